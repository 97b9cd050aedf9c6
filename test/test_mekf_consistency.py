"""
Statistical consistency of the MEKF (attitude_ftc.mekf) over a seeded campaign.

Each of RUNS independent runs (a tumbling torque-free body with the paper's inertia,
random attitude, rate ~ N(0, 0.05 rad/s) per axis, the default sensors, the true initial
bias and the prior's attitude error drawn from the filter's P0) gives the filter's error
and covariance at ONE instant, the end of the run (T_RUN s) minus ``r mod 10`` gyro
steps for run r, so that all phases of the 10 Hz star cycle are sampled. Runs are
independent, so under the hypothesis "the filter is consistent" (errors Gaussian with
the filter's covariance P):

* the sum over runs of the 6-state NEES ``e^T P^-1 e`` is chi-square(6 RUNS), and the
  attitude and bias parts are chi-square(3 RUNS) each;
* the number of runs whose bias error is outside its 3-sigma ellipsoid (3-D NEES >
  chi2_3^-1(0.9973)) is Binomial(RUNS, 0.0027).

Each of these four statistics is tested at ALPHA = 2.5e-4 (the two NEES bounds: the
ALPHA/2 and 1 - ALPHA/2 chi-square quantiles; the count: the smallest c with P(X > c)
<= ALPHA), so a consistent filter fails this file with probability <= 4 ALPHA = 1e-3
(union bound) whatever campaign seed is drawn. Power: with RUNS = 500 the NEES bounds are
+-9.5 % of the mean (6-state) and +-13 % (3-state), so a covariance off by more than
about 10 % fails. ``python test/test_mekf_consistency.py --seeds 1 2 ...`` runs the same
campaign for other seeds.
"""
import argparse
import sys

from attitude_ftc import sensor_stream as sg
from attitude_ftc import sensors
from attitude_ftc.mekf import Mekf, MekfConfig
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import binom, chi2

DT = 0.01
STAR = sensors.StarTrackerConfig()
GYRO = sensors.GyroConfig()
CFG = MekfConfig.from_sensors(STAR, GYRO)
RUNS, T_RUN = 500, 6.0
SEED = 2024
ALPHA = 2.5e-4                   # false-failure probability of each of the 4 statistics
P3SIG = chi2.cdf(9.0, 1)         # 0.9973, the 3-sigma probability


def campaign(seed, runs=RUNS, duration=T_RUN):
    """
    Return errors and covariances at one instant of each of ``runs`` independent runs.

    Errors (runs, 6) ``[dtheta, db]`` and covariances (runs, 6, 6) at one instant of
    each of ``runs`` independent runs.
    """
    rng = np.random.default_rng(seed)
    truths = sg.Truth.torque_free_batch(Rotation.random(runs, rng).as_quat(),
                                        rng.normal(0.0, 0.05, (runs, 3)), duration, DT,
                                        substeps=1)
    P0 = Mekf(CFG).default_P0()
    sd0 = np.sqrt(np.diag(P0))
    every = sensors.star_every(STAR, GYRO)
    m = int(round(duration / DT))
    err, cov = np.empty((runs, 6)), np.empty((runs, 6, 6))
    for r, truth in enumerate(truths):
        b_true0 = rng.normal(0.0, sd0[3:])              # filter's bias prior: 0
        dth0 = rng.normal(0.0, sd0[:3])                 # q_true = q_hat (x) exp(dth0)
        q_hat0 = (Rotation.from_quat(truth.q[0]) * Rotation.from_rotvec(-dth0)).as_quat()
        stream = sg.simulate_sensors(truth, STAR, GYRO, seed=seed * 100_003 + r,
                                     initial_bias=b_true0)
        k = m - r % every
        f = sg.run_to(Mekf(CFG), stream, k, q_hat0, P0=P0)
        dth = Rotation.from_quat(f.attitude).inv() * Rotation.from_quat(truth.q[k])
        err[r] = np.concatenate([dth.as_rotvec(), stream.bias[k] - f.bias])
        cov[r] = f.P
    return err, cov


def _nees(e, P):
    return np.einsum('ri,ri->r', e, np.linalg.solve(P, e[..., None])[..., 0])


def verdicts(err, cov):
    """{statistic: (value, lower bound, upper bound, passed)} of the four tests."""
    runs = len(err)
    out = {}
    for name, sl, dof in (('nees_6', slice(0, 6), 6), ('nees_attitude', slice(0, 3), 3),
                          ('nees_bias', slice(3, 6), 3)):
        mean = float(_nees(err[:, sl], cov[:, sl, sl]).mean())
        lo, hi = chi2.ppf([ALPHA / 2, 1 - ALPHA / 2], dof * runs) / runs
        out[name] = (mean, lo, hi, bool(lo <= mean <= hi))
    outside = int(np.sum(_nees(err[:, 3:], cov[:, 3:, 3:]) > chi2.ppf(P3SIG, 3)))
    limit = int(binom.isf(ALPHA, runs, 1 - P3SIG))     # P(X > limit) <= ALPHA
    out['bias_outside_3sigma'] = (outside, 0, limit, outside <= limit)
    return out


def _report(seed, v):
    return 'seed %d: ' % seed + '; '.join(
        '%s %.4g in [%.4g, %.4g] %s' % (k, x, lo, hi, 'ok' if ok else 'FAIL')
        for k, (x, lo, hi, ok) in v.items())


def test_consistency_pooled_over_independent_runs(record_property):
    """
    The filter is consistent, pooled over independent runs.

    The four statistics of the module docstring, each at ALPHA = 2.5e-4: this test
    fails for a consistent filter with probability <= 1e-3.
    """
    v = verdicts(*campaign(SEED))
    print(_report(SEED, v))
    print('expected bias-outside count %.2f' % (RUNS * (1 - P3SIG)))
    for k, (x, *_rest) in v.items():
        record_property(k, x)
    assert all(ok for *_rest, ok in v.values()), _report(SEED, v)


def main(argv=None):
    ap = argparse.ArgumentParser(description='the consistency campaign for other seeds')
    ap.add_argument('--seeds', type=int, nargs='+', default=list(range(1, 11)))
    ap.add_argument('--runs', type=int, default=RUNS)
    a = ap.parse_args(argv)
    passed = 0
    for seed in a.seeds:
        v = verdicts(*campaign(seed, a.runs))
        print(_report(seed, v), flush=True)
        passed += all(ok for *_rest, ok in v.values())
    print('%d of %d campaigns passed (a consistent filter fails one with probability '
          '<= %.0e)' % (passed, len(a.seeds), 4 * ALPHA))
    return 0 if passed == len(a.seeds) else 1


if __name__ == '__main__':
    sys.exit(main())
