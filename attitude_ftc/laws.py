"""
Finite-time control laws of the paper, and a PD baseline.

Notation (paper): sigma MRP attitude, omega body rate, J inertia, t_f final time,
lambda > 0 and k > 0 gains, phi = 2 (lambda / t_f + k) (Eq. 20), mu(t) the gain schedule
(:mod:`attitude_ftc.schedule`), K = (k/2 + 2/t_f) J + 1/2 I (the gain matrix of Eq. 35).

Regulation (set point sigma = 0, omega = 0):
    omega_r     = -phi mu^2 sigma                                              (20)
    omega_e     = omega - omega_r                                              (30)
    omega_r_dot = -phi (2 mu mu_dot sigma + mu^2 g(sigma) omega)               (36)
    u = -K mu^2 omega_e - 1/2 mu^(lambda-4) sigma + omega^* J omega + J omega_r_dot  (35)
With mu_dot = mu^2 / t_f, Eq. 36 is the paper's expression
-phi mu^2 [(2/t_f) mu sigma + g(sigma) omega]; once mu is capped (Eq. 52) mu_dot = 0,
and omega_r_dot is the true derivative of the omega_r actually commanded.

Tracking (Eqs. 47-51), derived again from V = mu^lambda ln(1 + ds^T ds) +
1/2 mu^4 dw_e^T J dw_e (the printed Eq. 51 has two slips: its mu^(lambda-4) term must act
on delta-sigma, not sigma, and its J omega_r_dot term must be J delta-omega_r_dot of Eq. 50):
    ds = sigma (x) sigma_d^{-1},  w_d^B = C(ds) omega_d,  dw = omega - w_d^B
    dw_r     = -phi mu^2 ds                                                    (47)
    dw_e     = dw - dw_r
    dw_r_dot = -phi (2 mu mu_dot ds + mu^2 g(ds) dw)                           (50)
    u = -K mu^2 dw_e - 1/2 mu^(lambda-4) ds + omega^* J omega + J dw_r_dot
        - J (dw^* C(ds) omega_d) + J C(ds) omega_d_dot                         (51, corrected)
(using C_dot(ds) = -dw^* C(ds)). With sigma_d = omega_d = omega_d_dot = 0 it reduces to
Eq. 35 exactly.

Lyapunov function (31): V = mu^lambda ln(1 + s^T s) + 1/2 mu^4 w_e^T J w_e; along the
closed loop V_dot <= -k mu^2 V + 1/2 mu^2 d_bar^2 (37).
"""
from .mrp import dcm_vec_t, kinematics_t, relative_t
from .vec3 import cross, dot, log1p, matvec, power


class LawGains:
    """Constants of the laws for (J, lambda, k, t_f); tuples for the kernels."""

    __slots__ = ('J', 'K', 'phi', 'lam', 'k', 't_f')

    def __init__(self, J_t, lam, k, t_f):
        self.J = tuple(J_t)
        self.lam = float(lam)
        self.k = float(k)
        self.t_f = float(t_f)
        self.phi = 2.0 * (self.lam / self.t_f + self.k)                       # Eq. 20
        c = 0.5 * self.k + 2.0 / self.t_f
        K = [c * x for x in self.J]
        K[0] += 0.5
        K[4] += 0.5
        K[8] += 0.5
        self.K = tuple(K)                                                      # Eq. 35


def _backstepping_t(g, ds, dw, omega, mu, mu_dot, trans=None, cwdd=None, h_w=None):
    """
    Compute the backstepping torque of Eq. 35, or of Eq. 51 (corrected) when tracking.

    Eq. 35 on the errors (ds, dw) = (sigma, omega) with Eqs. 20 and 36; given the
    tracking terms trans = dw x C(ds) omega_d and cwdd = C(ds) omega_d_dot, Eq. 51
    (corrected) with Eqs. 47-50: they join omega_r_dot inside the one product with J.
    With reaction wheels of momentum ``h_w`` (body axes), the gyroscopic term omega^* J omega
    of Eqs. 35 and 51 becomes omega^* (J omega + h_w): the derivation of Eq. 35 with
    J omega_dot = -omega^* (J omega + h_w) + u + d (:mod:`attitude_ftc.wheels`) cancels the
    total angular momentum. ``h_w`` None: exactly the arithmetic of the ideal actuator.
    """
    phi = g.phi
    J = g.J
    m2 = mu * mu
    a = phi * m2
    we = (dw[0] + a * ds[0], dw[1] + a * ds[1], dw[2] + a * ds[2])
    sd = kinematics_t(ds, dw)
    b = 2.0 * phi * mu * mu_dot
    wrd = (-(b * ds[0] + a * sd[0]), -(b * ds[1] + a * sd[1]), -(b * ds[2] + a * sd[2]))
    if trans is not None:
        wrd = (wrd[0] - trans[0] + cwdd[0], wrd[1] - trans[1] + cwdd[1],
               wrd[2] - trans[2] + cwdd[2])
    # J wrd, omega x (J omega) and K we: vec3.matvec / cross written out (same operations,
    # same order, so the same bits), this runs every control step
    r0, r1, r2 = wrd
    w0, w1, w2 = omega
    e0, e1, e2 = we
    h0 = J[0] * w0 + J[1] * w1 + J[2] * w2
    h1 = J[3] * w0 + J[4] * w1 + J[5] * w2
    h2 = J[6] * w0 + J[7] * w1 + J[8] * w2
    if h_w is not None:
        h0, h1, h2 = h0 + h_w[0], h1 + h_w[1], h2 + h_w[2]
    K = g.K
    c = 0.5 * power(mu, g.lam - 4.0)
    return (-m2 * (K[0] * e0 + K[1] * e1 + K[2] * e2) - c * ds[0] + (w1 * h2 - w2 * h1)
            + (J[0] * r0 + J[1] * r1 + J[2] * r2),
            -m2 * (K[3] * e0 + K[4] * e1 + K[5] * e2) - c * ds[1] + (w2 * h0 - w0 * h2)
            + (J[3] * r0 + J[4] * r1 + J[5] * r2),
            -m2 * (K[6] * e0 + K[7] * e1 + K[8] * e2) - c * ds[2] + (w0 * h1 - w1 * h0)
            + (J[6] * r0 + J[7] * r1 + J[8] * r2))


def regulation_torque_t(g, sigma, omega, mu, mu_dot, h_w=None):
    """Eq. 35 with Eqs. 20 and 36 (tuples in, tuple out); h_w: wheel momentum or None."""
    return _backstepping_t(g, sigma, omega, omega, mu, mu_dot, h_w=h_w)


def tracking_errors_t(sigma, omega, sigma_d, omega_d):
    """(delta-sigma, delta-omega, omega_d in body axes C(ds) omega_d)."""
    ds = relative_t(sigma, sigma_d)
    wdb = dcm_vec_t(ds, omega_d)
    return ds, (omega[0] - wdb[0], omega[1] - wdb[1], omega[2] - wdb[2]), wdb


def tracking_torque_t(g, sigma, omega, sigma_d, omega_d, omega_d_dot, mu, mu_dot, h_w=None):
    """Eq. 51 (corrected) with Eqs. 47-50. Returns (u, ds, dw)."""
    ds, dw, wdb = tracking_errors_t(sigma, omega, sigma_d, omega_d)
    return (tracking_torque_from_errors_t(g, ds, dw, omega, wdb, omega_d_dot, mu, mu_dot,
                                          h_w), ds, dw)


def tracking_torque_from_errors_t(g, ds, dw, omega, wdb, omega_d_dot, mu, mu_dot, h_w=None):
    """Eq. 51 (corrected) given ds, dw, omega and w_d^B = C(ds) omega_d."""
    return _backstepping_t(g, ds, dw, omega, mu, mu_dot, cross(dw, wdb),
                           dcm_vec_t(ds, omega_d_dot), h_w)


def lyapunov_t(g, ds, dw, mu):
    """V of Eq. 31 on the (tracking) errors; ds = sigma, dw = omega when regulating."""
    a = g.phi * mu * mu
    we = (dw[0] + a * ds[0], dw[1] + a * ds[1], dw[2] + a * ds[2])
    return (power(mu, g.lam) * log1p(dot(ds, ds))
            + 0.5 * power(mu, 4.0) * dot(we, matvec(g.J, we)))


def pd_torque_t(J, K, P, ds, dw, omega, wdb=None, omega_d_dot=None, h_w=None):
    """
    Compute the MRP PD law (Basilisk MRP_Feedback with Ki = 0, no known torque).

    u = -K ds - P dw + omega^* J omega (+ J (C w_d_dot - dw^* C w_d) when tracking); with
    wheel momentum h_w, omega^* (J omega + h_w) (as MRP_Feedback with its wheel inputs).
    """
    Jw = matvec(J, omega)
    if h_w is not None:
        Jw = (Jw[0] + h_w[0], Jw[1] + h_w[1], Jw[2] + h_w[2])
    gyro = cross(omega, Jw)
    u = (-K * ds[0] - P * dw[0] + gyro[0],
         -K * ds[1] - P * dw[1] + gyro[1],
         -K * ds[2] - P * dw[2] + gyro[2])
    if wdb is not None:
        cwdd = dcm_vec_t(ds, omega_d_dot)
        trans = cross(dw, wdb)
        ff = matvec(J, (cwdd[0] - trans[0], cwdd[1] - trans[1], cwdd[2] - trans[2]))
        u = (u[0] + ff[0], u[1] + ff[1], u[2] + ff[2])
    return u


def law_t(g, mode, pd_K, pd_P, sigma, omega, ref, mu, mu_dot, h_w=None):
    """
    Return the torque of the selected law and the errors it acted on: (u, ds, dw).

    ``mode`` 'track' with a reference ``ref = (sigma_d, omega_d, omega_d_dot)``: Eq. 51;
    'pd': the PD baseline (tracking the reference if one is given); otherwise (also
    'track' before a reference exists) Eq. 35, which holds the origin. ``h_w``: the
    reaction wheels' momentum [N m s, body axes] for the gyroscopic term, or None (ideal
    torque actuator).
    """
    if mode == 'track' and ref is not None:
        return tracking_torque_t(g, sigma, omega, ref[0], ref[1], ref[2], mu, mu_dot, h_w)
    if mode == 'pd':
        if ref is not None:
            ds, dw, wdb = tracking_errors_t(sigma, omega, ref[0], ref[1])
            return pd_torque_t(g.J, pd_K, pd_P, ds, dw, omega, wdb, ref[2], h_w), ds, dw
        return pd_torque_t(g.J, pd_K, pd_P, sigma, omega, omega, h_w=h_w), sigma, omega
    return _backstepping_t(g, sigma, omega, omega, mu, mu_dot, h_w=h_w), sigma, omega
