"""
The continuous-time closed loop (the paper's figures): the law inside an adaptive integrator.

Perfect measurements, no sample period (the guard is off), the law evaluated at every
stage of the integrator. What it shares with the sampled loop of :mod:`attitude_ftc.simulate`
and the ROS nodes, so that both take the same route:

* **The MRP set.** The controller sees the short-rotation set, |sigma| <= 1 (and
  |delta sigma| <= 1 when tracking), as after the quaternion wire with q_w >= 0. The law
  is not invariant under the switch to the shadow set (its sigma terms change sign for
  the same rotation), so the torque jumps where |sigma| crosses 1. The integration is
  stopped there by a terminal event on |sigma|^2 = 1 (located by the solver's root
  finder on its dense output) and restarted on the shadow set -sigma / |sigma|^2: each
  piece is smooth, and the jump is where the plant crosses, not somewhere inside a step.
  When tracking, delta sigma and the reference's sigma_d (which does not enter the law)
  switch the same way; a start with |sigma(0)| > 1 begins on its shadow set.
* **The mu cap.** The integration is split at kappa t_f, where mu_dot jumps to 0.
  Before it the law is integrated with ``method`` (default DOP853, 8th order, explicit),
  after it with ``capped_method`` (default Radau, the L-stable 5th-order implicit
  Radau IIA) and the exact Jacobian of the same right-hand side (complex-step
  differentiation of the kernels: no truncation error, no second copy of the
  equations). Once mu is capped the loop is a fixed-gain feedback whose eigenvalues grow
  like mu^2: about -6e5 /s at kappa = 0.999, where an explicit method is held to steps
  of about 10 us by its stability limit whatever the tolerance asks (DOP853: 7e6
  evaluations for the 6 s past the cap of Fig. 1 run to 1.2 t_f); the implicit method's
  steps follow the accuracy only (about 7400 evaluations there, with its absolute
  tolerance scaled to the state at the cap: :func:`capped_atol`). A short capped stretch whose
  explicit cost is bounded (:data:`EXPLICIT_STEPS`) is integrated with ``method``
  itself, so the paper's figures (0.15 s past kappa t_f) keep the explicit integrator's
  digits.
* **Output times.** The samples are t = i h up to the duration, and the duration itself,
  t_f and kappa t_f whenever they fall inside the run (a grid time within 1e-6 h of one
  of them is that time), so "at t_f" figures are read at t_f.

Tracking is integrated in error coordinates (delta sigma, delta omega, sigma_d, omega_d)
with the exact error dynamics of Eqs. 48-49, so the integrator's relative tolerance
applies to the vanishing errors themselves rather than to O(1) attitudes and rates whose
difference would drown in their round-off; the plant state is recovered as
sigma = delta sigma (x) sigma_d, omega = delta omega + C(delta sigma) omega_d.
"""
import numpy as np

from .control import FiniteTimeController
from .dynamics import RigidBody
from .laws import (lyapunov_t, regulation_torque_t, tracking_errors_t,
                   tracking_torque_from_errors_t)
from .mrp import compose_t, dcm_vec_t, kinematics_t, shadow_t
from .vec3 import as_tuple, cross

#: Past kappa t_f, the explicit ``method`` is kept while its stability-bound step count
#: rho (t_end - kappa t_f) / STABILITY would stay below this (rho: the spectral radius of
#: the Jacobian at kappa t_f); beyond it the ``capped_method`` takes over.
EXPLICIT_STEPS = 2000
#: h rho per step of scipy's explicit methods where their stability bounds the step,
#: measured on y' = -rho y (rtol 1e-12, atol 1e-20; rho = 1e4 to 1e6 /s: DOP853 6.36 to
#: 6.39, RK45 2.85 to 2.88, RK23 2.55 to 2.56), rejected steps included.
STABILITY = {'DOP853': 6.37, 'RK45': 2.85, 'RK23': 2.55}
#: the largest number of shadow-set switches in one run (a trajectory that grazes
#: |sigma| = 1 for ever is refused rather than looped on)
MAX_SWITCHES = 100000
_IMPLICIT = ('Radau', 'BDF', 'LSODA')
_STEP = 1e-100           # complex step: the imaginary part carries J dx exactly
_ZERO = (0.0, 0.0, 0.0)


def output_times(duration, h, t_f, t_kappa):
    """
    Return the output times of a continuous run of ``duration`` [s] with output step h.

    i h for i h <= duration, the duration itself, t_f and kappa t_f when they lie in
    (0, duration); a grid time within 1e-6 h of one of those is replaced by it.
    """
    if not (duration >= 0.0 and np.isfinite(duration)):
        raise ValueError('duration must be a finite number >= 0 s, got %r' % duration)
    if not (h > 0.0 and np.isfinite(h)):
        raise ValueError('output step h must be a finite number > 0 s, got %r' % h)
    tol = 1e-6 * h
    n = int(np.floor(duration / h + 1e-6))
    t = np.arange(n + 1) * h
    t = t[t <= duration + tol]
    special = [duration] + [x for x in (t_f, t_kappa) if 0.0 < x < duration]
    for x in special:
        near = np.abs(t - x) <= tol
        if near.any():
            t[near] = x
        else:
            t = np.append(t, x)
    return np.unique(t)


def _switch(x, sel):
    """Return x with the MRP components ``sel`` (a slice) on their shadow set."""
    y = np.array(x, dtype=float)
    s = y[sel]
    y[sel] = -s / (s @ s)
    return y


def _crossing(start):
    """Return the event |x[start:start+3]|^2 = 1, outward, terminal."""
    def event(t, x):
        return x[start] * x[start] + x[start + 1] * x[start + 1] + x[start + 2] * x[start + 2] \
            - 1.0
    event.terminal = True
    event.direction = 1.0
    event.start = start
    return event


class _Segment:
    """
    One span [a, b] of one solver, restarted on the shadow set at every crossing.

    ``run`` returns the states at the output times (rows), the state at b, the switch
    times, and the solver's counts.
    """

    def __init__(self, fun, jac, events, rtol, atol):
        self.fun = fun
        self.jac = jac
        self.events = events
        self.rtol = rtol
        self.atol = atol

    def run(self, a, b, x0, t_eval, method, atol=None):
        from scipy.integrate import solve_ivp
        atol = self.atol if atol is None else atol
        x = np.asarray(x0, dtype=float)
        out = []
        switches = []
        counts = {'nfev': 0, 'njev': 0, 'nlu': 0}
        kw = {'jac': self.jac} if method in _IMPLICIT else {}
        todo = np.asarray(t_eval, dtype=float)
        while True:
            if b <= a:                         # nothing to integrate: the outputs are x
                out.extend(x for _ in todo)
                return np.array(out).reshape(len(out), x.size), x, switches, counts
            te = np.append(todo, b) if not (todo.size and todo[-1] == b) else todo
            sol = solve_ivp(self.fun, (a, b), x, method=method, rtol=self.rtol,
                            atol=atol, t_eval=te, events=self.events, **kw)
            if sol.status < 0:
                raise RuntimeError('integration failed at t = %.9g s: %s'
                                   % (sol.t[-1] if sol.t.size else a, sol.message))
            for k in counts:
                counts[k] += getattr(sol, k)
            got = np.count_nonzero(todo <= sol.t[-1]) if sol.t.size else 0
            if sol.status == 0:
                out.extend(sol.y.T[:todo.size])
                return (np.array(out).reshape(len(out), x.size), sol.y[:, -1], switches,
                        counts)
            # a crossing of |sigma| = 1 (terminal event): restart there on the shadow set
            k = next(i for i, e in enumerate(sol.t_events) if e.size)
            t_switch = float(sol.t_events[k][0])
            out.extend(sol.y.T[:got])
            todo = todo[got:]
            x = _switch(sol.y_events[k][0], slice(self.events[k].start,
                                                  self.events[k].start + 3))
            switches.append((t_switch, self.events[k].start))
            if len(switches) > MAX_SWITCHES:
                raise RuntimeError('more than %d shadow-set switches by t = %.9g s: the '
                                   'trajectory grazes |sigma| = 1' % (MAX_SWITCHES, t_switch))
            a = t_switch


def complex_step_jacobian(f, t, x):
    """
    Return df/dx at (t, x) by complex-step differentiation of the tuple kernel ``f``.

    Column j is Im f(t, x + i eps e_j) / eps with eps = 1e-100: exact to round-off (no
    subtraction), all columns in one call on arrays over the columns.
    """
    n = len(x)
    X = np.tile(np.asarray(x, dtype=complex), (n, 1)).T
    X[np.arange(n), np.arange(n)] += 1j * _STEP
    return np.array([np.imag(c) for c in f(t, tuple(X))]) / _STEP


class ContinuousLoop:
    """
    The closed loop of a scenario as an ODE x_dot = f(t, x) for the integrator.

    Regulation: x = (sigma, omega). Tracking: x = (delta sigma, delta omega, sigma_d,
    omega_d) with the error dynamics of Eqs. 48-49. Perfect measurements, the law
    evaluated at x itself (the guard off: no sample period).
    """

    def __init__(self, scn):
        if scn.noisy:
            raise ValueError('continuous mode simulates perfect measurements only')
        if scn.controller.disturbance_observer:
            raise ValueError('continuous mode has no disturbance observer (a sampled-data '
                             'design)')
        cfg = scn.controller.replace(control_period=0.0, guard=False)
        ctl = FiniteTimeController(cfg)
        ctl.arm(0.0)
        self.gains = ctl.gains
        self.schedule = ctl.schedule
        self.body = RigidBody(scn.plant_inertia)
        self.ref_body = RigidBody(scn.reference_body_inertia)
        self.d = as_tuple(scn.disturbance)
        self.tracking = scn.reference is not None and cfg.mode == 'track'
        if self.tracking:
            ds0, dw0, _ = tracking_errors_t(as_tuple(scn.sigma0), as_tuple(scn.omega0),
                                            as_tuple(scn.reference[0]),
                                            as_tuple(scn.reference[1]))
            self.x0 = (ds0 + dw0 + shadow_t(as_tuple(scn.reference[0]))
                       + as_tuple(scn.reference[1]))
            self.events = [_crossing(0), _crossing(6)]
        else:
            self.x0 = shadow_t(as_tuple(scn.sigma0)) + as_tuple(scn.omega0)
            self.events = [_crossing(0)]

    def torque(self, mu, mu_dot, x):
        """
        Return (u, ds, dw, omega, extras) for the state x.

        Components are floats, or arrays over the output samples (or over the columns of
        a complex-step Jacobian).
        """
        g = self.gains
        if self.tracking:
            ds = (x[0], x[1], x[2])
            dw = (x[3], x[4], x[5])
            sd = (x[6], x[7], x[8])
            wd = (x[9], x[10], x[11])
            wdd = self.ref_body.derivative_t(sd, wd, _ZERO)[1]
            wdb = dcm_vec_t(ds, wd)
            w = (dw[0] + wdb[0], dw[1] + wdb[1], dw[2] + wdb[2])
            u = tracking_torque_from_errors_t(g, ds, dw, w, wdb, wdd, mu, mu_dot)
            return u, ds, dw, w, (wdb, wdd)
        ds = (x[0], x[1], x[2])
        dw = (x[3], x[4], x[5])
        return regulation_torque_t(g, ds, dw, mu, mu_dot), ds, dw, dw, None

    def rhs(self, t, x):
        """Return x_dot (a tuple) at (t, x)."""
        mu, mu_dot, _ = self.schedule.evaluate(t)
        u, s, w, w_abs, ex = self.torque(mu, mu_dot, x)
        d = self.d
        tq = (u[0] + d[0], u[1] + d[1], u[2] + d[2])
        if self.tracking:
            # Eq. 48/49: ds_dot = g(ds) dw,
            # dw_dot = J^-1(-w^* J w + u + d) + dw^* C(ds) w_d - C(ds) w_d_dot
            wdb, wdd = ex
            wdot = self.body.derivative_t(s, w_abs, tq)[1]
            tr = cross(w, wdb)
            cwdd = dcm_vec_t(s, wdd)
            dwdot = (wdot[0] + tr[0] - cwdd[0], wdot[1] + tr[1] - cwdd[1],
                     wdot[2] + tr[2] - cwdd[2])
            rs, rw = self.ref_body.derivative_t((x[6], x[7], x[8]), (x[9], x[10], x[11]),
                                                _ZERO)
            return (*kinematics_t(s, w), *dwdot, *rs, *rw)
        sd, wd = self.body.derivative_t(s, w, tq)
        return (*sd, *wd)

    def jac(self, t, x):
        """Return df/dx at (t, x) (:func:`complex_step_jacobian` of :meth:`rhs`)."""
        return complex_step_jacobian(self.rhs, t, x)


def capped_atol(x, rtol, atol):
    """
    Return the absolute tolerances of an implicit segment past the cap, starting at ``x``.

    Past kappa t_f the errors (the first six components: sigma and omega, or their
    tracking errors) can be far below ``atol`` (about 3e-21 at kappa = 0.999 with atol
    1e-20), which would leave the segment's tail uncontrolled, noise of atol's size: their
    tolerance becomes rtol times the largest of them at the segment's start (at most
    atol), so the error is controlled relative to the state the segment starts from. The
    reference's components (tracking) keep ``atol``.
    """
    tol = np.full(len(x), float(atol))
    scale = float(np.max(np.abs(x[:6])))
    if scale > 0.0:
        tol[:6] = min(float(atol), rtol * scale)
    return tol


def simulate_continuous(scn, rtol=1e-12, atol=1e-20, method='DOP853', capped_method='Radau'):
    """
    Run the law inside an adaptive integrator (the paper's continuous-time figures).

    ``method`` integrates [0, kappa t_f), ``capped_method`` the rest (see the module
    docstring; ``capped_method=method`` integrates the whole run with one method). The
    :class:`~attitude_ftc.simulate.Result` also has the solvers' counts ``nfev``
    (right-hand side evaluations), ``njev`` (Jacobians: one call of the right-hand side
    on complex arrays over the columns each) and ``nlu`` (LU decompositions), ``breaks``
    (the split at the cap), ``methods`` and ``segment_nfev`` (one per segment),
    ``switches`` (times of the shadow-set switches of the set the law sees, sigma or
    delta sigma) and, when tracking, ``reference_switches`` (those of sigma_d) and
    ``omega_d``.
    """
    from .simulate import Result
    loop = ContinuousLoop(scn)
    sch = loop.schedule
    t_cap = sch.t_kappa
    t_out = output_times(float(scn.duration), float(scn.h), sch.t_f, t_cap)
    end = float(t_out[-1])
    seg = _Segment(loop.rhs, loop.jac, loop.events, rtol, atol)
    # Integrate [0, kappa t_f) and [kappa t_f, end] separately (mu_dot jumps to 0 at the
    # cap). Every output time belongs to exactly one segment, a <= t < b (the last one
    # a <= t <= end); each segment also evaluates its end b, the next one's initial state.
    breaks = [0.0] + ([t_cap] if 0.0 < t_cap < end else []) + [end]
    X = np.full((t_out.size, len(loop.x0)), np.nan)
    counts = {'nfev': 0, 'njev': 0, 'nlu': 0}
    switches, ref_switches, methods, seg_nfev = [], [], [], []
    x = np.array(loop.x0, dtype=float)
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        last = k == len(breaks) - 2
        sel = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
        m = method
        if a >= t_cap and capped_method != method:
            m = capped_method
            if method not in _IMPLICIT and \
                    _explicit_steps(loop.jac(a, x), b - a, method) <= EXPLICIT_STEPS:
                m = method
        rows, x, sw, c = seg.run(a, b, x, t_out[sel], m, capped_atol(x, rtol, atol)
                                 if m in _IMPLICIT and a >= t_cap else None)
        X[sel] = rows
        switches += [t for t, start in sw if start == 0]
        ref_switches += [t for t, start in sw if start == 6]
        methods.append(m)
        seg_nfev.append(c['nfev'])
        for key in counts:
            counts[key] += c[key]
    # the outputs: the same kernels on arrays over the samples (the same bits as one
    # sample at a time)
    MU, MU_DOT = np.array([sch.evaluate(t)[:2] for t in t_out]).reshape(-1, 2).T
    xs = tuple(np.ascontiguousarray(c) for c in X.T)
    u, ds, dw, w, _ = loop.torque(MU, MU_DOT, xs)
    V = lyapunov_t(loop.gains, ds, dw, MU)
    U, DS, DW, W = (np.stack(v, axis=-1) for v in (u, ds, dw, w))
    if loop.tracking:
        S = np.stack(shadow_t(compose_t(xs[0:3], xs[6:9])), axis=-1)
        SD = np.stack(shadow_t(xs[6:9]), axis=-1)
    else:
        S, SD = X[:, :3].copy(), None
    label = method if all(m == method for m in methods) else '%s, %s after kappa t_f' % (
        method, methods[-1])
    res = Result(scn, 'continuous (%s, rtol %g)' % (label, rtol), t_out, S, W, U,
                 MU, V, DS, DW, SD,
                 t_cap if t_cap < scn.duration else None, 'kappa', None, None)
    res.nfev, res.njev, res.nlu = counts['nfev'], counts['njev'], counts['nlu']
    res.breaks = breaks
    res.switches = switches
    res.reference_switches = ref_switches
    res.methods = methods
    res.segment_nfev = seg_nfev
    res.omega_d = X[:, 9:12].copy() if loop.tracking else None
    return res


def _explicit_steps(jacobian, span, method):
    """Estimate the steps an explicit ``method`` needs over ``span`` [s] where rho bounds them."""
    rho = float(np.max(np.abs(np.linalg.eigvals(jacobian))))
    return rho * span / STABILITY.get(method, 6.37)


__all__ = ['ContinuousLoop', 'complex_step_jacobian', 'output_times', 'simulate_continuous']
