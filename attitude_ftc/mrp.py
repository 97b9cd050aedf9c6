"""
Modified Rodrigues Parameters (MRP): Eqs. 1-7 of the paper.

Conventions
-----------
* ``sigma`` is the attitude of the body frame B with respect to the inertial frame N.
  ``C(sigma)`` (Eq. 6) is the direction cosine matrix [BN]: it maps inertial components
  to body components. It equals ``Rotation.from_mrp(sigma).as_matrix().T`` in scipy.
* Quaternions (:mod:`attitude_ftc.quaternion`, ROS order x, y, z, w) relate to it by
  ``sigma = q_xyz / (1 + q_w)`` with ``q_w >= 0``.
* The shadow set of sigma is ``-sigma / |sigma|^2``; both describe the same rotation.
  Functions here return the set with ``|sigma| <= 1`` (rotation angle <= 180 deg).

The ``*_t`` kernels take and return tuples (floats or numpy arrays per component, see
:mod:`attitude_ftc.vec3`); the plain-named functions take array-likes and return
numpy arrays, for users and tests.
"""
import math

import numpy as np

from .vec3 import as_tuple, cross, dot, scale, sqrt, tan

# ---------------------------------------------------------------------------------
# Tuple kernels (hot path)
# ---------------------------------------------------------------------------------


def kinematics_t(sigma, omega):
    """
    Return sigma_dot, the MRP kinematics of Eq. 2.

    sigma_dot = 1/4 B(sigma) omega (Eq. 2), with B expanded from Eq. 3:
    B omega = (1 - s^T s) omega + 2 s x omega + 2 s (s^T omega).
    """
    s0, s1, s2 = sigma
    w0, w1, w2 = omega
    ss = s0 * s0 + s1 * s1 + s2 * s2        # vec3.dot and cross written out (same bits)
    sw = s0 * w0 + s1 * w1 + s2 * w2
    a = 0.25 * (1.0 - ss)
    return (a * w0 + 0.5 * ((s1 * w2 - s2 * w1) + s0 * sw),
            a * w1 + 0.5 * ((s2 * w0 - s0 * w2) + s1 * sw),
            a * w2 + 0.5 * ((s0 * w1 - s1 * w0) + s2 * sw))


def dcm_vec_t(sigma, v):
    """
    Return C(sigma) v without forming C (Eq. 6).

    C v = v + [8 s^*(s^* v) - 4 (1 - s^T s) s^* v] / (1 + s^T s)^2.
    """
    s2 = dot(sigma, sigma)
    sv = cross(sigma, v)
    ssv = cross(sigma, sv)
    d = 1.0 / ((1.0 + s2) * (1.0 + s2))
    a = 8.0 * d
    b = -4.0 * (1.0 - s2) * d
    return (v[0] + a * ssv[0] + b * sv[0],
            v[1] + a * ssv[1] + b * sv[1],
            v[2] + a * ssv[2] + b * sv[2])


def shadow_t(sigma):
    """Switch to the shadow set when |sigma| > 1 (same rotation, |sigma| <= 1)."""
    s2 = dot(sigma, sigma)
    if isinstance(s2, np.ndarray):
        f = np.where(s2 > 1.0, -1.0 / np.where(s2 > 1.0, s2, 1.0), 1.0)
        return scale(f, sigma)
    if s2 > 1.0:
        return scale(-1.0 / s2, sigma)
    return sigma


def compose_t(s1, s2):
    """
    sigma_3 = s1 (x) s2 with C(sigma_3) = C(s1) C(s2) (Eq. 5), never dividing by zero.

    Eq. 5's denominator ``1 + |s1|^2 |s2|^2 - 2 s1^T s2`` vanishes exactly when the
    composite rotation is 360 deg in the chosen representation (e.g. s1 = s2 on the
    unit sphere). Replacing s2 by its shadow set ``-s2/|s2|^2`` (the same rotation)
    turns the denominator into ``|s1 + s2|^2 / |s2|^2``. The two add up to
    ``(1 + |s1|^2)(1 + |s2|^2) >= 1`` (times |s2|^2 for the second), so the larger one is
    never below 1/2 of that sum: we evaluate whichever is larger. That choice also
    returns the short-rotation set, |sigma_3| <= 1, directly.
    """
    # vec3.dot / cross written out on the components (the same operations in the same
    # order: the same bits; this runs every sample of a noisy or tracking run)
    a0, a1, a2 = s1
    b0, b1, b2 = s2
    n1 = a0 * a0 + a1 * a1 + a2 * a2
    n2 = b0 * b0 + b1 * b1 + b2 * b2
    d = a0 * b0 + a1 * b1 + a2 * b2
    den = 1.0 + n1 * n2 - 2.0 * d
    alt = n1 + 2.0 * d + n2            # |s1 + s2|^2 = den of the shadow branch * |s2|^2
    c0 = b1 * a2 - b2 * a1             # s2 x s1
    c1 = b2 * a0 - b0 * a2
    c2 = b0 * a1 - b1 * a0
    p = 1.0 - n1
    if isinstance(den, np.ndarray):
        use_alt = alt > den
        # shadow branch with s2' = -s2/n2:  numerator*n2 = -(n2-1) s2 ... expanded below
        q = 1.0 - n2
        num_a = (p * b0 + q * a0 + 2.0 * c0, p * b1 + q * a1 + 2.0 * c1,
                 p * b2 + q * a2 + 2.0 * c2)
        q = n2 - 1.0
        num_b = (-p * b0 + q * a0 - 2.0 * c0, -p * b1 + q * a1 - 2.0 * c1,
                 -p * b2 + q * a2 - 2.0 * c2)
        r_a = 1.0 / np.where(use_alt, 1.0, den)
        r_b = 1.0 / np.where(use_alt, alt, 1.0)
        return tuple(np.where(use_alt, num_b[i] * r_b, num_a[i] * r_a) for i in range(3))
    if den >= alt:
        r = 1.0 / den
        q = 1.0 - n2
        return ((p * b0 + q * a0 + 2.0 * c0) * r, (p * b1 + q * a1 + 2.0 * c1) * r,
                (p * b2 + q * a2 + 2.0 * c2) * r)
    # Eq. 5 with s2 -> -s2/n2, numerator and denominator multiplied by n2:
    # num = (1 - n1)(-s2) + (n2 - 1) s1 + 2 (-s2) x s1 ,  den = |s1 + s2|^2
    r = 1.0 / alt
    q = n2 - 1.0
    return ((-p * b0 + q * a0 - 2.0 * c0) * r, (-p * b1 + q * a1 - 2.0 * c1) * r,
            (-p * b2 + q * a2 - 2.0 * c2) * r)


def relative_t(sigma, sigma_d):
    """
    Tracking error delta-sigma = sigma (x) sigma_d^{-1}, with sigma^{-1} = -sigma (Eq. 7).

    C(delta-sigma) = [BN][NR] = [BR]: the body attitude relative to the reference.
    """
    return compose_t(sigma, (-sigma_d[0], -sigma_d[1], -sigma_d[2]))


def from_rotation_vector_t(theta):
    """MRP of the rotation vector theta (rad): e tan(|theta| / 4) (Eq. 1)."""
    n = sqrt(dot(theta, theta))
    if isinstance(n, np.ndarray):
        nz = n != 0.0
        f = tan(0.25 * n) / np.where(nz, n, 1.0)
        return tuple(np.where(nz, f * c, 0.0) for c in theta)
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    f = math.tan(0.25 * n) / n
    return (f * theta[0], f * theta[1], f * theta[2])


# ---------------------------------------------------------------------------------
# numpy API
# ---------------------------------------------------------------------------------


def skew(v):
    """v^*: the skew-symmetric matrix with v^* a = v x a."""
    v = np.asarray(v, dtype=float)
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def B(sigma):
    """
    Return the matrix of the MRP kinematics (Eq. 3).

    B(sigma) = (1 - s^T s) I + 2 s^* + 2 s s^T.
    """
    s = np.asarray(sigma, dtype=float)
    return (1.0 - s @ s) * np.eye(3) + 2.0 * skew(s) + 2.0 * np.outer(s, s)


def C(sigma):
    """Direction cosine matrix [BN] of an MRP (Eq. 6)."""
    s = np.asarray(sigma, dtype=float)
    S = skew(s)
    s2 = s @ s
    return np.eye(3) + (8.0 * S @ S - 4.0 * (1.0 - s2) * S) / (1.0 + s2) ** 2


def inverse(sigma):
    """sigma^{-1} = -sigma (Eq. 7): C(sigma^{-1}) = C(sigma)^T."""
    return -np.asarray(sigma, dtype=float)


def from_axis_angle(axis, angle):
    """Return sigma = e tan(psi / 4) (Eq. 1), for a rotation psi about the unit axis e."""
    e = np.asarray(axis, dtype=float)
    e = e / np.linalg.norm(e)
    return e * math.tan(angle / 4.0)


def kinematics(sigma, omega):
    """sigma_dot = 1/4 B(sigma) omega (Eq. 2)."""
    return np.array(kinematics_t(as_tuple(sigma), as_tuple(omega)))


def shadow(sigma):
    """Return the set of sigma with |sigma| <= 1."""
    return np.array(shadow_t(as_tuple(sigma)))


def compose(s1, s2):
    """s1 (x) s2 (Eq. 5): C(s1 (x) s2) = C(s1) C(s2); |result| <= 1."""
    return np.array(compose_t(as_tuple(s1), as_tuple(s2)))


def relative(sigma, sigma_d):
    """delta-sigma = sigma (x) sigma_d^{-1}."""
    return np.array(relative_t(as_tuple(sigma), as_tuple(sigma_d)))


def angle(sigma):
    """Return the principal rotation angle 4 atan |sigma| (rad, in [0, pi] for |sigma| <= 1)."""
    return 4.0 * math.atan(float(np.linalg.norm(sigma)))


__all__ = ['B', 'C', 'angle', 'compose', 'from_axis_angle', 'inverse', 'kinematics',
           'relative', 'shadow', 'skew']
