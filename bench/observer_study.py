"""
Print the disturbance observer's figures of docs/CONTROL_LAW.md (headless core).

    python bench/observer_study.py [--seeds 5] [--quiet]

Fig. 2 at 100 Hz with and without the observer; a slow disturbance (1 N m at 0.01 Hz per
axis) against the bandwidth; Fig. 4 (noise, FFT cap) with and without d = [1, 1, 1] N m
and the observer over noise seeds; plant inertias 10 % off the controller's; the guard's
critical mu when the observer's model is wrong (inertia, delay). No timings: the figures
do not depend on the machine.
"""
import math
import os
import sys

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import cli, guard, scenarios  # noqa: E402 (see above)
from attitude_ftc.constants import PAPER_INERTIA  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate_sampled  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)

J = np.array(PAPER_INERTIA)
H = 0.01


def observer(scn, on=True, **changes):
    """Return the scenario with the disturbance observer on (or off)."""
    return scn.replace(controller=scn.controller.replace(disturbance_observer=on, **changes))


def slow(t, f=0.01):
    """1 N m at f Hz on each axis, 120 degrees apart."""
    return tuple(math.sin(2.0 * math.pi * (f * t + i / 3.0)) for i in range(3))


def rms_20_30(r):
    ns = r.norms()[0]
    return float(np.sqrt(np.mean(ns[(r.t >= 20.0 - 1e-9) & (r.t <= 30.0 + 1e-9)] ** 2)))


def main(argv=None):
    p = cli.Parser(prog='bench/observer_study.py', description=__doc__)
    p.add_argument('--seeds', type=cli.integer(lo=1, hi=100), default=5,
                   help='noise seeds of the Fig. 4 rows, 1..100 (default %(default)s)')
    cli.add_quiet_argument(p)
    a = p.parse_args(argv)
    bar = cli.progress(2 + 4 + 4 * a.seeds + 8, 'observer study', 'run', a.quiet)

    def run(*args, **kw):
        res = simulate_sampled(*args, **kw)
        bar.update(1)
        return res

    fig2 = scenarios.get('fig2_disturbance')
    print('Fig. 2 at 100 Hz (guard on):')
    print()
    print('| | \\|sigma(t_f)\\| | \\|omega(t_f)\\| | max abs(u(t_f) + d) | mu cap |')
    print('|---|---|---|---|---|')
    for on in (False, True):
        r = run(observer(fig2, on))
        ns, nw, _ = r.norms()
        print('| %s | %.3g | %.2g rad/s | %.2g N m | %.4g |'
              % ('observer (2 rad/s)' if on else 'no observer', ns[-1], nw[-1],
                 np.abs(r.u[-1] + 1.0).max(), r.mu.max()))
    print()
    print('Slow disturbance, 1 N m at 0.01 Hz per axis (Fig. 1 maneuver, 100 s), max '
          '|sigma| over the last 10 s:')
    print()
    print('| observer bandwidth | max \\|sigma\\| | ratio to no observer | 3 (2 pi f / bw)^2 |')
    print('|---|---|---|---|')
    fig1 = scenarios.get('fig1_regulation').replace(duration=100.0)
    base = None
    for bw in (None, 1.0, 2.0, 5.0):
        changes = {} if bw is None else {'observer_bandwidth': bw}
        r = run(observer(fig1, bw is not None, **changes), disturbance=slow)
        ns = r.norms()[0]
        tail = float(ns[r.t >= 90.0 - 1e-9].max())
        if bw is None:
            base = tail
            print('| none | %.3g | 1 | - |' % tail)
        else:
            print('| %g rad/s | %.3g | 1/%.0f | 1/%.0f |'
                  % (bw, tail, base / tail, 1.0 / (3.0 * (2 * math.pi * 0.01 / bw) ** 2)))
    print()
    print('Fig. 4 (noise, FFT cap), rms |sigma| over 20-30 s, seeds 0..%d:' % (a.seeds - 1))
    print()
    print('| seed | no d, no observer | d, no observer | no d, observer | d, observer | '
          'd, observer / no d, observer |')
    print('|---|---|---|---|---|---|')
    fig4 = scenarios.get('fig4_noise_fft')
    ratios = []
    for seed in range(a.seeds):
        row = []
        for on in (False, True):
            for d in ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)):
                row.append(rms_20_30(run(observer(fig4, on).replace(disturbance=d),
                                         seed=seed)))
        ratios.append(row)
        print('| %d | %.3g | %.3g (x%.1f) | %.3g (x%.2f) | %.3g (x%.2f) | %.4f |'
              % (seed, row[0], row[1], row[1] / row[0], row[2], row[2] / row[0], row[3],
                 row[3] / row[0], row[3] / row[2]))
    print()
    print("Plant inertia off the controller's (Fig. 2, observer 2 rad/s); guard "
          'mu_critical of the loop with that plant:')
    print()
    print('| plant J | \\|sigma(t_f)\\| no observer | \\|sigma(t_f)\\| observer | '
          'mu_critical no observer | mu_critical observer |')
    print('|---|---|---|---|---|')
    for label, scale in (('1.1 J', 1.1), ('0.9 J', 0.9), ('D J D, D^2 = diag(1.1, 0.9, 1)',
                                                          (1.1, 0.9, 1.0))):
        D = np.diag(np.sqrt(np.broadcast_to(scale, 3)))
        Jp = D @ J @ D
        cells = []
        for on in (False, True):
            scn = observer(fig2, on).replace(inertia=tuple(map(tuple, Jp)),
                                             inertia_mismatch=True)
            cells.append(run(scn).norms()[0][-1])
        g0 = guard.mu_limit(J, 8.0, 1.0, 30.0, H, plant_inertia=Jp).mu_critical
        g1 = guard.mu_limit(J, 8.0, 1.0, 30.0, H, observer_bandwidth=2.0,
                            plant_inertia=Jp).mu_critical
        print('| %s | %.3g | %.3g | %.5g | %.5g |' % (label, cells[0], cells[1], g0, g1))
    bar.update(2)
    print()
    print('Guard mu_critical when the loop has a delay the observer does not assume '
          '(delay, assumed):')
    print()
    print('| bandwidth | (0, 0) | (1, 1) | (1, 0) | (2, 0) |')
    print('|---|---|---|---|---|')
    for bw in (2.0, 10.0, 20.0, 50.0):
        cells = []
        for d, d_o in ((0, 0), (1, 1), (1, 0), (2, 0)):
            def rho(mu):
                return guard.spectral_radius(J, 8.0, 1.0, 30.0, H, mu, d, bw, d_o)
            if rho(1.0) >= 1.0:
                cells.append('unstable at every mu')
            else:
                cells.append('%.4g' % guard._bisect(lambda m: rho(m) < 1.0, 1.0, 40.0))
        print('| %g rad/s | %s |' % (bw, ' | '.join(cells)))
    bar.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
