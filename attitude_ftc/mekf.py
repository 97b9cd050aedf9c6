"""Star-tracker / gyro multiplicative extended Kalman filter (MEKF).

ROS-free (numpy/scipy only). The standard 6-state MEKF of Lefferts, Markley & Shuster
(1982) in the form of Markley & Crassidis, *Fundamentals of Spacecraft Attitude
Determination and Control* (2014), ch. 6, and Crassidis & Junkins, *Optimal Estimation
of Dynamic Systems*, 2nd ed., sec. 7.2.

Conventions: quaternions ``(x, y, z, w)``, Hamilton product, body w.r.t. inertial
(``q`` rotates body vectors into the inertial frame, scipy's ``Rotation.from_quat``
convention); body rates in rad/s.

State
    global: attitude quaternion ``q_hat`` and gyro bias ``b_hat`` (rad/s);
    error (6): ``dx = [dtheta, db]`` with ``q_true = q_hat (x) exp(dtheta)`` (body-frame
    rotation vector, small-angle) and ``b_true = b_hat + db``; covariance ``P`` (6x6).

Propagation (per gyro sample ``w_m`` over ``dt``)
    ``w_hat = w_m - b_hat``; ``q_hat <- q_hat (x) exp(w_hat dt)`` (exact for a constant
    rate over dt); ``P <- Phi P Phi^T + Q`` with the closed-form Phi and Q below.

Update (per star-tracker quaternion ``q_m``)
    residual ``r = log(q_hat^-1 (x) q_m)`` (rotation vector, the hemisphere of ``q_m``
    chosen so that the rotation is the short one), ``H = [I 0]``, ``R = diag(sigma^2)``,
    ``S = P_att + R``, NIS ``r^T S^-1 r`` gated against the chi-square(3) quantile;
    ``K = P H^T S^-1``, ``dx = K r``, Joseph-form ``P``; reset
    ``q_hat <- q_hat (x) exp(dtheta)``, ``b_hat <- b_hat + db`` and the first-order reset
    Jacobian ``P <- T P T^T``, ``T = diag(I - [dtheta x]/2, I)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import quaternion as quat
from .constants import DEG_PER_H
from .sensors import GyroConfig, StarTrackerConfig

__all__ = ['MekfConfig', 'InnovationRecord', 'Mekf', 'discrete_phi', 'discrete_q']

_GYRO, _STAR = GyroConfig(), StarTrackerConfig()


# --------------------------------------------------------------------------- Phi and Q

def _phi_coefficients(w, dt):
    """sin(w dt)/w, (1-cos(w dt))/w^2, (w dt - sin(w dt))/w^3, series for small w dt."""
    x = w * dt
    if x < 1e-3:     # Taylor: the truncation error is below 1e-16 relative here
        x2 = x * x
        return (dt * (1.0 - x2 / 6.0), dt * dt * (0.5 - x2 / 24.0),
                dt ** 3 * (1.0 / 6.0 - x2 / 120.0))
    s, c = math.sin(x), math.cos(x)
    return s / w, (1.0 - c) / (w * w), (x - s) / (w * w * w)


def _phi_blocks(wx, wy, wz, dt):
    """Rows of [Phi11 Phi12] (3x6) as nested tuples, for a constant rate w_hat.

    Written out entry by entry: ``Phi11 = I - a1 [w x] + a2 [w x]^2``,
    ``Phi12 = a2 [w x] - dt I - a3 [w x]^2`` with ``[w x]^2 = w w^T - |w|^2 I``.
    """
    xx, yy, zz = wx * wx, wy * wy, wz * wz
    w2 = xx + yy + zz
    a1, a2, a3 = _phi_coefficients(math.sqrt(w2), dt)
    xx, yy, zz = xx - w2, yy - w2, zz - w2
    xy, xz, yz = wx * wy, wx * wz, wy * wz
    return ((1.0 + a2 * xx, a1 * wz + a2 * xy, -a1 * wy + a2 * xz,
             -dt - a3 * xx, -a2 * wz - a3 * xy, a2 * wy - a3 * xz),
            (-a1 * wz + a2 * xy, 1.0 + a2 * yy, a1 * wx + a2 * yz,
             a2 * wz - a3 * xy, -dt - a3 * yy, -a2 * wx - a3 * yz),
            (a1 * wy + a2 * xz, -a1 * wx + a2 * yz, 1.0 + a2 * zz,
             -a2 * wy - a3 * xz, a2 * wx - a3 * yz, -dt - a3 * zz))


def discrete_phi(w_hat, dt):
    """6x6 error-state transition for a constant bias-corrected rate ``w_hat`` over ``dt``.

    ``Phi11 = I - [w x] sin(|w|dt)/|w| + [w x]^2 (1 - cos(|w|dt))/|w|^2``,
    ``Phi12 = [w x](1 - cos(|w|dt))/|w|^2 - I dt - [w x]^2 (|w|dt - sin(|w|dt))/|w|^3``,
    ``Phi21 = 0``, ``Phi22 = I`` (Crassidis & Junkins eq. 7.60-7.62), i.e. exactly
    ``expm(F dt)`` for ``F = [[-[w x], -I], [0, 0]]``.
    """
    phi = np.eye(6)
    phi[:3, :] = _phi_blocks(float(w_hat[0]), float(w_hat[1]), float(w_hat[2]), dt)
    return phi


def discrete_q(sigma_v, sigma_u, dt):
    """6x6 discrete process noise (Crassidis & Junkins eq. 7.64, Farrenkopf model).

    ``Q = [[(sv^2 dt + su^2 dt^3/3) I, -(su^2 dt^2/2) I], [-(su^2 dt^2/2) I, su^2 dt I]]``
    with ``sv`` the angle-random-walk density (rad/sqrt(s)) and ``su`` the rate-random-
    walk density (rad/s^1.5). This is ``int_0^dt expm(F s) G Qc G^T expm(F s)^T ds`` to
    first order in ``|w| dt`` (the rotation of the noise during one 10 ms step is
    negligible).
    """
    q11 = sigma_v ** 2 * dt + sigma_u ** 2 * dt ** 3 / 3.0
    q12 = -0.5 * sigma_u ** 2 * dt ** 2
    q22 = sigma_u ** 2 * dt
    Q = np.zeros((6, 6))
    i = np.arange(3)
    Q[i, i], Q[i, i + 3], Q[i + 3, i], Q[i + 3, i + 3] = q11, q12, q12, q22
    return Q


def chi2_quantile(p_false_alarm, dof=3):
    """Upper chi-square quantile: ``P(chi2_dof > x) = p_false_alarm``."""
    # imported here: scipy.special takes about 0.3 s to import and only a filter needs it
    # (the simulator and the Monte Carlo workers import this module through estimators)
    from scipy.special import gammainccinv
    return 2.0 * float(gammainccinv(0.5 * dof, p_false_alarm))


# --------------------------------------------------------------------------- filter

@dataclass(frozen=True)
class MekfConfig:
    """MEKF tuning, SI units. The defaults are those of the default sensors of
    :mod:`attitude_ftc.sensors` (see :meth:`from_sensors`).

    sigma_v, sigma_u
        gyro angle random walk (rad/sqrt(s)) and rate random walk (rad/s^1.5) densities.
    star_sigma
        star-tracker 1-sigma per body axis, rad (scalar or 3).
    p0_att_sigma, p0_bias_sigma
        default initial 1-sigma of attitude (rad) and bias (rad/s) per axis.
    gate_false_alarm
        probability that a correct measurement is gated out (NIS > chi2_3 quantile).
    acquire_on_first_fix
        the first valid star quaternion after :meth:`Mekf.initialize` replaces the
        attitude estimate (attitude covariance := R, cross-covariance := 0).
    reacquire_after
        after this many consecutive gated measurements, reset to the next measurement
        (lost-lock recovery); 0 disables.
    quat_norm_tol
        star quaternions with ``| |q| - 1 | <= tol`` are normalised, others rejected.
    max_dt
        propagation steps longer than this (s) are rejected.
    stale_after
        ``Mekf.star_tracker_stale`` turns true when no update has been accepted for
        this long (s).
    gyro_hold_accel
        1-sigma angular acceleration (rad/s^2) assumed while non-finite gyro samples are
        replaced by the last valid one: after n held steps the held rate is off by
        ``~ accel n dt``, so the attitude variance is raised to cover an error growing
        as ``accel (n dt)^2 / 2``.
    """
    sigma_v: float = _GYRO.sigma_v
    sigma_u: float = _GYRO.sigma_u
    star_sigma: float | tuple[float, float, float] = tuple(float(s) for s in _STAR.sigma)
    p0_att_sigma: float = math.radians(1.0)
    p0_bias_sigma: float = 5.0 * DEG_PER_H
    gate_false_alarm: float = 1e-6
    acquire_on_first_fix: bool = True
    reacquire_after: int = 20
    quat_norm_tol: float = 0.01
    max_dt: float = 1.0
    stale_after: float = 0.5
    gyro_hold_accel: float = 0.01

    @classmethod
    def from_sensors(cls, star, gyro, **overrides) -> 'MekfConfig':
        """Filter matched to :class:`~attitude_ftc.sensors.StarTrackerConfig` and
        :class:`~attitude_ftc.sensors.GyroConfig` (any object with ``sigma``,
        ``sigma_v`` and ``sigma_u``)."""
        return cls(sigma_v=gyro.sigma_v, sigma_u=gyro.sigma_u,
                   star_sigma=tuple(float(s) for s in star.sigma), **overrides)


@dataclass
class InnovationRecord:
    """Outcome of one :meth:`Mekf.update`.

    accepted: the measurement changed the state. reason: ``'ok'``, ``'acquired'``
    (reset to the measurement on first fix), ``'reacquired'`` (reset after
    ``reacquire_after`` gated samples), or why it was rejected (``'non-finite ...'``,
    ``'non-unit quaternion ...'``, ``'gated ...'``). nis: normalised innovation squared
    ``r^T S^-1 r`` (nan when not computed), gate: its threshold. residual: ``r`` (rad).
    normalised: the quaternion was rescaled to unit norm. gap: time (s) since the
    previous accepted measurement (inf before the first).
    """
    accepted: bool
    reason: str
    nis: float = math.nan
    gate: float = math.nan
    residual: tuple = (math.nan, math.nan, math.nan)
    normalised: bool = False
    gap: float = math.inf


@dataclass
class _Stats:
    propagated: int = 0
    gyro_rejected: int = 0       # non-finite gyro samples (last valid one held)
    consecutive_held: int = 0
    dt_rejected: int = 0         # non-finite, non-positive or too long dt
    accepted: int = 0
    acquired: int = 0            # first-fix and lost-lock resets
    rejected_nonfinite: int = 0
    rejected_norm: int = 0
    rejected_gate: int = 0
    consecutive_gated: int = 0
    max_gap: float = 0.0         # longest gap between accepted updates seen, s

    def as_dict(self):
        return dict(self.__dict__)


class Mekf:
    """6-state multiplicative EKF: attitude error + gyro bias.

    Typical loop (what the estimator node does)::

        f = Mekf(MekfConfig())
        f.initialize(q0)                  # or let the first star sample initialise
        every gyro sample:     f.propagate(w_meas, dt)
        every star sample:     rec = f.update(q_meas)
        publish f.attitude (xyzw), f.rate (rad/s)
    """

    def __init__(self, config: MekfConfig = MekfConfig()):
        self.config = config
        sig = np.broadcast_to(np.asarray(config.star_sigma, float), (3,))
        if not (np.all(np.isfinite(sig)) and np.all(sig > 0)):
            raise ValueError('star_sigma must be finite and positive')
        self._R = np.diag(sig ** 2)
        self._gate = chi2_quantile(config.gate_false_alarm, 3)
        self._q_dt = math.nan
        self._Q = None
        self._phi = np.eye(6)
        self._eye6 = np.eye(6)
        self._initialized = False
        self._q = (0.0, 0.0, 0.0, 1.0)
        self._set_bias(np.zeros(3))
        self._P = np.zeros((6, 6))
        self._gyro = None            # last valid gyro sample (floats)
        self._t = 0.0                # time since initialize, s
        self._t_last = -math.inf     # time of the last accepted update
        self._need_fix = False
        self.stats = _Stats()

    # ---------------------------------------------------------------- set-up
    def _set_bias(self, b):
        self._b = np.array(b, float)
        self._bt = tuple(float(x) for x in self._b)      # floats for the hot path

    def default_P0(self) -> np.ndarray:
        c = self.config
        return np.diag([c.p0_att_sigma ** 2] * 3 + [c.p0_bias_sigma ** 2] * 3)

    def initialize(self, q0, bias0=None, P0=None) -> None:
        """Start from attitude ``q0`` (xyzw, normalised here), bias ``bias0`` (rad/s,
        default 0) and covariance ``P0`` (6x6, default :meth:`default_P0`). Raises
        ValueError on non-finite or degenerate input."""
        q = np.asarray(q0, float).reshape(4)
        b = np.zeros(3) if bias0 is None else np.asarray(bias0, float).reshape(3)
        P = self.default_P0() if P0 is None else np.array(P0, float).reshape(6, 6)
        n = float(np.linalg.norm(q))
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(b)) and np.all(np.isfinite(P))):
            raise ValueError('initialize: non-finite q0, bias0 or P0')
        if n < 1e-6:
            raise ValueError('initialize: zero quaternion')
        P = 0.5 * (P + P.T)
        if np.linalg.eigvalsh(P)[0] <= 0.0:
            raise ValueError('initialize: P0 must be positive definite')
        self._q = tuple(float(x) / n for x in q)
        self._set_bias(b)
        self._P = P
        self._t = 0.0
        self._t_last = -math.inf
        self._need_fix = self.config.acquire_on_first_fix
        self._initialized = True
        self.stats = _Stats()

    # ---------------------------------------------------------------- propagate
    def propagate(self, gyro_meas, dt: float) -> bool:
        """Advance by ``dt`` (s) with the gyro sample ``gyro_meas`` (rad/s, 3).

        Returns True if the sample was used. A non-finite sample is rejected and the
        last valid one is held for this step (counted in ``stats.gyro_rejected``); a
        non-finite, non-positive or over-long ``dt`` is rejected and nothing changes.
        Before :meth:`initialize` only the sample is stored (for :attr:`rate`); a
        non-finite sample before any valid one is skipped (returns False, no change).
        """
        dt = float(dt)
        if not (0.0 < dt <= self.config.max_dt):        # false for nan too
            self.stats.dt_rejected += 1
            return False
        gx, gy, gz = gyro_meas
        gx, gy, gz = float(gx), float(gy), float(gz)
        used = math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)
        st = self.stats
        if used:
            self._gyro = (gx, gy, gz)
            st.consecutive_held = 0
        else:
            st.gyro_rejected += 1
            if self._gyro is None:
                return False
            gx, gy, gz = self._gyro
            st.consecutive_held += 1
        if not self._initialized:
            return used
        bx, by, bz = self._bt
        wx, wy, wz = gx - bx, gy - by, gz - bz
        # attitude: exact for a constant rate over dt
        self._q = quat.normalise_t(quat.mul_t(self._q,
                                              quat.exp_t((wx * dt, wy * dt, wz * dt))))
        # covariance
        if dt != self._q_dt:
            self._Q = discrete_q(self.config.sigma_v, self.config.sigma_u, dt)
            self._q_dt = dt
        phi = self._phi
        phi[:3, :] = _phi_blocks(wx, wy, wz, dt)
        self._P = phi @ self._P @ phi.T + self._Q
        if not used:     # held sample: variance of a drift accel (n dt)^2 / 2, step by step
            n = st.consecutive_held
            v = (0.5 * self.config.gyro_hold_accel * dt * dt) ** 2 * (n ** 4 - (n - 1) ** 4)
            for i in range(3):
                self._P[i, i] += v
        self._t += dt
        st.propagated += 1
        return used

    # ---------------------------------------------------------------- update
    def update(self, q_meas) -> InnovationRecord:
        """Fuse a star-tracker attitude quaternion (xyzw, body w.r.t. inertial).

        ``q`` and ``-q`` are the same attitude (the short rotation is used). Non-finite
        or far-from-unit quaternions are rejected without touching the state. Before
        :meth:`initialize`, the first valid measurement initialises the filter.
        """
        c, st = self.config, self.stats
        qm = tuple(float(x) for x in np.asarray(q_meas, float).reshape(4))
        gap = self._t - self._t_last
        if not all(math.isfinite(x) for x in qm):
            st.rejected_nonfinite += 1
            return InnovationRecord(False, 'non-finite measurement', gap=gap)
        n = math.sqrt(sum(x * x for x in qm))
        if not abs(n - 1.0) <= c.quat_norm_tol:
            st.rejected_norm += 1
            return InnovationRecord(False, f'non-unit quaternion (norm {n:.6g}, tolerance '
                                           f'{c.quat_norm_tol:g})', gap=gap)
        normalised = n != 1.0
        qm = tuple(x / n for x in qm)
        if not self._initialized:
            self.initialize(qm)
        if self._need_fix:
            return self._reset_to(qm, 'acquired', normalised, gap)

        r = quat.log_t(quat.mul_t(quat.conj_t(self._q), qm))
        res = tuple(float(x) for x in r)
        r = np.array(res)
        P = self._P
        S = P[:3, :3] + self._R
        Sinv = np.linalg.inv(S)
        nis = float(r @ Sinv @ r)
        if not nis <= self._gate:
            st.rejected_gate += 1
            st.consecutive_gated += 1
            if c.reacquire_after and st.consecutive_gated >= c.reacquire_after:
                return self._reset_to(qm, 'reacquired', normalised, gap, nis)
            return InnovationRecord(False, f'gated: NIS {nis:.4g} > {self._gate:.4g}',
                                    nis, self._gate, res, normalised, gap)
        K = P[:, :3] @ Sinv                                  # 6x3
        dx = K @ r
        ikh = self._eye6.copy()
        ikh[:, :3] -= K
        P = ikh @ P @ ikh.T + K @ self._R @ K.T                # Joseph form
        # reset the error into the global state
        dth = dx[:3]
        self._q = quat.normalise_t(quat.mul_t(self._q, quat.exp_t(dth)))
        self._set_bias(self._b + dx[3:])
        T = self._eye6.copy()
        T[:3, :3] -= 0.5 * np.array([[0.0, -dth[2], dth[1]],
                                     [dth[2], 0.0, -dth[0]],
                                     [-dth[1], dth[0], 0.0]])
        P = T @ P @ T.T
        self._P = 0.5 * (P + P.T)
        self._accept(gap)
        return InnovationRecord(True, 'ok', nis, self._gate, res, normalised, gap)

    def _reset_to(self, qm, reason, normalised, gap, nis=math.nan) -> InnovationRecord:
        """Attitude := measurement, attitude covariance := R, no attitude/bias correlation."""
        r = quat.log_t(quat.mul_t(quat.conj_t(self._q), qm))
        self._q = qm
        P = self._P.copy()
        P[:3, :3] = self._R
        P[:3, 3:] = 0.0
        P[3:, :3] = 0.0
        self._P = P
        self._need_fix = False
        self.stats.acquired += 1
        self._accept(gap)
        return InnovationRecord(True, reason, nis, self._gate, r, normalised, gap)

    def _accept(self, gap):
        st = self.stats
        st.accepted += 1
        st.consecutive_gated = 0
        if math.isfinite(gap):
            st.max_gap = max(st.max_gap, gap)
        self._t_last = self._t

    # ---------------------------------------------------------------- outputs
    @property
    def initialized(self) -> bool:
        return self._initialized

    @property
    def attitude(self) -> np.ndarray:
        """Estimated attitude quaternion, xyzw, body w.r.t. inertial."""
        return np.array(self._q)

    @property
    def bias(self) -> np.ndarray:
        """Estimated gyro bias, rad/s."""
        return self._b.copy()

    @property
    def rate(self) -> np.ndarray:
        """Body rate estimate = last valid gyro sample - bias estimate, rad/s (nan before
        the first gyro sample)."""
        if self._gyro is None:
            return np.full(3, math.nan)
        return np.array(self._gyro) - self._b

    @property
    def P(self) -> np.ndarray:
        """Error covariance of ``[dtheta (rad), db (rad/s)]``, 6x6."""
        return self._P.copy()

    @property
    def attitude_sigma(self) -> np.ndarray:
        """1-sigma attitude error per body axis, rad."""
        return np.sqrt(np.diag(self._P)[:3])

    @property
    def bias_sigma(self) -> np.ndarray:
        """1-sigma bias error per axis, rad/s."""
        return np.sqrt(np.diag(self._P)[3:])

    @property
    def time(self) -> float:
        """Propagated time since :meth:`initialize`, s."""
        return self._t

    @property
    def time_since_update(self) -> float:
        """Time since the last accepted star-tracker update, s (inf before the first)."""
        return self._t - self._t_last

    def status(self) -> dict:
        """Diagnostics snapshot (plain Python types), e.g. for a status topic."""
        return dict(initialized=self._initialized, time=self._t,
                    time_since_update=self.time_since_update,
                    star_tracker_stale=self.star_tracker_stale,
                    attitude_sigma=self.attitude_sigma.tolist(),
                    bias_sigma=self.bias_sigma.tolist(), **self.stats.as_dict())

    @property
    def star_tracker_stale(self) -> bool:
        """True while no update has been accepted for ``config.stale_after`` seconds."""
        return self.time_since_update > self.config.stale_after
