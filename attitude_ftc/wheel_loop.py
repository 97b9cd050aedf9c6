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
        self.n_plant_torque_limited = body.n_torque_limited
        self.n_plant_speed_limited = body.n_speed_limited
        self.n_plant_limited = body.n_torque_limited + body.n_speed_limited

    def peaks(self):
        """(peak |u_s| per wheel [N m], peak |Omega| per wheel [rad/s])."""
        return np.nanmax(np.abs(self.torque), axis=0), np.nanmax(np.abs(self.speeds), axis=0)


class WheelLoop:
    """The wheels of one headless run: plant state h_s, allocator, histories."""

    def __init__(self, scn, n):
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
