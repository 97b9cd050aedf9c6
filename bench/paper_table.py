"""
Print the README's table of the paper's figures beside this package's (headless core).

    python bench/paper_table.py [--seeds 20] [--quiet]

Figs. 1-3 continuous (law inside DOP853, as the paper), 100 Hz sampled with the
sampled-data guard, and the same with the disturbance observer (attitude_ftc.observer,
``disturbance_observer`` at its default bandwidth); Fig. 4 over N noise seeds (FKM vs
FFT), and the MEKF estimator.
A progress bar runs on stderr when it is a terminal (not with --quiet); the table on
stdout holds results only.
"""
import os
import sys

# The repository first on sys.path (no install needed), so the imports below follow code
# (E402); the third-party ones sort after attitude_ftc in the google order.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from attitude_ftc import cli  # noqa: E402 (see above)
from attitude_ftc import scenarios  # noqa: E402 (see above)
from attitude_ftc.estimators import MekfEstimator  # noqa: E402 (see above)
from attitude_ftc.simulate import simulate  # noqa: E402 (see above)
import numpy as np  # noqa: E402 (see above)


def from_text(t):
    """
    Return the cell of a 'from t' time: '20.2 s', or 'never'.

    'never' when the errors never stayed below the threshold.
    """
    return 'never' if t is None else '%.3g s' % t


def with_observer(name):
    """Return the scenario with the disturbance observer on."""
    scn = scenarios.get(name)
    return scn.replace(controller=scn.controller.replace(disturbance_observer=True))


def fig3_below(r):
    """Return the Fig. 3 'errors < 1e-14 from' cell of a sampled run."""
    below = r.first_below(1e-14)
    return (from_text(below) if below is not None
            else 'never: \\|delta omega\\| stays at round-off, at most %.1e after 22 s'
            % r.norms()[1][r.t >= 22].max())


def main(argv=None):
    p = cli.Parser(prog='bench/paper_table.py', description=__doc__)
    p.add_argument('--seeds', type=cli.integer(lo=1, hi=1000), default=20,
                   help='noise seeds of the Fig. 4 rows, 1..1000 (default %(default)s)')
    cli.add_quiet_argument(p)
    a = p.parse_args(argv)
    bar = cli.progress(9 + 3 * a.seeds, 'paper table', 'run', a.quiet)

    def run(*args, **kw):
        res = simulate(*args, **kw)
        bar.update(1)
        return res
    print('| figure | paper | continuous (DOP853) | 100 Hz sampled + guard | '
          '100 Hz + observer |')
    print('|---|---|---|---|---|')
    r1c, r1s = run('fig1_regulation', sampled=False), run('fig1_regulation')
    r1o = run(with_observer('fig1_regulation'))
    print('| Fig. 1: errors < 1e-14 from | "after 20 s" | %s | %s | %s |'
          % (from_text(r1c.first_below(1e-14)), from_text(r1s.first_below(1e-14)),
             from_text(r1o.first_below(1e-14))))
    print('| Fig. 1: max \\|u\\| for t >= 22 s | -> 0 | %.2e N m | %.2e N m | %.2e N m |'
          % tuple(r.norms()[2][r.t >= 22].max() for r in (r1c, r1s, r1o)))
    print('| Fig. 1: mu cap | kappa = 0.995 (mu 200 at 29.85 s) | %s (%.4g at %.2f s) | '
          '%s (%.4g at %.2f s) | %s (%.4g at %.2f s) |'
          % (r1c.cap_reason, r1c.mu.max(), r1c.cap_time, r1s.cap_reason, r1s.mu.max(),
             r1s.cap_time, r1o.cap_reason, r1o.mu.max(), r1o.cap_time))
    r2c, r2s = run('fig2_disturbance', sampled=False), run('fig2_disturbance')
    r2o = run(with_observer('fig2_disturbance'))
    print('| Fig. 2: \\|sigma(t_f)\\| | 3.62e-12 | %.3g | %.3g | %.3g |'
          % tuple(r.norms()[0][-1] for r in (r2c, r2s, r2o)))
    print('| Fig. 2: \\|omega(t_f)\\| | machine zero before t_f | %.2g rad/s | %.2g rad/s | '
          '%.2g rad/s |' % tuple(r.norms()[1][-1] for r in (r2c, r2s, r2o)))
    print('| Fig. 2: u(t_f) | -> [-1, -1, -1] | [%.7f, %.7f, %.7f] | [%.7f, %.7f, %.7f] | '
          '[%.7f, %.7f, %.7f] |' % (*r2c.u[-1], *r2s.u[-1], *r2o.u[-1]))
    r3c, r3s = run('fig3_tracking', sampled=False), run('fig3_tracking')
    r3o = run(with_observer('fig3_tracking'))
    print('| Fig. 3: errors < 1e-14 from | "after about 20 s" | %s | %s | %s |'
          % (from_text(r3c.first_below(1e-14)), fig3_below(r3s), fig3_below(r3o)))
    print('| Fig. 3: NaN anywhere | - | %s | %s | %s |'
          % tuple(bool(np.isnan(r.u).any()) for r in (r3c, r3s, r3o)))
    fft, fkm, mekf = [], [], []
    for seed in range(a.seeds):
        fft.append(run('fig4_noise_fft', seed=seed).summary())
        fkm.append(run('fig4_noise_fkm', seed=seed).summary())
        mekf.append(run('fig4_noise_fft', seed=seed, estimator=MekfEstimator(seed=seed))
                    .summary())
    caps = np.array([x['cap_time'] for x in fft])

    def m(rows, k):
        return np.mean([x[k] for x in rows])

    print()
    print('Fig. 4 over %d seeds (100 Hz, noisy; mean and rms over t = %g..%g s):'
          % (a.seeds, fft[0]['tail_from'], fft[0]['end']))
    print()
    print('| quantity | paper | FKM (kappa 0.85) | FFT | FFT + MEKF estimator |')
    print('|---|---|---|---|---|')
    spread = ('%.2f +- %.2f s (%.2f..%.2f)' % (caps.mean(), caps.std(ddof=1), caps.min(),
                                               caps.max()) if caps.size > 1
              else '%.2f s' % caps[0])
    print('| mu cap time | FKM 25.5 s, FFT 12.22 s | %.2f s | %s | %.2f s |'
          % (m(fkm, 'cap_time'), spread, m(mekf, 'cap_time')))
    print('| mean \\|u\\| | FKM > FFT | %.3g N m | %.3g N m | %.3g N m |'
          % (m(fkm, 'mean_torque_last'), m(fft, 'mean_torque_last'),
             m(mekf, 'mean_torque_last')))
    print('| rms \\|sigma\\| | FKM < FFT | %.3g | %.3g | %.3g |'
          % (m(fkm, 'rms_dsigma_last'), m(fft, 'rms_dsigma_last'), m(mekf, 'rms_dsigma_last')))
    print('| rms \\|omega\\| | FKM > FFT | %.3g rad/s | %.3g rad/s | %.3g rad/s |'
          % (m(fkm, 'rms_domega_last'), m(fft, 'rms_domega_last'),
             m(mekf, 'rms_domega_last')))
    bar.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
