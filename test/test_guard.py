"""Sampled-data guard: the 100 Hz loop's mu limit, checked by brute force."""
import math

from attitude_ftc import guard, scenarios
from attitude_ftc.control import ControllerConfig, FiniteTimeController, PAPER_INERTIA
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.simulate import simulate
import numpy as np
import pytest

J = np.array(PAPER_INERTIA)
H = 0.01


def sampled_map(ctl, body, x, t=0.0):
    u = ctl.update_t(t, tuple(x[:3]), tuple(x[3:])).u
    s, w = body.step_t(tuple(x[:3]), tuple(x[3:]), u, H, 1)
    return np.r_[s, w]


def frozen_controller(mu, lam=8.0, k=1.0):
    """Return a controller whose mu is fixed at ``mu`` (kappa cap reached, mu_dot = 0)."""
    cfg = ControllerConfig(lam=lam, k=k, kappa=1.0 - 1.0 / mu, guard=False, control_period=H)
    ctl = FiniteTimeController(cfg)
    ctl.arm(-1000.0)
    return ctl


@pytest.mark.parametrize('mu', [2.0, 8.0, 12.0])
def test_linearisation_matches_jacobian_of_the_real_sampled_loop(mu):
    body = RigidBody(J)
    ctl = frozen_controller(mu)
    eps = 1e-7
    M = np.empty((6, 6))
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = eps
        M[:, j] = (sampled_map(ctl, body, dx) - sampled_map(ctl, body, -dx)) / (2 * eps)
    np.testing.assert_allclose(M, guard.closed_loop_matrix(J, 8.0, 1.0, 30.0, H, mu),
                               rtol=1e-5, atol=1e-6)


def brute_force_mu_critical(lam, k):
    """
    Find the largest mu for which the nonlinear 100 Hz loop contracts, by bisection.

    Largest mu for which the nonlinear 100 Hz loop, started 1e-6 off the target,
    contracts over 20 s (bisection on simulation outcomes only).
    """
    return brute_force_delayed(0, lam, k)


@pytest.mark.parametrize('lam,k', [(8.0, 1.0), (2.0, 0.5)])
def test_guard_limit_agrees_with_brute_force_within_5_percent(lam, k):
    g = guard.mu_limit(J, lam, k, 30.0, H)
    mu_bf = brute_force_mu_critical(lam, k)
    assert g.mu_critical == pytest.approx(mu_bf, rel=0.05)
    assert g.mu_cap == pytest.approx(0.75 * g.mu_critical)
    assert g.rho_cap < 1.0 and g.met_margin


def test_guard_scales_with_sample_period():
    a = guard.mu_limit(J, 8.0, 1.0, 30.0, 0.01).mu_critical
    b = guard.mu_limit(J, 8.0, 1.0, 30.0, 0.001).mu_critical
    # rate-loop gains grow like mu^2: ten times faster sampling allows ~sqrt(10) more mu
    assert b / a == pytest.approx(math.sqrt(10.0), rel=0.1)
    assert math.isinf(guard.mu_limit(J, 8.0, 1.0, 30.0, 0.0).mu_cap)


def test_paper_kappa_diverges_at_100hz_without_guard_and_converges_with_it():
    """
    The paper's kappa diverges at 100 Hz without the guard and converges with it.

    Without the guard the 100 Hz Fig. 1 loop (kappa = 0.995: mu grows to 200) is
    finite while mu is below the guard's mu_critical and goes non-finite
    (Result.diverged) after mu has passed it, before t_f; with the guard it converges.
    """
    scn = scenarios.get('fig1_regulation')
    bad = simulate(scn, guard=False)
    good = simulate(scn, guard=True)
    mu_critical = good.guard.mu_critical
    above = bad.mu > mu_critical                        # (NaN once diverged: False)
    assert bad.mu[0] < mu_critical and above.any()
    t_crit = bad.t[np.argmax(above)]                    # mu grows monotonically
    assert bad.diverged is not None and t_crit < bad.diverged < scn.controller.t_f
    ns, nw, nu = bad.norms()
    assert np.all(np.isfinite(nu[bad.t <= t_crit])) and np.all(ns[bad.t <= t_crit] <= 1.0)
    assert not np.isfinite(nu[-1])
    ns, nw, nu = good.norms()
    assert np.all(np.isfinite(nu)) and ns[-1] < 1e-14 and nw[-1] < 1e-14
    assert good.cap_reason == 'guard'
    assert good.mu.max() == pytest.approx(good.guard.mu_cap)
    assert good.guard.mu_cap < 1.0 / (1.0 - 0.995)


@pytest.mark.parametrize('kappa', [0.5, 0.9, 0.95, 0.99, 0.995, 0.9999])
def test_no_kappa_makes_the_guarded_100hz_loop_diverge(kappa):
    scn = scenarios.get('fig1_regulation')
    scn = scn.replace(controller=scn.controller.replace(kappa=kappa), duration=40.0)
    r = simulate(scn, guard=True)
    ns, nw, nu = r.norms()
    assert np.all(np.isfinite(nu))
    assert ns[-1] < 1e-6 and nw[-1] < 1e-6
    assert np.all(ns[r.t > 15.0] < 1e-3)


def brute_force_delayed(delay, lam=8.0, k=1.0):
    """
    Find mu_critical of the nonlinear loop whose torque uses a ``delay`` periods old state.

    mu_critical of the nonlinear loop whose torque uses the state ``delay`` periods old:
    the largest mu for which it contracts over 20 s from 1e-6 off the target.
    """
    body = RigidBody(J)

    def stable(mu):
        ctl = frozen_controller(mu, lam, k)
        x = np.array([1e-6, -2e-6, 1.5e-6, 1e-6, 1e-6, -1e-6])
        hist = [x] * (delay + 1)
        n0 = np.linalg.norm(x)
        for i in range(2000):
            old = hist[-1 - delay]
            u = ctl.update_t(i * H, tuple(old[:3]), tuple(old[3:])).u
            s, w = body.step_t(tuple(x[:3]), tuple(x[3:]), u, H, 1)
            x = np.r_[s, w]
            hist.append(x)
            if not np.all(np.isfinite(x)) or np.linalg.norm(x) > 1e3 * n0:
                return False
        return np.linalg.norm(x) < n0

    lo, hi = 1.5, 40.0
    assert stable(lo) and not stable(hi)
    while hi / lo > 1.002:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@pytest.mark.parametrize('delay', [1, 2])
def test_guard_with_transport_delay_agrees_with_brute_force(delay):
    g = guard.mu_limit(J, 8.0, 1.0, 30.0, H, delay=delay)
    assert g.mu_critical < guard.mu_limit(J, 8.0, 1.0, 30.0, H).mu_critical
    assert g.mu_critical == pytest.approx(brute_force_delayed(delay), rel=0.05)
    M = guard.closed_loop_matrix(J, 8.0, 1.0, 30.0, H, g.mu_cap, delay)
    assert M.shape == (6 * (delay + 1),) * 2


def delayed_fig1(delay, guard_delay, duration=30.0):
    """Fig. 1 (kappa = 0.995) at 100 Hz whose torque uses the state ``delay`` periods old."""
    scn = scenarios.get('fig1_regulation')
    body = RigidBody(J)
    ctl = FiniteTimeController(scn.controller.replace(control_period=H,
                                                      guard_delay=guard_delay))
    s, w = tuple(scn.sigma0), tuple(scn.omega0)
    hist = [(s, w)] * (delay + 1)
    for i in range(int(round(duration / H))):
        so, wo = hist[-1 - delay]
        u = ctl.update_t(i * H, so, wo).u
        s, w = body.step_t(s, w, u, H, 1)
        if not all(map(math.isfinite, s + w)) or max(map(abs, w)) > 10.0:
            return math.inf
        hist.append((s, w))
    return float(np.linalg.norm(s))


def test_guard_delay_keeps_a_delayed_loop_stable():
    """
    The guard told about a transport delay keeps the delayed loop stable.

    One period of transport delay (a real-time loop) makes the delay-free cap
    (mu 9.66 > mu_critical 8.4 with the delay, rho = 1.17) unstable: over 60 s the
    round-off-sized state at the cap blows up. The guard told about the delay keeps
    Fig. 1 with kappa = 0.995 converging.
    """
    for d in (1, 2):
        assert delayed_fig1(d, guard_delay=0, duration=60.0) == math.inf
        assert delayed_fig1(d, guard_delay=d, duration=60.0) < 1e-30
