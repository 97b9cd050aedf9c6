"""Headless closed-loop simulator (no ROS) and its command line.

Two ways to close the loop:

* ``sampled`` (the ROS loop's semantics): every h seconds the estimator samples the
  truth, the controller computes one torque, and the plant integrates [t_i, t_i + h) with
  that torque held (zero-order hold, no extra delay). Attitudes go through the same
  quaternion conversions as on the ROS wire (plant -> estimator -> controller), so the
  ROS loop in lockstep reproduces this trajectory to round-off.
* ``continuous`` (as the paper computed its figures): the law is evaluated inside an
  adaptive 8th-order Runge-Kutta integrator (scipy DOP853), the integration is split at
  the mu-cap time, and the results are sampled every h for output. Perfect measurements
  only; the guard is off (there is no sample period).

``python -m attitude_ftc.simulate --scenario fig2_disturbance`` runs a scenario, prints a summary
table and writes log-scale plots of |sigma|, |omega| and |u| (PNG).
"""
import argparse
import math
import os
import sys

import numpy as np

from . import scenarios as scen_mod
from .control import FiniteTimeController
from .dynamics import RigidBody
from .laws import lyapunov_t, regulation_torque_t, tracking_errors_t, tracking_torque_t
from .mrp import from_quat_t, to_quat_t
from .reference import TorqueFreeReference
from .sensors import NoiseModel, apply_noise_t
from .vec3 import as_tuple

MACHINE_ZERO = 2.2e-16     # the paper: values below this are zero and not plotted


def wire_t(sigma):
    """What an MRP becomes after a trip through geometry_msgs/Quaternion."""
    return from_quat_t(to_quat_t(sigma))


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


def _reference(scn):
    if scn.reference is None:
        return None
    return TorqueFreeReference(scn.inertia, scn.reference[0], scn.reference[1], scn.h,
                               scn.substeps)


def simulate_sampled(scn, seed=None, guard=True, controller=None, estimator=None):
    """Sampled-data loop at h = scn.h; see the module docstring.

    ``estimator``: None for the scenario's own noise model (or perfect measurements), or
    an object with ``estimate_t(t, sigma, omega)`` from :mod:`attitude_ftc.estimators`
    (e.g. the MEKF), fed the decoded truth every sample."""
    cfg = scn.controller.replace(control_period=scn.h, guard=guard)
    ctl = controller or FiniteTimeController(cfg)
    body = RigidBody(scn.inertia)
    ref = _reference(scn)
    noise = None
    if scn.noisy:
        noise = NoiseModel(scn.attitude_std, scn.rate_std,
                           scn.seed if seed is None else seed)
    n = int(round(scn.duration / scn.h))
    h = scn.h
    sigma = wire_t(as_tuple(scn.sigma0))          # the plant's state is what it publishes
    omega = as_tuple(scn.omega0)
    d = as_tuple(scn.disturbance)
    z = noise.block(n + 1) if noise is not None else None
    # Samples are appended to lists and turned into arrays once at the end (a numpy row
    # assignment per quantity and step cost more than the loop's arithmetic).
    S, W, U, MU, V = [], [], [], [], []
    DS, DW, SD = ([], [], []) if ref is not None else (None, None, None)
    update, step = ctl.update_t, body.step_t
    cap_time = None
    cap_reason = ''
    diverged = None
    for i in range(n + 1):
        t = i * h
        sm = wire_t(sigma)                            # estimator decodes the truth
        wm = omega
        if estimator is not None:
            sm, wm = estimator.estimate_t(t, sm, wm)
        elif noise is not None:
            sm, wm = apply_noise_t(sm, wm, z[i], noise.attitude_std, noise.rate_std)
        sm = wire_t(sm)                               # controller decodes the estimate
        if ref is not None:
            sd, wd, wdd = ref.state_t(t)
            r = (wire_t(sd), wd, wdd)
            SD.append(sd)
            ds, dw, _ = tracking_errors_t(sigma, omega, sd, wd)
            DS.append(ds)
            DW.append(dw)
        else:
            r = None
        out = update(t, sm, wm, r)
        u = out.u
        if cap_time is None and out.mu_capped:
            cap_time, cap_reason = out.tau, out.cap_reason
        S.append(sigma)
        W.append(omega)
        U.append(u)
        MU.append(out.mu)
        V.append(out.V)
        if i < n:
            sigma, omega = step(sigma, omega, (u[0] + d[0], u[1] + d[1], u[2] + d[2]), h,
                                scn.substeps)
            if not all(map(math.isfinite, sigma + omega)):
                diverged = t + h      # e.g. no guard at 100 Hz: the rest is undefined
                break
    if diverged is not None:
        nan3 = (math.nan,) * 3
        for lst, fill in ((S, nan3), (W, nan3), (U, nan3), (MU, math.nan), (V, math.nan),
                          (DS, nan3), (DW, nan3), (SD, nan3)):
            if lst is not None:
                lst.extend([fill] * (n + 1 - len(lst)))
    S, W, U, MU, V = (np.array(x, dtype=float) for x in (S, W, U, MU, V))
    if ref is not None:
        DS, DW, SD = (np.array(x, dtype=float) for x in (DS, DW, SD))
    else:
        DS, DW = S.copy(), W.copy()
    t = np.arange(n + 1) * h
    res = Result(scn, 'sampled %g Hz%s' % (1.0 / h, ', guard' if guard else ''), t, S, W,
                 U, MU, V, DS, DW, SD, cap_time, cap_reason, ctl.fft_time,
                 ctl.guard_result)
    res.diverged = diverged        # time at which the state became non-finite, or None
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
    body = RigidBody(scn.inertia)
    d = as_tuple(scn.disturbance)
    tracking = scn.reference is not None and cfg.mode == 'track'
    zero = (0.0, 0.0, 0.0)

    # Tracking is integrated in error coordinates (delta-sigma, delta-omega, sigma_d,
    # omega_d) with the exact error dynamics of Eqs. 48-49, so the integrator's relative
    # tolerance applies to the vanishing errors themselves rather than to O(1) attitudes
    # and rates whose difference would drown in their round-off. The plant state is
    # recovered as sigma = ds (x) sigma_d, omega = dw + C(ds) omega_d.
    from .laws import tracking_torque_from_errors_t
    from .mrp import compose_t, dcm_vec_t, kinematics_t
    from .vec3 import cross

    def torque(t, x):
        """(u, ds, dw, mu, extras); for tracking x = (ds, dw, sigma_d, omega_d)."""
        mu, mu_dot, _ = sch.evaluate(t)
        if tracking:
            ds = (x[0], x[1], x[2])
            dw = (x[3], x[4], x[5])
            sd = (x[6], x[7], x[8])
            wd = (x[9], x[10], x[11])
            wdd = body.derivative_t(sd, wd, zero)[1]
            wdb = dcm_vec_t(ds, wd)
            w = (dw[0] + wdb[0], dw[1] + wdb[1], dw[2] + wdb[2])
            u = tracking_torque_from_errors_t(g, ds, dw, w, wdb, wdd, mu, mu_dot)
            return u, ds, dw, mu, (w, wdb, wdd)
        ds = (x[0], x[1], x[2])
        dw = (x[3], x[4], x[5])
        return regulation_torque_t(g, ds, dw, mu, mu_dot), ds, dw, mu, None

    def f(t, x):
        u, s, w, _, ex = torque(t, x)
        if tracking:
            # Eq. 48/49: ds_dot = g(ds) dw,
            # dw_dot = J^-1(-w^* J w + u + d) + dw^* C(ds) w_d - C(ds) w_d_dot
            w_abs, wdb, wdd = ex
            wdot = body.derivative_t(s, w_abs, (u[0] + d[0], u[1] + d[1], u[2] + d[2]))[1]
            tr = cross(w, wdb)
            cwdd = dcm_vec_t(s, wdd)
            dwdot = (wdot[0] + tr[0] - cwdd[0], wdot[1] + tr[1] - cwdd[1],
                     wdot[2] + tr[2] - cwdd[2])
            rs, rw = body.derivative_t((x[6], x[7], x[8]), (x[9], x[10], x[11]), zero)
            return (*kinematics_t(s, w), *dwdot, *rs, *rw)
        sd, wd = body.derivative_t(s, w, (u[0] + d[0], u[1] + d[1], u[2] + d[2]))
        return (*sd, *wd)

    if tracking:
        from .laws import tracking_errors_t
        ds0, dw0, _ = tracking_errors_t(as_tuple(scn.sigma0), as_tuple(scn.omega0),
                                        as_tuple(scn.reference[0]), as_tuple(scn.reference[1]))
        x0 = (list(ds0) + list(dw0) + list(as_tuple(scn.reference[0]))
              + list(as_tuple(scn.reference[1])))
    else:
        x0 = list(as_tuple(scn.sigma0)) + list(as_tuple(scn.omega0))
    n = int(round(scn.duration / scn.h))
    t_out = np.arange(n + 1) * scn.h
    t_cap = sch.t_kappa
    breaks = [0.0] + [b for b in (t_cap,) if 0.0 < b < scn.duration] + [scn.duration]
    X = np.empty((n + 1, len(x0)))
    nfev = 0
    for a, b in zip(breaks[:-1], breaks[1:]):
        sel = (t_out >= a - 1e-12) & (t_out <= b + 1e-12)
        sol = solve_ivp(f, (a, b), x0, method=method, rtol=rtol, atol=atol,
                        t_eval=t_out[sel])
        if not sol.success:
            raise RuntimeError('integration failed: %s' % sol.message)
        X[sel] = sol.y.T
        x0 = sol.y[:, -1] if sol.t[-1] == b else solve_ivp(
            f, (a, b), x0, method=method, rtol=rtol, atol=atol).y[:, -1]
        nfev += sol.nfev
    U = np.empty((n + 1, 3))
    DS = np.empty((n + 1, 3))
    DW = np.empty((n + 1, 3))
    MU = np.empty(n + 1)
    V = np.empty(n + 1)
    W = np.empty((n + 1, 3))
    for i, t in enumerate(t_out):
        u, ds, dw, mu, ex = torque(t, X[i])
        W[i] = ex[0] if tracking else dw
        U[i], DS[i], DW[i], MU[i] = u, ds, dw, mu
        V[i] = lyapunov_t(g, ds, dw, mu)
    if tracking:
        from .mrp import shadow_t
        S = np.array([shadow_t(compose_t(tuple(X[i, :3]), tuple(X[i, 6:9])))
                      for i in range(n + 1)])
        SD = np.array([shadow_t(tuple(X[i, 6:9])) for i in range(n + 1)])
    else:
        S, SD = X[:, :3], None
    res = Result(scn, 'continuous (%s, rtol %g)' % (method, rtol), t_out, S, W, U,
                 MU, V, DS, DW, SD,
                 t_cap if t_cap < scn.duration else None, 'kappa', None, None)
    res.nfev = nfev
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
