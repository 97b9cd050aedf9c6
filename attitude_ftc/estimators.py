"""Estimators the closed loop can run, as online (sample-by-sample) objects.

Both take the truth at each 100 Hz control sample and return the estimate the controller
sees (sigma, omega); the ROS estimator node and the headless simulator call the same
objects, so the two loops agree.

* :class:`PaperNoiseEstimator` (mode ``noise``): the paper's model, truth corrupted by a
  2 arcsec random rotation and 0.002 rad/s rate noise (:mod:`attitude_ftc.sensors`).
* :class:`MekfEstimator` (mode ``mekf``): simulated sensors plus the multiplicative EKF of
  :mod:`attitude_ftc.mekf`. Every sample k the gyro reports the true rotation over
  [t_(k-1), t_k] divided by dt, plus its Farrenkopf bias (trapezoid over the interval)
  and white noise (:class:`~attitude_ftc.star_gyro.GyroConfig`); every star period the
  tracker reports q_true (x) exp(v), v ~ N(0, sigma^2) per axis, unless a dropout window
  or the loss probability says otherwise (:class:`~attitude_ftc.star_gyro.StarTrackerConfig`).
  The filter propagates with the gyro and updates with the star tracker; the attitude
  estimate is the filter's, the rate estimate the bias-corrected gyro. Draws come from
  three independent streams spawned from the seed (gyro, star, dropouts), as in
  :func:`attitude_ftc.star_gyro.simulate_sensors`.
"""
import math

import numpy as np

from .mekf import Mekf, MekfConfig, quat_log, quat_mul
from .mrp import from_quat_t, to_quat_t
from .sensors import PAPER_ATTITUDE_STD, PAPER_RATE_STD, NoiseModel
from .star_gyro import GyroConfig, StarTrackerConfig


class PaperNoiseEstimator:
    """The paper's post-estimator noise model (mode ``noise``)."""

    mode = 'noise'

    def __init__(self, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD, seed=0):
        self.noise = NoiseModel(attitude_std, rate_std, seed)

    def estimate_t(self, t, sigma, omega):
        return self.noise.measure_t(sigma, omega)

    def status(self):
        return {'mode': self.mode}


class MekfEstimator:
    """Star tracker + gyro simulated from the truth, fused by the MEKF (mode ``mekf``)."""

    mode = 'mekf'

    def __init__(self, star=StarTrackerConfig(), gyro=GyroConfig(), seed=0, mekf=None,
                 initial_error_rad=0.0):
        self.star = star
        self.gyro = gyro
        self.dt = gyro.dt
        every = star.period / self.dt
        self.every = int(round(every))
        if self.every < 1 or not math.isclose(every, self.every, rel_tol=1e-9):
            raise ValueError('the star-tracker period must be a whole number of gyro periods')
        self.filter = Mekf(mekf or MekfConfig.from_sensors(star, gyro))
        self.rng_gyro, self.rng_star, self.rng_drop = (
            np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        self.bias = gyro.initial_bias.copy()
        self.initial_error_rad = float(initial_error_rad)
        self.k = -1                 # index of the last sample
        self.q_prev = None
        self.last_record = None
        self.star_sigma = star.sigma

    def _star_sample(self, t, q):
        lost = any(t0 - 1e-9 <= t < t1 - 1e-9 for t0, t1 in self.star.dropout_windows)
        p = self.star.dropout_probability
        if p > 0.0 and self.rng_drop.random() < p:
            lost = True
        v = self.star_sigma * self.rng_star.standard_normal(3)   # drawn even when lost
        if lost:
            return None
        from .mekf import quat_exp
        return quat_mul(q, quat_exp(tuple(v)))

    def estimate_t(self, t, sigma, omega):
        """(sigma_hat, omega_hat) at sample time t for the truth (sigma, omega)."""
        q = to_quat_t(sigma)
        f = self.filter
        self.k += 1
        if self.k == 0:
            from .mekf import quat_exp
            q0 = q
            if self.initial_error_rad:
                q0 = quat_mul(q, quat_exp((self.initial_error_rad, 0.0, 0.0)))
            f.initialize(q0, np.zeros(3))
            self._rate = tuple(float(x) for x in omega)
        else:
            # gyro: true rotation over the interval / dt + bias (trapezoid) + noise
            phi = quat_log(quat_mul((-self.q_prev[0], -self.q_prev[1], -self.q_prev[2],
                                     self.q_prev[3]), q))
            b0 = self.bias
            self.bias = b0 + self.gyro.bias_step_sigma(self.dt) * \
                self.rng_gyro.standard_normal(3)
            w = (np.asarray(phi) / self.dt + 0.5 * (b0 + self.bias)
                 + self.gyro.rate_noise_sigma(self.dt) * self.rng_gyro.standard_normal(3))
            f.propagate(w, self.dt)
            self._rate = tuple(float(x) for x in f.rate)
        self.q_prev = q
        if self.k % self.every == 0:
            qs = self._star_sample(t, q)
            if qs is not None:
                self.last_record = f.update(qs)
        return from_quat_t(tuple(float(x) for x in f.attitude)), self._rate

    def status(self):
        st = dict(self.filter.status())
        st['mode'] = self.mode
        return st


def make_estimator(mode, seed=0, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD,
                   **kw):
    """Estimator by mode name: ``noise`` or ``mekf``."""
    if mode == 'noise':
        return PaperNoiseEstimator(attitude_std, rate_std, seed)
    if mode == 'mekf':
        return MekfEstimator(seed=seed, **kw)
    raise ValueError("estimator mode must be 'noise' or 'mekf', got %r" % (mode,))
