"""
Component-wise 3-vector and 3x3-matrix kernels, and the elementwise math they use.

Every equation of the core is written with these helpers. A vector is any sequence of
three components, a matrix any sequence of nine (row major). The components may be
Python floats (one run: a 3-vector op on floats is several times cheaper than a numpy
call) or numpy arrays of equal shape (a batch of runs: each component holds one value per
run). The same code serves both, so a batch of N runs is bit-identical to N single runs:
elementwise IEEE arithmetic (+ - * / and sqrt are correctly rounded) gives the same bits
for a float and for each array element. Transcendental functions do not: numpy's SIMD
``power``, ``tan``, ``sin``, ``arctan2``, ``log1p`` (AVX-512 builds) can differ from
libm by an ulp, so :func:`power`, :func:`tan`, :func:`sin`, :func:`cos`, :func:`atan2`
and :func:`log1p` call the libm function (the ``math`` module, which float arithmetic
uses too) element by element on arrays.
"""
from itertools import repeat
import math

import numpy as np


def dot(a, b):
    """Return the dot product a . b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """Return the cross product a x b = a^* b (a^* is the skew-symmetric matrix of a)."""
    return (a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0])


def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def matvec(m, v):
    """M v for a row-major 9-sequence M."""
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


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
    a = np.asarray(m, dtype=float).reshape(9)
    return tuple(float(x) for x in a)


def component(values):
    """
    Return one component over the runs of a batch.

    A float when every run holds the same bits (cheaper, same results), else an array.
    """
    a = np.array(values, dtype=float)
    return float(a[0]) if np.all(a.view(np.int64) == a.view(np.int64)[0]) else a


# -- elementwise math: the same bits for a float and for every element of an array --------

def _each(fn, x):
    return np.fromiter(map(fn, x.ravel().tolist()), float, x.size).reshape(x.shape)


def power(x, e):
    """Return x ** e (libm ``pow``)."""
    if x.__class__ is float:
        return x ** e
    if isinstance(x, np.ndarray):
        return np.fromiter(map(math.pow, x.ravel().tolist(), repeat(e)), float,
                           x.size).reshape(x.shape)
    return x ** e


def tan(x):
    return _each(math.tan, x) if isinstance(x, np.ndarray) else math.tan(x)


def sin(x):
    return _each(math.sin, x) if isinstance(x, np.ndarray) else math.sin(x)


def cos(x):
    return _each(math.cos, x) if isinstance(x, np.ndarray) else math.cos(x)


def log1p(x):
    return _each(math.log1p, x) if isinstance(x, np.ndarray) else math.log1p(x)


def atan2(y, x):
    if isinstance(y, np.ndarray) or isinstance(x, np.ndarray):
        y, x = np.broadcast_arrays(y, x)
        return np.fromiter(map(math.atan2, y.ravel().tolist(), x.ravel().tolist()), float,
                           y.size).reshape(y.shape)
    return math.atan2(y, x)


def sqrt(x):
    """Correctly rounded in IEEE arithmetic, so numpy's and libm's agree."""
    return np.sqrt(x) if isinstance(x, np.ndarray) else math.sqrt(x)
