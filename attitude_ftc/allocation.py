"""
Body torque -> reaction-wheel motor torques: minimum-norm allocation with saturation.

The body feels L = -G_s u_s from the motor torques u_s (:mod:`attitude_ftc.wheels`). For a
wanted body torque L the minimum-norm solution is

    u_s = -G_s^T (G_s G_s^T)^-1 L                                   (pseudo-inverse)

the allocation of Basilisk's rwMotorTorque (with all three body axes controlled), which
returns u_s for its input torque request. Two limits then act, in this order:

* speed: a wheel at or over its speed limit must not be asked a torque that speeds it up
  (u_s,i Omega_i > 0). Such wheels are taken out and L is allocated again over the others
  (pseudo-inverse of their columns) while they still span the body; otherwise those wheels
  get zero (the body torque's direction is then not kept). Counted in ``n_speed_saturated``.
* torque: if any |u_s,i| exceeds its motor limit, every wheel is scaled by the same factor
  min_i u_max,i / |u_s,i| < 1, so the body torque keeps its direction and only its size is
  cut. Counted in ``n_torque_saturated``.

The counters count samples (calls) at which the limit acted; ``n_binding`` counts, per
wheel, the samples at which that wheel was the binding one.
"""
import math

import numpy as np


class Allocation:
    """The result of one call: motor torques and what limited them."""

    __slots__ = ('u_s', 'torque_saturated', 'speed_saturated', 'scale', 'wheel', 'body')

    def __repr__(self):
        return ('Allocation(u_s=%r, torque_saturated=%r, speed_saturated=%r, scale=%r, '
                'wheel=%r)' % (self.u_s, self.torque_saturated, self.speed_saturated,
                               self.scale, self.wheel))


def _pinv_rows(axes):
    """Rows of -G^T (G G^T)^-1 as tuples (u_s,i = row_i . L), or None if G is not rank 3."""
    G = np.asarray(axes, dtype=float).T
    if G.shape[1] < 3 or np.linalg.matrix_rank(G, tol=1e-9) < 3:
        return None
    P = -G.T @ np.linalg.inv(G @ G.T)
    return tuple(tuple(float(x) for x in row) for row in P)


class Allocator:
    """
    Minimum-norm wheel-torque allocation for a :class:`~attitude_ftc.wheels.WheelArray`.

    :meth:`allocate_t` is the per-sample call (the headless loop and the ROS controller node
    alike).
    """

    def __init__(self, wheels):
        self.wheels = wheels
        self.rows = _pinv_rows(wheels.axes)
        self._subset = {}
        self.n_calls = 0
        self.n_torque_saturated = 0
        self.n_speed_saturated = 0
        self.n_binding = [0] * wheels.n       # per wheel: samples at which it bound

    def _rows_without(self, blocked):
        key = tuple(blocked)
        if key not in self._subset:
            keep = [i for i in range(self.wheels.n) if i not in blocked]
            sub = _pinv_rows(self.wheels.axes[keep])
            rows = None
            if sub is not None:
                rows = [(0.0, 0.0, 0.0)] * self.wheels.n
                for i, r in zip(keep, sub):
                    rows[i] = r
                rows = tuple(rows)
            self._subset[key] = rows
        return self._subset[key]

    def allocate_t(self, torque, speeds):
        """
        Motor torques for the body torque ``torque`` [N m] given the wheel ``speeds`` [rad/s].

        Returns an :class:`Allocation`: ``u_s`` (N floats), ``torque_saturated`` and
        ``speed_saturated`` (bools), ``scale`` (1.0 or the common factor), ``wheel`` (the
        index of the binding wheel, or None) and ``body`` = -G_s u_s, the body torque the
        wheels will give.
        """
        L0, L1, L2 = torque
        wh = self.wheels
        rows = self.rows
        u = [r[0] * L0 + r[1] * L1 + r[2] * L2 for r in rows]
        out = Allocation()
        out.speed_saturated = False
        blocked = [i for i, (ui, s, sm) in enumerate(zip(u, speeds, wh.speed_max))
                   if abs(s) >= sm and ui * s > 0.0]
        if blocked:
            out.speed_saturated = True
            self.n_speed_saturated += 1
            sub = self._rows_without(blocked)
            if sub is not None:
                u = [r[0] * L0 + r[1] * L1 + r[2] * L2 for r in sub]
            else:
                for i in blocked:
                    u[i] = 0.0
        worst = 1.0
        wheel = blocked[0] if blocked else None
        for i, (ui, um) in enumerate(zip(u, wh.u_max)):
            if abs(ui) > um and um / abs(ui) < worst:
                worst = um / abs(ui)
                wheel = i
        out.torque_saturated = worst < 1.0
        if wheel is not None:
            self.n_binding[wheel] += 1
        if out.torque_saturated:
            self.n_torque_saturated += 1
            # clamped too: the scaled value may round one ulp past the limit
            u = [min(um, max(-um, ui * worst)) for ui, um in zip(u, wh.u_max)]
        self.n_calls += 1
        out.u_s = tuple(u)
        out.scale = worst
        out.wheel = wheel
        b = wh.body_t(out.u_s)
        out.body = (-b[0], -b[1], -b[2])
        return out

    def status(self):
        """Counters for status / diagnostics."""
        return {'allocations': self.n_calls, 'wheel_torque_saturated': self.n_torque_saturated,
                'wheel_speed_saturated': self.n_speed_saturated}


def max_body_torque(wheels, direction):
    """
    Return the largest body torque [N m] along ``direction`` the allocator gives unscaled.

    min over the wheels of u_max,i / |(G^+ e)_i| (math.inf if the wheels are unlimited).
    """
    e = np.asarray(direction, dtype=float)
    e = e / np.linalg.norm(e)
    P = np.asarray(_pinv_rows(wheels.axes))
    per = np.abs(P @ e)
    with np.errstate(divide='ignore'):
        lim = np.where(per > 0.0, np.asarray(wheels.u_max) / per, math.inf)
    return float(lim.min())


__all__ = ['Allocation', 'Allocator', 'max_body_torque']
