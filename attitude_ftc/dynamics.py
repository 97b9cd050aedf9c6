"""
Rigid-body attitude plant: Euler's equation (8) and MRP kinematics (2).

    J omega_dot = -omega^* J omega + u + d          (8)
    sigma_dot   = 1/4 B(sigma) omega                 (2)

:class:`RigidBody` integrates them with a fixed-step classical Runge-Kutta 4 scheme. The
torque is held constant over each call (zero-order hold, the sampled-data loop), and the
MRP is switched to its shadow set after every sub-step (|sigma| <= 1), as is usual for
MRP propagation: the switch changes the representation, not the rotation. It is the
package's one rigid-body integrator: the plant, the tumbling reference of Eq. 54 and the
truth of the sensor streams (:mod:`attitude_ftc.sensor_stream`) all step with it, one body
or many at once (components as arrays, :mod:`attitude_ftc.vec3`).
"""
import numpy as np

from .mrp import shadow_t
from .vec3 import as_tuple, component, mat_as_tuple, mat_inverse


def _check_inertia(inertia):
    J = np.asarray(inertia, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(J)):
        raise ValueError('inertia must be finite')
    if not np.allclose(J, J.T, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(J).max()))):
        raise ValueError('inertia must be symmetric (J = J^T)')
    eig = np.linalg.eigvalsh(0.5 * (J + J.T))
    if eig.min() <= 0.0:
        raise ValueError('inertia must be positive definite (eigenvalues %s)' % eig)
    return J


def _derivative(J, Ji, s0, s1, s2, w0, w1, w2, t0, t1, t2):
    """Return (sigma_dot, omega_dot) of Eqs. 2 and 8 as one 6-tuple (components in, out)."""
    h0 = J[0] * w0 + J[1] * w1 + J[2] * w2
    h1 = J[3] * w0 + J[4] * w1 + J[5] * w2
    h2 = J[6] * w0 + J[7] * w1 + J[8] * w2
    r0 = t0 - (w1 * h2 - w2 * h1)
    r1 = t1 - (w2 * h0 - w0 * h2)
    r2 = t2 - (w0 * h1 - w1 * h0)
    # mrp.kinematics_t inlined (the same operations in the same order: same bits)
    ss = s0 * s0 + s1 * s1 + s2 * s2
    sw = s0 * w0 + s1 * w1 + s2 * w2
    a = 0.25 * (1.0 - ss)
    return (a * w0 + 0.5 * ((s1 * w2 - s2 * w1) + s0 * sw),
            a * w1 + 0.5 * ((s2 * w0 - s0 * w2) + s1 * sw),
            a * w2 + 0.5 * ((s0 * w1 - s1 * w0) + s2 * sw),
            Ji[0] * r0 + Ji[1] * r1 + Ji[2] * r2,
            Ji[3] * r0 + Ji[4] * r1 + Ji[5] * r2,
            Ji[6] * r0 + Ji[7] * r1 + Ji[8] * r2)


class RigidBody:
    """
    Rigid body with inertia J (kg m^2, body frame, symmetric positive definite).

    ``inertia`` is one 3x3 matrix (9 values), or an (N, 3, 3) stack for N bodies stepped
    together: the components of J and J^-1 are then arrays over the bodies (a float where
    all bodies agree), each body's J^-1 the one its own RigidBody would have, so body j
    of the stack moves bit for bit as RigidBody(inertia[j]) does.
    """

    def __init__(self, inertia):
        J = np.asarray(inertia, dtype=float)
        if J.ndim == 3:
            # the checks of _check_inertia on the whole stack at once (one eigvalsh call),
            # then each body's J^-1 as its own RigidBody computes it
            if not np.all(np.isfinite(J)):
                raise ValueError('inertia must be finite')
            JT = J.transpose(0, 2, 1)
            atol = 1e-9 * np.maximum(1.0, np.abs(J).max(axis=(1, 2)))
            if not np.all(np.abs(J - JT).max(axis=(1, 2)) <= atol):
                raise ValueError('inertia must be symmetric (J = J^T)')
            eig = np.linalg.eigvalsh(0.5 * (J + JT))
            if eig.min() <= 0.0:
                raise ValueError('inertia must be positive definite (eigenvalues %s)'
                                 % eig[int(np.argmin(eig.min(axis=1)))])
            self.J = J.copy()
            J_t = [mat_as_tuple(Jj) for Jj in J]
            self.J_t = tuple(component(c) for c in zip(*J_t))
            self.Jinv_t = tuple(component(c) for c in zip(*(mat_inverse(x) for x in J_t)))
            return
        self.J = _check_inertia(J)
        self.J_t = mat_as_tuple(self.J)
        self.Jinv_t = mat_inverse(self.J_t)

    # -- derivative ---------------------------------------------------------------
    def derivative_t(self, sigma, omega, torque):
        """(sigma_dot, omega_dot) for the total torque ``torque = u + d`` (tuples)."""
        d = _derivative(self.J_t, self.Jinv_t, sigma[0], sigma[1], sigma[2],
                        omega[0], omega[1], omega[2], torque[0], torque[1], torque[2])
        return d[:3], d[3:]

    def derivative(self, sigma, omega, u, d=(0.0, 0.0, 0.0)):
        """Compute Eqs. 2 and 8 on numpy arrays: return (sigma_dot, omega_dot)."""
        tq = tuple(float(a) + float(b) for a, b in zip(u, d))
        sd, wd = self.derivative_t(as_tuple(sigma), as_tuple(omega), tq)
        return np.array(sd), np.array(wd)

    # -- integration ----------------------------------------------------------------
    def step_t(self, sigma, omega, torque, h, substeps=1):
        """Advance (sigma, omega) by h with the total torque held constant (RK4)."""
        J = self.J_t
        Ji = self.Jinv_t
        t0, t1, t2 = torque
        dt = h / substeps
        half = 0.5 * dt
        sixth = dt / 6.0
        s0, s1, s2 = sigma
        w0, w1, w2 = omega
        for _ in range(substeps):
            a0, a1, a2, a3, a4, a5 = _derivative(J, Ji, s0, s1, s2, w0, w1, w2, t0, t1, t2)
            b0, b1, b2, b3, b4, b5 = _derivative(
                J, Ji, s0 + half * a0, s1 + half * a1, s2 + half * a2,
                w0 + half * a3, w1 + half * a4, w2 + half * a5, t0, t1, t2)
            c0, c1, c2, c3, c4, c5 = _derivative(
                J, Ji, s0 + half * b0, s1 + half * b1, s2 + half * b2,
                w0 + half * b3, w1 + half * b4, w2 + half * b5, t0, t1, t2)
            d0, d1, d2, d3, d4, d5 = _derivative(
                J, Ji, s0 + dt * c0, s1 + dt * c1, s2 + dt * c2,
                w0 + dt * c3, w1 + dt * c4, w2 + dt * c5, t0, t1, t2)
            s0, s1, s2 = shadow_t((s0 + sixth * (a0 + 2.0 * (b0 + c0) + d0),
                                   s1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
                                   s2 + sixth * (a2 + 2.0 * (b2 + c2) + d2)))
            w0, w1, w2 = (w0 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
                          w1 + sixth * (a4 + 2.0 * (b4 + c4) + d4),
                          w2 + sixth * (a5 + 2.0 * (b5 + c5) + d5))
        return (s0, s1, s2), (w0, w1, w2)

    def step(self, sigma, omega, u, d=(0.0, 0.0, 0.0), h=0.01, substeps=1):
        """
        Step as :meth:`step_t` does, on numpy arrays.

        The torque u + d is held over h, with ``substeps`` RK4 steps.
        """
        if substeps < 1:
            raise ValueError('substeps must be >= 1')
        tq = tuple(float(a) + float(b) for a, b in zip(u, d))
        s, w = self.step_t(as_tuple(sigma), as_tuple(omega), tq, float(h), int(substeps))
        return np.array(s), np.array(w)

    def angular_momentum(self, sigma, omega):
        """Inertial angular momentum C(sigma)^T J omega (conserved when torque-free)."""
        from .mrp import C
        return C(sigma).T @ (self.J @ np.asarray(omega, dtype=float))

    def kinetic_energy(self, omega):
        w = np.asarray(omega, dtype=float)
        return 0.5 * w @ self.J @ w
