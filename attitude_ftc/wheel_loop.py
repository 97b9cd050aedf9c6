"""
The reaction-wheel half of the headless sampled loop (:func:`attitude_ftc.simulate.closed_loop`).

Per sample, in the order of the ROS loop:

1. the plant publishes the wheel speeds Omega = :meth:`WheelArray.speeds_t` of its state
   (``wheels/state``), and the controller forms h_w = :meth:`WheelArray.momentum_t` of
   those speeds and its measured body rate (:meth:`WheelLoop.momentum_t`);
2. the controller's body torque u (:meth:`FiniteTimeController.update_t` with h_w) is
   allocated to motor torques u_s by :meth:`Allocator.allocate_t` (``cmd/wheel_torque``);
3. the plant applies them within its motor limits and integrates the step
   (:meth:`WheeledBody.step_t`) (:meth:`WheelLoop.step_t`).

The ROS nodes call the same three objects, so the lockstep loop reproduces this run.
"""
import numpy as np

from .allocation import Allocator
from .wheels import WheeledBody

#: Why a loop with wheels refuses the disturbance observer (the headless loop and the
#: controller node): its model is the ideal actuator's (no omega^* h_w, the controller's
#: torque as the one applied), so with wheels it would take the wheels' gyroscopic torque
#: and the allocator's saturation for a disturbance.
OBSERVER_WITH_WHEELS = ('the disturbance observer does not model reaction wheels (h_w, '
                        'allocation); turn one of them off')


class WheelHistory:
    """Wheel time histories of a run (arrays over the samples, one column per wheel)."""

    def __init__(self, wheels, speeds, momentum, command, torque, allocator, body):
        self.names = wheels.names
        self.wheels = wheels
        self.speeds = speeds            # Omega(t_i) [rad/s], relative to the body
        self.momentum = momentum        # h_s(t_i) [N m s]
        self.command = command          # u_s asked over [t_i, t_i+1) [N m] (NaN at the end)
        self.torque = torque            # u_s applied over [t_i, t_i+1) [N m] (NaN at the end)
        self.n_torque_saturated = allocator.n_torque_saturated
        self.n_speed_saturated = allocator.n_speed_saturated
        self.n_binding = tuple(allocator.n_binding)   # per wheel: samples it bound
        self.n_plant_torque_limited = body.n_torque_limited
        self.n_plant_speed_limited = body.n_speed_limited
        self.n_plant_limited = body.n_torque_limited + body.n_speed_limited

    @property
    def binding(self):
        """Return the name of the wheel that bound most often ('' if none ever did)."""
        if not any(self.n_binding):
            return ''
        return self.names[int(np.argmax(self.n_binding))]

    def peaks(self):
        """(peak |u_s| per wheel [N m], peak |Omega| per wheel [rad/s])."""
        return np.nanmax(np.abs(self.torque), axis=0), np.nanmax(np.abs(self.speeds), axis=0)


class WheelLoop:
    """The wheels of one headless run: plant state h_s, allocator, histories."""

    def __init__(self, scn, n):
        if getattr(scn.controller, 'disturbance_observer', False):
            raise ValueError('scenario %r: %s' % (scn.name, OBSERVER_WITH_WHEELS))
        self.wheels = scn.wheels
        self.body = WheeledBody(scn.plant_inertia, self.wheels)
        self.allocator = Allocator(self.wheels)
        omega0 = tuple(float(x) for x in scn.omega0)
        self.hs = self.wheels.absolute_t(scn.initial_wheel_speeds, omega0)
        self.speeds = None
        self._S, self._H, self._C, self._U = [], [], [], []

    def momentum_t(self, sigma, omega, omega_meas):
        """Publish the speeds of the true state, return h_w from them and the measured rate."""
        self.speeds = self.wheels.speeds_t(self.hs, omega)
        self._S.append(self.speeds)
        self._H.append(self.hs)
        return self.wheels.momentum_t(self.speeds, omega_meas)

    def step_t(self, sigma, omega, u, d, h, substeps):
        """Allocate the body torque u, apply it and integrate: the new (sigma, omega)."""
        cmd = self.allocator.allocate_t(u, self.speeds).u_s
        sigma, omega, self.hs, applied = self.body.step_t(sigma, omega, self.hs, cmd, d, h,
                                                          substeps)
        self._C.append(cmd)
        self._U.append(applied)
        return sigma, omega

    def history(self, n):
        N = self.wheels.n
        nan = [(np.nan,) * N]
        S, H = (np.array(x + nan * (n + 1 - len(x)), dtype=float).reshape(n + 1, N)
                for x in (self._S, self._H))
        Cm, U = (np.array(x + nan * (n + 1 - len(x)), dtype=float).reshape(n + 1, N)
                 for x in (self._C, self._U))
        return WheelHistory(self.wheels, S, H, Cm, U, self.allocator, self.body)


def law_inside_rk4(scn, h, n, wheels=True):
    """
    Integrate the regulation law inside a fixed-step RK4 (no zero-order hold), n steps of h.

    The continuous-time closed loop of Eq. 35 on the ideal plant (``wheels`` False) or on
    the hub + wheels plant with unlimited wheels and the law's h_w from the wheel state
    (True): u is recomputed at every RK4 stage, so the law's omega^* (J omega + h_w) meets
    the plant's at every stage. The two loops then share their hub trajectory up to
    round-off (what "the law cancels the wheel momentum" means); under the sampled loop's
    zero-order hold they do not (the plant's -omega^* h_w varies within a period, the held
    torque does not). Returns the (n + 1, 3) sigma history.
    """
    from .dynamics import RigidBody
    from .laws import LawGains, law_t
    from .schedule import GainSchedule
    from .vec3 import mat_as_tuple
    c = scn.controller
    g = LawGains(mat_as_tuple(c.inertia), c.lam, c.k, c.t_f)
    sch = GainSchedule(c.t_f, c.kappa)
    rigid = RigidBody(scn.plant_inertia)
    wh = scn.wheels.unlimited() if wheels else None
    body = WheeledBody(scn.plant_inertia, wh) if wheels else None
    alloc = Allocator(wh) if wheels else None

    def f(t, x):
        s, w, hs = x[0:3], x[3:6], x[6:]
        mu, mu_dot, _ = sch.evaluate(t)
        if not wheels:
            u = law_t(g, 'regulate', 0.0, 0.0, s, w, None, mu, mu_dot)[0]
            sd, wd = rigid.derivative_t(s, w, u)
            return sd + wd
        hw = wh.body_t(hs)
        u = law_t(g, 'regulate', 0.0, 0.0, s, w, None, mu, mu_dot, hw)[0]
        u_s = alloc.allocate_t(u, (0.0,) * wh.n).u_s
        sd, wd, hd = body.derivative_t(s, w, hs, u_s)
        return sd + wd + hd

    from .mrp import shadow_t
    x = tuple(float(v) for v in scn.sigma0) + tuple(float(v) for v in scn.omega0)
    if wheels:
        x = x + wh.absolute_t(scn.initial_wheel_speeds, x[3:6])
    out = [x[0:3]]
    for i in range(n):
        t = i * h
        k1 = f(t, x)
        k2 = f(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(x, k1)))
        k3 = f(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(x, k2)))
        k4 = f(t + h, tuple(a + h * b for a, b in zip(x, k3)))
        x = tuple(a + h / 6.0 * (b + 2.0 * (c2 + c3) + d)
                  for a, b, c2, c3, d in zip(x, k1, k2, k3, k4))
        x = shadow_t(x[0:3]) + x[3:]
        out.append(x[0:3])
    return np.array(out)
