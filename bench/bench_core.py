"""
Core (ROS-free) figures: the Fig. 1 sampled loop and one control-law evaluation.

Accuracy and wall time of the 30 s Fig. 1 sampled loop, and the cost of one control-law
evaluation.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_core.py [--runs 20]

Accuracy. Fig. 1 at 100 Hz sampled control (one RK4 step per 10 ms period) against the
same sampled loop with 64 RK4 sub-steps per period (itself checked against 128). With
x(t) = (sigma(t), omega(t)) at the 3001 sample times:
    global    max_t |x - x_ref|_inf / max_t |x_ref|_inf
    pointwise max_t |x(t) - x_ref(t)|_2 / |x_ref(t)|_2  (over all samples; x_ref != 0)
Target: both <= 1e-9.

Time. ``simulate('fig1_regulation')`` end to end (controller construction with its
sampled-data guard, the loop, the result arrays), then its two parts separately; one evaluation of
laws.regulation_torque_t and of FiniteTimeController.update_t (blocks of 2000 calls).
Targets: 30 s of Fig. 1 <= 0.05 s; one law evaluation <= 20 us (median).
Anchor: Basilisk's C++ core, about 0.3 s for the same 30 s with its MRP PD law at 1 kHz;
the like-for-like row runs our PD mode at 1 kHz (30000 steps).
"""
import argparse
import os
import sys

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import scenarios as S  # noqa: E402 (see above)
from attitude_ftc.control import FiniteTimeController  # noqa: E402 (see above)
from attitude_ftc.laws import regulation_torque_t, tracking_torque_t  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate, simulate_sampled  # noqa: E402 (see above)
from benchlib import header, per_call, repeat, spread  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)

BASILISK_S = 0.3          # s for 30 s simulated, MRP PD at 1 kHz (C++ core)


def accuracy():
    base = S.get('fig1_regulation')

    def run(k):
        return simulate_sampled(base.replace(substeps=k))

    def X(r):
        return np.hstack([r.sigma, r.omega])

    def g(a, b):
        return np.abs(a - b).max() / np.abs(b).max()

    x, ref, ref2 = X(run(1)), X(run(64)), X(run(128))
    nr = np.linalg.norm(ref, axis=1)
    ok = nr > 0.0
    pw = (np.linalg.norm(x - ref, axis=1)[ok] / nr[ok]).max()
    return g(x, ref), pw, g(ref, ref2), int(ok.sum())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--runs', type=int, default=20, help='repetitions of each timing')
    a = ap.parse_args(argv)
    header()
    scn = S.get('fig1_regulation')

    glob, pw, conv, npts = accuracy()
    print('\naccuracy of Fig. 1 (100 Hz, 1 RK4 step per period) vs 64 sub-steps:')
    print('  global    max|x - x_ref| / max|x_ref|      = %.3e  (target <= 1e-9: %s)'
          % (glob, 'met' if glob <= 1e-9 else 'MISSED'))
    print('  pointwise max |x(t) - x_ref(t)| / |x_ref(t)| = %.3e  over %d samples (%s)'
          % (pw, npts, 'met' if pw <= 1e-9 else 'MISSED'))
    print('  reference converged: 64 vs 128 sub-steps, global %.1e' % conv)

    simulate('fig1_regulation')                                            # warm up imports
    wall, cpu, res = repeat(lambda: simulate('fig1_regulation'), a.runs)
    print('\nsimulate("fig1_regulation"): 30 s simulated, 3001 samples, sampled 100 Hz + guard')
    print('  wall  ' + spread(wall))
    print('  cpu   ' + spread(cpu))
    med = float(np.median(wall))
    print('  target <= 0.05 s: %s; %.0fx real time; Basilisk anchor %.2f s -> ratio %.1fx'
          % ('met' if med <= 0.05 else 'MISSED', 30.0 / med, BASILISK_S, BASILISK_S / med))
    cfg = scn.controller.replace(control_period=scn.h, guard=True)
    w_ctor, _, _ = repeat(lambda: FiniteTimeController(cfg), a.runs)
    w_loop, _, _ = repeat(lambda c: simulate_sampled(scn, controller=c), a.runs,
                          setup=lambda: FiniteTimeController(cfg))
    print('  of which FiniteTimeController() (guard mu_limit; memoised, so repeated '
          'calls are cache hits; the first call in a process pays ~8-20 ms): '
          + spread(w_ctor))
    print('  of which the loop (3001 steps, pre-built controller): ' + spread(w_loop))
    print('  per step: %.2f us' % (np.median(w_loop) / 3001 * 1e6))

    pd = scn.replace(h=0.001, controller=scn.controller.replace(mode='pd'))
    w_pd, _, _ = repeat(lambda: simulate_sampled(pd, guard=False), max(3, a.runs // 4))
    print('\nlike-for-like with the anchor: PD mode, 1 kHz, 30 s (30001 steps):')
    print('  wall  ' + spread(w_pd) + '; Basilisk %.2f s -> ratio %.2fx'
          % (BASILISK_S, BASILISK_S / np.median(w_pd)))

    ctl = FiniteTimeController(cfg)
    ctl.arm(0.0)
    g = ctl.gains
    s, w = (0.3, -0.2, 0.1), (0.01, 0.02, -0.03)
    ref = ((0.1, 0.2, -0.1), (0.01, 0.01, 0.01), (0.0, 1e-4, 0.0))
    print('\none control-law evaluation (blocks of 2000 calls, %d blocks):' % a.runs)
    rows = [('laws.regulation_torque_t', lambda: regulation_torque_t(g, s, w, 1.5, 0.075)),
            ('laws.tracking_torque_t', lambda: tracking_torque_t(g, s, w, *ref, 1.5, 0.075)),
            ('FiniteTimeController.update_t', lambda: ctl.update_t(12.0, s, w)),
            ('FiniteTimeController.update', lambda: ctl.update(12.0, s, w))]
    for name, fn in rows:
        us = per_call(fn, 2000, a.runs) * 1e6
        print('  %-30s %s  (target <= 20 us: %s)' % (
            name, spread(us, 'us', fmt='%.2f'), 'met' if np.median(us) <= 20 else 'MISSED'))
    from benchlib import loadavg
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()
