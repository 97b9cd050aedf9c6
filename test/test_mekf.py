"""
Tests of the star-tracker/gyro MEKF, its sensor models and the offline streams.

Tests of the star-tracker/gyro MEKF (attitude_ftc.mekf), its sensor models
(attitude_ftc.sensors) and the offline streams (attitude_ftc.sensor_stream): equations,
sensor statistics, bad input, dropouts, large initial errors. ROS-free; all random
streams are seeded. The filter's statistical consistency is in
test_mekf_consistency.py, its faults in test_mekf_faults.py.
"""
import dataclasses
import math

from attitude_ftc import sensor_stream as sg
from attitude_ftc import sensors
from attitude_ftc.constants import DEG_PER_H
from attitude_ftc.mekf import discrete_phi, discrete_q, Mekf, MekfConfig
from attitude_ftc.quaternion import exp_t as quat_exp
from attitude_ftc.quaternion import from_columns as quat_columns
from attitude_ftc.quaternion import log_t as quat_log
from attitude_ftc.quaternion import mul_t as quat_mul
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

DT = 0.01
STAR = sensors.StarTrackerConfig()
GYRO = sensors.GyroConfig()
CFG = MekfConfig.from_sensors(STAR, GYRO)
CFG1 = MekfConfig.from_sensors(STAR, GYRO, acquire_fixes=1)    # first fix unchecked
SIGMA_ST = STAR.sigma[0]
P3SIG = chi2.cdf(9.0, 1)                 # 0.9973: the 3-sigma probability


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _perturb(q, rotvec):
    """
    Return q (x) exp(-rotvec), an estimate whose error is rotvec.

    The error dtheta is defined by q = q_hat (x) exp(dtheta).
    """
    return (Rotation.from_quat(q) * Rotation.from_rotvec(-np.asarray(rotvec))).as_quat()


def _truths(n, duration, seed):
    rng = np.random.default_rng(seed)
    q0 = Rotation.random(n, rng).as_quat()
    w0 = rng.normal(0.0, 0.05, (n, 3))            # rad/s, the paper's |w(0)| scale
    return sg.Truth.torque_free_batch(q0, w0, duration, DT, substeps=1)


def _nees_bounds(dof, runs, p=0.95):
    lo, hi = chi2.ppf([(1 - p) / 2, (1 + p) / 2], dof * runs) / runs
    return lo, hi


# --------------------------------------------------------------------------- equations

@pytest.mark.parametrize('w, dt', [((0.0, 0.0, 0.0), 0.01), ((3e-4, -2e-4, 5e-4), 0.01),
                                   ((0.03, 0.04, -0.05), 0.01), ((0.3, -0.2, 0.5), 0.37),
                                   ((2.0, 1.0, -3.0), 0.01)])
def test_phi_is_matrix_exponential(w, dt):
    F = np.zeros((6, 6))
    F[:3, :3] = -_skew(w)
    F[:3, 3:] = -np.eye(3)
    assert np.allclose(discrete_phi(np.array(w), dt), expm(F * dt), rtol=0, atol=1e-15)


def test_q_is_van_loan_integral():
    """
    Q is the Van Loan integral of the continuous process noise.

    Q equals int_0^dt Phi(s) G Qc G^T Phi(s)^T ds exactly at zero rate, and to
    O(|w| dt) at the tumbling rates used here.
    """
    sv, su, dt = GYRO.sigma_v, GYRO.sigma_u, DT
    G = np.diag([-1.0, -1, -1, 1, 1, 1])
    Qc = np.diag([sv ** 2] * 3 + [su ** 2] * 3)

    def integral(w):
        return quad_vec(lambda s: (lambda p: p @ G @ Qc @ G.T @ p.T)(discrete_phi(w, s)),
                        0.0, dt, epsabs=1e-30, epsrel=1e-12)[0]

    Q = discrete_q(sv, su, dt)
    assert np.allclose(integral(np.zeros(3)), Q, rtol=1e-9, atol=0)
    w = np.array([0.03, 0.04, -0.05])
    assert np.abs(integral(w) - Q).max() <= 2 * np.linalg.norm(w) * dt * np.abs(Q).max()


quat_st = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: np.array(v) / np.linalg.norm(v))
vec_st = st.lists(st.floats(-3, 3), min_size=3, max_size=3).map(np.array)


@settings(max_examples=200, deadline=None)
@given(quat_st, quat_st, vec_st)
def test_quaternion_helpers_match_scipy(p, q, v):
    ref = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat()
    pq = np.array(quat_mul(p, q))
    assert np.allclose(pq, ref, atol=1e-12) or np.allclose(pq, -ref, atol=1e-12)
    assert np.allclose(np.array(quat_exp(v)) * np.sign(quat_exp(v)[3] or 1.0),
                       Rotation.from_rotvec(v).as_quat(canonical=True), atol=1e-12)
    r = np.array(quat_log(q))
    assert np.linalg.norm(r) <= math.pi + 1e-12                      # the short way round
    assert (Rotation.from_rotvec(r).inv() * Rotation.from_quat(q)).magnitude() < 1e-9
    if np.linalg.norm(r) < math.pi - 1e-6:                           # +-pi n are one rotation
        assert np.allclose(quat_log(-q), r, atol=1e-9)               # sign-blind


def test_propagation_is_exact_for_noise_free_gyro():
    """
    Propagation with a noise-free, bias-free gyro reproduces the truth.

    Bias-free, noise-free delta-angle gyro: 30 s of propagation only (no star tracker)
    reproduces the tumbling truth to 1e-10 rad.
    """
    truth = _truths(1, 30.0, 7)[0]
    gyro = sensors.GyroConfig(arw_deg_rt_h=0.0, rrw_deg_h_rt_h=0.0,
                              initial_bias_deg_h=(0, 0, 0))
    stream = sg.simulate_sensors(truth, STAR, gyro, seed=1)
    f = Mekf(CFG)
    f.initialize(truth.q[0])
    for g in stream.gyro:
        assert f.propagate(g, DT)
    err = (Rotation.from_quat(f.attitude).inv() * Rotation.from_quat(truth.q[-1])).magnitude()
    assert err < 1e-10


def test_converged_sigmas_after_60s(record_property):
    """
    The filter's converged sigmas after 60 s of the default sensors.

    What the filter claims after 60 s of the default sensors on a tumbling body (the
    covariance depends on the rates only, not on the draws; test_mekf_consistency.py
    checks that the errors follow it): attitude 1-sigma below 0.25 x the star tracker's,
    bias 3-sigma below 0.1 deg/h from the 5 deg/h prior.
    """
    stream = _stream(60.0, 61)
    f = sg.run_to(Mekf(CFG), stream, len(stream.gyro), stream.truth.q[0])
    att, bias3 = f.attitude_sigma.max() / SIGMA_ST, 3 * f.bias_sigma.max() / DEG_PER_H
    print(f'after 60 s: attitude sigma {att:.3f} x star tracker, bias 3-sigma {bias3:.4f} deg/h')
    record_property('attitude_sigma_over_star', att)
    assert att < 0.25 and bias3 < 0.1


# --------------------------------------------------------------------------- sensors

def test_datasheet_units():
    assert SIGMA_ST == pytest.approx(9.696e-6, rel=1e-3)               # 2 arcsec
    assert GYRO.sigma_v == pytest.approx(0.003 * math.pi / 180 / 60)    # deg/sqrt(h)
    assert GYRO.sigma_u == pytest.approx(0.004 * math.pi / 180 / 3600 / 60)
    assert GYRO.initial_bias[0] == pytest.approx(3.0 * math.pi / 180 / 3600)
    assert GYRO.rate_noise_sigma(DT) == pytest.approx(GYRO.sigma_v / math.sqrt(DT), rel=1e-6)
    assert GYRO.bias_step_sigma(DT) == pytest.approx(GYRO.sigma_u * math.sqrt(DT))


def _static_truth(duration):
    n = int(round(duration / DT))
    q = np.tile(Rotation.from_euler('xyz', [10, 20, 30], degrees=True).as_quat(), (n + 1, 1))
    return sg.Truth(DT, q, np.zeros((n + 1, 3)))


def _std_ok(x, sigma, n):
    """Sample std of n N(0, sigma^2) samples within the 99.99 % chi-square interval."""
    lo, hi = np.sqrt(chi2.ppf([5e-5, 1 - 5e-5], n) / n) * sigma
    return lo <= x <= hi


def test_gyro_noise_statistics():
    """
    The gyro's white noise, bias steps and initial bias have their stated statistics.

    White noise per sample sqrt(sv^2/dt + su^2 dt/12); bias steps su sqrt(dt); the
    initial bias is the configured one (600 s at rest, 60k samples per axis).
    """
    stream = sg.simulate_sensors(_static_truth(600.0), STAR, GYRO, seed=3)
    b = stream.bias
    assert np.allclose(b[0], GYRO.initial_bias)
    steps = np.diff(b, axis=0).ravel()
    assert _std_ok(steps.std(), GYRO.bias_step_sigma(DT), steps.size)
    white = (stream.gyro - 0.5 * (b[:-1] + b[1:])).ravel()
    assert _std_ok(white.std(), GYRO.rate_noise_sigma(DT), white.size)
    assert abs(white.mean()) < 5 * GYRO.rate_noise_sigma(DT) / math.sqrt(white.size)
    # angle random walk: the integrated white noise after T has std sv sqrt(T)
    ang = np.cumsum(white.reshape(-1, 3) * DT, axis=0)
    ang_T = ang[99::100]                                  # every 1 s
    incr = np.diff(ang_T, axis=0).ravel()
    assert _std_ok(incr.std(), GYRO.sigma_v * 1.0, incr.size)


def test_star_tracker_noise_and_dropouts():
    star = sensors.StarTrackerConfig(sigma_arcsec=(1.0, 2.0, 8.0),
                                     dropout_windows=((10.0, 15.0),), dropout_probability=0.2)
    truth = _static_truth(600.0)
    stream = sg.simulate_sensors(truth, star, GYRO, seed=5)
    t = stream.star_idx * DT
    assert not np.any((t >= 10.0) & (t < 15.0))
    assert np.any(np.isclose(t, 15.0))
    n_total = 6001
    in_window = 50
    kept = len(t) / (n_total - in_window)
    assert abs(kept - 0.8) < 4 * math.sqrt(0.2 * 0.8 / (n_total - in_window))
    assert len(t) + len(stream.star_dropped_idx) == n_total
    v = (Rotation.from_quat(truth.q[stream.star_idx]).inv()
         * Rotation.from_quat(stream.star_q)).as_rotvec()
    for axis in range(3):
        assert _std_ok(v[:, axis].std(), star.sigma[axis], len(v))


def test_sensor_streams_are_seeded():
    truth = _truths(1, 5.0, 1)[0]
    star = sensors.StarTrackerConfig(dropout_probability=0.3)
    a, b = (sg.simulate_sensors(truth, star, GYRO, seed=11) for _ in range(2))
    c = sg.simulate_sensors(truth, star, GYRO, seed=12)
    assert np.array_equal(a.gyro, b.gyro) and np.array_equal(a.star_q, b.star_q)
    assert np.array_equal(a.star_idx, b.star_idx)
    assert not np.array_equal(a.gyro, c.gyro) and not np.array_equal(a.star_idx, c.star_idx)


def test_online_sensors_and_offline_streams_are_one_model():
    """
    The online sensors and the offline streams are one model.

    The closed loop samples sensors.Gyro / StarTracker one step at a time, the offline
    stream over a whole truth at once: one seed gives the same samples either way
    (dropout windows, losses, a clipping range and faults included), and a block of K
    gyro samples is the Farrenkopf sample of eq. 7.52 with, per sample, 3 bias-walk
    normals then 3 white-noise normals (checked against scipy's rotation vectors).
    """
    truth = _truths(1, 3.0, 17)[0]
    q = [tuple(x) for x in truth.q]
    star = sensors.StarTrackerConfig(
        dropout_windows=((0.5, 1.2),), dropout_probability=0.3,
        errors=(sensors.AttitudeError(1.5, 2.0, (0.1, 0.0, 0.0)),
                sensors.AttitudeError(2.2, 2.5, (0.0, 0.0, 0.2), 'inertial')))
    gyro = sensors.GyroConfig(range_deg_s=10.0, faults=(
        sensors.GyroFault(0.5, 0.52, 'stuck', (0.1, 0.1, 0.1)),
        sensors.GyroFault(1.0, 1.01, 'offset', (0.01, 0.0, 0.0)),
        sensors.GyroFault(1.5, 1.8, 'clip', 0.01), sensors.GyroFault(2.0, 2.05, 'nan'),
        sensors.GyroFault(2.5, 2.6, 'frozen')))
    every = sensors.star_every(star, gyro)
    stream = sg.simulate_sensors(truth, star, gyro, seed=8)
    rng_gyro, rng_star, rng_loss = sensors.sensor_generators(8)
    online = sensors.StarTracker(star, rng_star, rng_loss)
    got = {k: online.sample(k * DT, q[k]) for k in range(0, len(q), every)}
    assert sorted(k for k, m in got.items() if m is None) == list(stream.star_dropped_idx)
    assert 0 < len(stream.star_dropped_idx) < len(got)
    np.testing.assert_array_equal([got[k] for k in stream.star_idx], stream.star_q)
    g = sensors.Gyro(gyro, rng_gyro)
    assert g.sample(q[0]) is None
    w_online = np.array([g.sample(q[k]) for k in range(1, len(q))])
    np.testing.assert_array_equal(w_online, stream.gyro)
    assert g.bias == tuple(stream.bias[-1])
    # the faults and the range, where they were put
    w, t_end = stream.gyro, np.arange(1, len(q)) * DT
    assert np.all(np.abs(w[np.isfinite(w)]) <= math.radians(10.0))
    stuck = (t_end >= 0.5 - 1e-9) & (t_end < 0.52 - 1e-9)
    assert stuck.sum() == 2 and np.all(w[stuck] == 0.1)
    assert np.all(np.isnan(w[(t_end >= 2.0 - 1e-9) & (t_end < 2.05 - 1e-9)]))
    frozen = np.flatnonzero((t_end >= 2.5 - 1e-9) & (t_end < 2.6 - 1e-9))
    assert len(frozen) == 10 and np.all(w[frozen] == w[frozen[0] - 1])
    assert not np.array_equal(w[frozen[-1] + 1], w[frozen[0] - 1])
    assert np.all(np.abs(w[(t_end >= 1.5 - 1e-9) & (t_end < 1.8 - 1e-9)]) <= 0.01)
    v = (Rotation.from_quat(truth.q[stream.star_idx]).inv()
         * Rotation.from_quat(stream.star_q)).as_rotvec()
    t_star = stream.star_idx * DT
    wrong = (t_star >= 1.5 - 1e-9) & (t_star < 2.0 - 1e-9)
    assert np.all(np.abs(v[wrong, 0] - 0.1) < 1e-4) and np.all(np.abs(v[~wrong]) < 0.25)
    # eq. 7.52, per sample N_u then N_v
    z = np.random.default_rng(6).standard_normal((len(q) - 1, 6))
    w, b = sensors.Gyro(GYRO, np.random.default_rng(6)).samples(quat_columns(truth.q))
    b_ref = GYRO.initial_bias + np.vstack([np.zeros(3), np.cumsum(
        GYRO.bias_step_sigma(DT) * z[:, :3], axis=0)])
    rot = Rotation.from_quat(truth.q)
    w_ref = ((rot[:-1].inv() * rot[1:]).as_rotvec() / DT + 0.5 * (b_ref[:-1] + b_ref[1:])
             + GYRO.rate_noise_sigma(DT) * z[:, 3:])
    np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=0)
    # the rotation over one period, from O(1) quaternions, carries ~1e-16 rad of
    # round-off in either implementation: 1e-13 rad/s once divided by dt
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-13)


def test_simulator_rejects_unaligned_clocks():
    truth = _truths(1, 1.0, 1)[0]
    with pytest.raises(ValueError):
        sg.simulate_sensors(truth, sensors.StarTrackerConfig(rate_hz=7.0), GYRO)
    with pytest.raises(ValueError):
        sg.simulate_sensors(truth, STAR, sensors.GyroConfig(rate_hz=50.0))


# --------------------------------------------------------------------------- robustness

def _stream(duration, seed, star=STAR):
    truth = _truths(1, duration, seed)[0]
    return sg.simulate_sensors(truth, star, GYRO, seed=seed)


def _att_nees(rp, stream, k):
    e = rp.errors(stream)[k, :3]
    return float(e @ np.linalg.solve(rp.P[k, :3, :3], e))


def test_star_tracker_dropout_5s():
    """
    A 5 s star-tracker dropout: propagation only, consistent, recovered within 3 s.

    20 runs with no star tracker during [30, 35) s: propagate only, covariance grows
    and is reported (time_since_update, star_tracker_stale), the first fix after it is
    accepted; the attitude sigma is back within 10 % of its pre-gap value within 3 s.
    Consistency through the gap: the 6-state NEES summed over the (independent) runs at
    the gap's last step, and 3 s after it, each inside its chi-square(6 x 20) bounds at
    2.5e-4 per bound pair (false-failure rate <= 5e-4 for a consistent filter).
    """
    star = sensors.StarTrackerConfig(dropout_windows=((30.0, 35.0),))
    k0, k1 = int(round(29.9 / DT)), int(round(35.0 / DT))     # last fix before, first after
    runs = 20
    nees, recovery, growth = [], [], []
    for seed, truth in enumerate(_truths(runs, 40.0, 100)):
        stream = sg.simulate_sensors(truth, star, GYRO, seed=100 + seed)
        rp = sg.replay(Mekf(CFG), stream, stream.truth.q[0])
        assert rp.since_update[k1 - 1] == pytest.approx(5.09, abs=1e-6)
        assert rp.stale[k1 - 1] and not rp.stale[k0 + 49] and rp.stale[k0 + 51]
        assert not rp.stale[k1]
        ks = [k for k, _ in rp.records]
        assert not any(k0 < k < k1 for k in ks)
        tr = np.trace(rp.P[k0:k1, :3, :3], axis1=1, axis2=2)
        assert np.all(np.diff(tr) > 0)                       # grows at every step of the gap
        assert tr[-1] > 2.0 * tr[0]
        rec = dict(rp.records)[k1]
        assert rec.accepted and rec.reason == 'ok' and rec.gap == pytest.approx(5.1, abs=1e-6)
        sig = np.sqrt(rp.P[:, range(3), range(3)])
        every = int(round(STAR.period / DT))     # compare post-update values (sawtooth)
        back = np.all(sig[k1::every] < 1.1 * sig[k0], axis=1)
        recovery.append(np.argmax(back) * STAR.period)
        assert back.any() and np.all(back[np.argmax(back):])     # and stays back
        growth.append(tr[-1] / tr[0])
        nees.append(rp.nees(stream)[[k1 - 1, k1 + 300]])
    avg = np.mean(nees, axis=0)
    lo, hi = _nees_bounds(6, runs, 1 - 2.5e-4)
    print(f'dropout: attitude variance trace grew x{min(growth):.2f}-{max(growth):.2f} over '
          f'the gap; sigma back within 10 % of pre-gap after {max(recovery):.2f} s at most; '
          f'run-averaged NEES {avg[0]:.2f} at the end of the gap, {avg[1]:.2f} 3 s after, '
          f'bounds [{lo:.2f}, {hi:.2f}]')
    assert max(recovery) <= 3.0
    assert np.all((lo <= avg) & (avg <= hi))


def test_quaternion_sign_flip_changes_nothing():
    """Feeding -q for every other star sample gives the same estimate and NIS."""
    stream = _stream(20.0, 21)
    flipped = stream.star_q.copy()
    flipped[::2] *= -1.0
    q0 = _perturb(stream.truth.q[0], [0.01, -0.02, 0.005])
    a = sg.replay(Mekf(CFG), stream, q0)
    b = sg.replay(Mekf(CFG), stream, q0, star_q=flipped)
    ang = (Rotation.from_quat(a.q).inv() * Rotation.from_quat(b.q)).magnitude()
    assert ang.max() < 1e-12
    assert np.allclose(a.bias, b.bias, rtol=0, atol=1e-18)
    assert np.allclose(a.P, b.P, rtol=1e-12, atol=0)
    assert [r.reason for _, r in a.records] == [r.reason for _, r in b.records]
    n = CFG.acquire_fixes
    assert b.records[n - 1][1].reason == 'acquired'
    assert all(rb.reason == 'ok' for _, rb in b.records[n:])
    nis_a = np.array([r.nis for _, r in a.records[1:]])       # chain tests, then updates
    nis_b = np.array([r.nis for _, r in b.records[1:]])
    assert np.allclose(nis_a, nis_b, rtol=1e-6)
    assert nis_b.max() < 30                          # not mistaken for a 360-deg error


def _state(f):
    return f.attitude, f.bias, f.P, f.stats.accepted


def test_non_finite_inputs_are_rejected_and_counted():
    f = Mekf(CFG)
    with pytest.raises(ValueError):
        f.initialize([np.nan, 0, 0, 1])
    with pytest.raises(ValueError):
        f.initialize([0, 0, 0, 1], bias0=[np.inf, 0, 0])
    with pytest.raises(ValueError):
        f.initialize([0, 0, 0, 0])
    f.initialize([0, 0, 0, 1])
    f.update([0, 0, 0, 1])
    f.propagate([0.01, 0.0, 0.0], DT)
    before = _state(f)
    for bad in ([np.nan, 0, 0, 1], [0, 0, np.inf, 1], [0, 0, 0, -np.inf]):
        rec = f.update(bad)
        assert not rec.accepted and 'non-finite' in rec.reason
    assert f.stats.rejected_nonfinite == 3
    for a, b in zip(before, _state(f)):
        assert np.array_equal(a, b)
    for dt in (math.nan, 0.0, -DT, math.inf, 5.0):
        assert not f.propagate([0.01, 0.0, 0.0], dt)
    assert f.stats.dt_rejected == 5
    # a rejected dt leaves the state but grows the covariance by one nominal period's
    # process noise and the rotation it dropped (rate estimate x the last valid dt)
    for a, b in zip(before[:2] + before[3:], _state(f)[:2] + _state(f)[3:]):
        assert np.array_equal(a, b)
    r = (np.array([0.01, 0.0, 0.0]) - f.bias) * DT
    grow = discrete_q(CFG.sigma_v, CFG.sigma_u, DT)
    grow[:3, :3] += np.outer(r, r)
    np.testing.assert_allclose(f.P - before[2], 5 * grow, rtol=1e-9, atol=1e-18)
    # a non-finite gyro axis is not used: the last good reading of the axis replaces it
    # (g is fed that value; without the repeat test, which would call it stuck)
    w1, w2 = [0.01, 2e-4, -3e-4], [0.0101, 2.1e-4, -3.1e-4]
    f, g = Mekf(CFG), Mekf(dataclasses.replace(CFG, gyro_resolution=1.0))
    for h in (f, g):
        h.initialize([0, 0, 0, 1])
        h.update([0, 0, 0, 1])
        assert h.propagate(w1, DT)
    assert not f.propagate([np.nan] + w2[1:], DT)
    assert g.propagate(w1[:1] + w2[1:], DT)
    assert f.stats.gyro_nonfinite == 1 and f.stats.gyro_replaced == 1
    assert f.time == g.time == pytest.approx(2 * DT)
    assert np.array_equal(f.attitude, g.attitude)
    # ... and the axis' attitude variance is raised by the 1-sigma error of the held
    # reading (its noise and an unknown acceleration over one step) times dt, squared
    held = (GYRO.rate_noise_sigma(DT) ** 2 + (CFG.rate_accel_sigma * DT) ** 2) * DT ** 2
    assert np.allclose(f.P - g.P, np.diag([held] + [0.0] * 5), rtol=1e-6, atol=1e-24)
    assert np.array_equal(f.rate, g.rate) and not f.rate_valid and g.rate_valid


def test_nan_bursts_in_a_run_are_rejected_and_the_filter_keeps_tracking():
    stream = _stream(30.0, 31)
    star_q = stream.star_q.copy()
    bad_star = [50, 51, 52, 120, 200]
    star_q[bad_star] = np.nan
    stream.gyro[1500:1520] = np.nan                              # 0.2 s gyro outage
    stream.gyro[2000, 1] = np.inf
    rp = sg.replay(Mekf(CFG), stream, stream.truth.q[0], star_q=star_q)
    rejected = [j for j, (_, r) in enumerate(rp.records)
                if not r.accepted and not r.reason.startswith('acquiring')]
    assert rejected == bad_star
    assert all('non-finite' in rp.records[j][1].reason for j in rejected)
    assert np.sum(~rp.gyro_used) == 21
    assert np.all(np.isfinite(rp.q)) and np.all(np.isfinite(rp.P)) and np.all(np.isfinite(rp.bias))
    nees = rp.nees(stream)
    assert nees[-1] <= chi2.ppf(P3SIG, 6)
    assert np.max(nees[1000:]) <= chi2.ppf(1 - 1e-6, 6)


def test_non_unit_quaternion_normalised_or_rejected():
    f, g = Mekf(CFG1), Mekf(CFG1)
    q = Rotation.from_euler('xyz', [5, -3, 40], degrees=True).as_quat()
    for h in (f, g):
        h.initialize(q)
        h.update(q)
        h.propagate([0.001, 0.0, 0.0], DT)
    m = _perturb(q, [1e-5, 0, 0])
    ra, rb = f.update(m), g.update(1.004 * m)
    assert ra.accepted and rb.accepted and rb.normalised and not ra.normalised
    assert np.allclose(f.attitude, g.attitude, atol=1e-15) and np.allclose(f.P, g.P, rtol=1e-12)
    before = _state(g)
    for bad in (1.5 * m, 0.9 * m, np.zeros(4)):
        rec = g.update(bad)
        assert not rec.accepted and 'non-unit' in rec.reason
    assert g.stats.rejected_norm == 3
    for a, b in zip(before, _state(g)):
        assert np.array_equal(a, b)


def test_30deg_initial_error_reset_on_a_confirmed_fix():
    """
    A 30 deg initial error is reset on a confirmed fix (the default).

    Default: once acquire_fixes fixes agree with each other through the gyro, the
    newest replaces the attitude (P0 says 1 deg, the prior is 30 deg off); until then the
    filter says it is acquiring.
    """
    stream = _stream(30.0, 41)
    q0 = _perturb(stream.truth.q[0], np.radians(30.0) * np.array([1.0, 1.0, -1.0]) / math.sqrt(3))
    rp = sg.replay(Mekf(CFG), stream, q0)
    n = CFG.acquire_fixes
    reasons = [r.reason for _, r in rp.records]
    assert all(x.startswith('acquiring') for x in reasons[:n - 1])
    assert reasons[n - 1] == 'acquired' and all(x == 'ok' for x in reasons[n:])
    k, rec = rp.records[n - 1]
    assert np.linalg.norm(rec.residual) == pytest.approx(np.radians(30), rel=1e-3)
    e = rp.errors(stream)
    assert np.all(np.abs(e[k, :3]) < 5 * SIGMA_ST)
    assert _att_nees(rp, stream, -1) <= chi2.ppf(P3SIG, 3)
    assert np.max(np.abs(e[k + 1000:, :3])) < SIGMA_ST


def test_30deg_initial_error_without_acquisition_gate_then_lost_lock():
    """
    A 30 deg initial error without the acquisition gate ends in a lost-lock reset.

    Without acquisition and with the 1-deg P0, the gate rejects the 30-deg fixes
    (NIS ~ 1e3); they agree with each other through the gyro, so once they have done so
    for lost_lock_after (10 s) the lost-lock reset takes the newest fix (and the bias
    prior) and the filter converges.
    """
    cfg = MekfConfig.from_sensors(STAR, GYRO, acquire=False)
    stream = _stream(30.0, 42)
    q0 = _perturb(stream.truth.q[0], np.radians([30.0, 0.0, 0.0]))
    f = Mekf(cfg)
    rp = sg.replay(f, stream, q0)
    reasons = [r.reason for _, r in rp.records]
    n = int(round(cfg.lost_lock_after * STAR.rate_hz))      # fixes 0..n-1: 10 s of chain
    assert all(x.startswith('gated') for x in reasons[:n])
    assert reasons[n] == 'reacquired' and all(x == 'ok' for x in reasons[n + 1:])
    assert f.stats.lost_lock == 1 and f.stats.chain_breaks == 0
    assert min(r.nis for _, r in rp.records[:n]) > 500
    e = rp.errors(stream)
    k = rp.records[n][0]
    assert k * DT == pytest.approx(cfg.lost_lock_after)
    assert np.all(np.abs(e[k, :3]) < 5 * SIGMA_ST)
    assert np.allclose(rp.P[k, 3:, 3:], Mekf(cfg).default_P0()[3:, 3:])   # bias prior again
    assert _att_nees(rp, stream, -1) <= chi2.ppf(P3SIG, 3)
    assert np.max(np.abs(e[k + 1000:, :3])) < SIGMA_ST


def test_30deg_initial_error_honest_prior_converges_by_update():
    """
    A 30 deg initial error with an honest prior converges by ordinary updates.

    Without any reset, a prior that admits the error (30 deg 1-sigma) converges through
    ordinary updates: the rotation-vector residual is exact at 30 deg and K ~ I.
    """
    cfg = MekfConfig.from_sensors(STAR, GYRO, acquire=False, lost_lock_after=0.0)
    stream = _stream(30.0, 43)
    q0 = _perturb(stream.truth.q[0], np.radians([0.0, -30.0, 0.0]))
    P0 = np.diag([np.radians(30.0) ** 2] * 3 + [CFG.p0_bias_sigma ** 2] * 3)
    rp = sg.replay(Mekf(cfg), stream, q0, P0=P0)
    assert all(r.reason == 'ok' for _, r in rp.records)
    e = rp.errors(stream)
    assert np.all(np.abs(e[0, :3]) < 5 * SIGMA_ST)
    assert _att_nees(rp, stream, -1) <= chi2.ppf(P3SIG, 3)
    assert np.max(np.abs(e[1000:, :3])) < SIGMA_ST


def test_first_measurement_initialises_and_rate_is_bias_corrected_gyro():
    f = Mekf(CFG)
    assert np.all(np.isnan(f.rate))
    assert f.propagate([0.01, 0.02, 0.03], DT)              # stored for rate only
    assert not f.initialized
    q = Rotation.from_euler('z', 30, degrees=True).as_quat()
    rec = f.update(q)                                       # initialises, starts the chain
    assert f.initialized and f.acquiring and not rec.accepted
    assert rec.reason == 'acquiring: 1 of %d consistent fixes' % CFG.acquire_fixes
    # the unconfirmed fix may be any attitude: pi rad per axis, the prior's bias block
    P0 = f.default_P0()
    P0[:3, :3] = np.eye(3) * math.pi ** 2
    assert np.allclose(f.attitude, q) and np.array_equal(f.P, P0)
    g = Mekf(CFG1)
    assert g.update(q).reason == 'acquired' and not g.acquiring
    assert np.allclose(g.P[:3, :3], np.diag(STAR.sigma ** 2))
    f.initialize(q, bias0=[1e-5, -2e-5, 3e-5])
    f.propagate([0.011, 0.021, 0.031], DT)      # (a repeat of the first would be stuck)
    assert np.allclose(f.rate, np.array([0.011, 0.021, 0.031]) - [1e-5, -2e-5, 3e-5],
                       atol=1e-18)
    assert f.time == pytest.approx(DT)
    status = f.status()
    assert status['initialized'] and status['propagated'] == 1 and status['accepted'] == 0
    assert status['acquiring'] and status['rate_valid']
    assert status['time_since_update'] == math.inf and status['star_tracker_stale']
