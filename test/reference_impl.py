"""
Independent re-implementation of the paper's equations with numpy matrices.

Written straight from the paper (Eqs. 3, 5, 6, 8, 20, 35, 36, 47-51, with the two
corrections of Eq. 51), without the component kernels of the package, as the test oracle
in the Basilisk style: module under test vs. a second, plain implementation.
"""
import numpy as np


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def B(s):
    s = np.asarray(s, float)
    return (1 - s @ s) * np.eye(3) + 2 * skew(s) + 2 * np.outer(s, s)


def C(s):
    s = np.asarray(s, float)
    S = skew(s)
    return np.eye(3) + (8 * S @ S - 4 * (1 - s @ s) * S) / (1 + s @ s) ** 2


def compose(s1, s2):
    """Eq. 5 as printed (divides by zero at 360 deg: the package must not)."""
    s1 = np.asarray(s1, float)
    s2 = np.asarray(s2, float)
    num = (1 - s1 @ s1) * s2 + (1 - s2 @ s2) * s1 + 2 * skew(s2) @ s1
    return num / (1 + (s1 @ s1) * (s2 @ s2) - 2 * s1 @ s2)


def gains(J, lam, k, t_f):
    phi = 2 * (lam / t_f + k)
    K = 0.5 * k * J + 2 / t_f * J + 0.5 * np.eye(3)
    return phi, K


def regulation(J, lam, k, t_f, sigma, omega, mu, mu_dot):
    """
    Compute the regulation torque of Eq. 35, independently of the package.

    Eq. 35 with omega_r of Eq. 20 and omega_r_dot the derivative of Eq. 20 (Eq. 36
    when mu_dot = mu^2 / t_f).
    """
    phi, K = gains(J, lam, k, t_f)
    g = B(sigma) / 4
    wr = -phi * mu ** 2 * sigma
    we = omega - wr
    wr_dot = -phi * (2 * mu * mu_dot * sigma + mu ** 2 * g @ omega)
    return (-K @ we * mu ** 2 - 0.5 * mu ** (lam - 4) * sigma
            + skew(omega) @ J @ omega + J @ wr_dot)


def tracking(J, lam, k, t_f, sigma, omega, sigma_d, omega_d, omega_d_dot, mu, mu_dot,
             printed=False):
    """Eq. 51 corrected (printed=False) or as printed (sigma and J omega_r_dot)."""
    phi, K = gains(J, lam, k, t_f)
    ds = compose(sigma, -np.asarray(sigma_d))
    if ds @ ds > 1:
        ds = -ds / (ds @ ds)
    Cd = C(ds)
    dw = omega - Cd @ omega_d
    dwr = -phi * mu ** 2 * ds
    dwe = dw - dwr
    dwr_dot = -phi * mu ** 2 * (2 / t_f * mu * ds + B(ds) / 4 @ dw) if mu_dot != 0 else \
        -phi * mu ** 2 * (B(ds) / 4 @ dw)
    if mu_dot != 0:
        dwr_dot = -phi * (2 * mu * mu_dot * ds + mu ** 2 * B(ds) / 4 @ dw)
    if printed:
        wr_dot = -phi * (2 * mu * mu_dot * sigma + mu ** 2 * B(sigma) / 4 @ omega)
        return (-K @ dwe * mu ** 2 - 0.5 * mu ** (lam - 4) * sigma
                + skew(omega) @ J @ omega + J @ wr_dot
                - J @ skew(dw) @ Cd @ omega_d + J @ Cd @ omega_d_dot)
    return (-K @ dwe * mu ** 2 - 0.5 * mu ** (lam - 4) * ds
            + skew(omega) @ J @ omega + J @ dwr_dot
            - J @ skew(dw) @ Cd @ omega_d + J @ Cd @ omega_d_dot)


def euler(J, omega, u, d):
    """omega_dot from Eq. 8."""
    return np.linalg.solve(J, -skew(omega) @ J @ omega + u + d)
