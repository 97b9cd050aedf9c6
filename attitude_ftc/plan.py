"""
Maneuvers a reaction-wheel spacecraft can fly with the prescribed-time guarantee kept.

Why a reference: the law's torque peak is at t = 0 and is set mostly by k, not by t_f (from
the paper's start, stretching t_f from 30 to 600 s only lowers it from 238 to 153 N m), so
no t_f alone brings a large slew within 0.2 N m wheels. The planner therefore plans a
smooth rest-to-rest eigen-axis slew the wheels can fly, :class:`SlewReference`, and the
law tracks it with Eq. 51 (corrected) from zero initial tracking error: the finite-time
law then converges by t_f onto a path whose torque and momentum the wheels have, and its
feedback only corrects the small errors the zero-order hold leaves.

The slew turns by the angle phi_0 of sigma_0 about its axis e (sigma_0 = e tan(phi_0 / 4))
back to the target sigma = 0, with the cycloidal profile p(tau) = tau/T - sin(2 pi tau/T)/(2 pi)
(rate and acceleration start and end at zero):

    phi = phi_0 (1 - p),  omega_d = e phi_dot,  omega_d_dot = e phi_ddot,
    sigma_d = e tan(phi / 4)                                    (Eq. 1, eigen-axis)

On the path (zero tracking error) the body torque is u = J omega_d_dot + omega_d^* H_B with
H_B = C(sigma_d) H_N the conserved total momentum in body axes (zero from rest with resting
wheels: the gyroscopic term then vanishes), the wheels get u_s = -G^+ u
(:mod:`attitude_ftc.allocation`) and their momenta h_s = h_s(0) + int u_s. The planner
picks the shortest T for which every wheel's torque and speed stay within ``utilization``
(default 0.9) of their limits, and takes t_f = T: the maneuver is done at t_f.

:func:`check_arming` is the controller's check when a maneuver is armed: the law's torque at
arming, the reference's demand over [t0, t0 + t_f] and the momentum the wheels must hold at
the end, against the wheels' limits (the ROS controller node logs its message once).

``python -m attitude_ftc.plan --scenario rw_slew`` prints the plan: t_f, gains, the binding
wheel and limit, the margins, and what the headless closed loop measured on it.
"""
import math
import sys

import numpy as np

from . import cli
from .allocation import _pinv_rows
from .laws import law_t, LawGains
from .mrp import C, shadow_t
from .vec3 import as_tuple, mat_as_tuple

TWO_PI = 2.0 * math.pi


def _profile(tau, T):
    """(p, p_dot, p_ddot) of the cycloidal profile at tau (clamped to [0, T]); arrays ok."""
    x = np.clip(np.asarray(tau, dtype=float) / T, 0.0, 1.0)
    inside = (x > 0.0) & (x < 1.0)
    a = TWO_PI * x
    p = x - np.sin(a) / TWO_PI
    pd = np.where(inside, (1.0 - np.cos(a)) / T, 0.0)
    pdd = np.where(inside, TWO_PI * np.sin(a) / (T * T), 0.0)
    return p, pd, pdd


class SlewReference:
    """
    Rest-to-rest eigen-axis slew from ``sigma0`` to sigma = 0 in ``T`` seconds (see module).

    ``state_t(t)`` gives (sigma_d, omega_d, omega_d_dot) at the sample nearest t on the grid
    of step ``h`` (as :class:`attitude_ftc.reference.TorqueFreeReference`), so the headless
    loop and the ROS reference node evaluate it at the same times; after T it holds 0.
    """

    def __init__(self, sigma0, T, h=0.01):
        if not (isinstance(T, (int, float)) and math.isfinite(T) and T > 0.0):
            raise ValueError('slew time T must be a finite number > 0 [s]')
        if not h > 0.0:
            raise ValueError('reference step h must be > 0 s')
        s = shadow_t(as_tuple(sigma0))
        n = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
        self.T = float(T)
        self.h = float(h)
        self.angle = 4.0 * math.atan(n)                     # phi_0 [rad]
        self.axis = (s[0] / n, s[1] / n, s[2] / n) if n > 0.0 else (1.0, 0.0, 0.0)
        self.sigma0 = s

    def arrays(self, tau):
        """(sigma_d, omega_d, omega_d_dot) as (len(tau), 3) arrays at the maneuver times tau."""
        p, pd, pdd = _profile(tau, self.T)
        e = np.asarray(self.axis)
        phi = self.angle * (1.0 - p)
        return (np.tan(phi / 4.0)[:, None] * e, (-self.angle * pd)[:, None] * e,
                (-self.angle * pdd)[:, None] * e)

    def state_t(self, t):
        """(sigma_d, omega_d, omega_d_dot) at t (tuples)."""
        n = int(round(t / self.h)) if t > 0.0 else 0
        tau = n * self.h
        e0, e1, e2 = self.axis
        if tau >= self.T:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if n == 0:
            return self.sigma0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        T = self.T
        a = TWO_PI * tau / T
        p = tau / T - math.sin(a) / TWO_PI
        s = math.tan(self.angle * (1.0 - p) / 4.0)
        w = -self.angle * (1.0 - math.cos(a)) / T
        wd = -self.angle * TWO_PI * math.sin(a) / (T * T)
        return (s * e0, s * e1, s * e2), (w * e0, w * e1, w * e2), (wd * e0, wd * e1, wd * e2)

    def state(self, t):
        return tuple(np.array(x) for x in self.state_t(t))


class Demand:
    """Peak wheel torque and speed a reference asks of the wheels, and the binding limit."""

    def __init__(self, wheels, u_s, speeds):
        self.peak_torque = np.abs(u_s).max(axis=0)              # per wheel [N m]
        self.peak_speed = np.abs(speeds).max(axis=0)            # per wheel [rad/s]
        self.torque_use = self.peak_torque / np.asarray(wheels.u_max)
        self.speed_use = self.peak_speed / np.asarray(wheels.speed_max)
        it = int(np.argmax(self.torque_use))
        isp = int(np.argmax(self.speed_use))
        if self.torque_use[it] >= self.speed_use[isp]:
            self.wheel, self.limit, self.use = it, 'motor torque', float(self.torque_use[it])
        else:
            self.wheel, self.limit, self.use = isp, 'speed', float(self.speed_use[isp])
        self.name = wheels.names[self.wheel]

    def describe(self):
        return '%s %s at %.1f %% of its limit' % (self.name, self.limit, 100.0 * self.use)


def reference_demand(inertia, wheels, reference, t0, t1, sigma0=None, omega0=(0, 0, 0),
                     speeds0=None, n=2001):
    """
    Return what flying ``reference`` over [t0, t1] with zero tracking error asks of wheels.

    On the path the body torque is J omega_d_dot + omega_d^* H_B, H_B = C(sigma_d) H_N the
    conserved total momentum (from the state at t0: ``sigma0`` (default the reference's),
    ``omega0``, the wheels' relative ``speeds0``, default 0); the motor torques the minimum
    norm ones and the momenta h_s(0) + int u_s (trapezoid rule over n points). Returns a
    :class:`Demand`.
    """
    J = np.asarray(inertia, dtype=float).reshape(3, 3)
    t = np.linspace(t0, t1, n)
    if isinstance(reference, SlewReference):
        S, W, WD = reference.arrays(t - t0)
    else:
        rows = [reference.state_t(float(x)) for x in t]
        S, W, WD = (np.array([r[k] for r in rows]) for k in range(3))
    s0 = as_tuple(S[0] if sigma0 is None else sigma0)
    w0 = as_tuple(omega0)
    sp0 = ((0.0,) * wheels.n if speeds0 is None
           else tuple(float(x) for x in speeds0))
    hs0 = np.asarray(wheels.absolute_t(sp0, w0))
    H_N = C(s0).T @ (J @ np.asarray(w0) + wheels.G @ hs0)
    H_B = np.einsum('nij,j->ni', C(S), H_N) if np.any(H_N) else np.zeros_like(W)
    u = WD @ J.T + np.cross(W, H_B)
    P = np.asarray(_pinv_rows(wheels.axes))                   # u_s = P u
    u_s = u @ P.T
    dt = np.diff(t)[:, None]
    hs = hs0 + np.vstack([np.zeros(wheels.n),
                          np.cumsum(0.5 * (u_s[1:] + u_s[:-1]) * dt, axis=0)])
    speeds = hs / np.asarray(wheels.Js) - W @ wheels.G
    return Demand(wheels, u_s, speeds)


class Plan:
    """A planned maneuver: slew time, t_f, gains, demand, and the scenario that flies it."""

    def __init__(self, scenario, T, demand, utilization):
        self.scenario = scenario
        self.T = T
        self.demand = demand
        self.utilization = utilization

    @property
    def t_f(self):
        return self.scenario.controller.t_f

    def describe(self):
        c = self.scenario.controller
        d = self.demand
        wh = self.scenario.wheels
        ref = SlewReference(self.scenario.sigma0, self.T)
        lines = ['%s: eigen-axis slew of %.4g deg about [%s], cycloidal profile' % (
                     self.scenario.name, math.degrees(ref.angle),
                     ', '.join('%.4f' % x for x in ref.axis)),
                 't_f = slew time = %.2f s (wheels used to %.0f %% of their limits at most)'
                 % (self.T, 100.0 * self.utilization),
                 'gains: lambda = %g, k = %g /s, kappa = %g, mode %s (Eq. 51 from zero '
                 'tracking error)' % (c.lam, c.k, c.kappa, c.mode),
                 'binding: %s' % d.describe()]
        for i, name in enumerate(wh.names):
            lines.append('  %s: peak torque %.4f N m (margin %5.1f %%), peak speed %7.1f '
                         'rad/s (margin %5.1f %%)' % (
                             name, d.peak_torque[i], 100.0 * (1.0 - d.torque_use[i]),
                             d.peak_speed[i], 100.0 * (1.0 - d.speed_use[i])))
        return '\n'.join(lines)


def plan_slew(scenario, utilization=0.9, rtol=1e-4):
    """
    Plan the fastest cycloidal eigen-axis slew of ``scenario`` within ``utilization``.

    The scenario must have wheels (``wheel_axes``) and start at rest, omega0 = 0 (the slew
    is rest to rest; the wheels may spin, ``wheel_speeds0``). Returns a
    :class:`Plan` whose scenario has t_f = slew_time = T (T rounded up to 0.01 s), mode
    'track' and a duration of T + 10 s.
    """
    if scenario.wheels is None:
        raise ValueError('scenario %r has no reaction wheels (wheel_axes is empty)'
                         % scenario.name)
    if any(x != 0.0 for x in scenario.omega0):
        raise ValueError('the planner plans rest-to-rest slews: scenario %r starts with '
                         'omega0 = %s rad/s, not 0' % (scenario.name, list(scenario.omega0)))
    if not 0.0 < utilization <= 1.0:
        raise ValueError('utilization must be in (0, 1]')
    wh = scenario.wheels
    J = scenario.plant_inertia

    def use(T):
        return reference_demand(J, wh, SlewReference(scenario.sigma0, T), 0.0, T,
                                speeds0=scenario.wheel_speeds0 or None).use

    lo, hi = 1.0, 1.0
    while use(hi) > utilization:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError('no slew within 1e6 s fits the wheels (momentum too small?)')
    lo = hi / 2.0
    while use(lo) <= utilization and lo > 1e-3:
        lo /= 2.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if use(mid) > utilization:
            lo = mid
        else:
            hi = mid
    T = math.ceil(hi * 100.0 - 1e-9) / 100.0
    scn = scaled(scenario, T)
    dem = reference_demand(J, wh, SlewReference(scenario.sigma0, T), 0.0, T,
                           speeds0=scenario.wheel_speeds0 or None)
    return Plan(scn, T, dem, utilization)


def scaled(scenario, T, settle=10.0):
    """Return the scenario flying the slew in T s: t_f = slew_time = T, duration T + settle."""
    return scenario.replace(controller=scenario.controller.replace(t_f=T, mode='track'),
                            slew_time=T, duration=round(T + settle, 9))


def check_arming(config, wheels, sigma, omega, speeds, reference=None, t0=0.0):
    """
    Check that the maneuver armed at t0 is flyable from this state with these wheels.

    ``config`` the :class:`~attitude_ftc.control.ControllerConfig`, ``wheels`` the
    :class:`~attitude_ftc.wheels.WheelArray`, the measured ``sigma``, ``omega``, wheel
    ``speeds``, the ``reference`` object (with ``state_t``) or None. Checks, against the
    wheels' limits: (1) the law's torque at arming (mu = 1), allocated by the minimum-norm
    pseudo-inverse; (2) along the reference (track mode) the torque and speeds of flying it
    over [t0, t0 + t_f] (:func:`reference_demand`); (3) the speeds the wheels must hold at
    rest at the end (the conserved momentum). Returns (ok, message): message one line
    naming the binding wheel and limit ('' when ok).
    """
    sigma, omega = as_tuple(sigma), as_tuple(omega)
    speeds = tuple(float(x) for x in speeds)
    if len(speeds) != wheels.n:
        raise ValueError('%d wheel speeds for %d wheels' % (len(speeds), wheels.n))
    J_t = mat_as_tuple(config.inertia)
    g = LawGains(J_t, config.lam, config.k, config.t_f)
    h_w = wheels.momentum_t(speeds, omega)
    ref = reference.state_t(t0) if reference is not None and config.mode != 'regulate' \
        else None
    u = law_t(g, config.mode, config.pd_K, config.pd_P, sigma, omega, ref, 1.0,
              1.0 / config.t_f, h_w)[0]
    P = np.asarray(_pinv_rows(wheels.axes))
    u_s = P @ np.asarray(u)
    use = np.abs(u_s) / np.asarray(wheels.u_max)
    i = int(np.argmax(use))
    if use[i] > 1.0:
        return False, ('infeasible maneuver: at arming the law asks %s a motor torque of '
                       '%.3g N m, limit %.3g N m (t_f = %g s, k = %g; plan one with '
                       'python -m attitude_ftc.plan)' % (wheels.names[i], abs(u_s[i]),
                                                         wheels.u_max[i], config.t_f,
                                                         config.k))
    if ref is not None:
        d = reference_demand(J_t, wheels, reference, t0, t0 + config.t_f, sigma, omega,
                             speeds)
        if d.use > 1.0:
            return False, ('infeasible maneuver: the reference asks %s %.0f %% of its %s '
                           'limit within t_f = %g s' % (d.name, 100.0 * d.use, d.limit,
                                                        config.t_f))
    # at rest at the end: the wheels hold all of H; the null-space part of h_s stays
    J = np.reshape(J_t, (3, 3))
    hs = np.asarray(wheels.absolute_t(speeds, omega))
    H_N = C(sigma).T @ (J @ np.asarray(omega) + wheels.G @ hs)
    end = ref is not None and reference.state_t(t0 + config.t_f)[0] or (0.0, 0.0, 0.0)
    h_end = C(np.asarray(end)) @ H_N
    Gp = -P                                            # G^+ (h_s = G^+ h_w + null part)
    null = hs - Gp @ (wheels.G @ hs)
    hs_end = null + Gp @ h_end
    use = np.abs(hs_end / np.asarray(wheels.Js)) / np.asarray(wheels.speed_max)
    i = int(np.argmax(use))
    if use[i] > 1.0:
        return False, ('infeasible maneuver: at rest at the end %s must spin at %.4g rad/s, '
                       'limit %.4g rad/s (the wheels cannot hold the momentum)'
                       % (wheels.names[i], abs(hs_end[i] / wheels.Js[i]),
                          wheels.speed_max[i]))
    return True, ''


def fly(plan_or_scenario):
    """Run the headless sampled loop on a plan's (or a scenario's) maneuver: the Result."""
    from .simulate import simulate_sampled
    scn = getattr(plan_or_scenario, 'scenario', plan_or_scenario)
    return simulate_sampled(scn)


USAGE = """Plan a reaction-wheel maneuver the wheels can fly with the finite-time guarantee.

Plans the fastest rest-to-rest eigen-axis slew (cycloidal profile) from the scenario's
initial attitude to sigma = 0 whose wheel torques and speeds stay within --utilization of
the wheels' limits, prints t_f, the gains, the binding wheel and limit and each wheel's
margins, then flies it through the headless 100 Hz loop (Eq. 51 tracking) and prints what
it measured (unless --no-fly).
"""


def build_parser():
    p = cli.Parser(prog='python -m attitude_ftc.plan', description=USAGE,
                   epilog=cli.scenarios_epilog() + '\n\nexample:\n'
                   '  python -m attitude_ftc.plan --scenario rw_slew')
    cli.add_scenario_argument(p, 'rw_slew')
    p.add_argument('--utilization', type=cli.number(lo=0.0, hi=1.0, lo_open=True),
                   default=0.9, help='largest fraction of each wheel limit the plan may use '
                                     '(0 < u <= 1, default 0.9)')
    p.add_argument('--no-fly', action='store_true', help='plan only, no closed-loop run')
    return p


def main(argv=None):
    from . import scenarios as scen_mod
    p = build_parser()
    a = p.parse_args(argv)
    scn = scen_mod.get(a.scenario)
    try:
        pl = plan_slew(scn, a.utilization)
    except ValueError as e:
        p.error(str(e))
    print(pl.describe())
    if not a.no_fly:
        res = fly(pl)
        w = res.wheels
        print('headless 100 Hz loop: |sigma(t_f)| = %.3e, peak |u_s| = %.4f N m, peak '
              '|Omega| = %.1f rad/s, wheel torque saturated %d, speed saturated %d, plant '
              'limited %d samples' % (
                  np.linalg.norm(res.sigma[res.at(pl.t_f)]), np.nanmax(np.abs(w.torque)),
                  np.nanmax(np.abs(w.speeds)), w.n_torque_saturated, w.n_speed_saturated,
                  w.n_plant_limited))
    return 0


if __name__ == '__main__':
    sys.exit(main())
