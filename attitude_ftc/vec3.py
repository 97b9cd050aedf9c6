"""Component-wise 3-vector and 3x3-matrix kernels.

Every equation of the core is written with these helpers. A vector is any sequence of
three components, a matrix any sequence of nine (row major). The components may be
Python floats (the fast single-run path: a 3-vector op on floats is several times
cheaper than a numpy call) or numpy arrays of equal shape (the batched Monte Carlo path:
each component holds one value per run). The same code serves both, so a batch of N
runs is bit-identical to N single runs of the float path's arithmetic order.
"""


def dot(a, b):
    """a . b"""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """a x b = a^* b (a^* is the skew-symmetric matrix of a)."""
    return (a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def axpy(s, a, b):
    """s * a + b"""
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


def matvec(m, v):
    """M v for a row-major 9-sequence M."""
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


def mat_t_vec(m, v):
    """M^T v for a row-major 9-sequence M."""
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
            m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])


def mat_inverse(m):
    """Inverse of a 3x3 row-major matrix by the adjugate (raises on a singular one)."""
    a, b, c, d, e, f, g, h, i = m
    A = e * i - f * h
    B = -(d * i - f * g)
    C = d * h - e * g
    det = a * A + b * B + c * C
    if det == 0.0:
        raise ValueError('singular 3x3 matrix')
    r = 1.0 / det
    return (A * r, -(b * i - c * h) * r, (b * f - c * e) * r,
            B * r, (a * i - c * g) * r, -(a * f - c * d) * r,
            C * r, -(a * h - b * g) * r, (a * e - b * d) * r)


def as_tuple(v):
    """Three Python floats from any 3-sequence (numpy array, list, tuple)."""
    return (float(v[0]), float(v[1]), float(v[2]))


def mat_as_tuple(m):
    """Nine Python floats, row major, from a 3x3 array or a 9-sequence."""
    import numpy as np
    a = np.asarray(m, dtype=float).reshape(9)
    return tuple(float(x) for x in a)
