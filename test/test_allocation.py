"""
Body torque -> wheel motor torques (attitude_ftc.allocation).

Against Basilisk's rwMotorTorque (bsk 2.12.1, an independent implementation of the same
minimum-norm allocation) on unsaturated requests, and against the properties the
saturation handling promises: the body-torque direction kept, each wheel within its limit,
speed-limited wheels not sped up, counters.
"""
from attitude_ftc.allocation import Allocator, max_body_torque
from attitude_ftc.constants import (HR16_MAX_SPEED, HR16_MAX_TORQUE, HR16_SPIN_INERTIA,
                                    PYRAMID_AXES)
from attitude_ftc.wheels import WheelArray
import numpy as np
import pytest

WHEELS = WheelArray(PYRAMID_AXES, HR16_SPIN_INERTIA, HR16_MAX_TORQUE, HR16_MAX_SPEED)
REST = (0.0,) * 4
RNG = np.random.default_rng(20)
REQUESTS = RNG.normal(scale=0.1, size=(20, 3))


def _body(u_s):
    return -(np.array(PYRAMID_AXES).T @ np.asarray(u_s))


def test_minimum_norm_solution():
    alloc = Allocator(WheelArray(PYRAMID_AXES, HR16_SPIN_INERTIA))       # unlimited
    G = np.array(PYRAMID_AXES).T
    for L in REQUESTS:
        out = alloc.allocate_t(tuple(L), REST)
        np.testing.assert_allclose(_body(out.u_s), L, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out.u_s, -np.linalg.pinv(G) @ L, rtol=0, atol=1e-15)
        assert not out.torque_saturated and out.scale == 1.0
    assert alloc.n_torque_saturated == alloc.n_speed_saturated == 0


def test_equals_basilisk_rwmotortorque():
    from Basilisk.architecture import messaging       # bsk: a test dependency, no skip
    from Basilisk.fswAlgorithms import rwMotorTorque
    params = messaging.RWArrayConfigMsgPayload()
    params.GsMatrix_B = np.array(PYRAMID_AXES).ravel().tolist()
    params.JsList = [HR16_SPIN_INERTIA] * 4
    params.uMax = [HR16_MAX_TORQUE] * 4
    params.numRW = 4
    params_msg = messaging.RWArrayConfigMsg().write(params)
    req_msg = messaging.CmdTorqueBodyMsg()
    req_msg.write(messaging.CmdTorqueBodyMsgPayload())
    m = rwMotorTorque.rwMotorTorque()
    m.controlAxes_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    m.vehControlInMsg.subscribeTo(req_msg)
    m.rwParamsInMsg.subscribeTo(params_msg)
    m.SelfInit()
    m.Reset(0)
    alloc = Allocator(WHEELS)
    for i, L in enumerate(REQUESTS * 0.5):
        req = messaging.CmdTorqueBodyMsgPayload()
        req.torqueRequestBody = L.tolist()
        req_msg.write(req, i)
        m.UpdateState(i)
        bsk = np.array(m.rwMotorTorqueOutMsg.read().motorTorque[:4])
        out = alloc.allocate_t(tuple(L), REST)
        assert not out.torque_saturated
        np.testing.assert_allclose(out.u_s, bsk, rtol=0, atol=1e-15)


def test_saturation_scales_every_wheel_and_keeps_the_direction():
    alloc = Allocator(WHEELS)
    L = (3.0, -1.0, 0.5)                      # far beyond 0.2 N m wheels
    out = alloc.allocate_t(L, REST)
    assert out.torque_saturated and 0.0 < out.scale < 1.0
    assert np.abs(out.u_s).max() == pytest.approx(HR16_MAX_TORQUE, rel=1e-15)
    body = np.asarray(out.body)
    np.testing.assert_allclose(body / np.linalg.norm(body), np.array(L) / np.linalg.norm(L),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(body, _body(out.u_s), rtol=0, atol=1e-16)
    assert out.wheel == int(np.argmax(np.abs(out.u_s)))
    assert alloc.n_torque_saturated == 1 and alloc.n_calls == 1
    # the largest unscaled torque along L is what the scaling delivered
    assert np.linalg.norm(body) == pytest.approx(max_body_torque(WHEELS, L), rel=1e-12)


def test_a_wheel_at_its_speed_limit_is_not_sped_up_and_the_others_take_over():
    alloc = Allocator(WHEELS)
    L = (0.05, 0.02, -0.03)
    free = alloc.allocate_t(L, REST)
    i = int(np.argmax(np.abs(free.u_s)))
    speeds = [0.0] * 4
    speeds[i] = np.sign(free.u_s[i]) * HR16_MAX_SPEED       # speeding it up is refused
    out = alloc.allocate_t(L, tuple(speeds))
    assert out.speed_saturated and out.u_s[i] == 0.0
    np.testing.assert_allclose(out.body, L, rtol=0, atol=1e-15)   # three wheels span
    assert alloc.n_speed_saturated == 1
    # slowing it down is allowed
    speeds[i] = -speeds[i]
    out = alloc.allocate_t(L, tuple(speeds))
    assert not out.speed_saturated and out.u_s == free.u_s
    # two wheels at their limits: the other two cannot span the body; those two get 0
    speeds = [np.sign(u) * HR16_MAX_SPEED for u in free.u_s[:2]] + [0.0, 0.0]
    out = alloc.allocate_t(L, tuple(speeds))
    assert out.speed_saturated and out.u_s[0] == out.u_s[1] == 0.0
    assert alloc.status() == {'allocations': 4, 'wheel_torque_saturated': 0,
                              'wheel_speed_saturated': 2}
