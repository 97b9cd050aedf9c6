"""
The continuous-time simulator: its split at kappa t_f, its MRP route, its output times.

The continuous-time simulator (the paper's figures) runs for every (t_f, kappa,
output step h): its integration is split at the mu cap kappa t_f, every output time is
evaluated once, in the segment that holds it (also when i h lands an ulp above or below
kappa t_f, e.g. 1990 * 0.01 = 19.900000000000002 for t_f = 20, kappa = 0.995), and the
state is carried across the split. It switches sigma to its shadow set where |sigma|
crosses 1, as the sampled loop does, so both take the same route from a near-180 deg
start; it runs any duration >= 0; it samples t_f and kappa t_f; past kappa t_f it stays
cheap where the capped gain makes the loop stiff.
"""
from attitude_ftc import scenarios as S
from attitude_ftc.simulate import simulate_continuous
import numpy as np
import pytest

KAPPAS = (0.85, 0.9, 0.95, 0.99, 0.995)
FIG1 = S.get('fig1_regulation')


def _scenario(t_f, kappa, h, **changes):
    return FIG1.replace(controller=FIG1.controller.replace(t_f=float(t_f), kappa=kappa),
                        h=h, duration=float(t_f), **changes)


def _near_the_cap(t_f, kappa, h):
    """Return some output time i h within 1e-12 s of kappa t_f but not equal to it."""
    t = np.arange(int(round(t_f / h)) + 1) * h
    d = np.abs(t - kappa * t_f)
    return bool(np.any((d > 0.0) & (d <= 1e-12)))


def test_every_output_time_is_split_at_the_cap():
    """
    Every output time is evaluated once, in the segment split at the cap.

    At rest (sigma0 = omega0 = 0, no disturbance) the law gives u = 0 and the state
    stays 0, so the integrator's work is trivial and the grid cheap: whole t_f in 5..60 s
    x the five kappas x output steps 0.01 and 0.05 s (560 runs). Each returns all
    samples (NaN marks one no segment evaluated), the grid i h and kappa t_f itself (a
    grid time within 1e-6 h of it is kappa t_f), split at kappa t_f, with mu of every
    sample the schedule's mu at its own time (the cap from kappa t_f on).
    """
    near = {0.01: 0, 0.05: 0}
    for h in (0.01, 0.05):
        for t_f in range(5, 61):
            for kappa in KAPPAS:
                scn = _scenario(t_f, kappa, h, sigma0=(0.0, 0.0, 0.0),
                                omega0=(0.0, 0.0, 0.0))
                r = simulate_continuous(scn, rtol=1e-3, atol=1e-9)
                near[h] += _near_the_cap(t_f, kappa, h)
                t_cap = kappa * float(t_f)
                assert r.breaks == [0.0, t_cap, r.t[-1]], (t_f, kappa, h)
                grid = np.arange(int(round(t_f / h)) + 1) * h
                on_grid = np.any(np.abs(grid - t_cap) <= 1e-6 * h)
                assert r.t.size == grid.size + (0 if on_grid else 1)
                assert np.count_nonzero(r.t == t_cap) == 1 and r.t[-1] == t_f
                assert np.all(r.sigma == 0.0) and np.all(r.omega == 0.0)
                assert np.all(r.u == 0.0)
                capped = r.t >= t_cap
                assert np.all(r.mu[capped] == 1.0 / (1.0 - kappa)), (t_f, kappa, h)
                np.testing.assert_array_equal(r.mu[~capped],
                                              float(t_f) / (float(t_f) - r.t[~capped]))
    # the grid holds the cases where an output time lands within 1e-12 s of the cap (a
    # split on a tolerance once raised "Values in t_eval are not within t_span" for all
    # of them): 68 of the 280 (t_f, kappa) at h = 0.01 s
    assert near[0.01] == 68 and near[0.05] > 0


@pytest.mark.parametrize('t_f, kappa', [(6, 0.85), (9, 0.85), (7, 0.95)])
def test_the_state_is_carried_across_the_cap(t_f, kappa):
    """
    The state is carried across the cap.

    Fig. 1 with t_f where 100 Hz output times land an ulp from kappa t_f: the run
    agrees at the common times with the same run sampled every 0.03 s (no output near
    the cap), and the loop converges.
    """
    assert _near_the_cap(t_f, kappa, 0.01) and not _near_the_cap(t_f, kappa, 0.03)
    fine = simulate_continuous(_scenario(t_f, kappa, 0.01), rtol=1e-10, atol=1e-14)
    coarse = simulate_continuous(_scenario(t_f, kappa, 0.03), rtol=1e-10, atol=1e-14)
    i = np.searchsorted(fine.t, coarse.t - 1e-9)
    np.testing.assert_allclose(fine.t[i], coarse.t, rtol=0, atol=1e-12)
    x = np.hstack([fine.sigma, fine.omega])[i]
    np.testing.assert_allclose(x, np.hstack([coarse.sigma, coarse.omega]),
                               rtol=0, atol=1e-8)
    ns = np.linalg.norm(fine.sigma, axis=1)
    assert np.all(np.isfinite(ns)) and ns[-1] < 1e-6 * ns[0]


# -- the shadow-set route -------------------------------------------------------------

_E = np.ones(3) / np.sqrt(3.0)
_A = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
_J = (12.0, 1.0, -0.5, 1.0, 8.0, 0.3, -0.5, 0.3, 6.0)     # not the paper's, not diagonal


def _near_half_turn(case):
    """
    Return a scenario starting at |sigma0| = 0.999 (179.9 deg) with rates pushing it out.

    'regulation': the paper's J; 'disturbed': another J and a constant disturbance;
    'tracking': the same with a tumbling reference, |delta sigma(0)| = 0.999.
    """
    from attitude_ftc.mrp import C, compose
    if case == 'regulation':
        return FIG1.replace(sigma0=tuple(0.999 * _E),
                            omega0=tuple(0.15 * _E + 0.02 * np.cross(_E, _A)), duration=7.0)
    if case == 'disturbed':
        return FIG1.replace(sigma0=tuple(0.999 * _A), omega0=tuple(0.1 * _A + 0.03 * _E),
                            disturbance=(0.3, -0.2, 0.1), duration=7.0).with_inertia(_J)
    fig3 = S.get('fig3_tracking')
    sd0, wd0 = np.array([0.2, -0.1, 0.3]), np.array([0.02, -0.01, 0.015])
    ds0, dw0 = 0.999 * _A, 0.12 * _A + 0.02 * _E
    return fig3.replace(sigma0=tuple(compose(ds0, sd0)), omega0=tuple(dw0 + C(ds0) @ wd0),
                        reference=(tuple(sd0), tuple(wd0)), disturbance=(0.2, 0.1, -0.3),
                        duration=7.0).with_inertia(_J)


def _other_route_torque(scn, r, i):
    """Return the torque at sample i had the controller seen the other MRP set (|.| > 1)."""
    from attitude_ftc.control import FiniteTimeController
    from attitude_ftc.dynamics import RigidBody
    ctl = FiniteTimeController(scn.controller.replace(control_period=0.0, guard=False))
    ctl.arm(0.0)
    if scn.reference is None:
        s = r.sigma[i]
        return np.array(ctl.update_t(r.t[i], tuple(-s / (s @ s)), tuple(r.omega[i])).u)
    sd, wd = r.sigma_d[i], r.omega_d[i]
    wdd = RigidBody(scn.reference_body_inertia).derivative(sd, wd, np.zeros(3))[1]
    # the plant's sigma such that the error the law forms is the long-way set of ds
    ctl_ds = r.dsigma[i]
    out = ctl.update_t(r.t[i], tuple(r.sigma[i]), tuple(r.omega[i]),
                       (tuple(sd), tuple(wd), tuple(wdd)))
    assert np.allclose(out.delta_sigma, ctl_ds, rtol=0, atol=1e-12)
    from attitude_ftc.laws import tracking_torque_from_errors_t
    from attitude_ftc.mrp import C
    long_ds = -ctl_ds / (ctl_ds @ ctl_ds)
    wdb = C(long_ds) @ wd
    mu, mu_dot, _ = ctl.schedule.evaluate(r.t[i])
    return np.array(tracking_torque_from_errors_t(ctl.gains, tuple(long_ds),
                                                  tuple(r.domega[i]), tuple(r.omega[i]),
                                                  tuple(wdb), tuple(wdd), mu, mu_dot))


@pytest.mark.parametrize('case', ['regulation', 'disturbed', 'tracking'])
def test_continuous_and_sampled_take_the_same_shadow_set_route(case):
    """
    From 179.9 deg with rates pushing |sigma| past 1, both loops switch to the shadow set.

    The continuous run stops at |sigma| = 1 (|delta sigma| when tracking) and restarts on
    the shadow set; the 100 Hz sampled loop (20 RK4 sub-steps: its plant integration
    error is negligible) sees the short set through the quaternion wire. The sampled
    loop's own discretisation error is measured by halving h: a first-order method
    (zero-order hold) has e(h) ~ 2 |x_h - x_h/2|; the continuous run must agree with
    the 100 Hz loop within 1.5 times that (torque, rate, attitude, over the 100 Hz
    samples up to 7 s). The other route (the law fed the long-way set) differs from it by
    far more at the first sample past the switch.
    """
    from attitude_ftc.mrp import angle, compose
    from attitude_ftc.simulate import simulate_sampled
    scn = _near_half_turn(case)
    c = simulate_continuous(scn)
    assert len(c.switches) == 1 and 0.0 < c.switches[0] < 0.05, c.switches
    errors = c.dsigma if scn.reference is not None else c.sigma
    assert np.linalg.norm(errors, axis=1).max() <= 1.0 + 1e-12
    s1 = simulate_sampled(scn.replace(substeps=20))
    s2 = simulate_sampled(scn.replace(h=0.005, substeps=20))
    assert np.linalg.norm(s1.dsigma, axis=1).max() <= 1.0 + 1e-12
    ic = np.searchsorted(c.t, s1.t)
    np.testing.assert_array_equal(c.t[ic], s1.t)
    np.testing.assert_allclose(s2.t[::2], s1.t, rtol=0, atol=1e-12)

    def gaps(a, ia, b, ib):
        rot = max(angle(compose(x, -y)) for x, y in zip(a.sigma[ia], b.sigma[ib]))
        return (np.abs(a.u[ia] - b.u[ib]).max(), np.abs(a.omega[ia] - b.omega[ib]).max(),
                rot)

    every = np.arange(s1.t.size)
    error = gaps(c, ic, s1, every)
    estimate = gaps(s1, every, s2, 2 * every)
    for name, e, est in zip(('|u| [N m]', 'omega [rad/s]', 'attitude [rad]'), error, estimate):
        assert e <= 3.0 * est, (case, name, e, est)
    first = int(np.searchsorted(c.t, c.switches[0]))       # first sample past the switch
    jump = np.abs(_other_route_torque(scn, c, first) - c.u[first]).max()
    assert error[0] < 0.1 * jump, (case, error[0], jump)


def test_a_start_on_the_unit_sphere_moving_out_switches_at_once():
    """
    The paper's sigma0 (|sigma0|^2 = 1 exactly) with sigma0 . omega0 > 0 switches at t = 0.

    Its own omega0 moves it inwards: Figs. 1-3 never switch.
    """
    assert sum(x * x for x in S.SIGMA0) == 1.0
    r = simulate_continuous(FIG1.replace(omega0=tuple(0.1 * _E), duration=1.0))
    assert r.switches == [0.0]
    assert np.all(np.linalg.norm(r.sigma[1:], axis=1) < 1.0)
    assert np.all(r.sigma[1:] @ _E < 0.0)              # on the shadow side
    for name in ('fig1_regulation', 'fig2_disturbance', 'fig3_tracking'):
        assert simulate_continuous(S.get(name).replace(duration=1.0)).switches == []


# -- output times ---------------------------------------------------------------------

@pytest.mark.parametrize('sampled', [False, True], ids=['continuous', 'sampled'])
@pytest.mark.parametrize('name', ['fig1_regulation', 'fig2_disturbance', 'fig3_tracking'])
def test_durations_below_half_a_period_give_a_run(name, sampled):
    """Durations 0, h/4 and h/2 return a run (the sample at 0, and the end if continuous)."""
    from attitude_ftc.simulate import figure, simulate
    base = S.get(name)
    for duration in (0.0, base.h / 4.0, base.h / 2.0):
        r = simulate(base.replace(duration=duration), sampled=sampled)
        want = [0.0] if sampled or duration == 0.0 else [0.0, duration]
        assert r.t.tolist() == want
        for x in (r.sigma, r.omega, r.u, r.dsigma, r.domega):
            assert x.shape == (len(want), 3) and np.all(np.isfinite(x))
        assert r.mu[0] == 1.0
        assert r.format_summary().count('\n') > 5
        figure([r])


@pytest.mark.parametrize('sampled', [False, True], ids=['continuous', 'sampled'])
def test_negative_and_non_finite_durations_are_refused(sampled):
    from attitude_ftc.simulate import simulate
    for duration in (-0.01, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='duration must be a finite number >= 0 s'):
            simulate(FIG1.replace(duration=duration), sampled=sampled)


def test_a_sample_at_t_f_and_at_kappa_t_f():
    """
    t_f and kappa t_f are sample times when they lie inside the run, on or off the grid.

    t_f = 17.005 s (off the 100 Hz grid): ending at t_f the run's last sample is t_f
    itself; running on to 20 s it holds t_f and kappa t_f (16.919975 s) beside the grid,
    with mu at kappa t_f the capped value.
    """
    ctl = FIG1.controller.replace(t_f=17.005)
    r = simulate_continuous(FIG1.replace(controller=ctl, duration=17.005), rtol=1e-10,
                            atol=1e-14)
    assert r.t[-1] == 17.005 and r.t[r.at(17.005)] == 17.005
    t_kappa = 0.995 * 17.005
    r = simulate_continuous(FIG1.replace(controller=ctl, duration=20.0), rtol=1e-10,
                            atol=1e-14)
    for t in (17.005, t_kappa):
        assert np.count_nonzero(r.t == t) == 1, t
    assert r.mu[r.at(t_kappa)] == 1.0 / (1.0 - 0.995)
    grid = np.arange(2001) * 0.01
    assert np.all(np.isin(grid, r.t)) and r.t.size == grid.size + 2
    assert np.all(np.diff(r.t) > 0.0)


# -- past kappa t_f -------------------------------------------------------------------

def _capped_linear_loop(cfg, mu):
    """
    Return the matrix of the capped loop linearised at the target (x = (sigma, omega)).

    The linearisation the sampled-data guard documents (attitude_ftc/guard.py), written
    out again here: sigma_dot = omega / 4, J omega_dot = -A sigma - D omega with
    A = phi mu^4 K + 1/2 mu^(lambda-4) I, D = mu^2 (K + phi J / 4).
    """
    J = np.array(cfg.inertia, dtype=float).reshape(3, 3)
    I3 = np.eye(3)
    phi = 2.0 * (cfg.lam / cfg.t_f + cfg.k)
    K = (0.5 * cfg.k + 2.0 / cfg.t_f) * J + 0.5 * I3
    A = phi * mu ** 4 * K + 0.5 * mu ** (cfg.lam - 4.0) * I3
    D = mu ** 2 * (K + 0.25 * phi * J)
    Ji = np.linalg.inv(J)
    return np.block([[np.zeros((3, 3)), 0.25 * I3], [-Ji @ A, -Ji @ D]])


def test_past_kappa_t_f_the_stiff_loop_costs_few_evaluations():
    """
    Fig. 1 with kappa = 0.999 for 1.2 t_f: cheap past the cap, the same figures.

    With mu capped at 1000 the loop's eigenvalues are -5.8e5 to -6.2e5 /s: an explicit
    method's stability would need more than 5e5 steps (6e6 evaluations) for the 6.03 s
    past kappa t_f. The implicit segment takes a few thousand (7407 with scipy 1.17), its
    error controlled relative to the state at the cap (``continuous.capped_atol``): at
    most 15000, 1/400 of the explicit method's (the deterministic proxy of the wall time
    in docs/PERFORMANCE.md). Before the cap the run
    is the explicit integrator's, bit for bit; after it, every sample agrees with the
    exact solution of the loop (its state at kappa t_f is ~1e-20: the loop is linear to
    that order) to 1e-9 of the state at the cap, and so does every figure of the summary.
    """
    from scipy.linalg import expm
    from attitude_ftc.simulate import Result
    cfg = FIG1.controller.replace(kappa=0.999)
    scn = FIG1.replace(controller=cfg, duration=36.0)
    t_cap = 0.999 * 30.0
    r = simulate_continuous(scn)
    assert r.methods == ['DOP853', 'Radau'] and r.breaks == [0.0, t_cap, 36.0]
    M = _capped_linear_loop(cfg, 1.0 / (1.0 - 0.999))
    rho = np.abs(np.linalg.eigvals(M)).max()
    assert rho * (36.0 - t_cap) / 6.37 > 5e5           # the explicit method's steps
    assert r.segment_nfev[1] <= 15000 and r.njev <= 10, (r.segment_nfev, r.njev)
    # before the cap: the explicit integrator's run, bit for bit
    head = simulate_continuous(scn.replace(duration=t_cap))
    i = r.at(t_cap)
    assert r.t[i] == t_cap and head.t[-1] == t_cap
    for a, b in ((r.sigma, head.sigma), (r.omega, head.omega), (r.u, head.u)):
        np.testing.assert_array_equal(a[:i + 1], b)
    # after it: the exact solution of the linear loop from the state at the cap
    x = np.hstack([r.sigma, r.omega])
    scale = np.abs(x[i]).max()
    assert 0.0 < scale < 1e-18
    exact = np.array([expm(M * (t - t_cap)) @ x[i] for t in r.t[i:]])
    np.testing.assert_allclose(x[i:], exact, rtol=0, atol=1e-9 * scale)
    u_scale = np.abs(r.u[i]).max()
    u_exact = np.array([r.u[i] if t == t_cap else np.zeros(3) for t in r.t[i:]])
    np.testing.assert_allclose(r.u[i:], u_exact, rtol=0, atol=1e-9 * u_scale)
    # the figures of the run with the exact tail in place of the integrated one
    X = np.vstack([x[:i], exact])
    U = np.vstack([r.u[:i], u_exact])
    ideal = Result(scn, r.mode, r.t, X[:, :3], X[:, 3:], U, r.mu, r.V, X[:, :3], X[:, 3:],
                   cap_time=r.cap_time, cap_reason=r.cap_reason)
    got, want = r.summary(), ideal.summary()
    assert got.keys() == want.keys()
    assert got['below_1e-14'] == want['below_1e-14'] == 20.2
    assert got['cap_time'] == t_cap and got['cap_reason'] == 'kappa'
    for key in got:
        if key == 'rows':          # t, |sigma|, |omega|, |u|, mu
            g, w = np.array(got[key]), np.array(want[key])
            atol = 1e-9 * np.array([0.0, scale, scale, u_scale, 0.0])
            assert np.all(np.abs(g - w) <= atol + 1e-9 * np.abs(w)), (g, w)
        elif isinstance(got[key], float):
            np.testing.assert_allclose(got[key], want[key], rtol=1e-9, atol=0.0)


@pytest.mark.parametrize('case', ['regulation', 'disturbed', 'tracking'])
def test_the_implicit_segment_gets_the_exact_jacobian(case):
    """
    The complex-step Jacobian of the loop equals central finite differences of it.

    At generic states (the plant's J off the controller's, so the gyroscopic terms do
    not cancel), while mu grows and once it is capped; each row to 1e-7 of its largest
    entry (the finite difference's own error: O(step^2) truncation, O(eps / step)
    round-off).
    """
    from attitude_ftc.continuous import ContinuousLoop
    scn = _near_half_turn(case)
    scn = scn.replace(inertia=(11.0, 0.5, 0.2, 0.5, 9.0, -0.1, 0.2, -0.1, 7.0),
                      inertia_mismatch=True)
    loop = ContinuousLoop(scn)
    rng = np.random.default_rng(3)
    for t in (3.0, 29.9):
        x = 0.4 * rng.standard_normal(len(loop.x0))
        jac = loop.jac(t, x)
        fd = np.empty_like(jac)
        for j in range(x.size):
            e = np.zeros(x.size)
            e[j] = 1e-6 * max(1.0, abs(x[j]))
            fd[:, j] = (np.array(loop.rhs(t, x + e)) - np.array(loop.rhs(t, x - e))) / (2 * e[j])
        row = np.abs(jac).max(axis=1, keepdims=True)      # each row on its own scale
        assert np.all(row > 0.0)
        assert np.all(np.abs(jac - fd) <= 1e-7 * row), (np.abs(jac - fd) / row).max()
