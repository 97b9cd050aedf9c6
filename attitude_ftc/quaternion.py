"""
Unit quaternions: the package's one set of quaternion helpers.

Conventions: ROS order ``(x, y, z, w)``, scalar last, Hamilton product; ``q`` is the
attitude of the body with respect to the inertial frame (it rotates body-frame vectors
into the inertial frame, scipy's ``Rotation.from_quat`` convention, and describes the
same attitude as geometry_msgs/Quaternion); kinematics ``q_dot = 1/2 q (x) [w, 0]``.
With the MRP of :mod:`attitude_ftc.mrp`: ``sigma = q_xyz / (1 + q_w)`` for ``q_w >= 0``.

The ``*_t`` kernels take and return tuples whose components are floats (one quaternion)
or numpy arrays of equal shape (many: one per run or per sample), with the same bits
either way (:mod:`attitude_ftc.vec3`); the plain-named functions are the numpy API.
"""
import math

import numpy as np

from .mrp import shadow_t
from .vec3 import as_tuple, atan2, cos, sin, sqrt


def mul_t(p, q):
    """Hamilton product ``p (x) q``."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return (pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
            pw * qw - px * qx - py * qy - pz * qz)


def conj_t(q):
    """Return the inverse of a unit quaternion."""
    return (-q[0], -q[1], -q[2], q[3])


def normalise_t(q):
    x, y, z, w = q
    n = sqrt(x * x + y * y + z * z + w * w)
    return (x / n, y / n, z / n, w / n)


def exp_t(v):
    """
    Return the unit quaternion of the rotation vector ``v`` (rad).

    ``[sin(|v|/2) v/|v|, cos(|v|/2)]``.
    """
    vx, vy, vz = v
    a = sqrt(vx * vx + vy * vy + vz * vz)
    h = 0.5 * a
    if isinstance(a, np.ndarray):
        big = a > 1e-8
        s = np.where(big, sin(h) / np.where(big, a, 1.0), 0.5 - a * a / 48.0)
    else:
        s = math.sin(h) / a if a > 1e-8 else 0.5 - a * a / 48.0
    return (s * vx, s * vy, s * vz, cos(h))


def log_t(q):
    """Rotation vector (rad) of a unit quaternion, the short way round (|angle| <= pi)."""
    x, y, z, w = q
    if isinstance(w, np.ndarray):
        f = np.where(w < 0.0, -1.0, 1.0)
        x, y, z, w = x * f, y * f, z * f, w * f
        n = np.sqrt(x * x + y * y + z * z)
        big = n > 1e-12
        with np.errstate(divide='ignore', invalid='ignore'):
            k = np.where(big, 2.0 * atan2(n, w) / np.where(big, n, 1.0), 2.0 / w)
    else:
        if w < 0.0:
            x, y, z, w = -x, -y, -z, -w
        n = math.sqrt(x * x + y * y + z * z)
        k = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / w
    return (k * x, k * y, k * z)


# -- MRP <-> quaternion ---------------------------------------------------------------

def from_mrp_t(sigma):
    """Quaternion with w >= 0 of an MRP with |sigma| <= 1."""
    s0, s1, s2 = sigma
    n2 = s0 * s0 + s1 * s1 + s2 * s2        # vec3.dot written out (same bits)
    r = 1.0 / (1.0 + n2)
    return (2.0 * s0 * r, 2.0 * s1 * r, 2.0 * s2 * r, (1.0 - n2) * r)


def _mrp_of(x, y, z, w, n):
    """Return sigma = q_xyz / (n + |q_w|), n = |q|, of the hemisphere with w >= 0."""
    if isinstance(n, np.ndarray):
        n = np.where(w < 0.0, -n, n)
    elif w < 0.0:
        n = -n
    r = 1.0 / (n + w)      # = 1 / (n (1 + w/n)); n + w >= n > 0 after the sign choice
    return (x * r, y * r, z * r)


def to_mrp_t(q):
    """
    Return the MRP (|sigma| <= 1) of a quaternion (x, y, z, w).

    q is normalised first and its sign chosen so that w >= 0. Raises ValueError on a zero or
    non-finite one.
    """
    x, y, z, w = q
    n2 = x * x + y * y + z * z + w * w
    if n2.__class__ is float:      # one quaternion of floats: _mrp_of inlined (same bits)
        n = math.sqrt(n2)
        if not (n > 0.0 and n < math.inf):
            raise ValueError('quaternion must be finite and non-zero, got %r' % (tuple(q),))
        if w < 0.0:
            n = -n
        r = 1.0 / (n + w)
        return (x * r, y * r, z * r)
    n = sqrt(n2)
    if isinstance(n, np.ndarray):
        ok = bool(np.all((n > 0.0) & np.isfinite(n)))
    else:
        ok = n > 0.0 and math.isfinite(n)
    if not ok:
        raise ValueError('quaternion must be finite and non-zero, got %r' % (tuple(q),))
    return _mrp_of(x, y, z, w, n)


def wire_t(sigma):
    """
    Return what an MRP becomes after one trip through geometry_msgs/Quaternion.

    The plant, estimator and controller exchange attitudes that way. Non-finite in, NaN
    out.
    """
    x, y, z, w = from_mrp_t(sigma)
    n2 = x * x + y * y + z * z + w * w
    if isinstance(n2, np.ndarray):
        return _mrp_of(x, y, z, w, np.sqrt(n2))
    n = math.sqrt(n2)          # _mrp_of inlined: this runs three times per loop step
    if w < 0.0:
        n = -n
    r = 1.0 / (n + w)
    return (x * r, y * r, z * r)


# -- numpy API ------------------------------------------------------------------------

def from_mrp(sigma):
    """ROS quaternion (x, y, z, w), w >= 0, of any MRP."""
    return np.array(from_mrp_t(shadow_t(as_tuple(sigma))))


def to_mrp(q):
    """MRP with |sigma| <= 1 of a ROS quaternion (x, y, z, w) (normalised first)."""
    q = np.asarray(q, dtype=float)
    return np.array(to_mrp_t((float(q[0]), float(q[1]), float(q[2]), float(q[3]))))


def from_columns(q):
    """Return the components of an (..., 4) array of quaternions, for the kernels."""
    q = np.asarray(q, dtype=float)
    return tuple(np.ascontiguousarray(q[..., i]) for i in range(4))


__all__ = ['conj_t', 'exp_t', 'from_columns', 'from_mrp', 'from_mrp_t', 'log_t', 'mul_t',
           'normalise_t', 'to_mrp', 'to_mrp_t', 'wire_t']
