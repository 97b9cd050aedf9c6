"""The finite-time attitude controller as one stateful object.

:class:`FiniteTimeController` owns everything the control law needs between samples:
the maneuver clock (armed at t0, so the maneuver time is tau = t - t0), the gain schedule
mu(tau) with the kappa cap (Eq. 52), the FFT noise heuristic, the sampled-data guard, the
torque limit and counters. The ROS controller node and the headless simulator both call
:meth:`FiniteTimeController.update`, so the two loops compute the same torques.

Modes: ``regulate`` (Eq. 35, target sigma = omega = 0), ``track`` (Eq. 51 corrected, the
reference sigma_d, omega_d, omega_d_dot given each sample) and ``pd`` (the MRP PD
baseline u = -K ds - P dw + omega^* J omega, Basilisk's MRP_Feedback without integral).

Behaviour after t_f: mu stays at its cap (kappa always caps it, kappa < 1), so the law
becomes a fixed-gain nonlinear feedback that holds the target; nothing is singular.
With ``pd_handover`` the controller instead switches to the PD law (pd_K, pd_P) for good
once the paper's residual-set indicators say the maneuver is done (Practical
Considerations): at maneuver time kappa t_f, or when the FFT heuristic fires. The switch
is latched until the next :meth:`FiniteTimeController.arm`.
"""
import math
from dataclasses import dataclass, replace

import numpy as np

from . import guard as guard_mod
from .fft_cap import FFTCapDetector
from .laws import LawGains, law_t, lyapunov_t
from .dynamics import _check_inertia
from .schedule import GainSchedule
from .vec3 import as_tuple, mat_as_tuple

PAPER_INERTIA = ((95.0, -0.69, 0.18), (-0.69, 190.0, 0.12), (0.18, 0.12, 142.5))  # Eq. 53

MODES = ('regulate', 'track', 'pd')
MU_CAPS = ('kappa', 'fft')


def _finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@dataclass
class ControllerConfig:
    """Controller settings; units in brackets. ``validate`` says what is allowed."""
    t_f: float = 30.0                 # [s] prescribed convergence time, > 0
    lam: float = 8.0                  # [-] lambda of V_0 (Eq. 13), > 0 (8 rejects disturbances)
    k: float = 1.0                    # [1/s] decay gain of Eq. 22, > 0
    kappa: float = 0.995              # [-] mu cap of Eq. 52, in (0, 1)
    inertia: tuple = PAPER_INERTIA    # [kg m^2] 3x3, symmetric positive definite
    mode: str = 'regulate'            # regulate | track | pd
    mu_cap: str = 'kappa'             # kappa | fft (FFT heuristic; kappa still caps)
    fft_window: int = 256             # [samples] FFT window length, >= 8
    fft_split_hz: float = 10.0        # [Hz] split frequency, in (0, fs/2)
    control_period: float = 0.01      # [s] sample period h of the loop; 0 = continuous
    guard: bool = True                # cap mu at the sampled-data stability limit
    guard_margin: float = 0.25        # [-] fractional margin below the critical mu, [0, 1)
    guard_delay: int = 0              # [periods] transport delay the guard assumes, 0..50
    torque_limit: float = 0.0         # [N m] limit on |u| (direction kept); 0 = none
    pd_K: float = 30.0                # [N m] PD attitude gain (mode pd)
    pd_P: float = 75.5                # [N m s] PD rate gain (mode pd)
    pd_handover: bool = False         # switch to PD at tau >= kappa t_f or on the FFT cap

    def validate(self):
        """Raise ValueError naming the first bad field and what is allowed."""
        def need(ok, msg):
            if not ok:
                raise ValueError(msg)
        need(_finite(self.t_f) and self.t_f > 0.0, 't_f must be a finite number > 0 [s]')
        need(_finite(self.lam) and self.lam > 0.0, 'lambda must be a finite number > 0')
        need(_finite(self.k) and self.k > 0.0, 'k must be a finite number > 0 [1/s]')
        need(_finite(self.kappa) and 0.0 < self.kappa < 1.0,
             'kappa must be a number in the open interval (0, 1)')
        need(self.mode in MODES, 'mode must be one of %s' % (MODES,))
        need(self.mu_cap in MU_CAPS, 'mu_cap must be one of %s' % (MU_CAPS,))
        need(isinstance(self.fft_window, int) and not isinstance(self.fft_window, bool)
             and 8 <= self.fft_window <= 65536, 'fft_window must be an integer in [8, 65536]')
        need(_finite(self.control_period) and self.control_period >= 0.0,
             'control_period must be a finite number >= 0 [s] (0 = continuous)')
        if self.control_period > 0.0:
            nyq = 0.5 / self.control_period
            need(_finite(self.fft_split_hz) and 0.0 < self.fft_split_hz < nyq,
                 'fft_split_hz must be in (0, %g) Hz (Nyquist of the control rate)' % nyq)
        need(isinstance(self.guard, bool), 'guard must be a boolean')
        need(_finite(self.guard_margin) and 0.0 <= self.guard_margin < 1.0,
             'guard_margin must be in [0, 1)')
        need(isinstance(self.guard_delay, int) and not isinstance(self.guard_delay, bool)
             and 0 <= self.guard_delay <= 50,
             'guard_delay must be an integer number of control periods in [0, 50]')
        need(_finite(self.torque_limit) and self.torque_limit >= 0.0,
             'torque_limit must be a finite number >= 0 [N m] (0 = no limit)')
        need(_finite(self.pd_K) and self.pd_K >= 0.0, 'pd_K must be a finite number >= 0')
        need(_finite(self.pd_P) and self.pd_P >= 0.0, 'pd_P must be a finite number >= 0')
        need(isinstance(self.pd_handover, bool), 'pd_handover must be a boolean')
        try:
            J = np.asarray(self.inertia, dtype=float)
            need(J.size == 9, 'inertia must have 9 values (row-major 3x3) [kg m^2]')
            _check_inertia(J)
        except (TypeError, ValueError) as e:
            raise ValueError('inertia: %s' % e) from None
        return self

    def replace(self, **changes):
        return replace(self, **changes)


class ControlOutput:
    """One sample's torque and the controller's internal state."""

    __slots__ = ('u', 'mu', 'mu_dot', 'tau', 't_go', 'V', 'mu_capped', 'cap_reason',
                 'mu_limit', 'delta_sigma', 'delta_omega', 'mode', 'saturated', 'valid')

    def as_dict(self):
        d = {s: getattr(self, s) for s in self.__slots__}
        for key in ('u', 'delta_sigma', 'delta_omega'):
            d[key] = [float(x) for x in d[key]]
        return d


_ZERO = (0.0, 0.0, 0.0)


class FiniteTimeController:
    """Stateful finite-time controller; see the module docstring."""

    def __init__(self, config=None):
        self.config = (config or ControllerConfig()).validate()
        c = self.config
        self.J_t = mat_as_tuple(c.inertia)
        self.gains = LawGains(self.J_t, c.lam, c.k, c.t_f)
        if c.guard and c.control_period > 0.0:
            self.guard_result = guard_mod.mu_limit(np.reshape(self.J_t, (3, 3)), c.lam, c.k,
                                                   c.t_f, c.control_period, c.guard_margin,
                                                   delay=c.guard_delay)
        else:
            self.guard_result = None
        # The FFT heuristic runs only when it is the selected mu-cap method.
        self.fft = (FFTCapDetector(c.fft_window, c.fft_split_hz, 1.0 / c.control_period)
                    if c.control_period > 0.0 and c.mu_cap == 'fft' else None)
        self.t0 = None
        self.n_updates = 0
        self.n_saturated = 0
        self.n_invalid = 0
        self.fft_time = None           # maneuver time at which the FFT detector fired
        self.handover_time = None      # maneuver time of the switch to PD (pd_handover)
        self.schedule = None

    # -- maneuver clock ---------------------------------------------------------------
    @property
    def mu_ceiling(self):
        return self.guard_result.mu_cap if self.guard_result is not None else math.inf

    def arm(self, t0):
        """Start (or restart) the maneuver at time t0: tau = t - t0, fresh mu(t)."""
        self.t0 = float(t0)
        self.schedule = GainSchedule(self.config.t_f, self.config.kappa, self.mu_ceiling,
                                     'guard')
        if self.fft is not None:
            self.fft.reset()
        self.fft_time = None
        self.handover_time = None

    @property
    def armed(self):
        return self.t0 is not None

    def mu(self, t):
        """(mu, mu_dot, cap_reason) at absolute time t."""
        return self.schedule.evaluate(t - self.t0)

    # -- the law ------------------------------------------------------------------------
    def update(self, t, sigma, omega, sigma_d=None, omega_d=None, omega_d_dot=None):
        """Torque for the measured state at time t (numpy or sequences in)."""
        ref = None
        if sigma_d is not None:
            ref = (as_tuple(sigma_d), as_tuple(omega_d if omega_d is not None else _ZERO),
                   as_tuple(omega_d_dot if omega_d_dot is not None else _ZERO))
        out = self.update_t(float(t), as_tuple(sigma), as_tuple(omega), ref)
        out.u = np.array(out.u)
        return out

    def update_t(self, t, sigma, omega, ref=None):
        """Fast path: tuples of floats in; ``ref`` = (sigma_d, omega_d, omega_d_dot)."""
        if self.t0 is None:
            self.arm(t)
        c = self.config
        g = self.gains
        self.n_updates += 1
        out = ControlOutput()
        tau = t - self.t0
        mode = c.mode
        if c.pd_handover:               # residual set reached: the PD law from now on
            if self.handover_time is None and (tau >= c.kappa * c.t_f
                                               or self.fft_time is not None):
                self.handover_time = tau
            if self.handover_time is not None:
                mode = 'pd'
        out.mode = mode
        out.tau = tau
        out.t_go = c.t_f - tau
        mu, mu_dot, reason = self.schedule.evaluate(tau)
        out.mu, out.mu_dot, out.cap_reason = mu, mu_dot, reason
        out.mu_capped = reason != ''
        out.mu_limit = self.mu_ceiling
        out.saturated = False
        vals = sigma + omega + (ref[0] + ref[1] + ref[2] if ref is not None else ())
        if not all(map(math.isfinite, vals)):
            self.n_invalid += 1
            out.valid = False
            out.u = _ZERO
            out.delta_sigma = out.delta_omega = _ZERO
            out.V = math.nan
            return out
        out.valid = True
        u, ds, dw = law_t(g, mode, c.pd_K, c.pd_P, sigma, omega, ref, mu, mu_dot)
        out.delta_sigma = ds
        out.delta_omega = dw
        out.V = lyapunov_t(g, ds, dw, mu)
        if self.fft is not None:
            wn = math.sqrt(dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2])
            if self.fft.update(wn):
                self.fft_time = tau
                self.schedule.freeze(mu, tau, 'fft')
        if not all(map(math.isfinite, u)):
            self.n_invalid += 1
            out.valid = False
            u = _ZERO
        lim = c.torque_limit
        if lim > 0.0:
            n = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            if n > lim:
                f = lim / n
                u = (u[0] * f, u[1] * f, u[2] * f)
                out.saturated = True
                self.n_saturated += 1
        out.u = u
        return out

    def status(self):
        """Counters and cap information for status/diagnostics."""
        gr = self.guard_result
        return {
            'armed': self.armed, 't0': self.t0, 'updates': self.n_updates,
            'saturated': self.n_saturated, 'invalid': self.n_invalid,
            'fft_time': self.fft_time, 'handover_time': self.handover_time,
            'guard_mu_critical': gr.mu_critical if gr else math.inf,
            'guard_mu_cap': gr.mu_cap if gr else math.inf,
            'kappa_mu_cap': 1.0 / (1.0 - self.config.kappa),
        }


__all__ = ['ControllerConfig', 'ControlOutput', 'FiniteTimeController', 'PAPER_INERTIA']
