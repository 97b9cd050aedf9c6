"""
Core-level fault cases: actuator limits, edge attitudes, a jumping reference, late times.

Actuator limits against the PD baseline, edge attitudes, a jumping reference,
behaviour long after t_f.
"""
import math

from attitude_ftc import mrp, scenarios
from attitude_ftc.constants import PAPER_INERTIA
from attitude_ftc.control import ControllerConfig, FiniteTimeController
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.reference import HoldReference
from attitude_ftc.simulate import simulate
import basilisk_pd
import numpy as np
import pytest

J = np.array(PAPER_INERTIA)


def test_pd_baseline_reproduces_basilisk():
    """
    The package's PD mode on Fig. 1 reproduces Basilisk's MRP_Feedback.

    The package's PD mode on Fig. 1 at 100 Hz is Basilisk's MRP_Feedback (no
    integral, controlLawType 1) to round-off: the same torques at every sample, the
    same trajectory (|sigma(30 s)| about 0.018, peak |u| about 28.8 N m at t = 0).
    """
    scn = scenarios.get('fig1_regulation')
    pd = simulate(scn.replace(controller=scn.controller.replace(mode='pd')))
    t, sigma, omega, u = basilisk_pd.fig1_pd()
    np.testing.assert_array_equal(pd.t, t)
    peak = basilisk_pd.peak_torque()
    np.testing.assert_allclose(pd.u, u, rtol=0, atol=1e-13 * peak)
    np.testing.assert_allclose(pd.sigma, sigma, rtol=0, atol=1e-15)
    np.testing.assert_allclose(pd.omega, omega, rtol=0, atol=1e-15)
    ns, nw, nu = pd.norms()
    assert ns[-1] == pytest.approx(basilisk_pd.sigma_30(), rel=1e-9)
    assert nu.max() == pytest.approx(peak, rel=1e-12) and nu.argmax() == 0


def test_saturated_finite_time_beats_pd_by_1e6():
    """
    Saturated to Basilisk's PD peak torque, the finite-time law ends 1e6 times closer.

    Limited to the peak torque of Basilisk's PD on Fig. 1, the finite-time law ends
    at least 1e6 times closer to the target at t = 30 s than that PD run.
    """
    limit = basilisk_pd.peak_torque()
    scn = scenarios.get('fig1_regulation')
    ctl = scn.controller.replace(torque_limit=limit)
    r = simulate(scn.replace(controller=ctl))
    ns, nw, nu = r.norms()
    assert nu.max() <= limit * (1 + 1e-12)
    sat = np.mean(nu >= limit * (1 - 1e-9))
    assert 0.05 < sat < 0.5               # it does saturate for a while (~27 % of samples)
    assert ns[-1] * 1e6 <= basilisk_pd.sigma_30()
    assert np.all(np.isfinite(nu))


def closed_loop(cfg, sigma0, omega0, duration, ref=None, h=0.01, jump=None):
    """Minimal sampled loop for edge cases (core only)."""
    body = RigidBody(J)
    ctl = FiniteTimeController(cfg.replace(control_period=h))
    s, w = tuple(sigma0), tuple(omega0)
    hist = []
    for i in range(int(round(duration / h)) + 1):
        t = i * h
        if jump is not None and t >= jump[0]:
            ref = jump[1]
        r = ref.state_t(t) if ref is not None else None
        out = ctl.update_t(t, s, w, r)
        assert all(map(math.isfinite, out.u))
        if r is not None:
            from attitude_ftc.laws import tracking_errors_t
            ds, dw, _ = tracking_errors_t(s, w, r[0], r[1])
        else:
            ds, dw = s, w
        hist.append((t, np.linalg.norm(ds), np.linalg.norm(dw), np.linalg.norm(out.u), out))
        s, w = body.step_t(s, w, out.u, h, 1)
        assert all(map(math.isfinite, s + w))
        assert math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2) <= 1.0 + 1e-12
    return hist


@pytest.mark.parametrize('axis', [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, -2, 0.5)])
def test_exact_180_degree_initial_attitudes(axis):
    s0 = mrp.from_axis_angle(axis, math.pi)       # |sigma| = 1: shadow-set boundary
    assert np.linalg.norm(s0) == pytest.approx(1.0)
    hist = closed_loop(ControllerConfig(), s0, (0.0, 0.0, 0.0), 30.0)
    assert hist[-1][1] < 1e-12 and hist[-1][2] < 1e-12


def test_initial_rate_of_one_radian_per_second():
    hist = closed_loop(ControllerConfig(), (0.2, -0.1, 0.3), (1.0, -1.0, 1.0) / np.sqrt(3),
                       30.0)
    assert hist[-1][1] < 1e-12 and hist[-1][2] < 1e-12
    assert max(h[3] for h in hist) < 1e5


def test_tracking_relative_attitude_near_360_degrees():
    sd0 = np.array([0.6, -0.8, 0.0])               # |sigma_d| = 1 (180 deg)
    s0 = -sd0 * (1.0 - 1e-9)                       # same attitude, other set: ~360 deg apart
    ref = HoldReference(sd0)
    hist = closed_loop(ControllerConfig(mode='track'), s0, (0.01, 0.0, 0.0), 30.0, ref=ref)
    assert hist[0][1] < 1e-8                       # the error is ~0, not ~360 deg
    assert hist[-1][1] < 1e-12 and hist[-1][2] < 1e-12


def test_reference_jump_is_followed_without_nan():
    a = HoldReference((0.0, 0.0, 0.0))
    b = HoldReference(mrp.from_axis_angle((0, 1, 0), 2.5))
    hist = closed_loop(ControllerConfig(mode='track'), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                       40.0, ref=a, jump=(10.0, b))
    # the jump lands at t = 10 s with mu already grown: the error shrinks anyway
    i = [h[0] for h in hist].index(10.0)
    assert hist[i][1] > 0.5
    assert hist[-1][1] < 1e-6 and all(math.isfinite(h[3]) for h in hist)


def test_stable_for_ten_times_t_f_after_t_f_with_noise():
    """After t_f mu stays at its cap; with noise the loop stays in its residual set."""
    scn = scenarios.get('fig4_noise_fft')
    r = simulate(scn.replace(duration=330.0), seed=7)
    ns, nw, nu = r.norms()
    late = r.t > 30.0
    assert np.all(np.isfinite(nu))
    assert ns[late].max() < 1e-3 and nw[late].max() < 1e-2
    # no drift: the residual at the end is like the residual just after t_f
    a = np.sqrt(np.mean(ns[(r.t > 30) & (r.t < 60)] ** 2))
    b = np.sqrt(np.mean(ns[r.t > 300] ** 2))
    assert b < 3 * a
    assert np.all(r.mu[late] == r.mu[-1])
