"""
Sampled-data stability guard for the finite-time laws.

The paper evaluates Eqs. 35/51 in continuous time. On a digital controller the torque is
computed every h seconds and held (zero-order hold). Near the target the closed loop is
linear with gains that grow like mu^2 (rate loop) and mu^4 (attitude loop), so for a given
h there is a largest mu beyond which the sampled loop diverges, whatever kappa says.

Linearisation at the target (sigma = omega = 0, mu frozen: mu_dot = 0, which is the
regime once mu is capped; the gyroscopic terms are second order and drop out):
    u = -A sigma - D omega,
    A = phi mu^4 K + 1/2 mu^(lambda-4) I,     D = mu^2 (K + phi J / 4),
    K = (k/2 + 2/t_f) J + 1/2 I,  phi = 2 (lambda/t_f + k).
Plant sigma_dot = omega / 4, J omega_dot = u, exactly discretised over h with u held
(the system is nilpotent, so RK4 is exact for it too):
    x+ = (Phi - Gamma [A D]) x,  Phi = [[I, h/4 I], [0, I]],  Gamma = [[h^2/8 J^-1], [h J^-1]].
The loop is stable iff the spectral radius rho(mu) of that 6x6 matrix is < 1.

Transport delay: with ``delay = d`` whole control periods between the state sample and
the torque it produces (a real-time loop: estimator timer phase plus latency; lockstep
has none), u_k = -[A D] x_(k-d) and the loop is the 6 (d + 1) companion system
    z+ = M z,  z = (x_k, x_(k-1), ..., x_(k-d)),  x_(k+1) = Phi x_k - Gamma [A D] x_(k-d).
A delay of one period lowers mu_critical from 12.9 to 8.4 for the paper's gains (two: 6.5).

``rho`` falls from about 1 at mu = 1 (slow convergence), reaches a minimum, and rises
through 1 at ``mu_critical``. The guard's cap is ``(1 - margin) mu_critical`` (default
margin 0.25: at the cap the mu^2 rate-loop gains could still grow 1.8x and the mu^4
attitude-loop gains 3.2x before the loop loses stability; rho there is reported). The
controller never lets mu exceed that cap, so no kappa in (0, 1) can make the sampled loop
diverge at the target.

With the disturbance observer (:mod:`attitude_ftc.observer`, ``observer_bandwidth`` > 0)
the loop has the observer's 9 states and the torque register it reads in it:
:func:`observer_loop_matrix` builds that whole linear loop and ``mu_limit`` searches its
spectral radius the same way. With the model exact (the plant's J is the controller's and
the observer assumes the loop's delay) the loop is block triangular (separation): rho is
max(rho without observer, exp(-omega_o h)) and mu_critical is the observer-free one; a
plant inertia other than the controller's (``plant_inertia``) or a delay other than the
observer's (``observer_delay``) couples them, and the same search then finds where the
coupled loop loses stability.
"""
import functools
import math

import numpy as np


def closed_loop_matrix(J, lam, k, t_f, h, mu, delay=0, observer_bandwidth=0.0,
                       observer_delay=None, plant_inertia=None):
    """
    Return the discrete closed-loop matrix of the linearised ZOH loop at fixed mu.

    It is 6x6, or 6 (delay + 1) square with a transport delay of ``delay`` control periods.
    With ``observer_bandwidth`` > 0 or a ``plant_inertia``: :func:`observer_loop_matrix`.
    """
    if observer_bandwidth > 0.0 or plant_inertia is not None:
        return observer_loop_matrix(J, lam, k, t_f, h, mu, observer_bandwidth, delay,
                                    observer_delay, plant_inertia)
    J = np.asarray(J, dtype=float).reshape(3, 3)
    I3 = np.eye(3)
    phi = 2.0 * (lam / t_f + k)
    K = (0.5 * k + 2.0 / t_f) * J + 0.5 * I3
    A = phi * mu ** 4 * K + 0.5 * mu ** (lam - 4.0) * I3
    D = mu ** 2 * (K + 0.25 * phi * J)
    Ji = np.linalg.inv(J)
    Phi = np.block([[I3, 0.25 * h * I3], [np.zeros((3, 3)), I3]])
    Gam = np.vstack([h * h / 8.0 * Ji, h * Ji])
    GK = Gam @ np.hstack([A, D])
    d = int(delay)
    if d <= 0:
        return Phi - GK
    n = 6 * (d + 1)
    M = np.zeros((n, n))
    M[:6, :6] = Phi
    M[:6, 6 * d:] -= GK
    M[6:, :-6] = np.eye(6 * d)           # shift register of past states
    return M


def _gain_matrices(J, lam, k, t_f, mu):
    """Return A and D of the linearised law (module docstring)."""
    I3 = np.eye(3)
    phi = 2.0 * (lam / t_f + k)
    K = (0.5 * k + 2.0 / t_f) * J + 0.5 * I3
    return phi * mu ** 4 * K + 0.5 * mu ** (lam - 4.0) * I3, mu ** 2 * (K + 0.25 * phi * J)


def observer_loop_matrix(J, lam, k, t_f, h, mu, observer_bandwidth=0.0, delay=0,
                         observer_delay=None, plant_inertia=None):
    """
    Return the linearised ZOH loop at fixed mu with the disturbance observer in it.

    State s_j = (sigma_j, omega_j, u_(j-1), ..., u_(j-m), p^, d^, r^) at sample j, the
    observer's after its correction at j - 1 (m = max(delay, observer_delay + 1) torques,
    most recent first). One sample, as :class:`attitude_ftc.observer.DisturbanceObserver`
    and the controller compute it with the gyroscopic terms dropped (second order):
        p^- = p^ + h (u_(j-1-d_o) + d^) + h^2/2 r^,  d^- = d^ + h r^,  nu = J omega_j - p^-
        p^+ = p^- + l1 nu,  d^+ = d^- + l2/h nu,  r^+ = r^ + l3/h^2 nu
        u_j = -A sigma_j - D omega_j - (d^+ + (d_o + 1/2) h r^+)
        x_(j+1) = Phi x_j + Gamma_p u_(j-delay)
    with Gamma_p built on ``plant_inertia`` (None: J) and d_o = ``observer_delay`` (None:
    ``delay``, what the controller's observer assumes). ``observer_bandwidth`` 0: no
    observer (the loop of :func:`closed_loop_matrix`, with the plant's inertia).
    """
    from .observer import observer_gains
    J = np.asarray(J, dtype=float).reshape(3, 3)
    Jp = J if plant_inertia is None else np.asarray(plant_inertia, dtype=float).reshape(3, 3)
    Jpi = np.linalg.inv(Jp)
    A, D = _gain_matrices(J, lam, k, t_f, mu)
    d = int(delay)
    obs = observer_bandwidth > 0.0
    d_o = d if observer_delay is None else int(observer_delay)
    m = max(d, d_o + 1 if obs else 0)
    n = 6 + 3 * m + (9 if obs else 0)
    eye = np.eye(n)

    def rows(i):
        return eye[i:i + 3]

    sig, om = rows(0), rows(3)
    U = [rows(6 + 3 * i) for i in range(m)]
    u = -A @ sig - D @ om
    if obs:
        _, l1, l2, l3 = observer_gains(observer_bandwidth, h)
        p, dh, r = rows(n - 9), rows(n - 6), rows(n - 3)
        pm = p + h * (U[d_o] + dh) + 0.5 * h * h * r
        nu = J @ om - pm
        p_new = pm + l1 * nu
        d_new = dh + h * r + l2 / h * nu
        r_new = r + l3 / (h * h) * nu
        u = u - (d_new + (d_o + 0.5) * h * r_new)
    applied = u if d == 0 else U[d - 1]
    blocks = [sig + 0.25 * h * om + h * h / 8.0 * Jpi @ applied, om + h * Jpi @ applied]
    if m:
        blocks += [u] + U[:-1]
    if obs:
        blocks += [p_new, d_new, r_new]
    return np.vstack(blocks)


def spectral_radius(J, lam, k, t_f, h, mu, delay=0, observer_bandwidth=0.0,
                    observer_delay=None, plant_inertia=None):
    """Return rho, the spectral radius of :func:`closed_loop_matrix`."""
    return float(np.max(np.abs(np.linalg.eigvals(
        closed_loop_matrix(J, lam, k, t_f, h, mu, delay, observer_bandwidth, observer_delay,
                           plant_inertia)))))


def _bisect(fun, lo, hi, tol=1e-6):
    """Largest x in [lo, hi] with fun(x) True, given fun(lo) True and fun(hi) False."""
    while hi - lo > tol * lo:
        mid = math.sqrt(lo * hi)
        if fun(mid):
            lo = mid
        else:
            hi = mid
    return lo


class GuardResult:
    """mu_critical (rho = 1), mu_cap (what the controller enforces), rho at the cap."""

    __slots__ = ('mu_critical', 'mu_cap', 'rho_cap', 'margin', 'h', 'met_margin')

    def __init__(self, mu_critical, mu_cap, rho_cap, margin, h, met_margin):
        self.mu_critical = mu_critical
        self.mu_cap = mu_cap
        self.rho_cap = rho_cap
        self.margin = margin
        self.h = h
        self.met_margin = met_margin

    def __repr__(self):
        return ('GuardResult(mu_critical=%.6g, mu_cap=%.6g, rho_cap=%.4f, margin=%g, h=%g)'
                % (self.mu_critical, self.mu_cap, self.rho_cap, self.margin, self.h))


def mu_limit(J, lam, k, t_f, h, margin=0.25, mu_max=1e6, delay=0, observer_bandwidth=0.0,
             plant_inertia=None):
    """
    Sampled-data limit on mu for control period h (s); see the module docstring.

    Returns a :class:`GuardResult`. ``h <= 0`` means continuous time: no limit (inf).
    ``observer_bandwidth`` > 0: the loop with the disturbance observer in it;
    ``plant_inertia``: a plant whose J differs from the controller's (an analysis: the
    controller itself only knows its own J).
    Results are memoised on the arguments (the search solves ~150 6x6 eigenproblems,
    and every controller re-arm or Monte Carlo run with the same gains asks again).
    """
    key = (tuple(float(x) for x in np.asarray(J, dtype=float).reshape(9)), float(lam),
           float(k), float(t_f), float(h), float(margin), float(mu_max), int(delay))
    if observer_bandwidth > 0.0 or plant_inertia is not None:
        Jp = None if plant_inertia is None else tuple(
            float(x) for x in np.asarray(plant_inertia, dtype=float).reshape(9))
        return _mu_limit_cached(*key, float(observer_bandwidth), Jp)
    return _mu_limit_cached(*key)


@functools.lru_cache(maxsize=256)
def _mu_limit_cached(J9, lam, k, t_f, h, margin, mu_max, delay, bandwidth=0.0, Jp9=None):
    return _mu_limit(np.reshape(J9, (3, 3)), lam, k, t_f, h, margin, mu_max, delay,
                     bandwidth, None if Jp9 is None else np.reshape(Jp9, (3, 3)))


def _mu_limit(J, lam, k, t_f, h, margin, mu_max, delay, bandwidth=0.0, Jp=None):
    if not h > 0.0:
        return GuardResult(math.inf, math.inf, 0.0, margin, h, True)
    if not 0.0 <= margin < 1.0:
        raise ValueError('guard margin must be in [0, 1)')

    def rho(mu):
        return spectral_radius(J, lam, k, t_f, h, mu, delay, bandwidth, None, Jp)

    # First instability on a geometric grid (about 2 % apart), then bisection.
    grid = np.geomspace(1.0, mu_max, 700)
    prev = 1.0
    for m in grid:
        if rho(m) >= 1.0:
            break
        prev = float(m)
    else:
        return GuardResult(math.inf, math.inf, rho(mu_max), margin, h, True)
    if m == grid[0]:
        return GuardResult(1.0, 1.0, rho(1.0), margin, h, False)
    mu_crit = _bisect(lambda x: rho(x) < 1.0, prev, float(m))
    cap = max(1.0, (1.0 - margin) * mu_crit)
    return GuardResult(mu_crit, cap, rho(cap), margin, h, rho(cap) < 1.0)
