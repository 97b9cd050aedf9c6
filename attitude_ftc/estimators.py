"""
Estimators the closed loop can run, as online (sample-by-sample) objects.

Both take the truth at each 100 Hz control sample and return the estimate the controller
sees (sigma, omega); the ROS estimator node and the headless simulator call the same
objects, so the two loops agree.

* :class:`PaperNoiseEstimator` (mode ``noise``): the paper's model, truth corrupted by a
  2 arcsec random rotation and 0.002 rad/s rate noise (:class:`~attitude_ftc.sensors.
  NoiseModel`); one run, or a batch of runs with one seed each.
* :class:`MekfEstimator` (mode ``mekf``): a simulated gyro and star tracker
  (:class:`~attitude_ftc.sensors.Gyro`, :class:`~attitude_ftc.sensors.StarTracker`,
  sampled every control period along the truth, with their noise, bias and dropouts)
  fused by the multiplicative EKF of :mod:`attitude_ftc.mekf`. The filter propagates with
  each gyro sample and updates with each star sample that is not lost; the attitude
  estimate is the filter's, the rate estimate the bias-corrected gyro (an axis whose
  reading the filter rejected: its rate model's value). ``status()`` reports the
  filter's counts (rejected gyro readings per cause, fixes by outcome) and a one-line
  ``warning`` that names every fault counter that moved since the previous
  ``status()``. The sensors are
  the objects :func:`attitude_ftc.sensor_stream.simulate_sensors` samples offline, with
  the same generators spawned from the seed (gyro, star noise, star losses).
"""
import numpy as np

from . import quaternion as quat
from .constants import PAPER_ATTITUDE_STD, PAPER_RATE_STD
from .mekf import FAULT_COUNTERS, Mekf, MekfConfig
from .sensors import (Gyro, GyroConfig, NoiseModel, sensor_generators, star_every, StarTracker,
                      StarTrackerConfig)


class PaperNoiseEstimator:
    """
    The paper's post-estimator noise model (mode ``noise``).

    ``seed`` is an int, or one per run for a batch.
    """

    mode = 'noise'

    def __init__(self, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD, seed=0):
        self.noise = NoiseModel(attitude_std, rate_std, seed)

    def estimate_t(self, t, sigma, omega):
        return self.noise.measure_t(sigma, omega)

    def status(self):
        return {'mode': self.mode}


class MekfEstimator:
    """Star tracker + gyro sampled along the truth, fused by the MEKF (mode ``mekf``)."""

    mode = 'mekf'

    def __init__(self, star=StarTrackerConfig(), gyro=GyroConfig(), seed=0, mekf=None,
                 initial_error_rad=0.0):
        self.dt = gyro.dt
        self.every = star_every(star, gyro)
        self.filter = Mekf(mekf or MekfConfig.from_sensors(star, gyro))
        rng_gyro, rng_star, rng_loss = sensor_generators(seed)
        self.gyro = Gyro(gyro, rng_gyro)
        self.star_tracker = StarTracker(star, rng_star, rng_loss)
        self.initial_error_rad = float(initial_error_rad)
        self.k = -1                 # index of the last sample
        self.last_record = None
        self._rate = None
        self._reported = dict.fromkeys(FAULT_COUNTERS, 0)   # the counts at the last status()

    def estimate_t(self, t, sigma, omega):
        """(sigma_hat, omega_hat) at sample time t for the truth (sigma, omega)."""
        q = quat.from_mrp_t(sigma)
        f = self.filter
        self.k += 1
        w = self.gyro.sample(q)
        if w is None:               # the first sample: no gyro interval yet
            q0 = q
            if self.initial_error_rad:
                q0 = quat.mul_t(q, quat.exp_t((self.initial_error_rad, 0.0, 0.0)))
            f.initialize(q0, np.zeros(3))
            self._rate = tuple(float(x) for x in omega)
        else:
            f.propagate(w, self.dt)
            self._rate = tuple(float(x) for x in f.rate)
        if self.k % self.every == 0:
            qs = self.star_tracker.sample(t, q)
            if qs is not None:
                self.last_record = f.update(qs)
        return quat.to_mrp_t(tuple(float(x) for x in f.attitude)), self._rate

    def status(self):
        """
        Return the filter's status, plus ``warning``: what is wrong now, in one line.

        ``warning`` is '' when nothing is wrong; it names each of the filter's fault
        counters (:data:`~attitude_ftc.mekf.FAULT_COUNTERS`) that moved since the previous
        call (the estimator node calls it once per /diagnostics report).
        """
        st = dict(self.filter.status())
        st['mode'] = self.mode
        moved = [(k, st[k] - self._reported[k]) for k in FAULT_COUNTERS
                 if st[k] != self._reported[k]]
        self._reported = {k: st[k] for k in FAULT_COUNTERS}
        st['warning'] = self.warning(st, moved)
        return st

    @staticmethod
    def warning(st, moved=()):
        """
        One line on the filter state a user must know of, from its status ``st``.

        ``moved``: (counter, increase) of the fault counters that moved since the last
        report, named with their status keys (``filter_<key>`` on /diagnostics).
        """
        out = []
        if st['acquiring']:
            out.append('acquiring: star fixes not yet confirmed, attitude from the prior')
        if not st['gyro_sampled']:
            out.append('no gyro sample yet')
        elif not st['rate_valid']:
            out.append('gyro reading not used (%s), rate from the rate model'
                       % st['gyro_not_used'])
        if moved:
            out.append('since the last report: ' + ', '.join(
                '%s +%d (%d in all)' % (k, n, st[k]) for k, n in moved))
        if st['consecutive_gated']:
            out.append('%d star fixes gated in a row' % st['consecutive_gated'])
        elif st['star_tracker_stale'] and not st['acquiring']:
            out.append('star tracker stale: no fix accepted for %.3g s'
                       % st['time_since_update'])
        return '; '.join(out)


class PerRunEstimators:
    """
    One single-run estimator per run of a batch, as the estimator of the batch.

    Each gets its run's components as Python floats, as in its single run.
    """

    def __init__(self, estimators):
        self.estimators = list(estimators)

    def estimate_t(self, t, sigma, omega):
        n = len(self.estimators)
        s = [np.broadcast_to(c, (n,)).tolist() for c in sigma]
        w = [np.broadcast_to(c, (n,)).tolist() for c in omega]
        out = [e.estimate_t(t, (s[0][j], s[1][j], s[2][j]), (w[0][j], w[1][j], w[2][j]))
               for j, e in enumerate(self.estimators)]
        return (tuple(np.array(c) for c in zip(*(o[0] for o in out))),
                tuple(np.array(c) for c in zip(*(o[1] for o in out))))


def make_estimator(mode, seed=0, attitude_std=PAPER_ATTITUDE_STD, rate_std=PAPER_RATE_STD,
                   **kw):
    """Estimator by mode name: ``noise`` or ``mekf``."""
    if mode == 'noise':
        return PaperNoiseEstimator(attitude_std, rate_std, seed)
    if mode == 'mekf':
        return MekfEstimator(seed=seed, **kw)
    raise ValueError("estimator mode must be 'noise' or 'mekf', got %r" % (mode,))
