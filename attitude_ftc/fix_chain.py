"""
Chains of star-tracker fixes that agree with each other through the gyro.

ROS-free (numpy only). :class:`~attitude_ftc.mekf.Mekf` keeps one :class:`FixChain` while it
acquires and while its fixes are gated. Fix b agrees with fix a when
``r = log((q_a (x) dq)^-1 (x) q_b)``, ``dq`` the filter's gyro-propagated rotation from a
to b, passes the chi-square(3) test with the covariance ``C^T R C + R + P_rel``
(:func:`agreement_nis`; ``C`` the rotation of ``dq``, ``R`` the tracker's noise,
``P_rel`` the propagation noise of ``dq``). Quaternions: :mod:`attitude_ftc.quaternion`.
"""
import numpy as np

from . import quaternion as quat

__all__ = ['Anchor', 'FixChain', 'agreement_nis']


def _dcm_t(q):
    """Rotation matrix (body -> inertial) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def agreement_nis(a, q_hat, qm, R):
    """
    Return the NIS of fix ``qm`` against the fix of anchor ``a`` through the gyro.

    ``q_hat``: the filter's attitude now (``a.q_hat`` at ``a``'s fix), so
    ``dq = a.q_hat^-1 (x) q_hat``; ``R``: the tracker's covariance (3x3); ``a.P``: the
    propagation covariance of ``dq`` (6x6, its attitude block used).
    """
    dq = quat.mul_t(quat.conj_t(a.q_hat), q_hat)           # gyro rotation a -> now
    r = np.array(quat.log_t(quat.mul_t(quat.conj_t(quat.mul_t(a.q_fix, dq)), qm)))
    C = _dcm_t(dq)
    S = C.T @ R @ C + R + a.P[:3, :3]
    return float(r @ np.linalg.solve(S, r))


class Anchor:
    """A fix (``q_fix``, the filter's ``q_hat`` then, time ``t``) and ``P`` since it."""

    __slots__ = ('q_fix', 'q_hat', 't', 'P')

    def __init__(self, q_fix, q_hat, t, P_bias):
        self.q_fix, self.q_hat, self.t = q_fix, q_hat, t
        self.P = np.zeros((6, 6))
        self.P[3:, 3:] = P_bias


class FixChain(Anchor):
    """
    Consecutive fixes that agree with each other through the gyro.

    As an :class:`Anchor`: the chain's last fix, with ``P`` grown from the prior's bias
    covariance (the test of the next fix: a filter whose bias went wrong cannot veto a
    reset). ``t0``: its first fix's time, ``n``: its fixes. ``old``, ``new``: two of its
    fixes with ``P`` grown from the filter's own bias covariance (the lost-lock test of
    the bias); ``new`` becomes ``old`` once it is ``half`` old, so at a lost lock
    (``2 half`` after ``t0``) ``old`` is between ``half`` and ``2 half`` back: the test
    looks at the chain's recent part, not at a transient that started it.
    """

    __slots__ = ('t0', 'n', 'old', 'new', 'half')

    def __init__(self, q_fix, q_hat, t, P_bias, P_bias_filter, half):
        super().__init__(q_fix, q_hat, t, P_bias)
        self.t0, self.n, self.half = t, 1, half
        self.old = Anchor(q_fix, q_hat, t, P_bias_filter)
        self.new = Anchor(q_fix, q_hat, t, P_bias_filter)

    def extend(self, q_fix, q_hat, t, P_bias, P_bias_filter):
        """Take ``q_fix`` as the chain's last fix."""
        Anchor.__init__(self, q_fix, q_hat, t, P_bias)
        self.n += 1
        if t - self.new.t >= self.half - 1e-9:
            self.old, self.new = self.new, Anchor(q_fix, q_hat, t, P_bias_filter)

    def grow(self, phi, Q):
        """Propagate the covariances over one gyro step (transition ``phi``, noise ``Q``)."""
        for x in (self, self.old, self.new):
            x.P = phi @ x.P @ phi.T + Q

    def add(self, dP, Q=None):
        """Add an attitude covariance increment (3x3), and ``Q`` (6x6), to the covariances."""
        for x in (self, self.old, self.new):
            if Q is not None:
                x.P = x.P + Q
            x.P[:3, :3] += dP
