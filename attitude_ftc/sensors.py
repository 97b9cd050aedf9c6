"""Measurement noise of the paper's estimator (section "Noise Corrupted Measurements").

The estimator runs at 100 Hz and outputs
* an attitude whose orientation error is a small random rotation with standard deviation
  sigma_phi = 2 arcsec = 9.7e-6 rad about each body axis: the rotation vector
  theta ~ N(0, sigma_phi^2 I) is turned into the MRP e tan(|theta|/4) and composed on the
  body side, C(sigma_meas) = C(d_sigma) C(sigma_true);
* an angular velocity with additive white noise of sigma_omega = 0.002 rad/s per axis.

Each sample draws six standard normals from a numpy Generator (3 attitude, then 3 rate),
so a seed gives the same sequence whether samples are drawn one at a time (the ROS node)
or as a block (:meth:`NoiseModel.block`, the batch simulator).
"""
import math

import numpy as np

from .mrp import compose_t

ARCSEC = math.pi / (180.0 * 3600.0)
PAPER_ATTITUDE_STD = 9.7e-6      # rad, 2 arcsec as printed in the paper
PAPER_RATE_STD = 0.002           # rad/s


def rotation_vector_to_mrp_t(theta):
    """MRP of the rotation vector theta (rad): e tan(|theta| / 4) (Eq. 1)."""
    n = math.sqrt(theta[0] * theta[0] + theta[1] * theta[1] + theta[2] * theta[2])
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    f = math.tan(0.25 * n) / n
    return (f * theta[0], f * theta[1], f * theta[2])


def apply_noise_t(sigma, omega, z, attitude_std, rate_std):
    """Corrupt (sigma, omega) with the six standard normals z (tuples in and out)."""
    if attitude_std > 0.0:
        d = rotation_vector_to_mrp_t((attitude_std * z[0], attitude_std * z[1],
                                      attitude_std * z[2]))
        sigma = compose_t(d, sigma)
    if rate_std > 0.0:
        omega = (omega[0] + rate_std * z[3], omega[1] + rate_std * z[4],
                 omega[2] + rate_std * z[5])
    return sigma, omega


class NoiseModel:
    """Seeded star-tracker attitude error and gyro rate noise (per-axis 1-sigma)."""

    def __init__(self, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD, seed=0):
        for name, v in (('attitude_std', attitude_std), ('rate_std', rate_std)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError('%s must be a finite number >= 0, got %r' % (name, v))
        self.attitude_std = float(attitude_std)
        self.rate_std = float(rate_std)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    @property
    def perfect(self):
        return self.attitude_std == 0.0 and self.rate_std == 0.0

    def draw(self):
        """Six standard normals for one sample."""
        return tuple(self.rng.standard_normal(6).tolist())

    def block(self, n):
        """(n, 6) standard normals: the next n samples' draws, as :meth:`draw` would give."""
        return self.rng.standard_normal((n, 6))

    def measure_t(self, sigma, omega):
        if self.perfect:
            return sigma, omega
        return apply_noise_t(sigma, omega, self.draw(), self.attitude_std, self.rate_std)

    def measure(self, sigma, omega):
        """(sigma_meas, omega_meas) as numpy arrays."""
        s, w = self.measure_t(tuple(map(float, sigma)), tuple(map(float, omega)))
        return np.array(s), np.array(w)
