"""
Time-varying gain mu(t): Eq. 10 with the kappa cap of Eq. 52 and run-time caps.

    mu(t) = t_f / (t_f - t),                t in [0, kappa t_f)          (10), (52)
    mu(t) = t_f / (t_f - kappa t_f) = 1/(1 - kappa),  t >= kappa t_f      (52)
    mu_dot = mu^2 / t_f while mu grows (11), and 0 once mu is capped.

Besides kappa, mu can be capped at run time: by the FFT noise heuristic (the value mu had
when noise was detected) and by the sampled-data stability guard (a fixed ceiling). The
schedule reports which cap is active (a code into :data:`CAP_REASONS`), so the controller
can say why mu stopped growing. For a batch of runs (:class:`~attitude_ftc.control.
FiniteTimeController` with ``runs``) the FFT cap is per run: ``frozen`` becomes an array
and so do mu, mu_dot and the code wherever a run is frozen.
"""
import math

import numpy as np

#: cap code -> reason; 0 (``''``) while mu grows.
CAP_REASONS = ('', 'kappa', 'guard', 'fft')
GROWING, KAPPA, GUARD, FFT = range(4)


class GainSchedule:
    """
    Gain schedule mu(t), mu_dot(t) for a maneuver of duration t_f (s).

    The cap kappa is in (0, 1); ``ceiling`` is the sampled-data guard's mu cap (inf = none).
    """

    __slots__ = ('t_f', 'kappa', 'mu_kappa', 't_kappa', 'ceiling', 'frozen')

    def __init__(self, t_f, kappa, ceiling=math.inf):
        if not (t_f > 0.0 and math.isfinite(t_f)):
            raise ValueError('t_f must be a finite number > 0 s')
        if not (0.0 < kappa < 1.0):
            raise ValueError('kappa must be in (0, 1)')
        self.t_f = float(t_f)
        self.kappa = float(kappa)
        self.t_kappa = self.kappa * self.t_f
        self.mu_kappa = 1.0 / (1.0 - self.kappa)
        self.ceiling = float(ceiling)
        self.frozen = math.inf          # the FFT cap: a float, or an array over the runs

    def freeze(self, mu, runs=None):
        """
        Cap mu at ``mu`` from now on (the FFT heuristic), if lower than any cap so far.

        For the one run (``runs`` None) or for the runs of the bool array ``runs``.
        """
        if runs is None:
            if mu < self.frozen:
                self.frozen = float(mu)
            return
        fr = self.frozen
        if not isinstance(fr, np.ndarray):
            fr = np.full(runs.shape, fr)
        mu = np.broadcast_to(mu, fr.shape)
        sel = runs & (mu < fr)
        fr[sel] = mu[sel]
        self.frozen = fr

    def evaluate(self, t):
        """(mu, mu_dot, cap code) at maneuver time t (s); the code is 0 while mu grows."""
        if t < 0.0:
            t = 0.0
        if t < self.t_kappa:
            mu = self.t_f / (self.t_f - t)
            mu_dot = mu * mu / self.t_f
            code = GROWING
        else:
            mu = self.mu_kappa
            mu_dot = 0.0
            code = KAPPA
        fr = self.frozen
        if isinstance(fr, np.ndarray):
            fz = (mu >= fr) & (fr <= self.ceiling)
            if fz.any():
                if mu >= self.ceiling:
                    mu, mu_dot, code = self.ceiling, 0.0, GUARD
                return (np.where(fz, fr, mu), np.where(fz, 0.0, mu_dot),
                        np.where(fz, FFT, code))
        elif mu >= fr and fr <= self.ceiling:
            return fr, 0.0, FFT
        if mu >= self.ceiling:
            return self.ceiling, 0.0, GUARD
        return mu, mu_dot, code
