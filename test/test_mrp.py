"""MRP algebra (Eqs. 1-7) against scipy.spatial.transform.Rotation and identities."""
import math

from attitude_ftc import mrp, quaternion
from attitude_ftc.vec3 import as_tuple
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import reference_impl as ref
from scipy.spatial.transform import Rotation as R

E = np.ones(3) / math.sqrt(3.0)


def random_rotations(n, seed):
    return R.random(n, random_state=np.random.default_rng(seed))


def edge_mrps(rng):
    """Near 180 deg, exactly on the shadow boundary, identity, tiny."""
    out = []
    for _ in range(50):
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        for ang in (math.pi, math.pi - 1e-9, math.pi + 1e-9, 1e-12, 0.0, 2 * math.pi - 1e-6):
            out.append(e * math.tan(ang / 4.0))
    out.append(E.copy())
    out.append(-E)
    return out


def test_dcm_matches_scipy_for_many_rotations():
    rots = random_rotations(2000, 1)
    for r in rots:
        s = r.as_mrp()
        np.testing.assert_allclose(mrp.C(s), r.as_matrix().T, atol=1e-13)
        np.testing.assert_allclose(mrp.C(s), ref.C(s), atol=1e-14)


def test_dcm_edge_cases_match_scipy():
    for s in edge_mrps(np.random.default_rng(2)):
        np.testing.assert_allclose(mrp.C(s), R.from_mrp(s).as_matrix().T, atol=1e-12)
        assert abs(np.linalg.det(mrp.C(s)) - 1.0) < 1e-12


def test_eq1_axis_angle():
    s = mrp.from_axis_angle([1, 1, 1], math.pi)
    np.testing.assert_allclose(s, E, rtol=1e-15)
    np.testing.assert_allclose(mrp.C(s), R.from_rotvec(math.pi * E).as_matrix().T, atol=1e-14)
    assert mrp.angle(s) == pytest.approx(math.pi)


def test_eq4_identity_sigma_T_B():
    for r in random_rotations(200, 3):
        s = r.as_mrp()
        np.testing.assert_allclose(s @ mrp.B(s), (1 + s @ s) * s, atol=1e-14)


def test_eq7_inverse_and_shadow_same_rotation():
    for s in list(random_rotations(200, 4).as_mrp()) + edge_mrps(np.random.default_rng(5)):
        np.testing.assert_allclose(mrp.C(mrp.inverse(s)), mrp.C(s).T, atol=1e-12)
        sh = -s / (s @ s) if s @ s > 0 else s
        np.testing.assert_allclose(mrp.C(sh), mrp.C(s), atol=1e-12)
        assert np.linalg.norm(mrp.shadow(sh)) <= 1 + 1e-15


def test_eq5_composition_rule():
    rots1 = random_rotations(1000, 6)
    rots2 = random_rotations(1000, 7)
    for r1, r2 in zip(rots1, rots2):
        s1, s2 = r1.as_mrp(), r2.as_mrp()
        s3 = mrp.compose(s1, s2)
        np.testing.assert_allclose(mrp.C(s3), mrp.C(s1) @ mrp.C(s2), atol=1e-13)
        assert np.linalg.norm(s3) <= 1 + 1e-14
        # Where Eq. 5 as printed is well conditioned, the result is the same rotation
        np.testing.assert_allclose(mrp.C(ref.compose(s1, s2)), mrp.C(s3), atol=1e-10)


def test_composition_near_360_never_divides_by_zero():
    rng = np.random.default_rng(8)
    # Exactly 360 deg for Eq. 5 as printed: s1 = s2 on the unit sphere
    for _ in range(200):
        e = rng.normal(size=3)
        e /= np.linalg.norm(e)
        for eps in (0.0, 1e-15, 1e-9, 1e-5):
            s1 = e
            s2 = e * (1 - eps)
            s3 = mrp.compose(s1, s2)
            assert np.all(np.isfinite(s3))
            np.testing.assert_allclose(mrp.C(s3), mrp.C(s1) @ mrp.C(s2), atol=1e-12)
    # the printed formula does divide by zero there
    with np.errstate(all='ignore'):
        assert not np.all(np.isfinite(ref.compose(E, E)))
    np.testing.assert_allclose(mrp.compose(E, E), 0.0, atol=1e-15)


def test_relative_attitude_of_shadow_pair_is_identity():
    """Fig. 3's printed initial condition: sigma(0) = e, sigma_d(0) = -e: same attitude."""
    ds = mrp.relative(E, -E)
    assert np.linalg.norm(ds) < 1e-15
    # relative attitudes near 360 deg in tracking
    rng = np.random.default_rng(9)
    for _ in range(200):
        sd = rng.normal(size=3)
        sd /= np.linalg.norm(sd)
        s = -sd * (1 + rng.uniform(-1e-8, 1e-8))
        ds = mrp.relative(s, sd)
        np.testing.assert_allclose(mrp.C(ds), mrp.C(s) @ mrp.C(sd).T, atol=1e-12)


def test_quaternion_conversions():
    rots = random_rotations(1000, 10)
    for r in rots:
        q = r.as_quat()          # scipy (x, y, z, w) = ROS order
        s = quaternion.to_mrp(q)
        assert np.linalg.norm(s) <= 1 + 1e-15
        np.testing.assert_allclose(mrp.C(s), r.as_matrix().T, atol=1e-13)
        np.testing.assert_allclose(quaternion.to_mrp(-q), s, atol=1e-15)   # q and -q
        q2 = quaternion.from_mrp(s)
        assert q2[3] >= 0.0
        np.testing.assert_allclose(abs(q2 @ q), 1.0, atol=1e-14)
        np.testing.assert_allclose(quaternion.to_mrp(3.7 * q), s, atol=1e-15)  # not unit
    qq = np.array([0.1, -0.2, 0.3, 0.9])
    qq /= np.linalg.norm(qq)
    np.testing.assert_allclose(quaternion.to_mrp(qq), qq[:3] / (1 + qq[3]), rtol=1e-15)
    for bad in ([0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 0]):
        with pytest.raises(ValueError):
            quaternion.to_mrp(bad)


def test_kinematics_eq2_against_finite_difference_of_dcm():
    """C_dot = -omega^* C, so sigma_dot from Eq. 2 must reproduce it."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        s = R.random(random_state=rng).as_mrp()
        w = rng.normal(size=3)
        sd = mrp.kinematics(s, w)
        h = 1e-6
        Cdot = (mrp.C(s + h * sd) - mrp.C(s - h * sd)) / (2 * h)
        np.testing.assert_allclose(Cdot, -ref.skew(w) @ mrp.C(s), atol=1e-7)
        np.testing.assert_allclose(sd, ref.B(s) @ w / 4, atol=1e-15)


def test_switching_is_continuous_in_rotation():
    """Rotating steadily through 180 deg: sigma jumps to its shadow set, C does not."""
    from attitude_ftc.dynamics import RigidBody
    body = RigidBody(np.diag([10.0, 10.0, 10.0]))
    s = mrp.from_axis_angle([0, 0, 1], math.pi - 0.05)
    w = np.array([0.0, 0.0, 1.0])
    prev = mrp.C(s)
    jumped = False
    for _ in range(100):
        s_new, w = body.step(s, w, np.zeros(3), h=0.001)
        if np.linalg.norm(s_new - s) > 0.5:
            jumped = True
        Cn = mrp.C(s_new)
        assert np.abs(Cn - prev).max() < 2e-3          # |omega| h = 1e-3 rad per step
        assert np.linalg.norm(s_new) <= 1 + 1e-15
        s, prev = s_new, Cn
    assert jumped


def test_tuple_kernels_work_on_arrays_per_component():
    rng = np.random.default_rng(12)
    a = R.random(64, random_state=rng).as_mrp()
    b = R.random(64, random_state=rng).as_mrp()
    b[:8] = a[:8]          # 360 deg cases in the batch too
    batch = np.array(mrp.compose_t(tuple(a.T), tuple(b.T))).T
    single = np.array([mrp.compose_t(as_tuple(x), as_tuple(y)) for x, y in zip(a, b)])
    np.testing.assert_array_equal(batch, single)


unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.tuples(unit, unit, unit), st.tuples(unit, unit, unit), st.tuples(unit, unit, unit))
def test_composition_is_associative_as_rotations(a, b, c):
    a, b, c = (mrp.shadow(np.array(x)) for x in (a, b, c))
    left = mrp.compose(mrp.compose(a, b), c)
    right = mrp.compose(a, mrp.compose(b, c))
    np.testing.assert_allclose(mrp.C(left), mrp.C(right), atol=1e-12)
    np.testing.assert_allclose(mrp.C(left), mrp.C(a) @ mrp.C(b) @ mrp.C(c), atol=1e-12)


def test_elementwise_math_and_quaternion_kernels_give_a_floats_bits_on_arrays():
    """
    The element-wise math and quaternion kernels give a float's bits on arrays.

    What makes a batch bit-identical to its single runs: every libm-backed helper of
    vec3 (power, tan, sin, cos, log1p, atan2, and sqrt, which IEEE rounds correctly) and
    every quaternion / rotation-vector kernel returns, for each array element, exactly
    what it returns for that element as a float (numpy's SIMD transcendentals may not).
    """
    from attitude_ftc import vec3
    rng = np.random.default_rng(13)
    x = np.concatenate([rng.uniform(0.0, 250.0, 4000), rng.uniform(-4.0, 4.0, 4000),
                        10.0 ** rng.uniform(-12, 2, 4000)])
    y = rng.normal(size=x.size)
    pos = np.abs(x) + 1e-3
    for name, fn, args in (('power', lambda a: vec3.power(a, 4.0), (pos,)),
                           ('power', lambda a: vec3.power(a, 3.7), (pos,)),
                           ('tan', vec3.tan, (x / 8.0,)), ('sin', vec3.sin, (x,)),
                           ('cos', vec3.cos, (x,)), ('log1p', vec3.log1p, (pos,)),
                           ('sqrt', vec3.sqrt, (pos,)), ('atan2', vec3.atan2, (y, x))):
        batch = fn(*args)
        single = [fn(*(float(a[i]) for a in args)) for i in range(x.size)]
        assert np.array_equal(batch, np.array(single)), name
    q = R.random(3000, random_state=rng).as_quat()
    q[:1000] *= -1.0                                  # both hemispheres
    v = rng.normal(size=(3000, 3)) * 10.0 ** rng.uniform(-10, 0.5, (3000, 1))
    s = R.random(3000, random_state=rng).as_mrp()

    def cols(a):
        return tuple(np.ascontiguousarray(c) for c in a.T)

    for name, fn, arg in (('log_t', quaternion.log_t, q), ('exp_t', quaternion.exp_t, v),
                          ('from_mrp_t', quaternion.from_mrp_t, s),
                          ('to_mrp_t', quaternion.to_mrp_t, q),
                          ('wire_t', quaternion.wire_t, s),
                          ('normalise_t', quaternion.normalise_t, q * 1.3),
                          ('from_rotation_vector_t', mrp.from_rotation_vector_t, v)):
        batch = np.stack(fn(cols(arg)), axis=-1)
        single = np.array([fn(tuple(float(c) for c in row)) for row in arg])
        assert np.array_equal(batch, single), name
