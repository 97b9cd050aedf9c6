"""
A spacecraft turned by N balanced reaction wheels: the wheel array and the hub + wheels plant.

Notation (as in Schaub and Junkins, "Analytical Mechanics of Space Systems", ch. 4, the
model Basilisk's reactionWheelStateEffector integrates for balanced wheels):

* G_s = [g_1 .. g_N], 3xN: the unit spin axes in body axes; J_s,i the spin inertia of wheel i.
* Omega_i: the speed of wheel i relative to the body [rad/s] (what a tachometer reads).
* h_s,i = J_s,i (g_i^T omega + Omega_i): its spin angular momentum, inertial rate included.
* J: the spacecraft's inertia with the wheels' spin inertia about their spin axes left out
  (hub, the wheels' transverse inertia and mass); J + sum J_s,i g_i g_i^T is the whole.
* u_s,i: the motor torque on wheel i; the body feels -G_s u_s.

Total angular momentum H = J omega + G_s h_s = J omega + h_w with h_w = G_s h_s, and

    J omega_dot = -omega^* (J omega + h_w) - G_s u_net + d          (Eq. 8 with wheels)
    h_s_dot     = u_net,   u_net,i = u_s,i - b_i Omega_i           (viscous friction b_i)
    sigma_dot   = 1/4 B(sigma) omega                                (2)

exactly (no small-wheel approximation). :class:`WheeledBody` integrates (sigma, omega, h_s)
with the same fixed-step RK4 and the same shadow-set switch after every sub-step as
:class:`attitude_ftc.dynamics.RigidBody`; the motor torque is held over the step (zero-order
hold).

Limits, applied by :meth:`WheelArray.motor_torque_t` to the commanded torque at the start of
each step (as a wheel drive electronics does with its command): each |u_s,i| is clipped to
its motor limit, and a wheel at or over its speed limit takes no torque that would speed it
up further (u_s,i Omega_i > 0 is set to zero; as Basilisk's effector does). The speed is
checked once per step, so a wheel just below its limit may pass it by at most one step's
change, |u_max| h / J_s (0.025 rad/s for an HR16-class wheel at 100 Hz).
"""
import math

import numpy as np

from .dynamics import _check_inertia
from .mrp import shadow_t
from .vec3 import mat_as_tuple, mat_inverse


def _per_wheel(value, n, name, lo=0.0, open_lo=False, zero_is_inf=False):
    """Return a tuple of n floats from a scalar or n values, checked against lo."""
    a = np.asarray(value, dtype=float).ravel()
    if a.size == 1:
        a = np.full(n, a[0])
    if a.size != n:
        raise ValueError('%s must be one value or one per wheel (%d), got %d'
                         % (name, n, a.size))
    bad = ~np.isfinite(a) | ((a <= lo) if open_lo else (a < lo))
    if bad.any():
        raise ValueError('%s must be finite and %s %g' % (name, '>' if open_lo else '>=', lo))
    if zero_is_inf:
        a = np.where(a == 0.0, math.inf, a)
    return tuple(float(x) for x in a)


class WheelArray:
    """
    N reaction wheels: spin axes, spin inertias, motor and speed limits, viscous friction.

    ``axes``: N rows of 3 (the spin axes g_i in body axes; each normalised, its norm must be
    within 1e-6 of 1 so that a typo is not silently rescaled). ``inertia`` J_s [kg m^2] > 0,
    ``max_torque`` [N m] and ``max_speed`` [rad/s] >= 0 (0: unlimited), ``friction`` b
    [N m s/rad] >= 0: one value for all wheels or one per wheel. The axes must span the body
    (rank 3) for the array to turn the spacecraft about every axis.
    """

    def __init__(self, axes, inertia, max_torque=0.0, max_speed=0.0, friction=0.0):
        A = np.asarray(axes, dtype=float)
        if A.ndim == 1 and A.size % 3 == 0:
            A = A.reshape(-1, 3)
        if A.ndim != 2 or A.shape[1] != 3 or A.shape[0] < 1:
            raise ValueError('wheel axes must be N rows of 3 values (one spin axis per wheel)')
        if not np.all(np.isfinite(A)):
            raise ValueError('wheel axes must be finite')
        norms = np.linalg.norm(A, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            raise ValueError('each wheel axis must be a unit vector (norms %s)'
                             % np.array2string(norms, precision=6))
        A = A / norms[:, None]
        if np.linalg.matrix_rank(A, tol=1e-9) < 3:
            raise ValueError('the wheel axes must span the body (rank 3): %d wheels cannot '
                             'turn the spacecraft about every axis' % A.shape[0])
        self.n = A.shape[0]
        self.axes = A                                   # (N, 3), row i = g_i
        self.G = A.T.copy()                             # G_s, 3xN
        self.axes_t = tuple(tuple(float(x) for x in row) for row in A)
        self.Js = _per_wheel(inertia, self.n, 'wheel_inertia', open_lo=True)
        self.u_max = _per_wheel(max_torque, self.n, 'wheel_max_torque', zero_is_inf=True)
        self.speed_max = _per_wheel(max_speed, self.n, 'wheel_max_speed', zero_is_inf=True)
        self.friction = _per_wheel(friction, self.n, 'wheel_friction')
        self.h_max = tuple(j * s for j, s in zip(self.Js, self.speed_max))   # [N m s]
        self.names = tuple('wheel_%d' % (i + 1) for i in range(self.n))

    @property
    def limited(self):
        """Return True if any wheel has a finite motor torque or speed limit."""
        return any(math.isfinite(x) for x in self.u_max + self.speed_max)

    def unlimited(self):
        """Return the same wheels without motor torque or speed limits."""
        return WheelArray(self.axes, self.Js, 0.0, 0.0, self.friction)

    # -- per-sample conversions (tuples of floats) -------------------------------------
    def absolute_t(self, speeds, omega):
        """h_s,i = J_s,i (g_i^T omega + Omega_i) from the relative speeds Omega [rad/s]."""
        w0, w1, w2 = omega
        return tuple(j * (g[0] * w0 + g[1] * w1 + g[2] * w2 + s)
                     for j, g, s in zip(self.Js, self.axes_t, speeds))

    def speeds_t(self, hs, omega):
        """Omega_i = h_s,i / J_s,i - g_i^T omega: the speeds relative to the body [rad/s]."""
        w0, w1, w2 = omega
        return tuple(h / j - (g[0] * w0 + g[1] * w1 + g[2] * w2)
                     for j, g, h in zip(self.Js, self.axes_t, hs))

    def body_t(self, x):
        """G_s x (3 components) for one value per wheel x (e.g. h_s or u_s)."""
        a0 = a1 = a2 = 0.0
        for g, v in zip(self.axes_t, x):
            a0 += g[0] * v
            a1 += g[1] * v
            a2 += g[2] * v
        return (a0, a1, a2)

    def momentum_t(self, speeds, omega):
        """
        h_w = G_s h_s [N m s, body axes]: the wheels' angular momentum.

        From the measured relative speeds and body rate; what the law adds to J omega in its
        gyroscopic term (:func:`attitude_ftc.laws.law_t`).
        """
        return self.body_t(self.absolute_t(speeds, omega))

    def motor_torque_t(self, command, speeds):
        """
        Return the motor torques applied for a command: (u_s, torque_limited, speed_limited).

        Each |u_s,i| clipped to its limit; a wheel with |Omega_i| >= its speed limit gets 0
        where u_s,i Omega_i > 0. The flags count the wheels limited (ints, 0: none).
        """
        out = []
        nt = ns = 0
        for u, um, s, sm in zip(command, self.u_max, speeds, self.speed_max):
            if u > um:
                u = um
                nt += 1
            elif u < -um:
                u = -um
                nt += 1
            if abs(s) >= sm and u * s > 0.0:
                u = 0.0
                ns += 1
            out.append(u)
        return tuple(out), nt, ns


def _wheeled_derivative(J, Ji, W, s, w, hs, u, d):
    """(sigma_dot, omega_dot, h_s_dot) of the hub + wheels equations (module docstring)."""
    s0, s1, s2 = s
    w0, w1, w2 = w
    # h_w = G_s h_s and the net wheel torques (motor minus viscous friction)
    a0 = a1 = a2 = 0.0                 # h_w
    n0 = n1 = n2 = 0.0                 # G_s u_net
    unet = []
    for (g, js, b), h, um in zip(W, hs, u):
        gx, gy, gz = g
        if b:
            um = um - b * (h / js - (gx * w0 + gy * w1 + gz * w2))
        unet.append(um)
        a0 += gx * h
        a1 += gy * h
        a2 += gz * h
        n0 += gx * um
        n1 += gy * um
        n2 += gz * um
    H0 = J[0] * w0 + J[1] * w1 + J[2] * w2 + a0
    H1 = J[3] * w0 + J[4] * w1 + J[5] * w2 + a1
    H2 = J[6] * w0 + J[7] * w1 + J[8] * w2 + a2
    r0 = d[0] - n0 - (w1 * H2 - w2 * H1)
    r1 = d[1] - n1 - (w2 * H0 - w0 * H2)
    r2 = d[2] - n2 - (w0 * H1 - w1 * H0)
    ss = s0 * s0 + s1 * s1 + s2 * s2
    sw = s0 * w0 + s1 * w1 + s2 * w2
    c = 0.25 * (1.0 - ss)
    return ((c * w0 + 0.5 * ((s1 * w2 - s2 * w1) + s0 * sw),
             c * w1 + 0.5 * ((s2 * w0 - s0 * w2) + s1 * sw),
             c * w2 + 0.5 * ((s0 * w1 - s1 * w0) + s2 * sw)),
            (Ji[0] * r0 + Ji[1] * r1 + Ji[2] * r2,
             Ji[3] * r0 + Ji[4] * r1 + Ji[5] * r2,
             Ji[6] * r0 + Ji[7] * r1 + Ji[8] * r2),
            tuple(unet))


def _axpy(x, a, y):
    return tuple(xi + a * yi for xi, yi in zip(x, y))


def _rk4_sum(x, sixth, ka, kb, kc, kd):
    """Return x + h/6 (k1 + 2 (k2 + k3) + k4) by components (as in RigidBody.step_t)."""
    return tuple(xi + sixth * (a + 2.0 * (b + c) + d)
                 for xi, a, b, c, d in zip(x, ka, kb, kc, kd))


class WheeledBody:
    """
    The hub + N balanced wheels plant (module docstring), one spacecraft.

    ``inertia`` J (kg m^2, wheels' spin inertia left out), ``wheels`` a :class:`WheelArray`.
    :meth:`step_t` is the plant's one step, called by the headless loop and the ROS plant
    node alike. Counters: ``n_torque_limited`` and ``n_speed_limited``, the steps at which
    the plant's motor limits changed a command (at least one wheel).
    """

    def __init__(self, inertia, wheels):
        self.J = _check_inertia(np.asarray(inertia, dtype=float))
        self.J_t = mat_as_tuple(self.J)
        self.Jinv_t = mat_inverse(self.J_t)
        self.wheels = wheels
        self._W = tuple(zip(wheels.axes_t, wheels.Js, wheels.friction))
        self.n_steps = 0
        self.n_torque_limited = 0
        self.n_speed_limited = 0

    def derivative_t(self, sigma, omega, hs, u_s, d=(0.0, 0.0, 0.0)):
        """(sigma_dot, omega_dot, h_s_dot) for the motor torques u_s held (tuples)."""
        return _wheeled_derivative(self.J_t, self.Jinv_t, self._W, sigma, omega, hs, u_s, d)

    def step_t(self, sigma, omega, hs, command, d=(0.0, 0.0, 0.0), h=0.01, substeps=1):
        """
        Advance (sigma, omega, h_s) by h: returns (sigma, omega, h_s, u_s applied).

        ``command`` the N motor torques asked [N m]; the wheels' limits
        (:meth:`WheelArray.motor_torque_t`, on the speeds at the start of the step) give the
        torques applied, held over h with the disturbance ``d`` [N m, body], ``substeps``
        RK4 steps.
        """
        wh = self.wheels
        u, nt, ns = wh.motor_torque_t(command, wh.speeds_t(hs, omega))
        self.n_steps += 1
        if nt:
            self.n_torque_limited += 1
        if ns:
            self.n_speed_limited += 1
        J, Ji, W = self.J_t, self.Jinv_t, self._W
        dt = h / substeps
        half = 0.5 * dt
        sixth = dt / 6.0
        s, w = sigma, omega
        for _ in range(substeps):
            a = _wheeled_derivative(J, Ji, W, s, w, hs, u, d)
            b = _wheeled_derivative(J, Ji, W, _axpy(s, half, a[0]), _axpy(w, half, a[1]),
                                    _axpy(hs, half, a[2]), u, d)
            c = _wheeled_derivative(J, Ji, W, _axpy(s, half, b[0]), _axpy(w, half, b[1]),
                                    _axpy(hs, half, b[2]), u, d)
            e = _wheeled_derivative(J, Ji, W, _axpy(s, dt, c[0]), _axpy(w, dt, c[1]),
                                    _axpy(hs, dt, c[2]), u, d)
            s = shadow_t(_rk4_sum(s, sixth, a[0], b[0], c[0], e[0]))
            w = _rk4_sum(w, sixth, a[1], b[1], c[1], e[1])
            hs = _rk4_sum(hs, sixth, a[2], b[2], c[2], e[2])
        return s, w, hs, u

    def angular_momentum(self, sigma, omega, hs):
        """Inertial angular momentum C(sigma)^T (J omega + G_s h_s) (conserved if d = 0)."""
        from .mrp import C
        H = self.J @ np.asarray(omega, dtype=float) + self.wheels.G @ np.asarray(hs, float)
        return C(sigma).T @ H

    def kinetic_energy(self, omega, hs):
        """Hub plus wheel spin kinetic energy [J]."""
        w = np.asarray(omega, dtype=float)
        Om = np.asarray(self.wheels.speeds_t(hs, tuple(w)))
        Js = np.asarray(self.wheels.Js)
        rel = self.wheels.axes @ w + Om          # absolute spin rate of each wheel
        return 0.5 * w @ self.J @ w + 0.5 * float(np.sum(Js * rel * rel))


__all__ = ['WheelArray', 'WheeledBody']
