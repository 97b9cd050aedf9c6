"""Star-tracker and gyro sensor models, and a truth-driven sensor-stream simulator.

ROS-free (numpy/scipy only). Conventions, shared with :mod:`attitude_ftc.mekf`:

* quaternions are ROS order ``(x, y, z, w)``, scalar last, Hamilton product;
* ``q`` is the attitude of the body with respect to the inertial frame: it rotates
  body-frame vectors into the inertial frame (``scipy.spatial.transform.Rotation.
  from_quat(q).apply(v_body) == v_inertial``);
* angular rates are body-frame, rad/s; kinematics ``q_dot = 0.5 q (x) [w, 0]``.

Sensor models (all noise seeded through :class:`numpy.random.Generator`):

Star tracker
    ``q_meas = q_true (x) exp(v)``, ``v ~ N(0, diag(sigma^2))`` a small random body-frame
    rotation (rad), at ``rate_hz`` on the gyro clock. Optional dropouts: time windows
    ``[t0, t1)`` with no output and/or an independent per-sample loss probability.

Gyro (Farrenkopf model)
    ``w_meas = w_true + beta + eta_v``, ``beta_dot = eta_u``, with angle random walk
    density ``sigma_v`` (rad/sqrt(s)) and rate (bias) random walk density ``sigma_u``
    (rad/s^(3/2)). The sample ``k`` is the average rate over ``[t_k, t_k+dt]`` (a
    rate-integrating gyro reporting delta-angle / dt); its exact discrete form is
    (Crassidis & Junkins, *Optimal Estimation of Dynamic Systems*, 2nd ed., eq. 7.52)::

        w_meas_k  = phi_k / dt + (beta_k + beta_k+1) / 2 + sqrt(sigma_v^2/dt + sigma_u^2 dt/12) N_v
        beta_k+1  = beta_k + sigma_u sqrt(dt) N_u

    where ``phi_k`` is the true rotation vector from ``q_k`` to ``q_k+1`` (body frame).
    The angle-random-walk term is the density divided by ``sqrt(dt)``; the bias step is
    the density times ``sqrt(dt)``; the ``sigma_u^2 dt/12`` term is the (tiny) effect of
    the bias moving inside the sample interval.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

# Unit conversions (datasheet units -> SI).
ARCSEC = math.pi / (180.0 * 3600.0)            # rad per arcsecond
DEG_PER_H = math.pi / 180.0 / 3600.0           # rad/s per deg/h
DEG_PER_SQRT_H = math.pi / 180.0 / 60.0        # rad/sqrt(s) per deg/sqrt(h)
DEG_PER_H_PER_SQRT_H = math.pi / 180.0 / 3600.0 / 60.0   # rad/s^1.5 per deg/h/sqrt(h)

#: Inertia of the paper's spacecraft, kg m^2 (eq. 53).
PAPER_INERTIA = np.array([[95.0, -0.69, 0.18],
                          [-0.69, 190.0, 0.12],
                          [0.18, 0.12, 142.5]])


@dataclass(frozen=True)
class StarTrackerConfig:
    """Star tracker attitude-quaternion output.

    Defaults: 10 Hz and 2 arcsec (9.7e-6 rad) 1-sigma per axis, the value the paper uses
    for its noisy-measurement runs; commercial trackers quote 1-2 arcsec cross-boresight
    (their roll axis is usually several times worse; set ``sigma_arcsec`` per axis to
    model that). 10 Hz is a typical commercial update rate. No dropouts by default.
    """
    rate_hz: float = 10.0
    sigma_arcsec: float | tuple[float, float, float] = 2.0   # 1-sigma per body axis
    dropout_windows: tuple[tuple[float, float], ...] = ()  # [t0, t1) seconds, no output
    dropout_probability: float = 0.0                       # independent loss per sample

    @property
    def sigma(self) -> np.ndarray:
        """Per-axis 1-sigma, rad (3,)."""
        return np.broadcast_to(np.asarray(self.sigma_arcsec, float) * ARCSEC, (3,)).copy()

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class GyroConfig:
    """Three-axis rate gyro, Farrenkopf model.

    Defaults are a navigation-grade fibre-optic gyro: angle random walk 0.003 deg/sqrt(h)
    (the navigation-grade band is about 0.001-0.005 deg/sqrt(h)), rate random walk
    0.004 deg/h/sqrt(h) (about Crassidis & Junkins' classic sigma_u = sqrt(10)e-10
    rad/s^1.5), sampled at 100 Hz (the paper's estimator rate). The constant initial
    bias of a few deg/h stands for an uncalibrated turn-on bias after launch; it is what
    the filter has to find. ``initial_bias_deg_h`` may be overridden per run by
    :func:`simulate_sensors`.
    """
    rate_hz: float = 100.0
    arw_deg_rt_h: float = 0.003                      # angle random walk, deg/sqrt(h)
    rrw_deg_h_rt_h: float = 0.004                    # rate (bias) random walk, deg/h/sqrt(h)
    initial_bias_deg_h: tuple[float, float, float] = (3.0, -2.0, 1.5)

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
        """Initial bias, rad/s (3,)."""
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


# --------------------------------------------------------------------------- truth

@dataclass
class Truth:
    """Truth trajectory on a uniform grid ``t_k = k dt``, k = 0..M."""
    dt: float
    q: np.ndarray      # (M+1, 4) xyzw, body w.r.t. inertial
    w: np.ndarray      # (M+1, 3) body rate, rad/s

    @property
    def t(self) -> np.ndarray:
        return np.arange(len(self.q)) * self.dt

    @classmethod
    def from_functions(cls, quat_of_t, rate_of_t, duration: float, dt: float) -> 'Truth':
        """Sample callables ``quat_of_t(t) -> (4,)`` and ``rate_of_t(t) -> (3,)``."""
        n = int(round(duration / dt))
        t = np.arange(n + 1) * dt
        q = np.array([quat_of_t(ti) for ti in t], float)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return cls(dt, q, np.array([rate_of_t(ti) for ti in t], float))

    @classmethod
    def torque_free(cls, q0, w0, duration: float, dt: float, inertia=PAPER_INERTIA,
                    substeps: int = 2) -> 'Truth':
        """Torque-free rigid body ``J w_dot = -w x J w``, RK4 with ``substeps`` per dt."""
        q, w = integrate_torque_free(q0, w0, int(round(duration / dt)), dt, inertia, substeps)
        return cls(dt, q, w)

    @classmethod
    def torque_free_batch(cls, q0, w0, duration: float, dt: float, inertia=PAPER_INERTIA,
                          substeps: int = 2) -> list['Truth']:
        """One truth per row of ``q0`` (N, 4), ``w0`` (N, 3), integrated together."""
        q, w = integrate_torque_free(q0, w0, int(round(duration / dt)), dt, inertia, substeps)
        return [cls(dt, q[:, i].copy(), w[:, i].copy()) for i in range(q.shape[1])]


def _quat_rate(q, w):
    """q_dot = 0.5 q (x) [w, 0] for arrays (..., 4), (..., 3)."""
    x, y, z, s = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    p, r, u = w[..., 0], w[..., 1], w[..., 2]
    return 0.5 * np.stack([s * p + y * u - z * r,
                           s * r + z * p - x * u,
                           s * u + x * r - y * p,
                           -x * p - y * r - z * u], axis=-1)


def integrate_torque_free(q0, w0, n_steps: int, dt: float, inertia=PAPER_INERTIA,
                          substeps: int = 2):
    """RK4 integration of torque-free attitude motion.

    ``q0`` (..., 4) and ``w0`` (..., 3) may carry a batch shape (one row per run);
    returns q (n+1, ..., 4) and w (n+1, ..., 3).
    """
    J = np.asarray(inertia, float)
    JT, JinvT = J.T, np.linalg.inv(J).T

    def f(q, w):            # row vectors: (J w)^T = w^T J^T
        return _quat_rate(q, w), -np.cross(w, w @ JT) @ JinvT

    q = np.asarray(q0, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = np.array(w0, float)
    qs = np.empty((n_steps + 1,) + q.shape)
    ws = np.empty((n_steps + 1,) + w.shape)
    qs[0], ws[0] = q, w
    h = dt / substeps
    for k in range(n_steps):
        for _ in range(substeps):
            k1q, k1w = f(q, w)
            k2q, k2w = f(q + 0.5 * h * k1q, w + 0.5 * h * k1w)
            k3q, k3w = f(q + 0.5 * h * k2q, w + 0.5 * h * k2w)
            k4q, k4w = f(q + h * k3q, w + h * k3w)
            q = q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
            w = w + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
            q /= np.linalg.norm(q, axis=-1, keepdims=True)
        qs[k + 1], ws[k + 1] = q, w
    return qs, ws


# --------------------------------------------------------------------------- sensors

@dataclass
class SensorStream:
    """Sensor samples generated from a :class:`Truth`.

    ``gyro[k]`` covers ``[t_k, t_k+1]`` and becomes available at ``t_k+1``; star-tracker
    sample ``j`` is taken at gyro-grid index ``star_idx[j]`` (time ``star_idx[j] * dt``).
    """
    truth: Truth
    gyro: np.ndarray              # (M, 3) rad/s
    bias: np.ndarray              # (M+1, 3) true bias at t_k, rad/s
    star_idx: np.ndarray          # (K,) int, grid index of each delivered star sample
    star_q: np.ndarray            # (K, 4) xyzw measured
    star_dropped_idx: np.ndarray  # grid indices of samples lost to dropouts
    star: StarTrackerConfig = field(default_factory=StarTrackerConfig)
    gyro_config: GyroConfig = field(default_factory=GyroConfig)

    @property
    def dt(self) -> float:
        return self.truth.dt


def simulate_sensors(truth: Truth, star: StarTrackerConfig = StarTrackerConfig(),
                     gyro: GyroConfig = GyroConfig(), seed: int = 0,
                     initial_bias=None) -> SensorStream:
    """Generate seeded gyro and star-tracker streams along ``truth``.

    ``truth.dt`` must be the gyro period; the star period must be a whole number of gyro
    periods (the star tracker is sampled on the gyro clock, latency is not modelled).
    ``initial_bias`` (rad/s) overrides ``gyro.initial_bias`` for this run.
    """
    dt = truth.dt
    if not math.isclose(dt, gyro.dt, rel_tol=1e-9):
        raise ValueError(f'truth.dt={dt} is not the gyro period {gyro.dt}')
    ratio = star.period / dt
    every = int(round(ratio))
    if every < 1 or not math.isclose(ratio, every, rel_tol=1e-9):
        raise ValueError('star period must be a whole number of gyro periods')
    rng_gyro, rng_star, rng_drop = (np.random.default_rng(s)
                                    for s in np.random.SeedSequence(seed).spawn(3))
    m = len(truth.q) - 1

    # Gyro: exact delta-angle of the truth + bias (trapezoid) + white noise.
    rot = Rotation.from_quat(truth.q)
    phi = (rot[:-1].inv() * rot[1:]).as_rotvec()          # (M, 3) body-frame increments
    b0 = gyro.initial_bias if initial_bias is None else np.asarray(initial_bias, float)
    steps = gyro.bias_step_sigma(dt) * rng_gyro.standard_normal((m, 3))
    bias = b0 + np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    noise = gyro.rate_noise_sigma(dt) * rng_gyro.standard_normal((m, 3))
    gyro_meas = phi / dt + 0.5 * (bias[:-1] + bias[1:]) + noise

    # Star tracker: q_true (x) exp(v), v ~ N(0, diag(sigma^2)), then dropouts.
    idx = np.arange(0, m + 1, every)
    v = star.sigma * rng_star.standard_normal((len(idx), 3))
    star_q = (rot[idx] * Rotation.from_rotvec(v)).as_quat()
    t_idx = idx * dt
    lost = np.zeros(len(idx), bool)
    for t0, t1 in star.dropout_windows:
        lost |= (t_idx >= t0 - 1e-9) & (t_idx < t1 - 1e-9)
    if star.dropout_probability > 0.0:
        lost |= rng_drop.random(len(idx)) < star.dropout_probability
    return SensorStream(truth, gyro_meas, bias, idx[~lost], star_q[~lost], idx[lost],
                        star, gyro)


# --------------------------------------------------------------------------- replay

@dataclass
class Replay:
    """What a filter produced along a :class:`SensorStream` (grid k = 0..M)."""
    q: np.ndarray          # (M+1, 4) estimate after any update at t_k
    bias: np.ndarray       # (M+1, 3)
    P: np.ndarray          # (M+1, 6, 6)
    records: list          # (k, innovation record) for each star sample delivered
    gyro_used: np.ndarray  # (M,) bool, what propagate returned
    since_update: np.ndarray  # (M+1,) filter's time_since_update, s
    stale: np.ndarray         # (M+1,) bool, filter's star_tracker_stale

    def errors(self, stream: SensorStream) -> np.ndarray:
        """6-state error ``[dtheta, db]`` with ``q_true = q_est (x) exp(dtheta)``, (M+1, 6)."""
        dth = (Rotation.from_quat(self.q).inv() * Rotation.from_quat(stream.truth.q)).as_rotvec()
        return np.hstack([dth, stream.bias - self.bias])

    def nees(self, stream: SensorStream) -> np.ndarray:
        """Normalised estimation error squared of the 6-state error, (M+1,)."""
        e = self.errors(stream)
        return np.einsum('ki,ki->k', e, np.linalg.solve(self.P, e[..., None])[..., 0])


def replay(filt, stream: SensorStream, q0, bias0=None, P0=None, star_q=None) -> Replay:
    """Run ``filt`` (a :class:`~attitude_ftc.mekf.Mekf` or anything with its
    initialize/propagate/update/attitude/bias/P/time_since_update/star_tracker_stale)
    on ``stream``.

    At each grid time: propagate with the gyro sample that just ended, then update with
    the star sample taken at that time, if any. ``star_q`` replaces the measured
    quaternions (same length as ``stream.star_idx``), e.g. to inject faults.
    """
    star_q = stream.star_q if star_q is None else np.asarray(star_q, float)
    m = len(stream.gyro)
    dt = stream.dt
    qs = np.empty((m + 1, 4))
    bs = np.empty((m + 1, 3))
    Ps = np.empty((m + 1, 6, 6))
    used = np.empty(m, bool)
    since = np.empty(m + 1)
    stale = np.empty(m + 1, bool)
    records = []
    filt.initialize(q0, bias0, P0)
    star_at = dict(zip(stream.star_idx.tolist(), range(len(star_q))))
    gyro = stream.gyro.tolist()          # float lists: cheapest per-sample access
    propagate, update = filt.propagate, filt.update
    for k in range(m + 1):
        if k:
            used[k - 1] = propagate(gyro[k - 1], dt)
        j = star_at.get(k)
        if j is not None:
            records.append((k, update(star_q[j])))
        qs[k], bs[k], Ps[k] = filt.attitude, filt.bias, filt.P
        since[k], stale[k] = filt.time_since_update, filt.star_tracker_stale
    return Replay(qs, bs, Ps, records, used, since, stale)
