"""
The MEKF (attitude_ftc.mekf) under the faults real gyros and star trackers produce.

Sensors: a set the other MEKF tests do not use: star tracker 5 Hz / 5 arcsec, gyro ARW
0.01 deg/sqrt(h), RRW 0.01 deg/h/sqrt(h), turn-on bias (10, -5, 3) deg/h, 100 Hz; a
torque-free body tumbling at 0.05 rad/s (the paper's inertia). The faults are made by
the sensor objects (:class:`~attitude_ftc.sensors.GyroFault`, the gyro's range,
:class:`~attitude_ftc.sensors.AttitudeError`). The filter is told the sensors and the
body's acceleration authority: ``rate_accel_sigma`` 0.01 rad/s^2, above the 2e-3 rad/s^2
the tumbling body reaches (checked below).

Every case asserts, at every 100 Hz step of the 40 s run, that the attitude and the bias
error are inside the filter's own covariance: 3-D NEES <= chi2_3^-1(1 - 1e-8) = 40.1
each, a bound a consistent filter exceeds somewhere in a run with probability < 1e-4
(union bound over the 2 x 4001 steps), while the faults, unhandled, give NEES of 1e2 to
1e8 (checked for two of them). Recovery is measured against the fault-free run of the
same seed: from ``recovered_by`` on, the filter's attitude sigma stays within 10 % of
that run's. ``python test/test_mekf_faults.py`` prints the table of docs/MEKF.md.
"""
import math
import sys

from attitude_ftc import sensor_stream as sg
from attitude_ftc import sensors
from attitude_ftc.constants import ARCSEC, DEG_PER_H
from attitude_ftc.mekf import discrete_q, Mekf, MekfConfig
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

DT = 0.01
T_RUN = 40.0
STAR = sensors.StarTrackerConfig(rate_hz=5.0, sigma_arcsec=5.0)
GYRO = sensors.GyroConfig(arw_deg_rt_h=0.01, rrw_deg_h_rt_h=0.01,
                          initial_bias_deg_h=(10.0, -5.0, 3.0))
ACCEL = 0.01                       # rad/s^2, the tumbling body's authority (see above)
BOUND = chi2.isf(1e-8, 3)          # 40.1
TEN_DEG = math.radians(10.0)
SEED = 3


def _gyro(**kw):
    return sensors.GyroConfig(**{**GYRO.__dict__, **kw})


def _star(**kw):
    return sensors.StarTrackerConfig(**{**STAR.__dict__, **kw})


def _cfg(gyro=GYRO, star=STAR, **kw):
    kw.setdefault('rate_accel_sigma', ACCEL)
    return MekfConfig.from_sensors(star, gyro, **kw)


def _tumbling(w0=None, seed=5):
    rng = np.random.default_rng(seed)
    q0 = Rotation.random(random_state=rng).as_quat()
    if w0 is None:
        d = rng.normal(size=3)
        w0 = 0.05 * d / np.linalg.norm(d)
    return sg.Truth.torque_free(q0, w0, T_RUN, DT, substeps=1)


TRUTH = _tumbling()


def _bump(t):
    """Body rate (rad/s) whose x component exceeds 0.03 rad/s for 1 s, [20, 21] s."""
    x = 0.02 + (0.0134 * (1.0 - math.cos(2 * math.pi * (t - 19.0) / 3.0)) / 2.0
                if 19.0 <= t <= 22.0 else 0.0)
    return (x, -0.01, 0.015)


class _DroppedDt(Mekf):
    """A Mekf whose ``k``-th propagate call (grid time k of a replay) gets dt = nan."""

    def __init__(self, cfg, k):
        super().__init__(cfg)
        self._k, self._calls = k, 0

    def propagate(self, gyro_meas, dt):
        self._calls += 1
        return super().propagate(gyro_meas, math.nan if self._calls == self._k else dt)


class Run:
    """
    One filter run along one sensor stream, from a prior error drawn from P0 (seeded).

    ``drop_dt_at``: the gyro sample ending at that grid time comes with a rejected dt.
    """

    def __init__(self, star=STAR, gyro=GYRO, cfg=None, truth=TRUTH, seed=SEED,
                 drop_dt_at=None):
        cfg = cfg or _cfg(gyro, star)
        self.stream = sg.simulate_sensors(truth, star, gyro, seed=seed)
        self.filter = Mekf(cfg) if drop_dt_at is None else _DroppedDt(cfg, drop_dt_at)
        rng = np.random.default_rng(seed + 1000)
        dth0 = rng.normal(0.0, cfg.p0_att_sigma, 3)             # drawn from P0
        q_hat0 = (Rotation.from_quat(truth.q[0]) * Rotation.from_rotvec(-dth0)).as_quat()
        self.rp = sg.replay(self.filter, self.stream, q_hat0)
        e = self.rp.errors(self.stream)
        P = self.rp.P
        self.err = e
        self.nees_att = np.einsum('ki,ki->k', e[:, :3], np.linalg.solve(
            P[:, :3, :3], e[:, :3, None])[..., 0])
        self.nees_bias = np.einsum('ki,ki->k', e[:, 3:], np.linalg.solve(
            P[:, 3:, 3:], e[:, 3:, None])[..., 0])
        self.sigma = np.sqrt(P[:, range(3), range(3)])
        self.reasons = [r.reason for _, r in self.rp.records]

    def consistent(self):
        return self.nees_att.max() <= BOUND and self.nees_bias.max() <= BOUND

    def recovered_by(self, nominal, after):
        """
        Return when the attitude sigma has recovered to the fault-free run's.

        First time >= ``after`` (s) from which the attitude sigma stays within 10 %
        of the fault-free run's (inf if never).
        """
        ok = np.all(self.sigma <= 1.1 * nominal.sigma, axis=1)
        k0 = int(round(after / DT))
        bad = np.nonzero(~ok[k0:])[0]
        if not len(bad):
            return after
        return math.inf if bad[-1] + k0 + 1 >= len(ok) else (bad[-1] + k0 + 1) * DT

    def worst(self):
        """
        Return the largest attitude error and the filter's 3-sigma there, arcsec.

        (max attitude error, the filter's 3-sigma (largest axis) there), arcsec, once
        the filter has acquired (before, it says it is acquiring).
        """
        k0 = next(k for k, r in self.rp.records if r.accepted)
        n = np.linalg.norm(self.err[k0:, :3], axis=1)
        k = int(np.argmax(n))
        return n[k] / ARCSEC, 3 * self.sigma[k0 + k].max() / ARCSEC


@pytest.fixture(scope='module')
def nominal():
    return Run()


def _check(run, nominal, fault_end, recover_within):
    assert run.consistent(), (run.nees_att.max(), run.nees_bias.max())
    t = run.recovered_by(nominal, fault_end)
    assert t <= fault_end + recover_within, t
    return t


def test_tumbling_body_is_within_the_filters_acceleration_authority(nominal):
    accel = np.abs(np.diff(TRUTH.w, axis=0)).max() / DT
    assert accel < ACCEL / 3
    assert nominal.consistent() and nominal.filter.stats.gyro_replaced == 0


def test_leading_nan_gyro_sample_advances_time_and_grows_the_covariance():
    """
    A leading NaN gyro sample advances time and grows the covariance.

    The bug of a NaN after initialize and before any good reading: the step is taken
    (clock, rotation at the unknown rate 0, covariance), not skipped.
    """
    f = Mekf(_cfg())
    f.initialize([0.0, 0.0, 0.0, 1.0])
    P0 = f.P
    assert not f.propagate([math.nan] * 3, DT)
    assert f.time == DT and f.stats.gyro_nonfinite == 1 and f.stats.propagated == 1
    grow = (f.config.rate_prior_sigma * DT) ** 2
    assert np.allclose(np.diag(f.P - P0)[:3], grow, rtol=1e-6)
    assert f.propagate([0.01, 0.0, 0.0], DT) and f.time == 2 * DT


@pytest.mark.parametrize('acquire', [True, False])
def test_ten_leading_nan_gyro_samples(nominal, acquire):
    gyro = _gyro(faults=(sensors.GyroFault(0.0, 0.105, 'nan'),))
    cfg = _cfg(gyro, acquire=acquire)
    run = Run(gyro=gyro, cfg=cfg)
    f = run.filter
    assert f.stats.gyro_nonfinite == 10 and f.stats.propagated == len(run.stream.gyro)
    assert f.time == pytest.approx(T_RUN, abs=1e-9)            # the sample clock
    tr = np.trace(run.rp.P[:11, :3, :3], axis1=1, axis2=2)
    assert np.all(np.diff(tr) > 0)
    ref = nominal if acquire else Run(cfg=_cfg(acquire=False))
    _check(run, ref, 0.1, 2.0)


def test_one_stuck_gyro_sample(nominal):
    """
    One stuck gyro sample is rejected and replaced; nothing else changes.

    One sample stuck at 0.1 rad/s per axis, at 20 s: rejected, replaced by the last
    good reading; nothing else changes.
    """
    gyro = _gyro(faults=(sensors.GyroFault(19.995, 20.005, 'stuck', (0.1, 0.1, 0.1)),))
    run = Run(gyro=gyro)
    st = run.filter.stats
    assert st.gyro_implausible == 1 and st.gyro_replaced == 1
    _check(run, nominal, 20.0, 1.0)


def test_one_stuck_gyro_sample_with_the_default_acceleration_authority():
    """
    One stuck gyro sample is rejected with the default acceleration authority too.

    With the default rate_accel_sigma (1 rad/s^2, for the paper's closed loop) the
    0.1 rad/s sample is still rejected (its jump is above the 0.05 rad/s gate); the
    replacement then costs the filter ~20 arcsec of sigma, rebuilt over the next ~20 s.
    """
    cfg = _cfg(rate_accel_sigma=MekfConfig.rate_accel_sigma)
    gyro = _gyro(faults=(sensors.GyroFault(19.995, 20.005, 'stuck', (0.1, 0.1, 0.1)),))
    run = Run(gyro=gyro, cfg=_cfg(gyro, rate_accel_sigma=cfg.rate_accel_sigma))
    assert run.filter.stats.gyro_implausible == 1
    _check(run, Run(cfg=cfg), 20.0, T_RUN - 20.0 - DT)


def test_one_glitch_is_not_absorbed_into_the_bias(nominal):
    """+0.01 rad/s on one axis for one sample: rejected; the bias is untouched."""
    gyro = _gyro(faults=(sensors.GyroFault(19.995, 20.005, 'offset', (0.01, 0.0, 0.0)),))
    run = Run(gyro=gyro)
    assert run.filter.stats.gyro_implausible == 1
    _check(run, nominal, 20.0, 1.0)
    bias_sigma = np.sqrt(nominal.rp.P[:, range(3, 6), range(3, 6)])
    assert np.max(np.abs(run.rp.bias - nominal.rp.bias) / bias_sigma) < 0.2


def test_one_second_clipped():
    """
    One second of clipped gyro readings: flagged, replaced, still consistent.

    A gyro with a +-0.03 rad/s range on a body exceeding it for 1 s: the clipped
    readings are flagged saturated, replaced, and the filter stays consistent.
    """
    truth = sg.Truth.kinematic(TRUTH.q[0], _bump, T_RUN, DT)
    gyro = _gyro(range_deg_s=math.degrees(0.03))
    cfg = _cfg(gyro, rate_accel_sigma=0.05)          # the bump: up to 0.014 rad/s^2
    run = Run(gyro=gyro, cfg=cfg, truth=truth)
    clipped = np.abs(run.stream.gyro).max(axis=1) >= 0.03
    assert 95 <= clipped.sum() <= 105                  # 1 s at 100 Hz
    assert run.filter.stats.gyro_saturated == clipped.sum()
    assert np.array_equal(~run.rp.gyro_used, clipped)
    nominal = Run(cfg=_cfg(rate_accel_sigma=0.05), truth=truth)    # no range
    _check(run, nominal, 21.0, 5.0)


def test_whole_run_clipped_is_flagged_and_consistent():
    """
    A gyro clipped for the whole run is flagged saturated and the filter stays consistent.

    x rate 0.041-0.045 rad/s, range 0.03: every sample saturated on x. The filter says
    so (counts, rate_valid) and its covariance covers the error it makes.
    """
    truth = _tumbling(w0=(0.045, 0.015, -0.01))
    gyro = _gyro(range_deg_s=math.degrees(0.03))
    run = Run(gyro=gyro, truth=truth)
    f = run.filter
    assert f.stats.gyro_saturated == len(run.stream.gyro) == f.stats.gyro_replaced
    assert not f.rate_valid and not f.status()['rate_valid']
    assert run.consistent(), (run.nees_att.max(), run.nees_bias.max())
    nominal = Run(truth=truth)
    assert run.sigma[100:, 0].max() > 100 * nominal.sigma[100:, 0].max()   # said, loudly
    # without the range the filter still sees the clipped readings repeat exactly: stuck
    blind = Run(gyro=gyro, truth=truth, cfg=_cfg(GYRO))
    assert blind.filter.stats.gyro_stuck == len(run.stream.gyro) - 1
    assert blind.filter.stats.gyro_saturated == 0 and blind.consistent()
    # ... and with the repeat test off too, it takes them as rates
    blinder = Run(gyro=gyro, truth=truth, cfg=_cfg(GYRO, gyro_resolution=1.0))
    assert blinder.nees_att.max() > 10 * BOUND


def test_ten_degree_first_fix_does_not_capture_the_filter(nominal):
    star = _star(errors=(sensors.AttitudeError(0.0, 0.1, (TEN_DEG, 0.0, 0.0)),))
    run = Run(star=star)
    n = run.filter.config.acquire_fixes
    assert run.reasons[1] == 'acquiring: fix inconsistent with the previous one, chain restarted'
    assert run.reasons[n] == 'acquired' and run.filter.stats.chain_breaks == 1
    _check(run, nominal, 0.1 * (n + 1) + 0.1, 2.0)
    # the fix taken unchecked (acquire_fixes = 1) leaves a 10 deg error with sigma 5 arcsec
    blind = Run(star=star, cfg=_cfg(acquire_fixes=1))
    assert blind.nees_att.max() > 1e6


def test_lost_lock_after_a_captured_start_resets_the_attitude():
    """
    The lost-lock reset after a captured start takes the newest fix.

    After a captured start (a 10 deg first fix taken unchecked) the gated fixes agree
    with each other; after lost_lock_after the filter resets the attitude to the newest
    fix. The bias, never updated by a gated fix, is still its prior (estimate and
    covariance) and agrees with the chain: kept. Consistent from there on.
    """
    star = _star(errors=(sensors.AttitudeError(0.0, 0.1, (TEN_DEG, 0.0, 0.0)),))
    cfg = _cfg(acquire_fixes=1)
    run = Run(star=star, cfg=cfg)
    f = run.filter
    assert f.stats.lost_lock == 1 and run.reasons.count('reacquired') == 1
    assert f.stats.lost_lock_bias_reset == 0
    k = run.rp.records[run.reasons.index('reacquired')][0]
    assert k * DT == pytest.approx(0.2 + cfg.lost_lock_after)   # the chain starts at 0.2 s
    assert np.array_equal(run.rp.bias[k], np.zeros(3))
    assert np.allclose(run.rp.P[k, 3:, 3:], f.default_P0()[3:, 3:])
    assert run.nees_att[k:].max() <= BOUND and run.nees_bias[k:].max() <= BOUND


@pytest.mark.parametrize('frame', ['body', 'inertial'])
def test_six_seconds_of_a_star_tracker_wrong_by_ten_degrees(nominal, frame):
    """
    Six seconds of a star tracker wrong by ten degrees are gated and ridden out.

    [15, 21) s: every fix is gated; the filter rides on the gyro (body side: the wrong
    fixes disagree with each other through the gyro, the chain breaks at each; inertial
    side: they agree, but for less than lost_lock_after) and takes the first right fix.
    """
    rot = tuple(TEN_DEG * np.array([0.6, 0.8, 0.0]))
    star = _star(errors=(sensors.AttitudeError(15.0, 21.0, rot, frame),))
    run = Run(star=star)
    st = run.filter.stats
    gated = [k for k, r in run.rp.records if r.reason.startswith('gated')]
    assert len(gated) == 30 and gated[0] * DT == pytest.approx(15.0)
    assert st.lost_lock == 0
    assert (st.chain_breaks == 29) if frame == 'body' else (st.chain_breaks == 0)
    _check(run, nominal, 21.0, 5.0)


# --------------------------------------------------------------------------- stuck gyro
# Seed sets drawn here (not chosen): per set a truth (random attitude and tumble), a
# sensor seed, and a fault onset on the gyro grid anywhere in [15, 25) s (any phase of
# the star cycle). The first one is the module's TRUTH and SEED.
T3SIGMA = chi2.ppf(chi2.cdf(9.0, 1), 3)          # 14.16: the 3-sigma ellipsoid of a 3-vector


def _seed_sets(n, entropy, lo, hi):
    out = []
    for s in np.random.SeedSequence(entropy).spawn(n):
        a, b, c = (int(x) for x in s.generate_state(3))
        out.append((a, b, round(np.random.default_rng(c).uniform(lo, hi) / DT) * DT))
    return out


STUCK_SETS = [(5, SEED, 20.0)] + _seed_sets(3, 2201, 15.0, 25.0)


def _truth_of(truth_seed):
    return TRUTH if truth_seed == 5 else _tumbling(seed=truth_seed)


def _stuck_run(kind, truth_seed, seed, t0, **cfg):
    """2 s of a frozen gyro (held at its last reading) or of one stuck at 0, from t0."""
    fault = (sensors.GyroFault(t0, t0 + 2.0, 'frozen') if kind == 'frozen' else
             sensors.GyroFault(t0, t0 + 2.0, 'stuck', (0.0, 0.0, 0.0)))
    gyro = _gyro(faults=(fault,))
    return Run(gyro=gyro, cfg=_cfg(gyro, **cfg), truth=_truth_of(truth_seed), seed=seed)


def _fault_steps(t0, t1):
    """Gyro sample indices whose interval ends in [t0, t1) (the fault's samples)."""
    return np.arange(int(round(t0 / DT)) - 1, int(round(t1 / DT)) - 1)


@pytest.mark.parametrize('kind', ['frozen', 'zero'])
@pytest.mark.parametrize('truth_seed, seed, t0', STUCK_SETS)
def test_two_seconds_of_a_stuck_gyro(kind, truth_seed, seed, t0):
    """
    2 s of a frozen gyro, or of one stuck at 0: flagged at once, covered, recovered.

    Flagged (rate_valid false, gyro_stuck) within 0.1 s of the onset (frozen: at its first
    sample, an exact repeat; stuck at 0: the first zero is new, the rate test or the next
    repeat flags it) and on every sample after, up to the fault's end; no sample outside
    the fault flagged. The attitude error inside the filter's covariance at every step
    (NEES bound, attitude and bias); while flagged, the largest error within the 3-sigma
    (largest axis) of its step; the 3-sigma back to the fault-free run's (10 %) within
    5 s of the fault's end. The same filter with the repeat test off (a quantum of 1
    rad/s says nothing) shows what the test prevents.
    """
    t1 = t0 + 2.0
    run = _stuck_run(kind, truth_seed, seed, t0)
    nominal = Run(truth=_truth_of(truth_seed), seed=seed)
    steps = _fault_steps(t0, t1)
    flagged = ~run.rp.gyro_used
    first = steps[0] + int(np.argmax(flagged[steps]))
    assert flagged[steps].any() and (first - steps[0] + 1) * DT <= 0.1 + 1e-9
    assert flagged[first:steps[-1] + 1].all()
    assert flagged.sum() == steps[-1] + 1 - first            # none outside the fault
    st = run.filter.stats
    assert st.gyro_stuck >= len(steps) - 2 and st.lost_lock == 0
    assert st.gyro_replaced == flagged.sum()
    assert run.consistent(), (run.nees_att.max(), run.nees_bias.max())
    k = steps + 1                                            # grid times of the fault
    n = np.linalg.norm(run.err[k, :3], axis=1)
    j = int(np.argmax(n))
    assert n[j] <= 3.0 * run.sigma[k[j]].max(), (n[j], run.sigma[k[j]])
    assert run.recovered_by(nominal, t1) <= t1 + 5.0
    blind = _stuck_run(kind, truth_seed, seed, t0, gyro_resolution=1.0)
    assert blind.filter.stats.gyro_stuck == 0
    assert blind.nees_att.max() > 10 * BOUND


LOST_LOCK_SETS = [(5, SEED, 10.0)] + _seed_sets(3, 2202, 8.0, 12.0)


@pytest.mark.parametrize('truth_seed, seed, t0', LOST_LOCK_SETS)
def test_lost_lock_after_an_undetected_frozen_gyro_keeps_the_bias(truth_seed, seed, t0):
    """
    A frozen gyro the filter cannot see drives it to lost lock; the reset keeps the bias.

    With the repeat test off (``gyro_resolution`` 1 rad/s: repeats say nothing), 2 s of a
    frozen gyro from t0 carry the attitude away; the fixes are gated and, once the gyro is
    back, agree with each other through it. After lost_lock_after of them the filter
    resets the attitude to the newest fix; the chain's recent fixes agree through the
    gyro at the filter's bias too, so bias and bias covariance are kept exactly, and the
    bias error is inside its 3-sigma ellipsoid at the reset and at the end of the run
    (NEES <= 14.16), and inside the test bound at every step after the fault.
    """
    t1 = t0 + 2.0
    gyro = _gyro(faults=(sensors.GyroFault(t0, t1, 'frozen'),))
    cfg = _cfg(gyro, gyro_resolution=1.0)
    run = Run(gyro=gyro, cfg=cfg, truth=_truth_of(truth_seed), seed=seed)
    st = run.filter.stats
    assert st.lost_lock == 1 and st.lost_lock_bias_reset == 0 and st.gyro_stuck == 0
    k = run.rp.records[run.reasons.index('reacquired')][0]
    assert t1 < k * DT <= t1 + cfg.lost_lock_after + 1.0
    assert np.array_equal(run.rp.bias[k], run.rp.bias[k - 1])        # the estimate kept
    Q = discrete_q(cfg.sigma_v, cfg.sigma_u, DT)[3:, 3:]
    np.testing.assert_allclose(run.rp.P[k, 3:, 3:], run.rp.P[k - 1, 3:, 3:] + Q,
                               rtol=1e-12, atol=0)                     # ... and its covariance
    assert np.all(run.rp.P[k, :3, 3:] == 0.0)
    assert run.nees_bias[k] <= T3SIGMA and run.nees_bias[-1] <= T3SIGMA
    k1 = int(round(t1 / DT))
    assert run.nees_bias[k1:].max() <= BOUND and run.nees_att[k:].max() <= BOUND


def test_lost_lock_resets_the_bias_when_the_chain_contradicts_it():
    """
    A bias step the filter cannot follow: lost lock resets the bias to its prior too.

    A -30 deg/h step of the x bias at 5 s (an offset on the output from there): the
    converged filter drifts, its fixes are gated and agree with each other through the
    gyro at the prior's bias uncertainty, not at the filter's own: the reset after
    lost_lock_after returns the bias to the prior (which covers the new bias, (-20, -5, 3)
    deg/h against 0 +- 5) and the filter is consistent from there on.
    """
    step = np.array([-30.0 * DEG_PER_H, 0.0, 0.0])
    gyro = _gyro(faults=(sensors.GyroFault(5.0, T_RUN + 1.0, 'offset', tuple(step)),))
    run = Run(gyro=gyro)
    st = run.filter.stats
    assert st.lost_lock == 1 and st.lost_lock_bias_reset == 1
    k = run.rp.records[run.reasons.index('reacquired, bias reset')][0]
    assert np.array_equal(run.rp.bias[k], np.zeros(3))
    np.testing.assert_allclose(run.rp.P[k, 3:, 3:], run.filter.default_P0()[3:, 3:], rtol=1e-6)
    e = run.stream.bias[k:] + step - run.rp.bias[k:]       # the true bias has the step
    nees = np.einsum('ki,ki->k', e, np.linalg.solve(run.rp.P[k:, 3:, 3:], e[..., None])[..., 0])
    assert nees.max() <= BOUND and run.nees_att[k:].max() <= BOUND


# the first two: between fixes, and at a fix's time (the fix measures the loss at once)
REJECTED_SETS = [(5, SEED, 20.05), (5, SEED, 20.0)] + _seed_sets(3, 2203, 10.0, 30.0)


@pytest.mark.parametrize('truth_seed, seed, t_bad', REJECTED_SETS)
def test_one_rejected_time_step_is_covered(truth_seed, seed, t_bad):
    """
    One gyro sample whose dt is rejected: its rotation is lost, the covariance covers it.

    The sample's rotation (0.05 rad/s x 10 ms = 100 arcsec, 20 star sigmas) is dropped;
    the covariance grows by it (r r^T) and one period's Q. At every step the attitude
    NEES within the test bound; from the drop through the next five fixes (1 s), the
    error along the dropped rotation within 3 sigma along it (further on, that is the
    fault-free filter's chance: it reaches 3.13 sigma at 26.96 s in the first set with
    or without the drop); the next fixes accepted (none gated). Judged by the fault-free
    covariance (what the filter claimed before), the same error is far outside it until
    the next fix.
    """
    truth = _truth_of(truth_seed)
    k_bad = int(round(t_bad / DT))
    run = Run(truth=truth, seed=seed, drop_dt_at=k_bad)
    f, stream, Ps, e = run.filter, run.stream, run.rp.P, run.err[:, :3]
    assert f.stats.dt_rejected == 1 and f.stats.rejected_gate == 0
    assert run.consistent(), (run.nees_att.max(), run.nees_bias.max())
    u = truth.w[k_bad] / np.linalg.norm(truth.w[k_bad])       # the dropped rotation's axis
    w = slice(k_bad, k_bad + 100)
    along = np.abs(e[w] @ u) / np.sqrt(np.einsum('i,kij,j->k', u, Ps[w, :3, :3], u))
    assert along.max() <= 3.0, along.max()
    dropped = np.linalg.norm(truth.w[k_bad]) * DT
    assert dropped > 20 * STAR.sigma[0]
    if k_bad not in set(stream.star_idx.tolist()):
        nominal = Run(truth=truth, seed=seed)
        blind = np.einsum('ki,ki->k', e, np.linalg.solve(nominal.rp.P[:, :3, :3],
                                                         e[..., None])[..., 0])
        assert blind[w].max() > 10 * BOUND


def test_a_first_fix_that_initialises_the_filter_claims_no_more_than_it_knows():
    """
    A first fix that initialises the filter is not trusted until the chain confirms one.

    The first fix is 20 deg off (a wrong star pattern), the next right: the filter starts
    from the first fix with the unconfirmed attitude sigma (pi rad per axis), so its error
    is inside its covariance while it acquires; the chain restarts at the second fix and
    confirms the fourth, and the filter is consistent from there on.
    """
    star = _star(errors=(sensors.AttitudeError(0.0, 0.1, (math.radians(20.0), 0.0, 0.0)),))
    stream = sg.simulate_sensors(TRUTH, star, GYRO, seed=SEED)
    f = Mekf(_cfg())
    star_at = dict(zip(stream.star_idx.tolist(), range(len(stream.star_q))))
    nees, acquiring = [], []
    for k in range(len(stream.gyro) + 1):
        if k:
            f.propagate(stream.gyro[k - 1], DT)
        j = star_at.get(k)
        if j is not None:
            f.update(stream.star_q[j])
        if f.initialized:
            e = (Rotation.from_quat(f.attitude).inv()
                 * Rotation.from_quat(TRUTH.q[k])).as_rotvec()
            nees.append(float(e @ np.linalg.solve(f.P[:3, :3], e)))
            acquiring.append(f.acquiring)
    nees, acquiring = np.array(nees), np.array(acquiring)
    n = f.config.acquire_fixes
    assert acquiring[:n * 20].all() and not acquiring[n * 20 + 1:].any()
    assert f.stats.chain_breaks == 1 and f.stats.acquired == 1
    assert nees[acquiring].max() <= 1.0 + 1e-9          # |error| <= pi: NEES <= 1
    assert np.linalg.norm((Rotation.from_quat(stream.star_q[0]).inv()
                           * Rotation.from_quat(TRUTH.q[0])).as_rotvec()) > math.radians(19)
    assert nees.max() <= BOUND


def test_statistics_survive_initialize():
    """Faults counted before the first fix initialises the filter stay counted."""
    f = Mekf(_cfg())
    assert not f.propagate([math.nan, 0.01, 0.02], DT)
    assert not f.propagate([0.01, 0.01, 0.02], math.nan)
    f.update([0.0, 0.0, 0.0, 1.0])                   # initialises
    f.initialize([0.0, 0.0, 0.0, 1.0])               # and again
    st = f.status()
    assert st['gyro_nonfinite'] == 1 and st['dt_rejected'] == 1
    assert st['rejected_acquiring'] == 1


def fault_table():
    """
    Compute the rows of the fault table of docs/MEKF.md.

    Rows of the fault table of docs/MEKF.md: (case, max attitude error, the 3-sigma
    there, max NEES, recovery time after the fault's end).
    """
    nominal = Run()
    rows = []

    def row(name, run, ref, end):
        err, three = run.worst()
        rows.append((name, err, three, max(run.nees_att.max(), run.nees_bias.max()),
                     run.recovered_by(ref, end) - end))

    row('fault-free', nominal, nominal, 0.0)
    g = _gyro(faults=(sensors.GyroFault(0.0, 0.105, 'nan'),))
    row('10 leading NaN gyro samples', Run(gyro=g), nominal, 0.1)
    row('10 leading NaN, acquire=False', Run(gyro=g, cfg=_cfg(g, acquire=False)),
        Run(cfg=_cfg(acquire=False)), 0.1)
    g = _gyro(faults=(sensors.GyroFault(19.995, 20.005, 'stuck', (0.1, 0.1, 0.1)),))
    row('one sample stuck at 0.1 rad/s', Run(gyro=g), nominal, 20.0)
    g = _gyro(faults=(sensors.GyroFault(19.995, 20.005, 'offset', (0.01, 0.0, 0.0)),))
    row('one +0.01 rad/s glitch', Run(gyro=g), nominal, 20.0)
    default = _cfg(g, rate_accel_sigma=MekfConfig.rate_accel_sigma)
    row('one +0.01 rad/s glitch, default accel 1 rad/s^2', Run(gyro=g, cfg=default),
        Run(cfg=_cfg(rate_accel_sigma=MekfConfig.rate_accel_sigma)), 20.0)
    truth = sg.Truth.kinematic(TRUTH.q[0], _bump, T_RUN, DT)
    g = _gyro(range_deg_s=math.degrees(0.03))
    cfg = _cfg(g, rate_accel_sigma=0.05)
    row('1 s clipped at +-0.03 rad/s', Run(gyro=g, cfg=cfg, truth=truth),
        Run(cfg=_cfg(rate_accel_sigma=0.05), truth=truth), 21.0)
    truth = _tumbling(w0=(0.045, 0.015, -0.01))
    row('whole run clipped at +-0.03 rad/s', Run(gyro=g, truth=truth), Run(truth=truth),
        T_RUN)
    s = _star(errors=(sensors.AttitudeError(0.0, 0.1, (TEN_DEG, 0.0, 0.0)),))
    row('10 deg first fix', Run(star=s), nominal, 0.1)
    row('10 deg first fix, acquire_fixes=1 (lost lock)', Run(star=s, cfg=_cfg(acquire_fixes=1)),
        nominal, 10.2)
    rot = tuple(TEN_DEG * np.array([0.6, 0.8, 0.0]))
    for frame in ('body', 'inertial'):
        s = _star(errors=(sensors.AttitudeError(15.0, 21.0, rot, frame),))
        row('6 s star tracker wrong by 10 deg (%s)' % frame, Run(star=s), nominal, 21.0)
    row('whole run clipped, range not configured (repeats: stuck)',
        Run(gyro=g, truth=truth, cfg=_cfg(GYRO)), Run(truth=truth), T_RUN)
    row('2 s frozen gyro', _stuck_run('frozen', 5, SEED, 20.0), nominal, 22.0)
    row('2 s gyro stuck at 0', _stuck_run('zero', 5, SEED, 20.0), nominal, 22.0)
    row('2 s frozen gyro, repeat test off (lost lock, bias kept)',
        _stuck_run('frozen', 5, SEED, 10.0, gyro_resolution=1.0), nominal, 12.0)
    row('one rejected dt (20.05 s)', Run(drop_dt_at=2005), nominal, 20.05)
    return rows


if __name__ == '__main__':
    print('| case | max attitude error (arcsec) | filter 3-sigma there (arcsec) | '
          'max NEES (att, bias) | sigma back within 10 % after |')
    print('| --- | --- | --- | --- | --- |')
    for name, err, three, nees, rec in fault_table():
        print('| %s | %.1f | %.1f | %.3g | %s |' % (
            name, err, three, nees, 'never' if rec == math.inf else '%.2f s' % rec))
    sys.exit(0)
