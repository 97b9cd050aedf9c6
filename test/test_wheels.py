"""
The reaction-wheel plant (attitude_ftc.wheels) and the sampled loop with wheels.

Checked against physics the plant must keep (total angular momentum and energy), its limits,
and against the ideal-torque loop: with unlimited wheels the law cancels the wheel momentum
exactly, so the hub moves as the ideal-torque plant does (Fig. 1, <= 1e-12).
"""
import math

from attitude_ftc import scenarios
from attitude_ftc.constants import (HR16_MAX_SPEED, HR16_MAX_TORQUE, HR16_SPIN_INERTIA,
                                    PAPER_INERTIA, PYRAMID_AXES)
from attitude_ftc.control import FiniteTimeController
from attitude_ftc.mrp import relative_t
from attitude_ftc.quaternion import wire_t
from attitude_ftc.simulate import reference_of, simulate_sampled
from attitude_ftc.wheel_loop import law_inside_rk4
from attitude_ftc.wheels import WheelArray, WheeledBody
import numpy as np
import pytest

J9 = tuple(x for row in PAPER_INERTIA for x in row)


def hr16(**kw):
    args = {'axes': PYRAMID_AXES, 'inertia': HR16_SPIN_INERTIA,
            'max_torque': HR16_MAX_TORQUE, 'max_speed': HR16_MAX_SPEED}
    args.update(kw)
    return WheelArray(**args)


def test_hr16_constants_give_50_nms_at_6000_rpm():
    assert HR16_MAX_SPEED == pytest.approx(628.3185307, rel=1e-9)
    assert HR16_SPIN_INERTIA * HR16_MAX_SPEED == pytest.approx(50.0, rel=1e-15)
    G = np.array(PYRAMID_AXES).T
    np.testing.assert_allclose(G @ G.T, 4.0 / 3.0 * np.eye(3), atol=1e-15)


@pytest.mark.parametrize('kw, words', [
    ({'axes': [[1, 0, 0], [0, 1, 0]]}, 'rank 3'),
    ({'axes': [[1, 0, 0], [0, 2, 0], [0, 0, 1]]}, 'unit vector'),
    ({'axes': [[1, 0]]}, 'rows of 3'),
    ({'axes': [[1, 0, math.nan], [0, 1, 0], [0, 0, 1]]}, 'finite'),
    ({'inertia': 0.0}, 'wheel_inertia'),
    ({'max_torque': -0.1}, 'wheel_max_torque'),
    ({'max_speed': math.inf}, 'wheel_max_speed'),
    ({'friction': [0.0, 0.1]}, 'one per wheel'),
])
def test_bad_wheel_arrays_are_refused_with_one_line(kw, words):
    with pytest.raises(ValueError, match=words) as e:
        hr16(**kw)
    assert '\n' not in str(e.value)


def test_relative_speeds_and_absolute_momenta_round_trip():
    wh = hr16()
    w = (0.03, -0.02, 0.05)
    speeds = (100.0, -50.0, 3.0, 0.0)
    hs = wh.absolute_t(speeds, w)
    np.testing.assert_allclose(wh.speeds_t(hs, w), speeds, rtol=0, atol=1e-13)
    hw = wh.momentum_t(speeds, w)
    G = np.array(PYRAMID_AXES).T
    expect = G @ (HR16_SPIN_INERTIA * (G.T @ np.array(w) + np.array(speeds)))
    np.testing.assert_allclose(hw, expect, rtol=1e-15, atol=1e-15)


def test_motor_limits_clip_torque_and_block_speeding_up_at_the_speed_limit():
    wh = hr16()
    top = HR16_MAX_SPEED
    u, nt, ns = wh.motor_torque_t((0.5, -0.5, 0.1, -0.1), (0.0, 0.0, top, top))
    assert u == (0.2, -0.2, 0.0, -0.1) and (nt, ns) == (2, 1)
    u, nt, ns = wh.motor_torque_t((0.1, -0.1, 0.0, 0.0), (-top, -top, 0.0, 0.0))
    assert u == (0.1, 0.0, 0.0, 0.0) and (nt, ns) == (0, 1)
    assert not hr16(max_torque=0.0, max_speed=0.0).limited


def test_internal_torques_keep_total_momentum_and_friction_spins_the_wheels_down():
    wh = hr16(friction=1e-3)
    body = WheeledBody(J9, wh)
    s, w = (0.1, -0.2, 0.3), (0.03, -0.04, 0.05)
    hs = wh.absolute_t((200.0, -100.0, 50.0, 0.0), w)
    H0 = body.angular_momentum(s, w, hs)
    for i in range(3000):
        s, w, hs, _ = body.step_t(s, w, hs, (0.05, -0.05, 0.02, 0.0), h=0.01)
    np.testing.assert_allclose(body.angular_momentum(s, w, hs), H0, rtol=0, atol=1e-11)
    # torque-free and friction-free: the energy is kept too
    wh0 = hr16()
    body0 = WheeledBody(J9, wh0)
    s, w = (0.1, -0.2, 0.3), (0.03, -0.04, 0.05)
    hs = wh0.absolute_t((200.0, -100.0, 50.0, 0.0), w)
    E0 = body0.kinetic_energy(w, hs)
    for i in range(3000):
        s, w, hs, _ = body0.step_t(s, w, hs, (0.0,) * 4, h=0.01)
    assert body0.kinetic_energy(w, hs) == pytest.approx(E0, rel=1e-12)
    # friction alone (no motor torque) slows a spinning wheel relative to the body
    wf = WheelArray(PYRAMID_AXES, HR16_SPIN_INERTIA, friction=1e-3)
    bf = WheeledBody(J9, wf)
    s, w, hs = (0.0,) * 3, (0.0,) * 3, wf.absolute_t((300.0, 0.0, 0.0, 0.0), (0.0,) * 3)
    for i in range(1000):
        s, w, hs, _ = bf.step_t(s, w, hs, (0.0,) * 4, h=0.01)
    # at least 90 % of the decay rate b / J_s of a wheel on a fixed body, over 10 s
    bound = 300.0 * math.exp(-0.9 * 1e-3 / HR16_SPIN_INERTIA * 10.0)
    assert 0.0 < wf.speeds_t(hs, w)[0] < bound


def _fig1_with_wheels():
    fig1 = scenarios.get('fig1_regulation')
    return fig1.replace(wheel_axes=PYRAMID_AXES, wheel_inertia=HR16_SPIN_INERTIA)


def _gap(S1, S2):
    return max(np.linalg.norm(relative_t(tuple(x), tuple(y))) for x, y in zip(S1, S2))


def test_unlimited_wheels_fly_fig1_as_the_ideal_torque_actuator_with_the_law_inside():
    # Eq. 35 evaluated at every RK4 stage (1 kHz: the law's stiff end is stable there):
    # the law's omega x (J omega + h_w) meets the plant's at every stage, the hub moves as
    # the ideal-torque body does, to round-off (measured 1.1e-16)
    rw = _fig1_with_wheels()
    ideal = law_inside_rk4(rw, 1e-3, 30000, wheels=False)
    wheeled = law_inside_rk4(rw, 1e-3, 30000, wheels=True)
    assert np.all(np.isfinite(ideal)) and np.linalg.norm(ideal[-1]) < 1e-100
    assert _gap(ideal, wheeled) <= 1e-12


def test_unlimited_wheels_in_the_sampled_loop_differ_by_the_hold_only():
    # The 100 Hz loop holds the torque over a period while the plant's -omega x h_w moves
    # within it, so the wheel spacecraft is not the ideal one between samples: the hub
    # differs by O(h) in the transient (1.9e-4 at t = 1.88 s) and converges alike
    ideal = scenarios.get('fig1_regulation')
    a, b = simulate_sampled(ideal), simulate_sampled(_fig1_with_wheels())
    assert b.wheels is not None and a.wheels is None
    assert 1e-6 < _gap(a.sigma, b.sigma) < 1e-3
    assert np.linalg.norm(b.sigma[-1]) < 1e-100 and np.linalg.norm(b.omega[-1]) < 1e-100
    # the wheels did carry momentum (the law had something to cancel): tens of N m s
    assert np.nanmax(np.abs(b.wheels.momentum)) > 10.0
    assert b.wheels.n_torque_saturated == b.wheels.n_plant_limited == 0


def test_ideal_scenarios_have_no_wheels():
    for name, scn in scenarios.SCENARIOS.items():
        if name != 'rw_slew':
            assert scn.wheels is None and scn.initial_wheel_speeds == ()


def test_zero_wheel_momentum_is_the_ideal_actuators_arithmetic():
    # h_w = 0 adds +0.0 to each component of J omega: the same torques, bit for bit, as
    # without h_w and as the headless loop's, on a regulation (Eq. 35) and a tracking run
    # (Eq. 51) of the paper (the controller sees the attitudes after the loop's quaternion
    # round trips, as in simulate.closed_loop)
    for name in ('fig1_regulation', 'fig3_tracking'):
        scn = scenarios.get(name).replace(duration=3.0)
        res = simulate_sampled(scn)
        ref = reference_of(scn)
        cfg = scn.controller.replace(control_period=scn.h)
        plain, zero = FiniteTimeController(cfg), FiniteTimeController(cfg)
        for i, t in enumerate(res.t):
            r = None
            if ref is not None:
                sd, wd, wdd = ref.state_t(t)
                r = (wire_t(sd), wd, wdd)
            s = wire_t(wire_t(tuple(float(x) for x in res.sigma[i])))
            w = tuple(float(x) for x in res.omega[i])
            u = plain.update_t(t, s, w, r).u
            assert zero.update_t(t, s, w, r, (0.0, 0.0, 0.0)).u == u
            assert u == tuple(res.u[i])


def test_a_scenario_with_bad_wheels_is_refused_when_made():
    rw = scenarios.get('rw_slew')
    with pytest.raises(ValueError, match='unit vector'):
        rw.replace(wheel_axes=((1.0, 1.0, 0.0),) * 4)
    with pytest.raises(ValueError, match='3 initial wheel speeds for 4 wheels'):
        rw.replace(wheel_speeds0=(0.0, 0.0, 0.0))


def test_the_disturbance_observer_is_refused_with_wheels():
    rw = scenarios.get('rw_slew')
    scn = rw.replace(controller=rw.controller.replace(disturbance_observer=True))
    with pytest.raises(ValueError, match='does not model reaction wheels'):
        simulate_sampled(scn)
