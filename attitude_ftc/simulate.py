"""Headless closed-loop simulator (no ROS): the sampled loop and the continuous-time
loop of the paper, and their command line.

Two ways to close the loop:

* ``sampled`` (the ROS loop's semantics, :func:`closed_loop`): every h seconds the
  estimator samples the truth, the controller computes one torque, and the plant
  integrates [t_i, t_i + h) with that torque held (zero-order hold, no extra delay).
  Attitudes go through the same quaternion round trip as on the ROS wire (plant ->
  estimator -> controller, reference -> controller), so the ROS loop in lockstep
  reproduces this trajectory to round-off. :func:`simulate_sampled` runs it for one run
  (Python floats); :func:`attitude_ftc.montecarlo.simulate_batch` runs the very same loop
  for a batch of runs (numpy arrays over the runs), bit-identical run by run.
* ``continuous`` (as the paper computed its figures): the law is evaluated inside an
  adaptive 8th-order Runge-Kutta integrator (scipy DOP853), the integration is split at
  the mu-cap time kappa t_f, and the results are sampled every h for output. Perfect
  measurements only; the guard is off (there is no sample period).

``python -m attitude_ftc.simulate --scenario fig2_disturbance`` runs a scenario, prints a summary
table and writes log-scale plots of |sigma|, |omega| and |u| (PNG).
"""
import argparse
import math
import os
import sys

import numpy as np

from . import scenarios as scen_mod
from .constants import MACHINE_ZERO
from .control import FiniteTimeController
from .dynamics import RigidBody
from .estimators import PaperNoiseEstimator
from .laws import (lyapunov_t, regulation_torque_t, tracking_errors_t,
                   tracking_torque_from_errors_t)
from .mrp import compose_t, dcm_vec_t, kinematics_t, shadow_t
from .quaternion import wire_t
from .reference import TorqueFreeReference
from .schedule import CAP_REASONS
from .vec3 import as_tuple, cross


def closed_loop(n, h, substeps, plant, controller, sigma, omega, disturbance, estimator,
                reference, record):
    """The sampled-data loop over the samples i = 0..n at t = i h (see the module
    docstring), for one run (every component a float) or a batch (arrays over the runs,
    with a batch ``controller`` and ``plant``, and a batch ``estimator`` if any).

    ``plant`` a :class:`RigidBody`, ``controller`` a :class:`FiniteTimeController`,
    (``sigma``, ``omega``) the plant's initial state, ``disturbance`` the constant body
    torque, ``estimator`` an object with ``estimate_t(t, sigma, omega)`` fed the decoded
    truth (None: perfect measurements), ``reference`` one with ``state_t(t)`` (None:
    regulation). ``record(sigma, omega, out, ds, dw, sigma_d)`` sees every sample in
    turn: the true state, the :class:`~attitude_ftc.control.ControlOutput`, the true
    tracking errors (the state itself without a reference) and the reference attitude
    (or None). Returns the time at which the state became non-finite (every run's), or
    None."""
    d = disturbance
    update = controller.update_t
    step = plant.step_t
    estimate = estimator.estimate_t if estimator is not None else None
    one = not isinstance(sigma[0], np.ndarray)      # one run: floats
    sd = None
    for i in range(n + 1):
        t = i * h
        sm, wm = wire_t(sigma), omega                # the estimator decodes the truth
        if estimate is not None:
            sm, wm = estimate(t, sm, wm)
        sm = wire_t(sm)                              # the controller decodes the estimate
        if reference is not None:
            sd, wd, wdd = reference.state_t(t)
            out = update(t, sm, wm, (wire_t(sd), wd, wdd))
            ds, dw, _ = tracking_errors_t(sigma, omega, sd, wd)
        else:
            out = update(t, sm, wm, None)
            ds, dw = sigma, omega
        record(sigma, omega, out, ds, dw, sd)
        if i < n:
            u = out.u
            sigma, omega = step(sigma, omega, (u[0] + d[0], u[1] + d[1], u[2] + d[2]), h,
                                substeps)
            tot = sigma[0] + sigma[1] + sigma[2] + omega[0] + omega[1] + omega[2]
            if not (math.isfinite(tot) if one else np.isfinite(tot).any()):
                return t + h      # e.g. no guard at 100 Hz: the rest is undefined
    return None


def reference_of(scn):
    """The scenario's reference trajectory (Eq. 54, its own J), or None."""
    if scn.reference is None:
        return None
    return TorqueFreeReference(scn.reference_body_inertia, scn.reference[0],
                               scn.reference[1], scn.h, scn.substeps)


def _format_inertia(J):
    return '[%s]' % ', '.join('[%s]' % ', '.join('%.6g' % x for x in J[i:i + 3])
                              for i in (0, 3, 6))


class Result:
    """Time histories of one run (arrays over the sample times t)."""

    def __init__(self, scenario, mode, t, sigma, omega, u, mu, V, dsigma, domega,
                 sigma_d=None, cap_time=None, cap_reason='', fft_time=None, guard=None):
        self.scenario = scenario
        self.mode = mode
        self.t = t
        self.sigma = sigma
        self.omega = omega
        self.u = u
        self.mu = mu
        self.V = V
        self.dsigma = dsigma
        self.domega = domega
        self.sigma_d = sigma_d
        self.cap_time = cap_time
        self.cap_reason = cap_reason
        self.fft_time = fft_time
        self.guard = guard
        self.diverged = None
        self.handover_time = None      # maneuver time of the switch to PD (pd_handover)

    def norms(self):
        return (np.linalg.norm(self.dsigma, axis=1), np.linalg.norm(self.domega, axis=1),
                np.linalg.norm(self.u, axis=1))

    def at(self, time):
        """Index of the sample nearest ``time``."""
        return int(np.argmin(np.abs(self.t - time)))

    def first_below(self, tol):
        """First time after which |ds| and |dw| both stay below tol (None if never)."""
        ns, nw, _ = self.norms()
        bad = np.nonzero((ns >= tol) | (nw >= tol))[0]
        if bad.size == 0:
            return float(self.t[0])
        if bad[-1] + 1 >= self.t.size:
            return None
        return float(self.t[bad[-1] + 1])

    def summary(self, times=(0.0, 5.0, 10.0, 15.0, 20.0, 22.0, 25.0, 29.0, 30.0), last=10.0):
        ns, nw, nu = self.norms()
        rows = []
        for tt in times:
            if tt <= self.t[-1] + 1e-9:
                i = self.at(tt)
                rows.append((float(self.t[i]), ns[i], nw[i], nu[i], float(self.mu[i])))
        tail = self.t >= self.t[-1] - last - 1e-9
        return {
            'rows': rows,
            'peak_torque': float(nu.max()),
            'mean_torque': float(nu.mean()),
            'mean_torque_last': float(nu[tail].mean()),
            'rms_dsigma_last': float(np.sqrt(np.mean(ns[tail] ** 2))),
            'rms_domega_last': float(np.sqrt(np.mean(nw[tail] ** 2))),
            'cap_time': self.cap_time,
            'cap_reason': self.cap_reason,
            'below_1e-14': self.first_below(1e-14),
        }

    def format_summary(self, times=None):
        s = self.summary() if times is None else self.summary(times=times)
        err = 'delta-' if self.scenario.reference is not None else ''
        lines = ['%s [%s]' % (self.scenario.description, self.mode),
                 '%8s %14s %14s %14s %10s' % ('t [s]', '|%ssigma|' % err,
                                              '|%somega|' % err, '|u| [N m]', 'mu')]
        for t, a, b, c, m in s['rows']:
            lines.append('%8.2f %14.4e %14.4e %14.4e %10.4g' % (t, a, b, c, m))
        scn = self.scenario
        Jp, Jc, Jr = scn.plant_inertia, scn.controller_inertia, scn.reference_body_inertia
        tracked = scn.reference is not None
        if Jp == Jc and (Jr == Jc or not tracked):
            lines.append('inertia [kg m^2]: plant = controller%s = %s' % (
                ' = reference' if tracked else '', _format_inertia(Jp)))
        else:
            lines.append('inertia [kg m^2] (model mismatch): plant %s, controller %s%s' % (
                _format_inertia(Jp), _format_inertia(Jc),
                ', reference %s' % _format_inertia(Jr) if tracked else ''))
        lines.append('mu capped at t = %s s (%s)' % (
            '%.3f' % s['cap_time'] if s['cap_time'] is not None else 'never',
            s['cap_reason'] or '-'))
        if self.guard is not None:
            lines.append('sampled-data guard: mu_critical = %.4g, cap = %.4g (h = %g s)'
                         % (self.guard.mu_critical, self.guard.mu_cap, self.guard.h))
        lines.append('peak |u| = %.4g N m, mean |u| = %.4g N m, mean |u| over last 10 s = '
                     '%.4g N m' % (s['peak_torque'], s['mean_torque'], s['mean_torque_last']))
        lines.append('rms over last 10 s: |%ssigma| = %.3e, |%somega| = %.3e rad/s'
                     % (err, s['rms_dsigma_last'], err, s['rms_domega_last']))
        b = s['below_1e-14']
        lines.append('errors below 1e-14 from t = %s s' % ('%.2f' % b if b is not None
                                                            else 'never'))
        return '\n'.join(lines)


def simulate_sampled(scn, seed=None, guard=True, controller=None, estimator=None):
    """One run of the sampled-data loop at h = scn.h (:func:`closed_loop`).

    ``seed`` overrides the scenario's noise seed; ``controller`` a fresh
    :class:`FiniteTimeController` to use (e.g. to read its state afterwards);
    ``estimator``: None for the scenario's own noise model (or perfect measurements), or
    an object with ``estimate_t(t, sigma, omega)`` from :mod:`attitude_ftc.estimators`
    (e.g. the MEKF), fed the decoded truth every sample."""
    cfg = scn.controller.replace(control_period=scn.h, guard=guard)
    ctl = controller or FiniteTimeController(cfg)
    if estimator is None and scn.noisy:
        estimator = PaperNoiseEstimator(scn.attitude_std, scn.rate_std,
                                        scn.seed if seed is None else seed)
    n = int(round(scn.duration / scn.h))
    h = scn.h
    # The samples are appended to lists as they come and turned into arrays once at the
    # end (a numpy row assignment per quantity and step cost more than the loop's
    # arithmetic; a new tuple per sample would cost the garbage collector).
    S, W, U, MU, V, DS, DW, SD = ([] for _ in range(8))
    tracking = scn.reference is not None

    def record(sigma, omega, out, ds, dw, sd):
        S.append(sigma)
        W.append(omega)
        U.append(out.u)
        MU.append(out.mu)
        V.append(out.V)
        if tracking:
            DS.append(ds)
            DW.append(dw)
            SD.append(sd)

    diverged = closed_loop(n, h, scn.substeps, RigidBody(scn.plant_inertia), ctl,
                           wire_t(as_tuple(scn.sigma0)),   # the plant's state is what it
                           as_tuple(scn.omega0),           # publishes
                           as_tuple(scn.disturbance), estimator, reference_of(scn), record)
    fill = [(np.nan,) * 3] * (n + 1 - len(S))           # NaN after a divergence
    nans = [np.nan] * len(fill)
    S, W, U = (np.array(x + fill, dtype=float) for x in (S, W, U))
    MU, V = (np.array(x + nans, dtype=float) for x in (MU, V))
    if tracking:
        DS, DW, SD = (np.array(x + fill, dtype=float) for x in (DS, DW, SD))
    else:
        DS, DW, SD = S.copy(), W.copy(), None
    t = np.arange(n + 1) * h
    res = Result(scn, 'sampled %g Hz%s' % (1.0 / h, ', guard' if guard else ''), t, S, W,
                 U, MU, V, DS, DW, SD, ctl.cap_time, CAP_REASONS[ctl.cap_code], ctl.fft_time,
                 ctl.guard_result)
    res.diverged = diverged        # time at which the state became non-finite, or None
    res.handover_time = ctl.handover_time
    return res


def simulate_continuous(scn, rtol=1e-12, atol=1e-20, method='DOP853'):
    """The law inside an adaptive integrator (the paper's continuous-time figures)."""
    from scipy.integrate import solve_ivp
    if scn.noisy:
        raise ValueError('continuous mode simulates perfect measurements only')
    cfg = scn.controller.replace(control_period=0.0, guard=False)
    ctl = FiniteTimeController(cfg)
    ctl.arm(0.0)
    g = ctl.gains
    sch = ctl.schedule
    body = RigidBody(scn.plant_inertia)
    ref_body = RigidBody(scn.reference_body_inertia)
    d = as_tuple(scn.disturbance)
    tracking = scn.reference is not None and cfg.mode == 'track'
    zero = (0.0, 0.0, 0.0)

    # Tracking is integrated in error coordinates (delta-sigma, delta-omega, sigma_d,
    # omega_d) with the exact error dynamics of Eqs. 48-49, so the integrator's relative
    # tolerance applies to the vanishing errors themselves rather than to O(1) attitudes
    # and rates whose difference would drown in their round-off. The plant state is
    # recovered as sigma = ds (x) sigma_d, omega = dw + C(ds) omega_d.
    def torque(mu, mu_dot, x):
        """(u, ds, dw, omega, extras) for the state x (for tracking x = (ds, dw, sigma_d,
        omega_d)): components floats, or arrays over the output samples."""
        if tracking:
            ds = (x[0], x[1], x[2])
            dw = (x[3], x[4], x[5])
            sd = (x[6], x[7], x[8])
            wd = (x[9], x[10], x[11])
            wdd = ref_body.derivative_t(sd, wd, zero)[1]
            wdb = dcm_vec_t(ds, wd)
            w = (dw[0] + wdb[0], dw[1] + wdb[1], dw[2] + wdb[2])
            u = tracking_torque_from_errors_t(g, ds, dw, w, wdb, wdd, mu, mu_dot)
            return u, ds, dw, w, (wdb, wdd)
        ds = (x[0], x[1], x[2])
        dw = (x[3], x[4], x[5])
        return regulation_torque_t(g, ds, dw, mu, mu_dot), ds, dw, dw, None

    def f(t, x):
        mu, mu_dot, _ = sch.evaluate(t)
        u, s, w, w_abs, ex = torque(mu, mu_dot, x)
        if tracking:
            # Eq. 48/49: ds_dot = g(ds) dw,
            # dw_dot = J^-1(-w^* J w + u + d) + dw^* C(ds) w_d - C(ds) w_d_dot
            wdb, wdd = ex
            wdot = body.derivative_t(s, w_abs, (u[0] + d[0], u[1] + d[1], u[2] + d[2]))[1]
            tr = cross(w, wdb)
            cwdd = dcm_vec_t(s, wdd)
            dwdot = (wdot[0] + tr[0] - cwdd[0], wdot[1] + tr[1] - cwdd[1],
                     wdot[2] + tr[2] - cwdd[2])
            rs, rw = ref_body.derivative_t((x[6], x[7], x[8]), (x[9], x[10], x[11]),
                                           zero)
            return (*kinematics_t(s, w), *dwdot, *rs, *rw)
        sd, wd = body.derivative_t(s, w, (u[0] + d[0], u[1] + d[1], u[2] + d[2]))
        return (*sd, *wd)

    if tracking:
        ds0, dw0, _ = tracking_errors_t(as_tuple(scn.sigma0), as_tuple(scn.omega0),
                                        as_tuple(scn.reference[0]), as_tuple(scn.reference[1]))
        x0 = (list(ds0) + list(dw0) + list(as_tuple(scn.reference[0]))
              + list(as_tuple(scn.reference[1])))
    else:
        x0 = list(as_tuple(scn.sigma0)) + list(as_tuple(scn.omega0))
    n = int(round(scn.duration / scn.h))
    t_out = np.arange(n + 1) * scn.h
    end = float(t_out[-1])
    t_cap = sch.t_kappa
    # Integrate [0, kappa t_f) and [kappa t_f, end] separately (mu_dot jumps to 0 at the
    # cap). Every output time belongs to exactly one segment, a <= t < b (the last one
    # a <= t <= end), so it lies inside the span the solver is given, however the grid
    # i h falls around kappa t_f; each segment also evaluates its end b, the next one's
    # initial state.
    breaks = [0.0] + ([t_cap] if 0.0 < t_cap < end else []) + [end]
    X = np.full((n + 1, len(x0)), np.nan)
    nfev = 0
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        last = k == len(breaks) - 2
        sel = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        t_eval = t_out[sel]
        if not (t_eval.size and t_eval[-1] == b):
            t_eval = np.append(t_eval, b)
        sol = solve_ivp(f, (a, b), x0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError('integration failed: %s' % sol.message)
        X[sel] = sol.y.T[:np.count_nonzero(sel)]
        x0 = sol.y[:, -1]
        nfev += sol.nfev
    # the outputs: the same kernels on arrays over the samples (the same bits as one
    # sample at a time)
    MU, MU_DOT = np.array([sch.evaluate(t)[:2] for t in t_out]).T
    x = tuple(np.ascontiguousarray(c) for c in X.T)
    u, ds, dw, w, _ = torque(MU, MU_DOT, x)
    V = lyapunov_t(g, ds, dw, MU)
    U, DS, DW, W = (np.stack(v, axis=-1) for v in (u, ds, dw, w))
    if tracking:
        S = np.stack(shadow_t(compose_t(x[0:3], x[6:9])), axis=-1)
        SD = np.stack(shadow_t(x[6:9]), axis=-1)
    else:
        S, SD = X[:, :3], None
    res = Result(scn, 'continuous (%s, rtol %g)' % (method, rtol), t_out, S, W, U,
                 MU, V, DS, DW, SD,
                 t_cap if t_cap < scn.duration else None, 'kappa', None, None)
    res.nfev = nfev
    res.breaks = breaks
    res.omega_d = X[:, 9:12].copy() if tracking else None
    return res


def simulate(scenario, sampled=True, seed=None, guard=True, **kw):
    """Run a scenario (a :class:`Scenario` or its name) and return a :class:`Result`."""
    scn = scen_mod.get(scenario) if isinstance(scenario, str) else scenario
    if sampled:
        return simulate_sampled(scn, seed=seed, guard=guard, **kw)
    return simulate_continuous(scn, **kw)


def plot(results, path, title=None):
    """Paper-style log plots of |sigma|, |omega|, |u| (values < 2.2e-16 not shown)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    labels = ('|delta sigma|', '|delta omega| [rad/s]', '|u| [N m]')
    for res in results:
        for ax, y in zip(axes, res.norms()):
            yy = np.where(y < MACHINE_ZERO, np.nan, y)
            ax.semilogy(res.t, yy, lw=1.0, label='%s %s' % (res.scenario.name, res.mode))
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.grid(True, which='both', alpha=0.3)
    axes[-1].set_xlabel('t [s]')
    axes[0].legend(fontsize=7)
    fig.suptitle(title or results[0].scenario.description, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    p = argparse.ArgumentParser(prog='python -m attitude_ftc.simulate', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='fig1_regulation', choices=sorted(scen_mod.SCENARIOS))
    p.add_argument('--continuous', action='store_true',
                   help='law inside an adaptive integrator (as the paper); default sampled')
    p.add_argument('--both', action='store_true', help='continuous and sampled side by side')
    p.add_argument('--no-guard', action='store_true', help='disable the sampled-data mu cap')
    p.add_argument('--seed', type=int, default=None, help='noise seed (noisy scenarios)')
    p.add_argument('--duration', type=float, default=None, help='[s] simulated time')
    p.add_argument('--out', default='out', help='directory for the PNG plot')
    p.add_argument('--times', default=None,
                   help='comma-separated times [s] for the summary table '
                        '(default 0,5,10,15,20,22,25,29,30)')
    p.add_argument('--no-plot', action='store_true')
    a = p.parse_args(argv)
    scn = scen_mod.get(a.scenario)
    if a.duration is not None:
        scn = scn.replace(duration=a.duration)
    runs = []
    if a.both or a.continuous:
        if scn.noisy:
            print('note: %s is noisy; continuous mode needs perfect measurements, skipped'
                  % scn.name, file=sys.stderr)
        else:
            runs.append(simulate(scn, sampled=False))
    if a.both or not a.continuous:
        runs.append(simulate(scn, sampled=True, seed=a.seed, guard=not a.no_guard))
    times = None
    if a.times:
        try:
            times = tuple(float(x) for x in a.times.split(','))
        except ValueError:
            p.error('--times takes numbers separated by commas, got %r' % a.times)
    for r in runs:
        print(r.format_summary(times))
        print()
    if not a.no_plot and runs:
        os.makedirs(a.out, exist_ok=True)
        path = plot(runs, os.path.join(a.out, '%s.png' % scn.name))
        print('plot: %s' % path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
