"""
The finite-time attitude controller as one stateful object, for one run or a batch.

:class:`FiniteTimeController` owns everything the control law needs between samples:
the maneuver clock (armed at t0, so the maneuver time is tau = t - t0), the gain schedule
mu(tau) with the kappa cap (Eq. 52), the FFT noise heuristic, the sampled-data guard, the
torque limit, the hand-over to PD and counters. The ROS controller node, the headless
simulator and the Monte Carlo batch all call :meth:`FiniteTimeController.update_t`, so
they compute the same torques.

One run (``runs=None``): the state components are Python floats (the cheap path of the
ROS node and of one headless run). A batch (``runs=N``): every component is a numpy array
over the N runs (:mod:`attitude_ftc.vec3`), the per-run state (the FFT detector's window,
the mu it froze, the cap time, the hand-over time, the saturation and invalid-input
counters) is an array too, and the same arithmetic makes run j of the batch bit-identical
to its own single run.

Modes: ``regulate`` (Eq. 35, target sigma = omega = 0), ``track`` (Eq. 51 corrected, the
reference sigma_d, omega_d, omega_d_dot given each sample) and ``pd`` (the MRP PD
baseline u = -K ds - P dw + omega^* J omega, Basilisk's MRP_Feedback without integral).

Behaviour after t_f: mu stays at its cap (kappa always caps it, kappa < 1), so the law
becomes a fixed-gain nonlinear feedback that holds the target; nothing is singular.
With ``pd_handover`` the controller instead switches to the PD law (pd_K, pd_P) for good
once the paper's residual-set indicators say the maneuver is done (Practical
Considerations): at maneuver time kappa t_f, or when the FFT heuristic fires. The switch
is latched until the next :meth:`FiniteTimeController.arm`.

Bad input: a sample whose components (state and reference) are not all finite (their
sum is not) is not acted on: zero torque, ``valid`` False, counted in ``n_invalid``; a
torque that comes out non-finite is replaced by zero the same way. The torque on the
wire is always finite.
"""
from dataclasses import dataclass, replace
import math

import numpy as np

from . import guard as guard_mod
from .constants import PAPER_INERTIA
from .dynamics import _check_inertia
from .fft_cap import FFTCapDetector
from .laws import law_t, LawGains, lyapunov_t
from .observer import DisturbanceObserver
from .schedule import CAP_REASONS, GainSchedule
from .vec3 import as_tuple, mat_as_tuple, sqrt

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
    disturbance_observer: bool = False  # estimate d and cancel it (attitude_ftc.observer)
    observer_bandwidth: float = 2.0   # [rad/s] observer poles exp(-bandwidth h), (0, 0.5/h]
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
        need(isinstance(self.disturbance_observer, bool),
             'disturbance_observer must be a boolean')
        need(_finite(self.observer_bandwidth) and self.observer_bandwidth > 0.0,
             'observer_bandwidth must be a finite number > 0 [rad/s]')
        if self.control_period > 0.0:
            need(self.observer_bandwidth <= 0.5 / self.control_period,
                 'observer_bandwidth must be <= %g rad/s (0.5 / control_period)'
                 % (0.5 / self.control_period))
        need(not self.disturbance_observer or self.control_period > 0.0,
             'disturbance_observer needs a control_period > 0 (the observer is discrete)')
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


def saturate_t(u, limit):
    """
    Apply the torque limit to the vector norm, keeping the direction.

    Returns ``(u, saturated)`` with u scaled to |u| = limit where |u| > limit > 0. One run:
    floats and a bool; a batch: arrays and a bool array (False when no run saturates). The
    controller, the controller node's cached torque and the plant node's actuator all use it.
    """
    if not limit > 0.0:
        return u, False
    n = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if isinstance(n, np.ndarray):
        sat = n > limit
        if not sat.any():
            return u, False
        f = limit / n
        return tuple(np.where(sat, c * f, c) for c in u), sat
    if n > limit:
        f = limit / n
        return (u[0] * f, u[1] * f, u[2] * f), True
    return u, False


class ControlOutput:
    """
    One sample's torque and the controller's internal state.

    Floats for one run, arrays over the runs for a batch.
    """

    __slots__ = ('u', 'mu', 'mu_dot', 'tau', 't_go', 'cap_code', 'mu_limit', 'delta_sigma',
                 'delta_omega', 'mode', 'saturated', 'valid', 'evaluated', 'gains')

    @property
    def mu_capped(self):
        return self.cap_code != 0

    @property
    def cap_reason(self):
        """Why mu stopped growing ('' while it grows): kappa, guard or fft."""
        c = self.cap_code
        return np.array(CAP_REASONS)[c] if isinstance(c, np.ndarray) else CAP_REASONS[c]

    @property
    def V(self):
        """V of Eq. 31 on the errors the law acted on (NaN where the input was invalid)."""
        ok = self.evaluated
        if ok is False:
            return math.nan
        v = lyapunov_t(self.gains, self.delta_sigma, self.delta_omega, self.mu)
        return v if ok is True else np.where(ok, v, np.nan)

    @property
    def u_norm(self):
        """|u| (N m) of the torque on the wire."""
        return _norm(self.u)

    @property
    def delta_sigma_norm(self):
        """|delta sigma|, the attitude error (MRP) the law acted on (0 if not evaluated)."""
        return _norm(self.delta_sigma)

    @property
    def delta_omega_norm(self):
        """|delta omega| (rad/s), the rate error the law acted on (0 if not evaluated)."""
        return _norm(self.delta_omega)


def _norm(v):
    """|v|: sqrt(dot(v, v)) (math.sqrt directly for floats, the same bits)."""
    n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    return math.sqrt(n2) if n2.__class__ is float else sqrt(n2)


_ZERO = (0.0, 0.0, 0.0)


class FiniteTimeController:
    """
    Stateful finite-time controller for one run or a batch.

    One run: ``runs=None``; a batch: ``runs`` runs sharing its configuration. See the module
    docstring.
    """

    def __init__(self, config=None, runs=None):
        self.config = (config or ControllerConfig()).validate()
        if runs is not None and not (isinstance(runs, int) and not isinstance(runs, bool)
                                     and runs >= 1):
            raise ValueError('runs must be an integer >= 1 (or None for one run)')
        self.runs = runs
        c = self.config
        self.J_t = mat_as_tuple(c.inertia)
        self.gains = LawGains(self.J_t, c.lam, c.k, c.t_f)
        self.observer = None
        self._set_guard()
        # The FFT heuristic runs only when it is the selected mu-cap method.
        self.fft = (FFTCapDetector(c.fft_window, c.fft_split_hz, 1.0 / c.control_period, runs)
                    if c.control_period > 0.0 and c.mu_cap == 'fft' else None)
        self.t0 = None
        self.n_updates = 0
        self.n_saturated = self._per_run(0, np.int64)
        self.n_invalid = self._per_run(0, np.int64)
        self.schedule = None
        self._maneuver_state()

    def _per_run(self, value, dtype=float):
        return value if self.runs is None else np.full(self.runs, value, dtype)

    def _maneuver_state(self):
        """Per-run state of a maneuver (NaN: not yet)."""
        self._fft_time = self._per_run(math.nan)      # when the FFT detector fired
        self._handover = self._per_run(math.nan)      # when the law switched to PD
        self._cap_time = self._per_run(math.nan)      # first sample with mu capped
        self._cap_code = self._per_run(0, np.int64)   # ... and why (schedule.CAP_REASONS)
        self._all_capped = False
        self._all_handed = False

    def _public(self, x):
        """One run: a float, or None for 'never'; a batch: the array (NaN = never)."""
        if self.runs is None:
            return None if x != x else x
        return x.copy()

    @property
    def fft_time(self):
        """Maneuver time at which the FFT detector fired."""
        return self._public(self._fft_time)

    @property
    def handover_time(self):
        """Maneuver time of the switch to PD (pd_handover)."""
        return self._public(self._handover)

    @property
    def cap_time(self):
        """Maneuver time of the first sample at which mu was capped."""
        return self._public(self._cap_time)

    @property
    def cap_code(self):
        """Why mu was first capped, as a code into schedule.CAP_REASONS (0: not yet)."""
        return self._cap_code if self.runs is None else self._cap_code.copy()

    # -- disturbance observer -----------------------------------------------------------
    def _set_guard(self):
        """(Re)build the observer of the configuration and the guard of the loop with it."""
        c = self.config
        old = self.observer
        self.observer = None
        if c.disturbance_observer:
            self.observer = DisturbanceObserver(self.J_t, c.observer_bandwidth,
                                                c.control_period, c.guard_delay, self.runs)
            self.observer.adopt(old)
        if c.guard and c.control_period > 0.0:
            self.guard_result = guard_mod.mu_limit(
                np.reshape(self.J_t, (3, 3)), c.lam, c.k, c.t_f, c.control_period,
                c.guard_margin, delay=c.guard_delay,
                observer_bandwidth=c.observer_bandwidth if self.observer else 0.0)
        else:
            self.guard_result = None

    def retune_observer(self, config):
        """
        Apply a new disturbance_observer / observer_bandwidth without re-arming.

        The estimate is kept across a bandwidth change. Returns True when the guard's mu cap
        changed with it (the caller must then re-arm: the schedule holds the old cap).
        """
        cap = self.mu_ceiling
        self.config = config.validate()
        self._set_guard()
        return self.mu_ceiling != cap

    def adopt_estimate(self, other):
        """Continue from another controller's disturbance estimate (a re-built controller)."""
        if self.observer is not None and other is not None:
            self.observer.adopt(other.observer)

    # -- maneuver clock ---------------------------------------------------------------
    @property
    def mu_ceiling(self):
        return self.guard_result.mu_cap if self.guard_result is not None else math.inf

    def arm(self, t0):
        """Start (or restart) the maneuver at time t0: tau = t - t0, fresh mu(t)."""
        self.t0 = float(t0)
        self.schedule = GainSchedule(self.config.t_f, self.config.kappa, self.mu_ceiling)
        if self.fft is not None:
            self.fft.reset()
        self._maneuver_state()

    @property
    def armed(self):
        return self.t0 is not None

    # -- the law ------------------------------------------------------------------------
    def update(self, t, sigma, omega, sigma_d=None, omega_d=None, omega_d_dot=None):
        """Torque for the measured state at time t (one run; numpy or sequences in)."""
        ref = None
        if sigma_d is not None:
            ref = (as_tuple(sigma_d), as_tuple(omega_d if omega_d is not None else _ZERO),
                   as_tuple(omega_d_dot if omega_d_dot is not None else _ZERO))
        out = self.update_t(float(t), as_tuple(sigma), as_tuple(omega), ref)
        out.u = np.array(out.u)
        return out

    def update_t(self, t, sigma, omega, ref=None):
        """
        Compute the torque for the measured state at time t (the same t for every run).

        ``sigma``, ``omega`` and ``ref`` = (sigma_d, omega_d, omega_d_dot) or None are tuples of
        floats (one run) or of arrays over the runs (a batch).
        """
        if self.t0 is None:
            self.arm(t)
        c = self.config
        g = self.gains
        one = self.runs is None
        self.n_updates += 1
        tau = t - self.t0
        pd = self._handed_over(tau) if c.pd_handover else False
        mu, mu_dot, code = self.schedule.evaluate(tau)
        if not self._all_capped and (code.__class__ is not int or code):
            self._note_cap(tau, code)
        out = ControlOutput()
        out.gains = g
        out.tau = tau
        out.t_go = c.t_f - tau
        out.mu, out.mu_dot, out.cap_code = mu, mu_dot, code
        out.mu_limit = self.mu_ceiling
        out.mode = ('pd' if pd is True else c.mode if pd is False
                    else np.where(pd, 'pd', c.mode))
        tot = sigma[0] + sigma[1] + sigma[2] + omega[0] + omega[1] + omega[2]
        if ref is not None:
            for v in ref:
                tot = tot + v[0] + v[1] + v[2]
        if one:
            ok = math.isfinite(tot)
            if not ok:
                self.n_invalid += 1
                out.valid = out.evaluated = out.saturated = False
                out.u = out.delta_sigma = out.delta_omega = _ZERO
                if self.observer is not None:       # no measurement; zero torque sent
                    self.observer.estimate_t(t, omega, False)
                    self.observer.applied_t(_ZERO)
                return out
        else:
            ok = np.isfinite(tot)
            if ok.all():
                ok = True
        out.evaluated = ok
        if pd is True or pd is False:
            u, ds, dw = law_t(g, 'pd' if pd else c.mode, c.pd_K, c.pd_P, sigma, omega, ref,
                              mu, mu_dot)
        else:                           # a batch in which only some runs handed over
            u, ds, dw = law_t(g, c.mode, c.pd_K, c.pd_P, sigma, omega, ref, mu, mu_dot)
            u_pd = law_t(g, 'pd', c.pd_K, c.pd_P, sigma, omega, ref, mu, mu_dot)[0]
            u = tuple(np.where(pd, a, b) for a, b in zip(u_pd, u))
        if ok is not True:
            ds = tuple(np.where(ok, x, 0.0) for x in ds)
            dw = tuple(np.where(ok, x, 0.0) for x in dw)
        out.delta_sigma = ds
        out.delta_omega = dw
        obs = self.observer
        if obs is not None:             # cancel the estimated disturbance (observer.py)
            dh = obs.estimate_t(t, omega, ok)
            u = (u[0] - dh[0], u[1] - dh[1], u[2] - dh[2])
        if self.fft is not None:
            fired = self.fft.update(_norm(dw), ok)
            if fired is not None:
                if one:
                    self._fft_time = tau
                    self.schedule.freeze(mu)
                else:
                    self._fft_time[fired] = tau
                    self.schedule.freeze(mu, fired)
        tot = u[0] + u[1] + u[2]
        if one:
            good = math.isfinite(tot)
            if not good:
                self.n_invalid += 1
                u = _ZERO
        else:
            good = ok & np.isfinite(tot)
            if good.all():
                good = True
            else:
                self.n_invalid += ~good
                u = tuple(np.where(good, x, 0.0) for x in u)
        out.valid = good
        sat = False
        if c.torque_limit > 0.0:
            u, sat = saturate_t(u, c.torque_limit)
            if sat is not False:
                self.n_saturated += sat
        out.saturated = sat
        out.u = u
        if obs is not None:
            obs.applied_t(u)
        return out

    def _handed_over(self, tau):
        """
        Latch the hand-over to PD (at kappa t_f or once the FFT fired).

        Returns True where handed over (a bool, or for a batch a bool array while only some runs
        are).
        """
        c = self.config
        h = self._handover
        if self.runs is None:
            if h != h and (tau >= c.kappa * c.t_f or self._fft_time == self._fft_time):
                self._handover = h = tau
            return h == h
        if self._all_handed:
            return True
        new = np.isnan(h) & ((tau >= c.kappa * c.t_f) | ~np.isnan(self._fft_time))
        if new.any():
            h[new] = tau
        done = ~np.isnan(h)
        if done.all():
            self._all_handed = True
            return True
        return done if done.any() else False

    def _note_cap(self, tau, code):
        """Remember the first sample at which mu is capped, and why."""
        if not isinstance(code, np.ndarray):
            if not code:
                return
            if self.runs is None:
                self._cap_time, self._cap_code, self._all_capped = tau, code, True
                return
        new = (self._cap_code == 0) & (code != 0)
        if new.any():
            self._cap_time[new] = tau
            self._cap_code[new] = np.broadcast_to(code, new.shape)[new]
            self._all_capped = bool(np.all(self._cap_code != 0))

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
            'disturbance_estimate': (None if self.observer is None
                                     else self.observer.estimate),
        }


__all__ = ['ControllerConfig', 'ControlOutput', 'FiniteTimeController', 'MODES', 'MU_CAPS',
           'saturate_t']
