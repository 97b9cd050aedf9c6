"""Plant: Euler's equation (8), kinematics (2), RK4 integrator, reference (54)."""
import math

from attitude_ftc import mrp
from attitude_ftc.constants import PAPER_INERTIA
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.reference import TorqueFreeReference
import numpy as np
import pytest
import reference_impl as ref

J = np.array(PAPER_INERTIA)


def test_derivative_matches_independent_euler_equation():
    body = RigidBody(J)
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = mrp.shadow(rng.normal(size=3))
        w, u, d = rng.normal(size=(3, 3))
        sd, wd = body.derivative(s, w, u, d)
        np.testing.assert_allclose(wd, ref.euler(J, w, u, d), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sd, ref.B(s) @ w / 4, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize('bad', [
    np.diag([1.0, 2.0, -3.0]),                      # not positive definite
    np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1.0]]),  # not symmetric
    np.diag([1.0, np.nan, 1.0]),
])
def test_bad_inertia_is_rejected(bad):
    with pytest.raises(ValueError):
        RigidBody(bad)


def test_torque_free_invariants_conserved():
    body = RigidBody(J)
    s = mrp.from_axis_angle([1, 2, 3], 2.0)
    w = np.array([0.3, -0.2, 0.25])
    H0 = body.angular_momentum(s, w)
    T0 = body.kinetic_energy(w)
    for _ in range(10000):              # 100 s at 0.01 s, rotating through the boundary
        s, w = body.step(s, w, np.zeros(3), h=0.01)
    np.testing.assert_allclose(body.angular_momentum(s, w), H0, rtol=1e-10)
    assert body.kinetic_energy(w) == pytest.approx(T0, rel=1e-10)


def test_rk4_is_fourth_order():
    body = RigidBody(J)
    s0 = np.array([0.3, -0.1, 0.2])
    w0 = np.array([0.5, -0.4, 0.3])
    u = np.array([1.0, -2.0, 0.5])

    def run(n):
        s, w = s0, w0
        return body.step(s, w, u, h=2.0, substeps=n)

    ref_s, ref_w = run(4096)
    errs = []
    for n in (16, 32, 64):
        s, w = run(n)
        errs.append(np.linalg.norm(np.r_[s - ref_s, w - ref_w]))
    ratios = [errs[i] / errs[i + 1] for i in range(2)]
    for r in ratios:
        assert 14.0 < r < 18.0, ratios


def test_reference_eq54_is_torque_free_motion():
    refgen = TorqueFreeReference(J, -np.ones(3) / math.sqrt(3), [0.01, 0.01, 0.01], h=0.01)
    s0, w0, wd0 = refgen.state(0.0)
    np.testing.assert_allclose(wd0, ref.euler(J, w0, np.zeros(3), np.zeros(3)), rtol=1e-12)
    body = RigidBody(J)
    H0 = body.angular_momentum(s0, w0)
    s, w, wd = refgen.state(30.0)
    np.testing.assert_allclose(body.angular_momentum(s, w), H0, rtol=1e-12)
    # going back restarts from t = 0 and reproduces the same grid values
    s_b, w_b, _ = refgen.state(10.0)
    s_c, w_c, _ = TorqueFreeReference(J, s0, w0, h=0.01).state(10.0)
    np.testing.assert_array_equal(s_b, s_c)
    np.testing.assert_array_equal(w_b, w_c)
