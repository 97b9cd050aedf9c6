"""
Offline sensor streams: a truth trajectory, its sensor samples, a filter replayed.

A truth trajectory, the gyro and star-tracker samples taken along it, and a filter
replayed over them (ROS-free, numpy only).

The truth is a torque-free rigid body (:class:`~attitude_ftc.dynamics.RigidBody`, the
package's one integrator, many runs at once) or the attitude path of a prescribed rate;
the samples come from the same :class:`~attitude_ftc.sensors.Gyro` and
:class:`~attitude_ftc.sensors.StarTracker` objects the closed loop samples step by step
(:class:`~attitude_ftc.estimators.MekfEstimator`), here over the whole stream at once,
with the same values for one seed (faults and ranges included: they are the sensors'
configuration). Quaternion conventions: :mod:`attitude_ftc.quaternion`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from . import quaternion as quat
from .constants import PAPER_INERTIA
from .dynamics import RigidBody
from .sensors import (Gyro, GyroConfig, sensor_generators, star_every, StarTracker,
                      StarTrackerConfig)

# --------------------------------------------------------------------------- truth


@dataclass
class Truth:
    """Truth trajectory on a uniform grid ``t_k = k dt``, k = 0..M."""

    dt: float
    q: np.ndarray      # (M+1, 4) xyzw, body w.r.t. inertial (w >= 0)
    w: np.ndarray      # (M+1, 3) body rate, rad/s

    @property
    def t(self) -> np.ndarray:
        return np.arange(len(self.q)) * self.dt

    @classmethod
    def torque_free(cls, q0, w0, duration: float, dt: float, inertia=PAPER_INERTIA,
                    substeps: int = 2) -> 'Truth':
        """
        Return the truth of a torque-free rigid body from attitude q0 (xyzw) and rate w0.

        ``J w_dot = -w x J w`` (RigidBody, ``substeps`` RK4 steps per dt).
        """
        return cls.torque_free_batch(np.reshape(q0, (1, 4)), np.reshape(w0, (1, 3)),
                                     duration, dt, inertia, substeps)[0]

    @classmethod
    def kinematic(cls, q0, rate, duration: float, dt: float, substeps: int = 10) -> 'Truth':
        """
        Return the attitude path of a prescribed body rate ``rate(t)`` (rad/s, 3) from q0.

        q0 is xyzw; ``substeps`` steps ``q <- q (x) exp(rate(t_mid) h)`` per dt (midpoint rule,
        error O(h^2) per unit time times the rate's second derivative).
        """
        n = int(round(duration / dt))
        h = dt / substeps
        q = tuple(float(x) for x in np.asarray(q0, float) / np.linalg.norm(q0))
        Q, W = [q], [np.asarray(rate(0.0), float)]
        for k in range(n):
            for j in range(substeps):
                w = np.asarray(rate(k * dt + (j + 0.5) * h), float) * h
                q = quat.normalise_t(quat.mul_t(q, quat.exp_t(tuple(w.tolist()))))
            Q.append(q)
            W.append(np.asarray(rate((k + 1) * dt), float))
        Q = np.array(Q)
        return cls(dt, Q * np.where(Q[:, 3:] < 0.0, -1.0, 1.0), np.array(W))

    @classmethod
    def torque_free_batch(cls, q0, w0, duration: float, dt: float, inertia=PAPER_INERTIA,
                          substeps: int = 2) -> list['Truth']:
        """One truth per row of ``q0`` (N, 4), ``w0`` (N, 3), integrated together."""
        q0 = np.asarray(q0, float).reshape(-1, 4)
        w0 = np.asarray(w0, float).reshape(-1, 3)
        if q0.shape[0] == 1:          # one body: floats (the cheap path)
            sigma = tuple(float(x) for x in quat.to_mrp(q0[0]))
            omega = tuple(float(x) for x in w0[0])
        else:
            sigma = quat.to_mrp_t(quat.from_columns(q0))
            omega = tuple(np.ascontiguousarray(w0[:, i]) for i in range(3))
        body = RigidBody(inertia)
        zero = (0.0, 0.0, 0.0)
        S, W = [sigma], [omega]
        for _ in range(int(round(duration / dt))):
            sigma, omega = body.step_t(sigma, omega, zero, dt, substeps)
            S.append(sigma)
            W.append(omega)
        S = np.array(S, float).reshape(len(S), 3, -1)           # (M+1, 3, N)
        q = np.stack(quat.from_mrp_t((S[:, 0], S[:, 1], S[:, 2])), axis=-1)
        w = np.array(W, float).reshape(len(W), 3, -1).transpose(0, 2, 1)
        return [cls(dt, np.ascontiguousarray(q[:, i]), np.ascontiguousarray(w[:, i]))
                for i in range(q0.shape[0])]


# --------------------------------------------------------------------------- sensors

@dataclass
class SensorStream:
    """
    Sensor samples generated from a :class:`Truth`.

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
    """
    Sample seeded gyro and star-tracker streams along ``truth``.

    The gyro, the star-tracker noise and its losses have independent generators, from
    ``seed``.

    ``truth.dt`` must be the gyro period; the star period must be a whole number of gyro
    periods (the star tracker is sampled on the gyro clock, latency is not modelled).
    ``initial_bias`` (rad/s) overrides ``gyro.initial_bias`` for this run.
    """
    dt = truth.dt
    if not math.isclose(dt, gyro.dt, rel_tol=1e-9):
        raise ValueError(f'truth.dt={dt} is not the gyro period {gyro.dt}')
    every = star_every(star, gyro)
    rng_gyro, rng_star, rng_loss = sensor_generators(seed)
    q = quat.from_columns(truth.q)
    rates, bias = Gyro(gyro, rng_gyro, initial_bias).samples(q)
    idx = np.arange(0, len(truth.q), every)
    star_q, lost = StarTracker(star, rng_star, rng_loss).samples(idx * dt,
                                                                 tuple(c[idx] for c in q))
    return SensorStream(truth, rates, bias, idx[~lost], star_q[~lost], idx[lost], star, gyro)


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
        dth = quat.log_t(quat.mul_t(quat.conj_t(quat.from_columns(self.q)),
                                    quat.from_columns(stream.truth.q)))
        return np.hstack([np.stack(dth, axis=-1), stream.bias - self.bias])

    def nees(self, stream: SensorStream) -> np.ndarray:
        """Normalised estimation error squared of the 6-state error, (M+1,)."""
        e = self.errors(stream)
        return np.einsum('ki,ki->k', e, np.linalg.solve(self.P, e[..., None])[..., 0])


def _steps(filt, stream: SensorStream, q0, bias0, P0, star_q, k_end):
    """
    Initialise ``filt`` and step it along ``stream`` to grid time ``k_end``.

    At each grid time propagate with the gyro sample that just ended, then update with the
    star sample taken at that time, if any. Yields (k, what propagate returned (None at
    k = 0), the innovation record or None) after each grid time.
    """
    filt.initialize(q0, bias0, P0)
    star_at = dict(zip(stream.star_idx.tolist(), range(len(star_q))))
    gyro = stream.gyro.tolist()          # float lists: cheapest per-sample access
    propagate, update = filt.propagate, filt.update
    dt = stream.dt
    for k in range(k_end + 1):
        used = propagate(gyro[k - 1], dt) if k else None
        j = star_at.get(k)
        yield k, used, (None if j is None else update(star_q[j]))


def run_to(filt, stream: SensorStream, k: int, q0, bias0=None, P0=None, star_q=None):
    """
    Run ``filt`` along ``stream`` as :func:`replay` does, up to grid time ``k``.

    Nothing is recorded (e.g. for one independent sample per run of a campaign).
    """
    star_q = stream.star_q if star_q is None else np.asarray(star_q, float)
    for _ in _steps(filt, stream, q0, bias0, P0, star_q, k):
        pass
    return filt


def replay(filt, stream: SensorStream, q0, bias0=None, P0=None, star_q=None) -> Replay:
    """
    Run ``filt`` on ``stream`` and record what it estimates.

    ``filt`` is a :class:`~attitude_ftc.mekf.Mekf` or anything with its
    initialize/propagate/update/attitude/bias/P/time_since_update/star_tracker_stale.

    At each grid time: propagate with the gyro sample that just ended, then update with
    the star sample taken at that time, if any. ``star_q`` replaces the measured
    quaternions (same length as ``stream.star_idx``), e.g. to inject faults.
    """
    star_q = stream.star_q if star_q is None else np.asarray(star_q, float)
    m = len(stream.gyro)
    qs = np.empty((m + 1, 4))
    bs = np.empty((m + 1, 3))
    Ps = np.empty((m + 1, 6, 6))
    used = np.empty(m, bool)
    since = np.empty(m + 1)
    stale = np.empty(m + 1, bool)
    records = []
    for k, u, rec in _steps(filt, stream, q0, bias0, P0, star_q, m):
        if k:
            used[k - 1] = u
        if rec is not None:
            records.append((k, rec))
        qs[k], bs[k], Ps[k] = filt.attitude, filt.bias, filt.P
        since[k], stale[k] = filt.time_since_update, filt.star_tracker_stale
    return Replay(qs, bs, Ps, records, used, since, stale)
