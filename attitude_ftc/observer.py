"""
Disturbance observer for the sampled finite-time loop: estimate d of Eq. 8 and cancel it.

The rigid body of Eq. 8, J omega_dot = -omega^* J omega + u + d, written for the body
angular momentum p = J omega, is p_dot = -omega^* J omega + u + d. Between two samples
(period h, torque u held: zero-order hold) and with the disturbance locally a ramp,
d(t) = d_k + r_k (t - t_k), it is exactly

    p_(k+1) = p_k + h u_k + h d_k + h^2/2 r_k + G_k,   d_(k+1) = d_k + h r_k,   r_(k+1) = r_k
    G_k = integral of -omega^* J omega over [t_k, t_k + h]

(ZOH-exact: no discretisation error in the linear part; G_k, which vanishes to second
order at the target, is taken by the trapezoidal rule on the measured rates,
G_k = -h/2 (omega_k^* J omega_k + omega_(k+1)^* J omega_(k+1))). The observer is the
current-estimator form of that model per body axis, measured p = J omega:

    predict   p^- = p^ + h (u_a + d^) + h^2/2 r^ + G,   d^- = d^ + h r^,   r^- = r^
    correct   nu = J omega - p^-,  p^ = p^- + l1 nu,  d^ = d^- + l2/h nu,  r^ = r^- + l3/h^2 nu

with u_a the torque actually applied over the last period: the controller's own output
after the torque limit, ``delay`` updates old (the transport delay the guard assumes, 0 in
lockstep). The estimation error e = (p - p^, d - d^, r - r^) then obeys e+ = (I - L C) F e
whatever the torque (u is known), and the gains place its three poles at
a = exp(-omega_o h), the zero-order-hold image of a triple pole at -omega_o
(omega_o the bandwidth, rad/s):

    l1 = 1 - a^3,   l2 = 3/2 (1 - a)^2 (1 + a),   l3 = (1 - a)^3

(char. polynomial (w + l1 + l2 + l3/2) w^2 ... with w = z - 1, matched to (w + 1 - a)^3).
The controller adds -(d^ + (delay + 1/2) h r^), the estimate of the mean disturbance over
the period in which its torque will act, to the torque of Eq. 35 / 51 (or PD) before the
torque limit. A constant or ramp disturbance is cancelled exactly (the residual of Fig. 2
at 100 Hz goes to round-off), a slow sinusoid with an error of about 3 (2 pi f / omega_o)^2
of its amplitude.

Why it keeps the guard's stability result: with the linearised plant (the guard's model)
the error e evolves on its own, and the plant sees it only through the input u + d =
-A sigma - D omega + (d - d^ - ...), so the closed loop is block triangular: its poles are
the guard's poles of the loop without observer together with the observer's a (separation
principle). :func:`attitude_ftc.guard.mu_limit` with ``observer_bandwidth`` builds the
whole loop (plant, delay line, observer) and finds its critical mu; it differs from the
observer-free one only when the model is wrong (an inertia error, a delay other than the
assumed one), which :func:`attitude_ftc.guard.closed_loop_matrix` can analyse.

At an equilibrium (omega constant, hence 0) the observer's estimate is d exactly even when
J is wrong: p does not change, so d^ = -u_a = d. An inertia error changes the transient
and the stability margin (:func:`attitude_ftc.guard.mu_limit` with ``plant_inertia``), not
the residual.

One run (floats) or a batch (numpy arrays over the runs): the same elementwise arithmetic
(:mod:`attitude_ftc.vec3`), so run j of a batch is bit-identical to its single run. A
sample the controller could not evaluate (``ok`` False for a run) is not a measurement:
that run's estimate is held and its chain restarts at its next valid sample (p^ = J omega);
so does every run's when the update times do not step by one period (a re-arm, a gap).
"""
import collections
import math

import numpy as np

_ZERO = (0.0, 0.0, 0.0)


def observer_gains(bandwidth, h):
    """
    Return (a, l1, l2, l3): the pole a = exp(-omega_o h) and the gains placing it three times.

    ``bandwidth`` omega_o [rad/s] > 0, ``h`` the control period [s] > 0; see the module
    docstring.
    """
    a = math.exp(-bandwidth * h)
    b = 1.0 - a
    return a, 1.0 - a * a * a, 1.5 * b * b * (1.0 + a), b * b * b


def _gyro(J, w):
    """Return omega^* J omega (the same operations as dynamics._derivative)."""
    w0, w1, w2 = w
    h0 = J[0] * w0 + J[1] * w1 + J[2] * w2
    h1 = J[3] * w0 + J[4] * w1 + J[5] * w2
    h2 = J[6] * w0 + J[7] * w1 + J[8] * w2
    return (w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0)


def _select(mask, a, b):
    """Per run: a where mask, else b (3-tuples of components)."""
    return tuple(np.where(mask, x, y) for x, y in zip(a, b))


class DisturbanceObserver:
    """
    ZOH-exact momentum observer of a ramp disturbance (module docstring), one run or a batch.

    ``J_t`` the inertia the controller assumes (9 floats, row major), ``bandwidth``
    omega_o [rad/s], ``h`` the control period [s], ``delay`` the whole periods between a
    sample and its torque (the observer takes the torque ``delay`` updates old as the one
    applied), ``runs`` None (floats) or the batch size (arrays).
    """

    def __init__(self, J_t, bandwidth, h, delay=0, runs=None):
        if not (bandwidth > 0.0 and math.isfinite(bandwidth)):
            raise ValueError('observer bandwidth must be a finite number > 0 [rad/s]')
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError('the disturbance observer needs a control period h > 0 [s]')
        self.J = tuple(J_t)
        self.bandwidth = float(bandwidth)
        self.h = float(h)
        self.delay = int(delay)
        self.runs = runs
        self.pole, self.l1, l2, l3 = observer_gains(self.bandwidth, self.h)
        self.l2h = l2 / self.h
        self.l3h2 = l3 / (self.h * self.h)
        self.hh2 = 0.5 * self.h * self.h
        self.lead = (self.delay + 0.5) * self.h     # d^ + lead r^: mean d while u acts
        self.reset()

    def _zero(self):
        if self.runs is None:
            return _ZERO
        z = np.zeros(self.runs)
        return (z, z.copy(), z.copy())

    def reset(self):
        """Forget everything: estimate 0, no previous sample."""
        self.d_hat = self._zero()
        self.r_hat = self._zero()
        self._restart()

    def _restart(self):
        """Keep the estimate; the next valid sample starts a new chain (p^ = J omega)."""
        self.p_hat = self._zero()
        self._g_prev = self._zero()     # omega^* J omega at the last valid sample
        self._have = False if self.runs is None else np.zeros(self.runs, bool)
        self._torques = collections.deque(maxlen=self.delay + 1)
        self._t_prev = None

    def adopt(self, other):
        """Continue from another observer's estimate (same inertia and runs: a retune)."""
        if other is not None and other.runs == self.runs and other.J == self.J:
            self.d_hat, self.r_hat = other.d_hat, other.r_hat

    def estimate_t(self, t, omega, ok=True):
        """
        Correct with the measured rate ``omega`` at time t; return the feed-forward estimate.

        Returns d^ + (delay + 1/2) h r^ (N m, body frame), the mean disturbance expected
        over the period the torque computed now will act in. ``ok``: True, False, or per
        run (batch) whether this sample is a measurement. Call :meth:`applied_t` with the
        torque sent.
        """
        tp = self._t_prev
        if tp is not None and not 0.5 * self.h < t - tp < 1.5 * self.h:
            self._restart()
        self._t_prev = t
        one = self.runs is None
        J = self.J
        jw = (J[0] * omega[0] + J[1] * omega[1] + J[2] * omega[2],
              J[3] * omega[0] + J[4] * omega[1] + J[5] * omega[2],
              J[6] * omega[0] + J[7] * omega[1] + J[8] * omega[2])
        g1 = _gyro(J, omega)
        have = self._have
        full = len(self._torques) == self._torques.maxlen
        if full and (have is True or (not one and have.any())):
            u = self._torques[0]
            g0 = self._g_prev
            h, hh2, hg = self.h, self.hh2, -0.5 * self.h
            l1, l2h, l3h2 = self.l1, self.l2h, self.l3h2
            d, r, p = self.d_hat, self.r_hat, self.p_hat
            # predict, innovation nu = J omega - p^-, correct (written out per axis)
            p0 = p[0] + h * (u[0] + d[0]) + hh2 * r[0] + hg * (g0[0] + g1[0])
            p1 = p[1] + h * (u[1] + d[1]) + hh2 * r[1] + hg * (g0[1] + g1[1])
            p2 = p[2] + h * (u[2] + d[2]) + hh2 * r[2] + hg * (g0[2] + g1[2])
            n0, n1, n2 = jw[0] - p0, jw[1] - p1, jw[2] - p2
            p_new = (p0 + l1 * n0, p1 + l1 * n1, p2 + l1 * n2)
            d_new = (d[0] + h * r[0] + l2h * n0, d[1] + h * r[1] + l2h * n1,
                     d[2] + h * r[2] + l2h * n2)
            r_new = (r[0] + l3h2 * n0, r[1] + l3h2 * n1, r[2] + l3h2 * n2)
            if one:
                if ok is True:
                    self.p_hat, self.d_hat, self.r_hat = p_new, d_new, r_new
            else:
                use = have & ok
                if use.all():
                    self.p_hat, self.d_hat, self.r_hat = p_new, d_new, r_new
                else:
                    self.p_hat = _select(use, p_new, jw)
                    self.d_hat = _select(use, d_new, d)
                    self.r_hat = _select(use, r_new, r)
        else:
            self.p_hat = jw
        if one:
            self._have = ok is True
            if ok is True:
                self._g_prev = g1
        elif ok is True:
            self._have = np.ones(self.runs, bool)
            self._g_prev = g1
        else:
            okv = np.broadcast_to(ok, (self.runs,))
            self._have = okv.copy()
            self._g_prev = _select(okv, g1, self._g_prev)
        d, r, c = self.d_hat, self.r_hat, self.lead
        return (d[0] + c * r[0], d[1] + c * r[1], d[2] + c * r[2])

    def applied_t(self, u):
        """Record the torque sent at this sample (after the torque limit)."""
        self._torques.append(u)

    @property
    def estimate(self):
        """d^ (N m, body frame): floats, or arrays over the runs."""
        return self.d_hat


__all__ = ['DisturbanceObserver', 'observer_gains']
