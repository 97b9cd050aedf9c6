"""Time-varying gain mu(t): Eq. 10 with the kappa cap of Eq. 52 and run-time caps.

    mu(t) = t_f / (t_f - t),                t in [0, kappa t_f)          (10), (52)
    mu(t) = t_f / (t_f - kappa t_f) = 1/(1 - kappa),  t >= kappa t_f      (52)
    mu_dot = mu^2 / t_f while mu grows (11), and 0 once mu is capped.

Besides kappa, mu can be capped at run time: by the FFT noise heuristic (the value mu had
when noise was detected) and by the sampled-data stability guard (a fixed ceiling). The
schedule reports which cap is active, so the controller can say why mu stopped growing.
"""
import math


class GainSchedule:
    """mu(t), mu_dot(t) for a maneuver of duration t_f (s) with cap kappa in (0, 1)."""

    __slots__ = ('t_f', 'kappa', 'mu_kappa', 't_kappa', 'ceiling', 'ceiling_reason',
                 'frozen', 'frozen_reason', 'frozen_time')

    def __init__(self, t_f, kappa, ceiling=math.inf, ceiling_reason='guard'):
        if not (t_f > 0.0 and math.isfinite(t_f)):
            raise ValueError('t_f must be a finite number > 0 s')
        if not (0.0 < kappa < 1.0):
            raise ValueError('kappa must be in (0, 1)')
        self.t_f = float(t_f)
        self.kappa = float(kappa)
        self.t_kappa = self.kappa * self.t_f
        self.mu_kappa = 1.0 / (1.0 - self.kappa)
        self.ceiling = float(ceiling)
        self.ceiling_reason = ceiling_reason
        self.frozen = math.inf          # a cap set at run time (FFT)
        self.frozen_reason = ''
        self.frozen_time = None

    def freeze(self, mu, t, reason):
        """Cap mu at ``mu`` from now on (the FFT heuristic), if lower than any cap so far."""
        if mu < self.frozen:
            self.frozen = float(mu)
            self.frozen_reason = reason
            self.frozen_time = float(t)

    def evaluate(self, t):
        """(mu, mu_dot, cap_reason) at maneuver time t (s); cap_reason '' while mu grows."""
        if t < 0.0:
            t = 0.0
        if t < self.t_kappa:
            mu = self.t_f / (self.t_f - t)
            mu_dot = mu * mu / self.t_f
            reason = ''
        else:
            mu = self.mu_kappa
            mu_dot = 0.0
            reason = 'kappa'
        if mu >= self.frozen and self.frozen <= self.ceiling:
            return self.frozen, 0.0, self.frozen_reason
        if mu >= self.ceiling:
            return self.ceiling, 0.0, self.ceiling_reason
        return mu, mu_dot, reason

    def cap_time(self):
        """Maneuver time at which mu stops growing under the caps known so far."""
        cap = min(self.mu_kappa, self.frozen, self.ceiling)
        return self.t_f * (1.0 - 1.0 / cap) if cap > 1.0 else 0.0
