"""
Star-tracker / gyro multiplicative extended Kalman filter (MEKF).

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

Faults (:class:`Mekf`): gyro readings are checked per axis (non-finite, saturated,
stuck: :mod:`attitude_ftc.gyro_health`, failing a rate innovation test) and replaced by a
rate model's prediction with the attitude covariance raised accordingly; a sample whose
``dt`` is rejected raises the covariance by the rotation it dropped; star fixes are taken
as an attitude only when consecutive fixes agree with each other through the gyro
(acquisition, lost lock).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from . import quaternion as quat
from .constants import DEG_PER_H
from .fix_chain import agreement_nis, FixChain
from .gyro_health import StuckDetector
from .sensors import GyroConfig, StarTrackerConfig

__all__ = ['FAULT_COUNTERS', 'MekfConfig', 'InnovationRecord', 'Mekf', 'discrete_phi',
           'discrete_q']

_GYRO, _STAR = GyroConfig(), StarTrackerConfig()
# 1-sigma per axis of the attitude taken from a fix not yet confirmed: it may be any
# attitude, whose error rotation is at most pi rad, so the 3-D NEES stays <= 1
UNCONFIRMED_ATTITUDE_SIGMA = math.pi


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
    """
    Rows of [Phi11 Phi12] (3x6) as nested tuples, for a constant rate w_hat.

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
    """
    6x6 error-state transition for a constant bias-corrected rate ``w_hat`` over ``dt``.

    ``Phi11 = I - [w x] sin(|w|dt)/|w| + [w x]^2 (1 - cos(|w|dt))/|w|^2``,
    ``Phi12 = [w x](1 - cos(|w|dt))/|w|^2 - I dt - [w x]^2 (|w|dt - sin(|w|dt))/|w|^3``,
    ``Phi21 = 0``, ``Phi22 = I`` (Crassidis & Junkins eq. 7.60-7.62), i.e. exactly
    ``expm(F dt)`` for ``F = [[-[w x], -I], [0, 0]]``.
    """
    phi = np.eye(6)
    phi[:3, :] = _phi_blocks(float(w_hat[0]), float(w_hat[1]), float(w_hat[2]), dt)
    return phi


def discrete_q(sigma_v, sigma_u, dt):
    """
    6x6 discrete process noise (Crassidis & Junkins eq. 7.64, Farrenkopf model).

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
    """
    MEKF tuning, SI units.

    The sensor figures default to those of the default sensors of :mod:`attitude_ftc.sensors` (see
    :meth:`from_sensors`).

    sigma_v, sigma_u
        gyro angle random walk (rad/sqrt(s)) and rate random walk (rad/s^1.5) densities.
    star_sigma
        star-tracker 1-sigma per body axis, rad (scalar or 3).
    p0_att_sigma, p0_bias_sigma
        default initial 1-sigma of attitude (rad) and bias (rad/s) per axis.
    gate_false_alarm
        probability that a correct star measurement is gated out (NIS > chi2_3
        quantile); also the false-alarm probability of the fix-chain test below.
    gyro_range
        gyro measurement range per axis, rad/s: an axis reading ``|w_i| >= gyro_range``
        is saturated (the sensor clips there) and not used.
    gyro_resolution
        the gyro output's quantum (LSB), rad/s; 0: an unquantised floating-point output.
        Sets how many exact repeats in a row declare an axis stuck
        (:mod:`attitude_ftc.gyro_health`: one for the default gyro); a quantum of
        ``sqrt(2 pi)`` times the noise of one sample or more turns the test off.
    gyro_gate_false_alarm
        probability that a gyro sample that follows the rate model has an axis rejected
        by the rate innovation test (per sample, all three axes together).
    rate_accel_sigma, rate_prior_sigma
        the rate model of the gyro test and of the replacement of rejected readings:
        per axis the body rate stays at the last good reading but for an unknown
        constant angular acceleration of 1-sigma ``rate_accel_sigma`` (rad/s^2): set it
        to the vehicle's acceleration authority (torque / inertia). The default 1 rad/s^2
        covers the paper's Fig. 4 closed loop (0.95 rad/s^2 at its start, the torque
        stepping from 0 to 180 N m); it lets one-sample glitches below about 5 sigma_a dt
        = 0.05 rad/s at 100 Hz pass. Before any good reading of an axis its rate is
        unknown, 1-sigma ``rate_prior_sigma`` (rad/s).
    acquire, acquire_fixes
        with ``acquire``, the attitude is taken from the star tracker only once
        ``acquire_fixes`` consecutive fixes agree with each other through the gyro
        (a chain, see :class:`Mekf`): then the newest fix replaces the attitude
        (attitude covariance := R, cross-covariance := 0). ``acquire_fixes = 1`` takes
        the first fix unchecked; without ``acquire`` the prior is updated normally.
    lost_lock_after
        when the gated fixes have formed one gyro-consistent chain for this long (s),
        the filter declares lost lock: attitude := the newest fix. The bias estimate
        and its covariance are kept when an older fix of the chain (half to all of
        ``lost_lock_after`` back) and the newest agree through the gyro at that bias
        (with its own covariance: the evidence points at the attitude alone), else they
        return to the prior of :meth:`Mekf.initialize`; 0 disables. Shorter
        self-consistent tracker faults are ridden out on the gyro.
    quat_norm_tol
        star quaternions with ``| |q| - 1 | <= tol`` are normalised, others rejected.
    max_dt
        propagation steps longer than this (s) are rejected.
    stale_after
        ``Mekf.star_tracker_stale`` turns true when no update has been accepted for
        this long (s).
    """

    sigma_v: float = _GYRO.sigma_v
    sigma_u: float = _GYRO.sigma_u
    star_sigma: float | tuple[float, float, float] = tuple(float(s) for s in _STAR.sigma)
    p0_att_sigma: float = math.radians(1.0)
    p0_bias_sigma: float = 5.0 * DEG_PER_H
    gate_false_alarm: float = 1e-6
    gyro_range: float = _GYRO.range_rad_s
    gyro_resolution: float = 0.0
    gyro_gate_false_alarm: float = 1e-6
    rate_accel_sigma: float = 1.0
    rate_prior_sigma: float = 0.1
    acquire: bool = True
    acquire_fixes: int = 3
    lost_lock_after: float = 10.0
    quat_norm_tol: float = 0.01
    max_dt: float = 1.0
    stale_after: float = 0.5

    @classmethod
    def from_sensors(cls, star, gyro, **overrides) -> 'MekfConfig':
        """
        Return the filter matched to the star tracker and gyro configurations.

        :class:`~attitude_ftc.sensors.StarTrackerConfig` and
        :class:`~attitude_ftc.sensors.GyroConfig`, or any objects with ``sigma``, ``sigma_v``,
        ``sigma_u`` and ``range_rad_s``.
        """
        kw = {'sigma_v': gyro.sigma_v, 'sigma_u': gyro.sigma_u, 'gyro_range': gyro.range_rad_s,
              'star_sigma': tuple(float(s) for s in star.sigma)}
        kw.update(overrides)
        return cls(**kw)

    def validate(self) -> None:
        """Raise ValueError naming the first setting out of its domain."""
        for name in ('sigma_v', 'sigma_u', 'rate_accel_sigma', 'lost_lock_after',
                     'gyro_resolution'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')
        for name in ('p0_att_sigma', 'p0_bias_sigma', 'rate_prior_sigma', 'max_dt',
                     'stale_after', 'quat_norm_tol'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} must be a finite number > 0, got {v!r}')
        if not self.gyro_range > 0.0:
            raise ValueError(f'gyro_range must be > 0 (inf: no range), got {self.gyro_range!r}')
        for name in ('gate_false_alarm', 'gyro_gate_false_alarm'):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f'{name} must be in (0, 1), got {v!r}')
        if int(self.acquire_fixes) != self.acquire_fixes or self.acquire_fixes < 1:
            raise ValueError(f'acquire_fixes must be an integer >= 1, got {self.acquire_fixes!r}')


@dataclass
class InnovationRecord:
    """
    Outcome of one :meth:`Mekf.update`.

    accepted: the measurement changed the state. reason: ``'ok'``, ``'acquired'``
    (the attitude reset to a confirmed fix), ``'reacquired'`` (lost-lock reset of the
    attitude, the bias kept), ``'reacquired, bias reset'`` (lost-lock reset of attitude
    and bias), ``'acquiring ...'`` (held back until a chain confirms it), or why
    it was rejected (``'non-finite ...'``, ``'non-unit quaternion ...'``, ``'gated ...'``).
    nis: normalised innovation squared ``r^T S^-1 r`` (nan when not computed; for an
    acquiring fix, the chain test's), gate: its threshold. residual: ``r`` (rad).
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
    dt_rejected: int = 0         # non-finite, non-positive or too long dt
    # gyro samples with at least one axis not used, by cause (a sample may count twice)
    gyro_nonfinite: int = 0
    gyro_saturated: int = 0      # |w_i| >= gyro_range
    gyro_implausible: int = 0    # rate innovation test
    gyro_stuck: int = 0          # exact repeats (gyro_health)
    gyro_replaced: int = 0       # samples with an axis replaced by the rate model
    consecutive_replaced: int = 0   # samples in a row (the longest axis run)
    accepted: int = 0
    acquired: int = 0            # resets to a confirmed fix (start-up and lost lock)
    lost_lock: int = 0           # of which lost-lock resets
    lost_lock_bias_reset: int = 0   # ... of which also reset the bias to the prior
    rejected_nonfinite: int = 0
    rejected_norm: int = 0
    rejected_gate: int = 0
    rejected_acquiring: int = 0  # held back while acquiring
    chain_breaks: int = 0        # fixes inconsistent with the previous one (gyro)
    consecutive_gated: int = 0
    max_gap: float = 0.0         # longest gap between accepted updates seen, s

    def as_dict(self):
        return dict(self.__dict__)


# the counters of ``Mekf.stats`` that count rejected input or a fault (the others count
# normal operation: propagated, accepted, acquired; gyro_replaced sums the gyro causes)
FAULT_COUNTERS = ('dt_rejected', 'gyro_nonfinite', 'gyro_saturated', 'gyro_stuck',
                  'gyro_implausible', 'rejected_nonfinite', 'rejected_norm', 'rejected_gate',
                  'rejected_acquiring', 'chain_breaks', 'lost_lock', 'lost_lock_bias_reset')
# causes of an unused gyro axis (the bits of Mekf._check_gyro)
_CAUSES = ((1, 'non-finite'), (2, 'saturated'), (8, 'stuck'), (4, 'implausible'))


class Mekf:
    """
    6-state multiplicative EKF: attitude error + gyro bias.

    Typical loop (what the estimator node does)::

        f = Mekf(MekfConfig())
        f.initialize(q0)                  # or let the first star sample initialise
        every gyro sample:     f.propagate(w_meas, dt)
        every star sample:     rec = f.update(q_meas)
        publish f.attitude (xyzw), f.rate (rad/s)

    Gyro samples (:meth:`propagate`), per axis: a non-finite reading, one at the range
    (``|w_i| >= gyro_range``: saturated), a stuck one (an exact repeat of the reading before,
    :mod:`attitude_ftc.gyro_health`) or one failing the rate innovation test is not
    used. The test compares the reading with the rate model's prediction, the last good
    reading of the axis (see :class:`MekfConfig`):
    ``(w - w_a)^2 <= chi2_1^-1(1 - p_axis) (2 sigma_n^2 + (rate_accel_sigma tau)^2)``,
    ``tau`` the time since that reading, ``sigma_n`` the white noise of one sample,
    ``p_axis = 1 - (1 - gyro_gate_false_alarm)^(1/3)``. A rejected axis is replaced by
    the prediction (the last good reading: under the model the best estimate of the
    rate; no torque is known to the filter), and the attitude variance of the axis is
    raised by the prediction's 1-sigma error integrated over the replaced steps since
    the later of the last good reading and the last accepted star update, taken fully
    correlated (an unknown constant acceleration: ``sigma_a tau^2 / 2`` after ``tau``).
    Every step with a valid ``dt`` advances the clock, used sample or not,
    also before the first good reading (the rate is then unknown: 0, or the rail value
    of a saturated axis, with ``rate_prior_sigma``). A step whose ``dt`` is rejected
    leaves the state where it is but raises the covariance by what one nominal period
    (the last valid ``dt``) would have brought: the rotation ``r = w_hat dt`` it dropped
    (``P_att += r r^T``: an error of at most ``r`` adds at most 1 to the NEES) and the
    process noise ``Q``.

    Star fixes (:meth:`update`): while acquiring (after :meth:`initialize` with
    ``acquire``) and while tracking fixes are gated, consecutive fixes form a chain:
    fix b is consistent with fix a when ``r = log((q_a (x) dq)^-1 (x) q_b)``, ``dq`` the
    filter's gyro-propagated rotation from a to b, passes the chi-square(3) test at
    ``gate_false_alarm`` with covariance ``C^T R C + R + P_rel`` (``C`` the rotation
    of ``dq``; ``P_rel`` the propagation noise from a to b with the prior bias
    covariance: the test trusts the gyro's bias only to its prior, so a filter whose
    bias went wrong cannot veto a reset). An inconsistent fix restarts the chain.
    ``acquire_fixes`` fixes in a chain confirm the acquisition; a chain of gated fixes
    lasting ``lost_lock_after`` declares lost lock. The reset takes the newest fix as the
    attitude; it keeps the bias estimate and its covariance when an older fix of the
    chain (:class:`~attitude_ftc.fix_chain.FixChain`: half to all of ``lost_lock_after``
    back, past a transient that
    started the chain) and the newest agree through the gyro at that bias, tested as
    above with the relative rotation's covariance grown from the filter's own bias
    covariance (an attitude gone wrong while the bias is right: a gyro fault ridden out,
    a dropped step), and returns them to the prior of :meth:`initialize` when that test
    fails (the bias is contradicted too). A first fix that initialises the filter is not yet
    confirmed: its attitude covariance is ``UNCONFIRMED_ATTITUDE_SIGMA^2 I`` (pi rad:
    any attitude) until the chain confirms a fix.
    """

    def __init__(self, config: MekfConfig = MekfConfig()):
        config.validate()
        self.config = config
        sig = np.broadcast_to(np.asarray(config.star_sigma, float), (3,))
        if not (np.all(np.isfinite(sig)) and np.all(sig > 0)):
            raise ValueError('star_sigma must be finite and positive')
        self._R = np.diag(sig ** 2)
        self._gate = chi2_quantile(config.gate_false_alarm, 3)
        p_axis = -math.expm1(math.log1p(-config.gyro_gate_false_alarm) / 3.0)
        self._rate_gate = chi2_quantile(p_axis, 1)
        self._health = StuckDetector(config.gyro_resolution, p_axis)
        self._checked_gyro = None    # self._gyro as the slow path (_check_gyro) left it
        self._causes = 0             # why the slow path's last sample lost axes (bits)
        self._q_dt = math.nan
        self._Q = None
        self._sn2 = math.nan         # white-noise variance of one gyro sample at _q_dt
        self._phi = np.eye(6)
        self._eye6 = np.eye(6)
        self._initialized = False
        self._q = (0.0, 0.0, 0.0, 1.0)
        self._set_bias(np.zeros(3))
        self._b0 = np.zeros(3)
        self._P = np.zeros((6, 6))
        self._P0 = np.zeros((6, 6))
        self._gyro = None            # the rate sample last propagated with (floats)
        self._rate_valid = False     # ... and whether every axis of it was a good reading
        # rate model per axis: the last good reading and its time on the sample clock
        self._ts = 0.0               # sample clock: sum of the accepted dt, never reset
        self._wa, self._ta = [0.0] * 3, [0.0] * 3
        self._good = [False] * 3
        self._fast = False           # the last sample was good on every axis
        self._radius1 = math.nan
        self._held_sigma = [0.0] * 3     # attitude error bound of the replaced run, rad
        self._held_steps = [0, 0, 0]
        self._t = 0.0                # time since initialize, s
        self._t_last = -math.inf     # time of the last accepted update
        self._acquiring = False
        self._chain = None
        self.stats = _Stats()

    # ---------------------------------------------------------------- set-up
    def _set_bias(self, b):
        self._b = np.array(b, float)
        self._bt = tuple(float(x) for x in self._b)      # floats for the hot path

    def default_P0(self) -> np.ndarray:
        c = self.config
        return np.diag([c.p0_att_sigma ** 2] * 3 + [c.p0_bias_sigma ** 2] * 3)

    def initialize(self, q0, bias0=None, P0=None) -> None:
        """
        Start from attitude ``q0``, bias ``bias0`` and covariance ``P0``.

        ``q0`` is xyzw, normalised here; ``bias0`` in rad/s, default 0; ``P0`` 6x6, default
        :meth:`default_P0`. Raises ValueError on non-finite or degenerate input. The bias prior
        (``bias0`` and the bias block of ``P0``) is what a lost-lock reset returns to when it
        resets the bias. ``stats`` keeps counting across calls.
        """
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
        self._b0 = b.copy()
        self._P = P
        self._P0 = P.copy()
        self._t = 0.0
        self._t_last = -math.inf
        self._acquiring = self.config.acquire
        self._chain = None
        self._initialized = True
        # the counts go on (faults seen before a fix initialised the filter stay counted)
        self.stats.consecutive_gated = 0

    # ---------------------------------------------------------------- gyro
    def _predict(self, i, t):
        """
        Predict axis i's rate from its rate model at sample-clock time t.

        Returns (prediction, error variance), or (nan, prior variance) before any good reading.
        """
        c = self.config
        if not self._good[i]:
            return math.nan, c.rate_prior_sigma ** 2
        return self._wa[i], self._sn2 + (c.rate_accel_sigma * (t - self._ta[i])) ** 2

    def _check_gyro(self, w, dt):
        """
        Validate the gyro sample ``w`` ending at sample-clock time ``self._ts``.

        ``w`` is a list, changed in place: rejected axes are replaced by the rate model.
        Returns (all axes used, attitude-variance increments per axis or None).
        """
        st, rng, t = self.stats, self.config.gyro_range, self._ts
        if self._gyro is not self._checked_gyro and self._gyro is not None:
            # the fast path took the samples since the last check: each was new on every
            # axis, and the last of them is the reading before this one
            self._health.resync(self._gyro)
        stuck = self._health.check(w, self._sn2)
        causes = 0                   # bit 1 non-finite, 2 saturated, 4 implausible, 8 stuck
        infl = None
        for i in range(3):
            x = w[i]
            if not math.isfinite(x):
                cause = 1
            elif abs(x) >= rng:
                cause = 2
            elif stuck[i]:
                cause = 8
            elif self._good[i]:
                pred, var = self._predict(i, t)
                cause = 4 if (x - pred) ** 2 > self._rate_gate * (var + self._sn2) else 0
            else:
                cause = 0
            if not cause:
                self._wa[i], self._ta[i] = x, t
                self._good[i] = True
                self._held_sigma[i] = 0.0
                self._held_steps[i] = 0
                continue
            causes |= cause
            pred, var = self._predict(i, t)
            if pred != pred:          # no good reading yet: unknown, or beyond the rail
                pred = math.copysign(rng, x) if cause == 2 else 0.0
            w[i] = pred
            e0 = self._held_sigma[i]
            e1 = e0 + math.sqrt(var) * dt
            self._held_sigma[i] = e1
            self._held_steps[i] += 1
            if infl is None:
                infl = [0.0, 0.0, 0.0]
            infl[i] = e1 * e1 - e0 * e0
        self._causes = causes
        if causes:
            st.gyro_nonfinite += causes & 1
            st.gyro_saturated += (causes >> 1) & 1
            st.gyro_implausible += (causes >> 2) & 1
            st.gyro_stuck += (causes >> 3) & 1
            st.gyro_replaced += 1
        st.consecutive_replaced = max(self._held_steps)
        return not causes, infl

    # ---------------------------------------------------------------- propagate
    def propagate(self, gyro_meas, dt: float) -> bool:
        """
        Advance by ``dt`` (s) with the gyro sample ``gyro_meas`` (rad/s, 3).

        Returns True if every axis of the sample was used (see the class docstring for
        the checks and the replacement of rejected axes, counted in ``stats`` by cause).
        A non-finite, non-positive or over-long ``dt`` is rejected (it says nothing sure
        about the time that passed): the state stays, the covariance grows by what one
        nominal period would have brought (:meth:`_drop_interval`). Before
        :meth:`initialize` only the rate model is fed (for :attr:`rate`).
        """
        dt = float(dt)
        if not (0.0 < dt <= self.config.max_dt):        # false for nan too
            self.stats.dt_rejected += 1
            self._drop_interval()
            return False
        gx, gy, gz = gyro_meas
        w = [float(gx), float(gy), float(gz)]
        if dt != self._q_dt:
            c = self.config
            self._Q = discrete_q(c.sigma_v, c.sigma_u, dt)
            self._sn2 = c.sigma_v ** 2 / dt + c.sigma_u ** 2 * dt / 12.0
            # the test's radius one step after a good reading (the common case)
            self._radius1 = math.sqrt(self._rate_gate * (
                2.0 * self._sn2 + (c.rate_accel_sigma * dt) ** 2))
            self._q_dt = dt
        t = self._ts = self._ts + dt
        gx, gy, gz = w
        wa, r1, rng = self._wa, self._radius1, self.config.gyro_range
        if (self._fast and abs(gx - wa[0]) <= r1 and abs(gy - wa[1]) <= r1
                and abs(gz - wa[2]) <= r1 and abs(gx) < rng and abs(gy) < rng
                and abs(gz) < rng and gx != wa[0] and gy != wa[1] and gz != wa[2]):
            # every axis good and new (false for nan); _check_gyro up to rounding
            wa[0], wa[1], wa[2] = gx, gy, gz
            ta = self._ta
            ta[0] = ta[1] = ta[2] = t
            used, infl = True, None
            self._gyro = (gx, gy, gz)
        else:
            used, infl = self._check_gyro(w, dt)
            gx, gy, gz = w
            self._gyro = self._checked_gyro = (gx, gy, gz)
        self._fast = used
        self._rate_valid = used
        if not self._initialized:
            return used
        bx, by, bz = self._bt
        wx, wy, wz = gx - bx, gy - by, gz - bz
        # attitude: exact for a constant rate over dt
        self._q = quat.normalise_t(quat.mul_t(self._q,
                                              quat.exp_t((wx * dt, wy * dt, wz * dt))))
        # covariance
        phi = self._phi
        phi[:3, :] = _phi_blocks(wx, wy, wz, dt)
        self._P = phi @ self._P @ phi.T + self._Q
        ch = self._chain
        if ch is not None:
            ch.grow(phi, self._Q)
        if infl is not None:        # replaced axes: the rate model's error, integrated
            for i in range(3):
                self._P[i, i] += infl[i]
            if ch is not None:
                ch.add(np.diag(infl))
        self._t += dt
        self.stats.propagated += 1
        return used

    def _drop_interval(self):
        """
        Grow the covariance for a gyro interval whose ``dt`` was rejected.

        The state stays (the time that passed is unknown); the interval is taken as one
        nominal period ``dt_n`` (the last valid ``dt``) at the current rate estimate
        ``w_hat``: ``P_att += r r^T`` for the dropped rotation ``r = w_hat dt_n`` (an error
        of at most ``r``, the rotation itself if that time did pass, none if it did not)
        and ``P += Q(dt_n)``. Nothing before :meth:`initialize` or the first valid ``dt``.
        """
        if not self._initialized or self._gyro is None or self._Q is None:
            return
        r = (np.array(self._gyro) - self._b) * self._q_dt
        dP = np.outer(r, r)
        self._P = self._P + self._Q
        self._P[:3, :3] += dP
        if self._chain is not None:
            self._chain.add(dP, self._Q)

    # ---------------------------------------------------------------- update
    def update(self, q_meas) -> InnovationRecord:
        """
        Fuse a star-tracker attitude quaternion (xyzw, body w.r.t. inertial).

        ``q`` and ``-q`` are the same attitude (the short rotation is used). Non-finite
        or far-from-unit quaternions are rejected without touching the state. Before
        :meth:`initialize`, the first valid measurement initialises the filter (default
        covariance) and, with ``acquire``, starts the acquisition chain.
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
            # the fix is not confirmed: it may be any attitude (the default P0's bias block)
            P0 = self.default_P0()
            P0[:3, :3] = np.eye(3) * UNCONFIRMED_ATTITUDE_SIGMA ** 2
            self.initialize(qm, P0=P0)
        if self._acquiring:
            return self._acquire(qm, normalised, gap)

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
            chain_nis = self._chain_step(qm)
            ch = self._chain
            if (c.lost_lock_after and ch.n >= c.acquire_fixes
                    and self._t - ch.t0 >= c.lost_lock_after - 1e-9):
                st.lost_lock += 1
                # the bias stays if the recent fixes agree through the gyro at its estimate
                keep = agreement_nis(ch.old, self._q, qm, self._R) <= self._gate
                if not keep:
                    st.lost_lock_bias_reset += 1
                return self._reset_to(qm, 'reacquired' if keep else 'reacquired, bias reset',
                                      normalised, gap, chain_nis, reset_bias=not keep)
            return InnovationRecord(False, f'gated: NIS {nis:.4g} > {self._gate:.4g}',
                                    nis, self._gate, res, normalised, gap)
        self._chain = None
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

    def _chain_step(self, qm) -> float:
        """
        Extend the chain with the fix ``qm``, or restart the chain there.

        The chain is extended if ``qm`` agrees with the chain's last fix through the gyro, else
        restarted at ``qm``; returns the test's NIS (nan when the chain starts).
        """
        ch = self._chain
        nis = math.nan
        if ch is not None:
            nis = agreement_nis(ch, self._q, qm, self._R)
            if nis <= self._gate:
                ch.extend(qm, self._q, self._t, self._P0[3:, 3:], self._P[3:, 3:])
                return nis
            self.stats.chain_breaks += 1
        self._chain = FixChain(qm, self._q, self._t, self._P0[3:, 3:], self._P[3:, 3:],
                               0.5 * self.config.lost_lock_after)
        return nis

    def _acquire(self, qm, normalised, gap) -> InnovationRecord:
        nis = self._chain_step(qm)
        n, need = self._chain.n, self.config.acquire_fixes
        if n >= need:
            return self._reset_to(qm, 'acquired', normalised, gap, nis)
        self.stats.rejected_acquiring += 1
        what = ('fix inconsistent with the previous one, chain restarted'
                if nis == nis and n == 1 else f'{n} of {need} consistent fixes')
        return InnovationRecord(False, f'acquiring: {what}', nis, self._gate,
                                normalised=normalised, gap=gap)

    def _reset_to(self, qm, reason, normalised, gap, nis=math.nan,
                  reset_bias=False) -> InnovationRecord:
        """
        Reset the attitude to the measurement.

        Attitude := measurement, attitude covariance := R, no attitude/bias
        correlation; with ``reset_bias`` also bias := prior, bias covariance := prior.
        """
        r = quat.log_t(quat.mul_t(quat.conj_t(self._q), qm))
        self._q = qm
        P = self._P.copy()
        P[:3, :3] = self._R
        P[:3, 3:] = 0.0
        P[3:, :3] = 0.0
        if reset_bias:
            self._set_bias(self._b0)
            P[3:, 3:] = self._P0[3:, 3:]
        self._P = P
        self._acquiring = False
        self._chain = None
        self.stats.acquired += 1
        self._accept(gap)
        return InnovationRecord(True, reason, nis, self._gate, r, normalised, gap)

    def _accept(self, gap):
        st = self.stats
        # the attitude was measured: what the rate model leaves unknown from here on is
        # the drift of the replaced axes since now
        self._held_sigma = [0.0, 0.0, 0.0]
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
    def acquiring(self) -> bool:
        """Return True until a star fix has been confirmed (the attitude is the prior's)."""
        return self._acquiring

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
        """
        Return the body rate estimate, rad/s (nan before the first sample).

        Body rate estimate = the gyro sample last propagated with (a rejected axis: the rate
        model's value) - bias estimate.
        """
        if self._gyro is None:
            return np.full(3, math.nan)
        return np.array(self._gyro) - self._b

    @property
    def rate_valid(self) -> bool:
        """Return True when every axis of the last gyro sample was a good reading."""
        return self._rate_valid

    @property
    def gyro_not_used(self) -> str:
        """Say why axes of the last gyro sample were not used ('' when all were)."""
        if self._rate_valid or self._gyro is None:
            return ''
        return ', '.join(name for bit, name in _CAUSES if self._causes & bit)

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
        return dict(initialized=self._initialized, acquiring=self._acquiring,
                    rate_valid=self._rate_valid, gyro_sampled=self._gyro is not None,
                    gyro_not_used=self.gyro_not_used, time=self._t,
                    time_since_update=self.time_since_update,
                    star_tracker_stale=self.star_tracker_stale,
                    attitude_sigma=self.attitude_sigma.tolist(),
                    bias_sigma=self.bias_sigma.tolist(), **self.stats.as_dict())

    @property
    def star_tracker_stale(self) -> bool:
        """Return True while no update has been accepted for ``config.stale_after`` seconds."""
        return self.time_since_update > self.config.stale_after
