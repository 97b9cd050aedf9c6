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
from attitude_ftc.constants import ARCSEC
from attitude_ftc.mekf import Mekf, MekfConfig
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


class Run:
    """One filter run along one sensor stream; ``prior`` fixes the drawn prior error."""

    def __init__(self, star=STAR, gyro=GYRO, cfg=None, truth=TRUTH, seed=SEED):
        cfg = cfg or _cfg(gyro, star)
        self.stream = sg.simulate_sensors(truth, star, gyro, seed=seed)
        self.filter = Mekf(cfg)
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
    # without the range the filter would take the clipped readings as rates
    blind = Run(gyro=gyro, truth=truth, cfg=_cfg(GYRO))
    assert blind.nees_att.max() > 10 * BOUND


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


def test_lost_lock_reset_returns_the_bias_to_its_prior():
    """
    The lost-lock reset returns the bias to its prior.

    After a captured start (a 10 deg first fix taken unchecked) the gated fixes agree
    with each other; after lost_lock_after the filter resets the attitude to the newest
    fix and the bias to its prior (estimate and covariance), and is consistent from
    there on.
    """
    star = _star(errors=(sensors.AttitudeError(0.0, 0.1, (TEN_DEG, 0.0, 0.0)),))
    cfg = _cfg(acquire_fixes=1)
    run = Run(star=star, cfg=cfg)
    f = run.filter
    assert f.stats.lost_lock == 1 and run.reasons.count('reacquired') == 1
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
    return rows


if __name__ == '__main__':
    print('| case | max attitude error (arcsec) | filter 3-sigma there (arcsec) | '
          'max NEES (att, bias) | sigma back within 10 % after |')
    print('| --- | --- | --- | --- | --- |')
    for name, err, three, nees, rec in fault_table():
        print('| %s | %.1f | %.1f | %.3g | %s |' % (
            name, err, three, nees, 'never' if rec == math.inf else '%.2f s' % rec))
    sys.exit(0)
