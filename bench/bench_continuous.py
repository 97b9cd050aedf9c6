"""
The continuous-time simulator past kappa t_f, where the capped gain makes the loop stiff.

Run from the repository root after ``. scripts/bootstrap``::

    python bench/bench_continuous.py [--runs 3] [--explicit]

Fig. 1 with kappa = 0.999 for 1.2 t_f (36 s; mu capped at 1000 from 29.97 s): wall and
CPU time of ``simulate_continuous`` (DOP853 before the cap, Radau with the complex-step
Jacobian after it), with the right-hand side evaluations of each segment; the paper's
Fig. 1 (kappa = 0.995, 30 s) beside it. Target: under 5 s. ``--explicit`` also runs the
same scenario with DOP853 throughout (``capped_method='DOP853'``, the integrator before
the implicit segment; minutes) and prints how far its samples and summary figures are
from the implicit run's.
"""
import argparse
import os
import sys

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import scenarios as S  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate_continuous  # noqa: E402 (see above)
from benchlib import header, loadavg, repeat, spread  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)


def stiff_scenario():
    """Fig. 1 with kappa = 0.999 for 1.2 t_f."""
    fig1 = S.get('fig1_regulation')
    return fig1.replace(controller=fig1.controller.replace(kappa=0.999),
                        duration=1.2 * fig1.controller.t_f)


def compare(a, b):
    """Print the largest differences of samples and summary figures of runs a and b."""
    i = a.at(a.breaks[1])
    for name in ('sigma', 'omega', 'u'):
        x, y = getattr(a, name), getattr(b, name)
        print('  %-5s up to kappa t_f bitwise equal: %s; after it max |diff| %.3g '
              '(implicit max %.3g, explicit max %.3g)'
              % (name, np.array_equal(x[:i + 1], y[:i + 1]),
                 np.abs(x[i + 1:] - y[i + 1:]).max(), np.abs(x[i + 1:]).max(),
                 np.abs(y[i + 1:]).max()))
    sa, sb = a.summary(), b.summary()
    for key in sa:
        if key == 'rows':
            d = np.abs(np.array(sa[key]) - np.array(sb[key])).max(axis=0)
            print('  summary rows: max |diff| of |sigma|, |omega|, |u|: %.3g, %.3g, %.3g'
                  % tuple(d[1:4]))
        elif isinstance(sa[key], float):
            print('  %-18s implicit %-12.6g explicit %-12.6g |diff| %.3g'
                  % (key, sa[key], sb[key], abs(sa[key] - sb[key])))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--runs', type=int, default=3, help='repetitions of each timing')
    ap.add_argument('--explicit', action='store_true',
                    help='also run DOP853 throughout (minutes) and compare')
    a = ap.parse_args(argv)
    header()
    scn = stiff_scenario()
    for label, s in (('Fig. 1, kappa 0.999, 36 s', scn),
                     ('Fig. 1 (kappa 0.995, 30 s)', S.get('fig1_regulation'))):
        wall, cpu, r = repeat(lambda: simulate_continuous(s), a.runs)
        print('\n%s: %s' % (label, r.mode))
        print('  wall  ' + spread(wall))
        print('  cpu   ' + spread(cpu))
        print('  segments %s: right-hand side evaluations %s, Jacobians %d, LU %d'
              % (r.methods, r.segment_nfev, r.njev, r.nlu))
        if s is scn:
            print('  target < 5 s: %s' % ('met' if np.median(wall) < 5.0 else 'MISSED'))
            implicit = r
    if a.explicit:
        wall, cpu, r = repeat(lambda: simulate_continuous(scn, capped_method='DOP853'), 1)
        print('\nFig. 1, kappa 0.999, 36 s, DOP853 throughout: wall %.1f s, cpu %.1f s, '
              'right-hand side evaluations %s' % (wall[0], cpu[0], r.segment_nfev))
        compare(implicit, r)
    print('\nload average at the end: %s' % loadavg())


if __name__ == '__main__':
    main()
