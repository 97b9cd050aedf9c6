"""
Sensor models, sampled step by step or over a block of samples.

Objects sampled step by step (the closed loop, the estimator node) or over a block of
samples (the offline streams of :mod:`attitude_ftc.sensor_stream`): the same object and
the same arithmetic either way. All noise is seeded through
:class:`numpy.random.Generator`, and every sample draws a fixed number of variates in a
fixed order, so a seed fixes the sequence.

:class:`NoiseModel` (the paper's section "Noise Corrupted Measurements")
    The output of the paper's 100 Hz estimator: the attitude with a small random error
    rotation, theta ~ N(0, sigma_phi^2 I) (2 arcsec = 9.7e-6 rad per axis), turned into
    the MRP e tan(|theta|/4) and composed on the body side, C(sigma_meas) = C(d_sigma)
    C(sigma_true); the angular velocity with white noise (0.002 rad/s per axis). Six
    standard normals per sample (3 attitude, then 3 rate). One run, or a batch of runs
    (one seed, i.e. one generator, per run; components as arrays over the runs).

:class:`Gyro` (Farrenkopf model, :class:`GyroConfig`)
    ``w_meas = w_true + beta + eta_v``, ``beta_dot = eta_u``, with angle random walk
    density ``sigma_v`` (rad/sqrt(s)) and rate (bias) random walk density ``sigma_u``
    (rad/s^(3/2)). Sample ``k`` is the average rate over ``[t_k, t_k+dt]`` (a
    rate-integrating gyro reporting delta-angle / dt); its exact discrete form is
    (Crassidis & Junkins, *Optimal Estimation of Dynamic Systems*, 2nd ed., eq. 7.52)::

        w_meas_k  = phi_k / dt + (beta_k + beta_k+1) / 2 + sqrt(sigma_v^2/dt + sigma_u^2 dt/12) N_v
        beta_k+1  = beta_k + sigma_u sqrt(dt) N_u

    where ``phi_k`` is the true rotation vector from ``q_k`` to ``q_k+1`` (body frame).
    The angle-random-walk term is the density divided by ``sqrt(dt)``; the bias step is
    the density times ``sqrt(dt)``; the ``sigma_u^2 dt/12`` term is the (tiny) effect of
    the bias moving inside the sample interval. Draws: per sample 3 normals N_u, then 3
    normals N_v, from its generator, whether sampled one at a time (the closed loop) or
    over a block of samples (:func:`attitude_ftc.sensor_stream.simulate_sensors`): one
    seed gives the same samples either way. The output is clipped to the measurement
    range ``+-range_deg_s`` per axis (saturation). Faults (:class:`GyroFault`, time
    windows of sample end times): ``stuck`` (the output replaced by a value), ``frozen``
    (the output held at the last one before the window), ``offset`` (a value added: a
    glitch), ``clip`` (a narrower range), ``nan`` (no valid output).

:class:`StarTracker` (:class:`StarTrackerConfig`)
    ``q_meas = q_true (x) exp(v)``, ``v ~ N(0, diag(sigma^2))`` a small random body-frame
    rotation (rad), on the gyro clock (latency is not modelled). Dropouts: time windows
    ``[t0, t1)`` with no output and/or an independent per-sample loss probability. Wrong
    output (:class:`AttitudeError`): in a time window the output is off by a fixed
    rotation, on the body side (``q_true (x) exp(r) (x) exp(v)``) or the inertial side
    (``exp(r) (x) q_true (x) exp(v)``), e.g. a misidentified star pattern. Three normals
    per sample (drawn also for a lost one) and, with a loss probability, one uniform from
    a separate generator: the same sequence one sample at a time or as a block.

Quaternions: :mod:`attitude_ftc.quaternion` conventions (x, y, z, w; body w.r.t. inertial).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from . import quaternion as quat
from .constants import (ARCSEC, DEG_PER_H, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H,
                        PAPER_ATTITUDE_STD, PAPER_RATE_STD)
from .mrp import compose_t, from_rotation_vector_t


def _generator(rng):
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


# --------------------------------------------------------------------------- paper noise

class NoiseModel:
    """
    Seeded star-tracker attitude error and gyro rate noise at the estimator output.

    Per-axis 1-sigma, for one run (``seed`` an int) or a batch (``seed`` a sequence of ints,
    one per run).
    """

    CHUNK = 512      # samples drawn (and turned into error MRPs) at a time

    def __init__(self, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD, seed=0):
        for name, v in (('attitude_std', attitude_std), ('rate_std', rate_std)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError('%s must be a finite number >= 0, got %r' % (name, v))
        self.attitude_std = float(attitude_std)
        self.rate_std = float(rate_std)
        if np.ndim(seed) == 0:
            self.runs, self.seed = None, int(seed)
            self._rngs = [np.random.default_rng(self.seed)]
        else:
            self.seed = tuple(int(s) for s in seed)
            self.runs = len(self.seed)
            self._rngs = [np.random.default_rng(s) for s in self.seed]
        self._k = self.CHUNK
        self._dsigma = self._domega = None

    @property
    def perfect(self):
        return self.attitude_std == 0.0 and self.rate_std == 0.0

    def normals(self, n, by_run=False, out=None):
        """
        Draw the standard normals of the next n samples.

        (n, 6) for one run, (n, 6, runs) for a batch (per sample 3 for the attitude error, then
        3 for the rate); ``by_run``: (runs, n, 6) for a batch, into ``out`` if given (an
        array of that shape, reused from chunk to chunk).
        """
        if by_run and self.runs is not None:
            z = np.empty((self.runs, n, 6)) if out is None else out
            for r, row in zip(self._rngs, z):
                r.standard_normal(out=row)     # the numbers of standard_normal((n, 6))
            return z
        z = [r.standard_normal((n, 6)) for r in self._rngs]
        return z[0] if self.runs is None else np.stack(z, axis=-1)

    def _refill(self):
        z = self.normals(self.CHUNK)
        a, r = self.attitude_std, self.rate_std
        ds = from_rotation_vector_t((a * z[:, 0], a * z[:, 1], a * z[:, 2]))
        dw = (r * z[:, 3], r * z[:, 4], r * z[:, 5])
        if self.runs is None:        # floats per sample: the cheap path of one run
            ds, dw = (c.tolist() for c in ds), (c.tolist() for c in dw)
        # sample k: (component 0, 1, 2) of row k, floats or arrays over the runs
        self._dsigma = list(zip(*ds))
        self._domega = list(zip(*dw))

    def measure_t(self, sigma, omega):
        """Return the next sample's (sigma_meas, omega_meas) of the true (sigma, omega)."""
        if self.perfect:
            return sigma, omega
        a, r = self.attitude_std, self.rate_std
        k = self._k
        if k == self.CHUNK:
            self._refill()
            k = 0
        self._k = k + 1
        if a > 0.0:
            sigma = compose_t(self._dsigma[k], sigma)
        if r > 0.0:
            dw = self._domega[k]
            omega = (omega[0] + dw[0], omega[1] + dw[1], omega[2] + dw[2])
        return sigma, omega

    def measure(self, sigma, omega):
        """(sigma_meas, omega_meas) as numpy arrays (one run)."""
        s, w = self.measure_t(tuple(map(float, sigma)), tuple(map(float, omega)))
        return np.array(s), np.array(w)


# --------------------------------------------------------------------------- star tracker

def _in_window(t, t0, t1):
    """Test t in [t0, t1) with 1e-9 s of slack for grid times (floats or arrays)."""
    return (t >= t0 - 1e-9) & (t < t1 - 1e-9)


@dataclass(frozen=True)
class AttitudeError:
    """
    Star-tracker output wrong by the rotation vector ``rotvec`` (rad).

    For samples at times in ``[t0, t1)`` (s); ``frame`` ``'body'`` (``q (x) exp(r)``) or
    ``'inertial'`` (``exp(r) (x) q``).
    """

    t0: float
    t1: float
    rotvec: tuple[float, float, float]
    frame: str = 'body'

    def __post_init__(self):
        if self.frame not in ('body', 'inertial'):
            raise ValueError("AttitudeError.frame must be 'body' or 'inertial', got %r"
                             % (self.frame,))


@dataclass(frozen=True)
class StarTrackerConfig:
    """
    Star tracker attitude-quaternion output.

    Defaults: 10 Hz and 2 arcsec (9.7e-6 rad) 1-sigma per axis, the value the paper uses
    for its noisy-measurement runs; commercial trackers quote 1-2 arcsec cross-boresight
    (their roll axis is usually several times worse; set ``sigma_arcsec`` per axis to
    model that). 10 Hz is a typical commercial update rate. No dropouts by default.
    """

    rate_hz: float = 10.0
    sigma_arcsec: float | tuple[float, float, float] = 2.0   # 1-sigma per body axis
    dropout_windows: tuple[tuple[float, float], ...] = ()  # [t0, t1) seconds, no output
    dropout_probability: float = 0.0                       # independent loss per sample
    errors: tuple['AttitudeError', ...] = ()                 # windows of wrong output

    @property
    def sigma(self) -> np.ndarray:
        """Per-axis 1-sigma, rad (3,)."""
        return np.broadcast_to(np.asarray(self.sigma_arcsec, float) * ARCSEC, (3,)).copy()

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


class StarTracker:
    """A star tracker sampled at times t of attitudes q (see the module docstring)."""

    def __init__(self, config: StarTrackerConfig = StarTrackerConfig(), rng=None,
                 rng_loss=None):
        self.config = config
        self.rng = _generator(rng)
        self.rng_loss = _generator(rng_loss)
        self.sigma = tuple(float(s) for s in config.sigma)

    def sample(self, t, q):
        """
        Return the measured quaternion at time t (s) of the true attitude q (4 floats).

        Returns None when the sample is lost.
        """
        p = self.config.dropout_probability
        u = self.rng_loss.random() if p > 0.0 else None
        qm, lost = self._measure_t(t, q, self.rng.standard_normal(3).tolist(), u)
        return None if lost else qm

    def samples(self, t, q):
        """
        Take the samples offline at the times ``t`` (array) of the attitudes q.

        q's components are arrays. Returns (measured quaternions (K, 4), lost (K,) bool).
        """
        t = np.asarray(t, float)
        p = self.config.dropout_probability
        u = self.rng_loss.random(t.size) if p > 0.0 else None
        z = self.rng.standard_normal((t.size, 3))
        qm, lost = self._measure_t(t, q, (z[:, 0], z[:, 1], z[:, 2]), u)
        return np.stack(qm, axis=-1), np.broadcast_to(lost, t.shape).copy()

    def _measure_t(self, t, q, z, u):
        c = self.config
        lost = False
        for t0, t1 in c.dropout_windows:
            lost = lost | _in_window(t, t0, t1)
        if u is not None:
            lost = lost | (u < c.dropout_probability)
        for e in c.errors:
            q = _where(_in_window(t, e.t0, e.t1),
                       quat.mul_t(q, quat.exp_t(e.rotvec)) if e.frame == 'body'
                       else quat.mul_t(quat.exp_t(e.rotvec), q), q)
        s = self.sigma
        qm = quat.mul_t(q, quat.exp_t((s[0] * z[0], s[1] * z[1], s[2] * z[2])))
        return qm, lost


def _where(mask, a, b):
    """Componentwise ``a if mask else b`` for tuples of floats or of arrays."""
    if isinstance(mask, np.ndarray):
        return tuple(np.where(mask, x, y) for x, y in zip(a, b))
    return a if mask else b


# --------------------------------------------------------------------------- gyro

@dataclass(frozen=True)
class GyroConfig:
    """
    Three-axis rate gyro, Farrenkopf model.

    Defaults are a navigation-grade fibre-optic gyro: angle random walk 0.003 deg/sqrt(h)
    (the navigation-grade band is about 0.001-0.005 deg/sqrt(h)), rate random walk
    0.004 deg/h/sqrt(h) (about Crassidis & Junkins' classic sigma_u = sqrt(10)e-10
    rad/s^1.5), sampled at 100 Hz (the paper's estimator rate). The constant initial
    bias of a few deg/h stands for an uncalibrated turn-on bias after launch; it is what
    the filter has to find. ``initial_bias_deg_h`` may be overridden per :class:`Gyro`.
    The measurement range ``+-range_deg_s`` per axis (output clipped beyond it) is a
    round 100 deg/s, above the 27 deg/s the paper's Fig. 4 closed loop reaches: set the
    datasheet's value to model a saturating gyro. ``faults``: :class:`GyroFault` windows.
    """

    rate_hz: float = 100.0
    arw_deg_rt_h: float = 0.003                      # angle random walk, deg/sqrt(h)
    rrw_deg_h_rt_h: float = 0.004                    # rate (bias) random walk, deg/h/sqrt(h)
    initial_bias_deg_h: tuple[float, float, float] = (3.0, -2.0, 1.5)
    range_deg_s: float = 100.0                       # measurement range, +- deg/s per axis
    faults: tuple['GyroFault', ...] = ()

    @property
    def range_rad_s(self) -> float:
        """Measurement range per axis, rad/s (outputs are clipped to +-range)."""
        return math.radians(self.range_deg_s)

    @property
    def sigma_v(self) -> float:
        """Angle random walk density, rad/sqrt(s)."""
        return self.arw_deg_rt_h * DEG_PER_SQRT_H

    @property
    def sigma_u(self) -> float:
        """Rate random walk density, rad/s^(3/2)."""
        return self.rrw_deg_h_rt_h * DEG_PER_H_PER_SQRT_H

    @property
    def initial_bias(self) -> np.ndarray:
        """Return the initial bias, rad/s (3,)."""
        return np.asarray(self.initial_bias_deg_h, float) * DEG_PER_H

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def rate_noise_sigma(self, dt: float | None = None) -> float:
        """1-sigma of the white noise on one rate sample, rad/s."""
        dt = self.dt if dt is None else dt
        return math.sqrt(self.sigma_v ** 2 / dt + self.sigma_u ** 2 * dt / 12.0)

    def bias_step_sigma(self, dt: float | None = None) -> float:
        """1-sigma of the bias increment over one sample, rad/s."""
        dt = self.dt if dt is None else dt
        return self.sigma_u * math.sqrt(dt)


@dataclass(frozen=True)
class GyroFault:
    """
    A gyro fault for the samples whose interval ends at a time in ``[t0, t1)``.

    Times in s after the first attitude the gyro saw. ``kind``: ``'stuck'`` (output :=
    ``value``, 3 rad/s), ``'frozen'`` (output := the last output before the window, all
    three axes; the first output when the window starts at the first sample; ``value``
    unused), ``'offset'`` (output += ``value``, 3 rad/s: a glitch), ``'clip'`` (range :=
    ``value``, one rad/s figure), ``'nan'`` (output NaN; ``value`` unused).
    """

    t0: float
    t1: float
    kind: str
    value: float | tuple[float, float, float] = 0.0

    def __post_init__(self):
        if self.kind not in ('stuck', 'frozen', 'offset', 'clip', 'nan'):
            raise ValueError('GyroFault.kind must be stuck, frozen, offset, clip or nan, '
                             'got %r' % (self.kind,))


class Gyro:
    """
    A gyro sampled every ``config.dt`` along the true attitude.

    See the module docstring. ``bias`` is the true bias at the last sample time (rad/s).
    """

    def __init__(self, config: GyroConfig = GyroConfig(), rng=None, initial_bias=None):
        self.config = config
        self.dt = config.dt
        self.rng = _generator(rng)
        b = config.initial_bias if initial_bias is None else np.asarray(initial_bias, float)
        self.bias = tuple(float(x) for x in np.reshape(b, 3))
        self._step = config.bias_step_sigma(self.dt)
        self._white = config.rate_noise_sigma(self.dt)
        self._range = config.range_rad_s
        self._q = None               # the attitude at the last sample time
        self._k = 0                  # samples given so far
        self._last = None            # the last output (rad/s, 3), for a frozen output

    def sample(self, q):
        """
        Return the rate over the interval that ends at the true attitude q (4 floats).

        The rate is 3 floats, rad/s; None at the first call (no interval yet).
        """
        q0, self._q = self._q, q
        if q0 is None:
            return None
        z = self.rng.standard_normal(6).tolist()
        w = self._measure_t(q0, q, z[:3], z[3:])[0]
        self._k += 1
        if self.config.faults:
            return tuple(float(x) for x in self._output(np.array([w]), self._k)[0])
        r = self._range               # the clip of _output, on floats (the same bits)
        return tuple(r if x > r else -r if x < -r else x for x in w)

    def samples(self, q):
        """
        Take the samples offline along K + 1 true attitudes q, as one block.

        q's components are arrays. Returns (rates (K, 3), true bias at the K + 1 sample times
        (K + 1, 3)).
        """
        k = len(q[0]) - 1
        z = self.rng.standard_normal((k, 6))          # per sample: N_u (3), then N_v (3)
        w, bias = self._measure_t(tuple(c[:-1] for c in q), tuple(c[1:] for c in q),
                                  z[:, :3].T, z[:, 3:].T)
        self._q = tuple(float(c[-1]) for c in q)
        w = self._output(np.stack(w, axis=-1), self._k + 1)
        self._k += k
        return w, np.stack(bias, axis=-1)

    def _output(self, w, k0):
        """
        Return the rates (K, 3) of the samples k0, k0+1, and so on.

        The rates are clipped to the range, with the faults of their end times k dt applied.
        """
        rng = np.full(w.shape, self._range)
        t = (k0 + np.arange(len(w)))[:, None] * self.dt
        w = w.copy()
        frozen = np.zeros(len(w), bool)
        for f in self.config.faults:
            m = np.broadcast_to(_in_window(t, f.t0, f.t1), w.shape)
            if f.kind == 'clip':
                rng = np.where(m, min(float(f.value), self._range), rng)
            elif f.kind == 'stuck':
                w = np.where(m, np.broadcast_to(f.value, w.shape), w)
            elif f.kind == 'offset':
                w = np.where(m, w + np.broadcast_to(f.value, w.shape), w)
            elif f.kind == 'frozen':
                frozen |= m[:, 0]
            else:
                w = np.where(m, math.nan, w)
        w = np.clip(w, -rng, rng)
        for k in np.flatnonzero(frozen):       # in order: a run holds its first value
            if k:
                w[k] = w[k - 1]
            elif self._last is not None:
                w[k] = self._last
        if len(w):
            self._last = w[-1].copy()
        return w

    def _measure_t(self, q0, q1, zb, zw):
        """
        Compute the rates over q0 -> q1 for the bias-walk and white-noise normals zb, zw.

        Normals per axis: one sample (floats) or consecutive samples (arrays); also returns the
        bias path (one sample: its end).
        """
        phi = quat.log_t(quat.mul_t(quat.conj_t(q0), q1))
        b0, s = self.bias, self._step
        if isinstance(phi[0], np.ndarray):
            path = [np.cumsum(np.concatenate(([b0[i]], s * zb[i]))) for i in range(3)]
            start = [p[:-1] for p in path]
            end = [p[1:] for p in path]
            self.bias = tuple(float(p[-1]) for p in path)
        else:
            start = b0
            end = path = (b0[0] + s * zb[0], b0[1] + s * zb[1], b0[2] + s * zb[2])
            self.bias = end
        dt, n = self.dt, self._white
        return tuple(phi[i] / dt + 0.5 * (start[i] + end[i]) + n * zw[i]
                     for i in range(3)), path


def star_every(star: StarTrackerConfig, gyro: GyroConfig) -> int:
    """Gyro periods per star-tracker period (ValueError unless a whole number)."""
    ratio = star.period / gyro.dt
    every = int(round(ratio))
    if every < 1 or not math.isclose(ratio, every, rel_tol=1e-9):
        raise ValueError('the star-tracker period must be a whole number of gyro periods')
    return every


def sensor_generators(seed):
    """Independent generators (gyro, star tracker noise, star tracker losses) of a seed."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))


__all__ = ['AttitudeError', 'Gyro', 'GyroConfig', 'GyroFault', 'NoiseModel', 'StarTracker',
           'StarTrackerConfig', 'sensor_generators', 'star_every']
