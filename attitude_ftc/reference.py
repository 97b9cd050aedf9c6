"""
Reference trajectories for tracking.

:class:`TorqueFreeReference` is the tumbling reference of Eq. 54:
    sigma_d_dot = g(sigma_d) omega_d,   J omega_d_dot = -omega_d^* J omega_d,
integrated with the same RK4 as the plant on a fixed grid of step h, so the ROS reference
node and the headless simulator produce the same samples. ``state(t)`` returns the
reference at the grid point nearest t (times are multiples of h in a sampled loop) and
propagates forward as needed; going backwards restarts from t = 0.

:class:`HoldReference` is a constant attitude with zero rate (a slew to a fixed target).
"""
import math

from .dynamics import RigidBody
from .mrp import shadow_t
from .vec3 import as_tuple


class TorqueFreeReference:
    """Torque-free rigid-body motion from (sigma0, omega0): the reference of Fig. 3."""

    def __init__(self, inertia, sigma0, omega0, h=0.01, substeps=1):
        if not h > 0.0:
            raise ValueError('reference step h must be > 0 s')
        self.body = RigidBody(inertia)
        self.sigma0 = shadow_t(as_tuple(sigma0))
        self.omega0 = as_tuple(omega0)
        for v in self.sigma0 + self.omega0:
            if not math.isfinite(v):
                raise ValueError('reference initial state must be finite')
        self.h = float(h)
        self.substeps = int(substeps)
        self.reset()

    def reset(self):
        self.i = 0
        self.sigma = self.sigma0
        self.omega = self.omega0

    def state_t(self, t):
        """(sigma_d, omega_d, omega_d_dot) at t (tuples)."""
        n = int(round(t / self.h)) if t > 0.0 else 0
        if n < self.i:
            self.reset()
        zero = (0.0, 0.0, 0.0)
        while self.i < n:
            self.sigma, self.omega = self.body.step_t(self.sigma, self.omega, zero, self.h,
                                                      self.substeps)
            self.i += 1
        wd = self.body.derivative_t(self.sigma, self.omega, zero)[1]
        return self.sigma, self.omega, wd

    def state(self, t):
        import numpy as np
        return tuple(np.array(x) for x in self.state_t(t))


class HoldReference:
    """Constant target attitude sigma_d with omega_d = omega_d_dot = 0."""

    def __init__(self, sigma_d=(0.0, 0.0, 0.0)):
        self.sigma = shadow_t(as_tuple(sigma_d))

    def state_t(self, t):
        return self.sigma, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)

    def state(self, t):
        import numpy as np
        return tuple(np.array(x) for x in self.state_t(t))
