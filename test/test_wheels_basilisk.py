"""
The hub + wheels plant against Basilisk on the same spacecraft and torque history.

Basilisk (test/basilisk_rw.py) integrates a spacecraft hub with a reactionWheelStateEffector
of the same four balanced HR16-class wheels, no friction, from the same state; both are
driven for 60 s by the motor torques the package's rw_slew loop applied (held over each
10 ms period). The start is made harder than rw_slew's rest: the paper's tumble and spinning
wheels, so that the gyroscopic coupling omega x (J omega + G_s h_s) is exercised.

Tolerance, derived from both integrators: each is fixed-step RK4 on its own states (the
package h_s, Basilisk Omega), so each has its own truncation error, estimated by step
halving (Richardson: e = |x(h) - x(h/2)| * 16/15 for a 4th-order method), plus the round-off
of n steps (n eps max|x| as a bound). The difference must stay within their sum, and that
sum within 1e-9.

Basilisk's own PD loop (mrpFeedback + rwMotorTorque on its wheel spacecraft, the baseline of
docs/WHEELS.md) is checked against the package's PD mode flying the same wheels headless:
the same law (omega x (J omega + h_w) included), allocation and plant, computed twice.
"""
import functools

from attitude_ftc import scenarios
from attitude_ftc.mrp import relative_t
from attitude_ftc.quaternion import wire_t
from attitude_ftc.simulate import simulate_sampled
from attitude_ftc.wheels import WheeledBody
from basilisk_rw import drive, pd_loop
import numpy as np
import pytest

EPS = np.finfo(float).eps
OMEGA0 = scenarios.OMEGA0                       # the paper's tumble
SPEEDS0 = (120.0, -80.0, 40.0, -20.0)           # [rad/s] spinning wheels


@functools.lru_cache(maxsize=None)
def _case():
    scn = scenarios.get('rw_slew').replace(duration=60.0)
    torques = simulate_sampled(scn).wheels.torque[:-1]
    return scn, torques


def _package(scn, torques, substeps):
    wh = scn.wheels
    body = WheeledBody(scn.plant_inertia, wh)
    s = wire_t(tuple(scn.sigma0))
    w = OMEGA0
    hs = wh.absolute_t(SPEEDS0, w)
    S, W, R = [s], [w], [wh.speeds_t(hs, w)]
    for u in torques:
        s, w, hs, applied = body.step_t(s, w, hs, tuple(u), h=scn.h, substeps=substeps)
        assert applied == tuple(u)          # no limit acts: the same torques as Basilisk's
        S.append(s)
        W.append(w)
        R.append(wh.speeds_t(hs, w))
    return np.array(S), np.array(W), np.array(R)


def _bsk(scn, torques, substeps):
    return drive(scn.plant_inertia, scn.wheels, wire_t(tuple(scn.sigma0)), OMEGA0, SPEEDS0,
                 torques, scn.h, substeps)


def _attitude_gap(S1, S2):
    """Largest |sigma_1 (x) sigma_2^-1| (the rotation between them, shadow sets alike)."""
    return max(np.linalg.norm(relative_t(tuple(a), tuple(b))) for a, b in zip(S1, S2))


def test_package_equals_basilisk_on_the_same_wheel_spacecraft_and_torques():
    scn, torques = _case()
    assert np.abs(torques).max() > 0.15             # the slew's torques, not a coast
    P1, P2 = _package(scn, torques, 1), _package(scn, torques, 2)
    B1, B2 = _bsk(scn, torques, 1), _bsk(scn, torques, 2)
    n = len(torques)
    gaps = (_attitude_gap(P1[0], B1[0]), np.abs(P1[1] - B1[1]).max(),
            np.abs(P1[2] - B1[2]).max())
    trunc_p = (_attitude_gap(P1[0], P2[0]), np.abs(P1[1] - P2[1]).max(),
               np.abs(P1[2] - P2[2]).max())
    trunc_b = (_attitude_gap(B1[0], B2[0]), np.abs(B1[1] - B2[1]).max(),
               np.abs(B1[2] - B2[2]).max())
    scale = (1.0, np.abs(P1[1]).max(), np.abs(P1[2]).max())
    for name, gap, tp, tb, x in zip(('sigma', 'omega', 'wheel speed'), gaps, trunc_p,
                                    trunc_b, scale):
        tol = 16.0 / 15.0 * (tp + tb) + n * EPS * x
        assert gap <= tol, (name, gap, tol)
        assert tol <= 1e-9, (name, tol)
    # the wheels did exchange momentum with the hub (speeds moved by tens of rad/s)
    assert np.abs(P1[2] - np.array(SPEEDS0)).max() > 10.0


def test_basilisk_pd_loop_equals_the_packages_pd_mode_with_wheels():
    scn = scenarios.get('rw_slew')
    K, P = 0.2, 5.33                      # the baseline's gains (bench/rw_table.py)
    bsk = pd_loop(scn, K, P, 200.0)
    pd = scn.replace(controller=scn.controller.replace(mode='pd', pd_K=K, pd_P=P),
                     slew_time=0.0, duration=200.0)
    res = simulate_sampled(pd)
    n = len(bsk['t'])
    assert n == 20000 and bsk['t'][-1] == pytest.approx(199.99, abs=1e-9)
    # the same command in every sample (the law, h_w and the allocation agree)...
    assert np.abs(bsk['u_s'] - res.wheels.command[:n]).max() <= 1e-12
    # ...and the same trajectories (bounds as in the test above: both RK4 at h)
    assert _attitude_gap(bsk['sigma'], res.sigma[:n]) <= 1e-9
    assert np.abs(bsk['omega'] - res.omega[:n]).max() <= 1e-9
    assert np.abs(bsk['speeds'] - res.wheels.speeds[:n]).max() <= 1e-9
    # a real slew: the PD turned the spacecraft most of the way and spun the wheels up
    assert np.linalg.norm(bsk['sigma'][-1]) < 0.1 and np.abs(bsk['speeds']).max() > 20.0


def test_speed_limit_acts_as_basilisks_effector():
    # wheels just over, just under and at minus their speed limit, all asked +0.1 N m for
    # 1 s: the one over its limit is not sped up, the others are (or slowed down), in
    # Basilisk's reactionWheelStateEffector and in the package's plant alike
    scn = scenarios.get('rw_slew')
    wh = scn.wheels
    top = wh.speed_max[0]
    speeds0 = (top + 1.0, top - 5.0, -top - 1.0, 0.0)
    cmd = (0.1,) * 4
    B = drive(scn.plant_inertia, wh, (0.0,) * 3, (0.0,) * 3, speeds0, [cmd] * 100, scn.h)[2]
    body = WheeledBody(scn.plant_inertia, wh)
    s, w, hs = (0.0,) * 3, (0.0,) * 3, wh.absolute_t(speeds0, (0.0,) * 3)
    for i in range(100):
        s, w, hs, applied = body.step_t(s, w, hs, cmd, h=scn.h)
    assert applied == (0.0, 0.1, 0.1, 0.1) and body.n_speed_limited == 100
    P = np.array(wh.speeds_t(hs, w))
    assert abs(P[0] - speeds0[0]) < 1e-3 and P[1] - speeds0[1] > 1.0
    np.testing.assert_allclose(P, B[-1], rtol=0, atol=1e-9)
