"""Control laws (35), (51), gain schedule (10)-(12), (52), Lyapunov decrease (37)."""
import math

from attitude_ftc import laws, mrp
from attitude_ftc.constants import PAPER_INERTIA
from attitude_ftc.control import ControllerConfig, FiniteTimeController
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.schedule import FFT, GainSchedule, GROWING, KAPPA
from attitude_ftc.vec3 import as_tuple, mat_as_tuple
import numpy as np
import pytest
import reference_impl as ref

J = np.array(PAPER_INERTIA)
G = laws.LawGains(mat_as_tuple(J), 8.0, 1.0, 30.0)


def rand_state(rng):
    return (mrp.shadow(rng.normal(size=3)), 0.3 * rng.normal(size=3),
            mrp.shadow(rng.normal(size=3)), 0.05 * rng.normal(size=3),
            0.01 * rng.normal(size=3))


def test_schedule_eqs_10_11_12_52():
    sch = GainSchedule(30.0, 0.995)
    mu, mu_dot, why = sch.evaluate(0.0)
    assert (mu, why) == (1.0, GROWING)
    for t in np.linspace(0, 29.8, 50):
        mu, mu_dot, why = sch.evaluate(t)
        assert mu == pytest.approx(30 / (30 - t), rel=1e-14)
        assert mu_dot == pytest.approx(mu ** 2 / 30, rel=1e-14)              # Eq. 11
        h = 1e-6
        fd = (sch.evaluate(t + h)[0] - sch.evaluate(t - h)[0]) / (2 * h) if t > h else mu_dot
        assert mu_dot == pytest.approx(fd, rel=1e-6)
    # Eq. 12: integral of mu^2 = t_f (mu - 1)
    ts = np.linspace(0, 20, 200001)
    mus = np.array([sch.evaluate(t)[0] for t in ts[::100]])
    integral = np.trapezoid(np.array([sch.evaluate(t)[0] ** 2 for t in ts]), ts)
    assert integral == pytest.approx(30 * (sch.evaluate(20)[0] - 1), rel=1e-8)
    assert np.all(np.diff(mus) > 0)
    # Eq. 52: capped at 1/(1 - kappa) from kappa t_f on, mu_dot = 0
    for t in (29.85, 30.0, 100.0):
        assert sch.evaluate(t) == (pytest.approx(200.0), 0.0, KAPPA)
    sch.freeze(3.0)
    assert sch.evaluate(25.0) == (3.0, 0.0, FFT)
    assert sch.evaluate(10.0)[0] == pytest.approx(1.5)     # below the frozen value: grows


def test_regulation_law_matches_independent_implementation():
    rng = np.random.default_rng(1)
    for _ in range(300):
        s, w, *_ = rand_state(rng)
        mu = rng.uniform(1, 50)
        for mu_dot in (mu * mu / 30.0, 0.0):
            u = laws.regulation_torque_t(G, as_tuple(s), as_tuple(w), mu, mu_dot)
            np.testing.assert_allclose(u, ref.regulation(J, 8.0, 1.0, 30.0, s, w, mu, mu_dot),
                                       rtol=1e-10, atol=1e-10 * mu ** 4)


def test_eq36_equals_derivative_of_eq20_along_the_closed_loop():
    """omega_r_dot used in Eq. 35 is the time derivative of omega_r = -phi mu^2 sigma."""
    body = RigidBody(J)
    sch = GainSchedule(30.0, 0.995)
    s = np.array([0.3, -0.2, 0.1])
    w = np.array([0.01, 0.02, -0.03])
    for t in (1.0, 10.0, 20.0):
        mu, mu_dot, _ = sch.evaluate(t)
        phi = G.phi
        h = 1e-5
        u = laws.regulation_torque_t(G, as_tuple(s), as_tuple(w), mu, mu_dot)
        sp, _ = body.step(s, w, u, h=h)
        sm, _ = body.step(s, w, u, h=-h)

        def wr(tt, ss):
            return -phi * sch.evaluate(tt)[0] ** 2 * ss

        fd = (wr(t + h, sp) - wr(t - h, sm)) / (2 * h)
        eq36 = -phi * mu ** 2 * (2 / 30 * mu * s + mrp.B(s) / 4 @ w)
        np.testing.assert_allclose(fd, eq36, rtol=1e-7)


def test_tracking_law_matches_corrected_independent_implementation():
    rng = np.random.default_rng(2)
    for _ in range(300):
        s, w, sd, wd, wdd = rand_state(rng)
        mu = rng.uniform(1, 50)
        for mu_dot in (mu * mu / 30.0, 0.0):
            u, ds, dw = laws.tracking_torque_t(G, as_tuple(s), as_tuple(w), as_tuple(sd),
                                               as_tuple(wd), as_tuple(wdd), mu, mu_dot)
            uref = ref.tracking(J, 8.0, 1.0, 30.0, s, w, sd, wd, wdd, mu, mu_dot)
            np.testing.assert_allclose(u, uref, rtol=1e-9, atol=1e-9 * mu ** 4)


def test_tracking_with_zero_reference_is_regulation():
    rng = np.random.default_rng(3)
    z = (0.0, 0.0, 0.0)
    for _ in range(200):
        s, w, *_ = rand_state(rng)
        mu = rng.uniform(1, 50)
        u1 = laws.regulation_torque_t(G, as_tuple(s), as_tuple(w), mu, mu * mu / 30)
        u2, _, _ = laws.tracking_torque_t(G, as_tuple(s), as_tuple(w), z, z, z, mu, mu * mu / 30)
        np.testing.assert_allclose(u2, u1, rtol=1e-12, atol=1e-12 * mu ** 4)


def _vdot(g, body, t, s, w, sch, ref_state=None, printed=False, d=(0.0, 0.0, 0.0), h=1e-6):
    """V_dot by central differences along the exact closed-loop vector field, and V."""
    def V_at(tt, ss, ww, rr):
        mu = sch.evaluate(tt)[0]
        if rr is None:
            return laws.lyapunov_t(g, as_tuple(ss), as_tuple(ww), mu)
        ds, dw, _ = laws.tracking_errors_t(as_tuple(ss), as_tuple(ww), as_tuple(rr[0]),
                                           as_tuple(rr[1]))
        return laws.lyapunov_t(g, ds, dw, mu)

    mu, mu_dot, _ = sch.evaluate(t)
    if ref_state is None:
        u = laws.regulation_torque_t(g, as_tuple(s), as_tuple(w), mu, mu_dot)
    elif printed:
        u = ref.tracking(np.reshape(g.J, (3, 3)), g.lam, g.k, g.t_f, s, w, *ref_state, mu,
                         mu_dot, printed=True)
    else:
        u, _, _ = laws.tracking_torque_t(g, as_tuple(s), as_tuple(w),
                                         *(as_tuple(x) for x in ref_state), mu, mu_dot)
    tq = np.asarray(u) + np.asarray(d)
    sdot, wdot = body.derivative(s, w, tq)
    rp = rm = None
    if ref_state is not None:
        sd, wd, wdd = ref_state
        sdd = mrp.kinematics(sd, wd)
        rp = (sd + h * sdd, wd + h * wdd)
        rm = (sd - h * sdd, wd - h * wdd)
    Vp = V_at(t + h, s + h * sdot, w + h * wdot, rp)
    Vm = V_at(t - h, s - h * sdot, w - h * wdot, rm)
    return (Vp - Vm) / (2 * h), V_at(t, s, w, ref_state), mu


def test_lyapunov_decrease_eq37_regulation_and_tracking():
    """
    V_dot <= -k mu^2 V (Eq. 37) at random states and along the Fig. 1 trajectory.

    V_dot <= -k mu^2 V (Eq. 37, d = 0) at many random states and times, and V decreases
    along the Fig. 1 trajectory.
    """
    body = RigidBody(J)
    sch = GainSchedule(30.0, 0.995)
    rng = np.random.default_rng(4)
    worst = -np.inf
    for _ in range(300):
        s, w, sd, wd, _ = rand_state(rng)
        s = s * 0.5
        t = rng.uniform(0, 29.9)
        wdd = np.asarray(body.derivative(sd, wd, np.zeros(3))[1])
        for r in (None, (sd, wd, wdd)):
            vdot, V, mu = _vdot(G, body, t, s, w, sch, r)
            bound = -G.k * mu ** 2 * V
            # relative tolerance of the finite difference
            assert vdot <= bound + 1e-6 * abs(bound) + 1e-12, (vdot, bound)
            worst = max(worst, (vdot - bound) / abs(bound))
    assert worst <= 1e-6


def test_printed_eq51_violates_the_lyapunov_bound():
    """
    Eq. 51 as printed violates the Lyapunov bound of Eq. 37.

    The slips matter: with Eq. 51 as printed (sigma in the mu^(lambda-4) term and
    J omega_r_dot), V_dot <= -k mu^2 V fails at generic tracking states.
    """
    body = RigidBody(J)
    sch = GainSchedule(30.0, 0.995)
    rng = np.random.default_rng(5)
    violations = 0
    for _ in range(100):
        s, w, sd, wd, _ = rand_state(rng)
        wdd = np.asarray(body.derivative(sd, wd, np.zeros(3))[1])
        vdot, V, mu = _vdot(G, body, rng.uniform(0, 20), s * 0.5, w, sch, (sd, wd, wdd),
                            printed=True)
        violations += vdot > -G.k * mu ** 2 * V + 1e-6 * abs(G.k * mu ** 2 * V)
    assert violations > 50


def test_controller_output_is_always_finite():
    ctl = FiniteTimeController(ControllerConfig())
    out = ctl.update(0.0, [np.nan, 0, 0], [0, 0, 0])
    assert not out.valid and np.all(out.u == 0.0)
    out = ctl.update(0.01, [0.1, 0.2, 0.3], [np.inf, 0, 0])
    assert not out.valid and np.all(np.isfinite(out.u))
    out = ctl.update(0.02, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0])
    assert out.valid and np.all(np.isfinite(out.u))
    assert ctl.n_invalid == 2


def test_torque_limit_on_norm_keeps_direction():
    ctl = FiniteTimeController(ControllerConfig(torque_limit=5.0))
    free = FiniteTimeController(ControllerConfig())
    a = ctl.update(0.0, [0.5, 0.5, 0.5], [0.1, 0, 0])
    b = free.update(0.0, [0.5, 0.5, 0.5], [0.1, 0, 0])
    assert a.saturated and np.linalg.norm(a.u) == pytest.approx(5.0)
    np.testing.assert_allclose(a.u / 5.0, b.u / np.linalg.norm(b.u), rtol=1e-12)


@pytest.mark.parametrize('field,value', [
    ('t_f', 0.0), ('t_f', math.nan), ('t_f', math.inf), ('lam', -1.0), ('k', 0.0),
    ('kappa', 1.0), ('kappa', 0.0), ('kappa', math.nan), ('mode', 'fly'), ('mu_cap', 'x'),
    ('fft_window', 4), ('fft_window', 3.5), ('fft_split_hz', 60.0), ('torque_limit', -1.0),
    ('inertia', ((1, 0, 0), (0, -1, 0), (0, 0, 1))), ('inertia', (1, 2, 3)),
    ('guard_margin', 1.0), ('t_f', '30'), ('guard', 1),
])
def test_config_validation_names_the_problem(field, value):
    cfg = ControllerConfig().replace(**{field: value})
    name = 'lambda' if field == 'lam' else field
    with pytest.raises(ValueError, match=name):
        cfg.validate()


def test_lyapunov_bound_along_noise_free_trajectories_and_after_the_cap():
    """
    Eq. 37 holds along noise-free trajectories, also after the cap.

    Eq. 37 along the Fig. 1 (regulation) and Fig. 3 (tracking) trajectories of the
    continuous simulation, including the capped phase t >= kappa t_f (mu_dot = 0).
    """
    from attitude_ftc import scenarios
    from attitude_ftc.simulate import simulate
    body = RigidBody(J)
    sch = GainSchedule(30.0, 0.995)
    for name in ('fig1_regulation', 'fig3_tracking'):
        r = simulate(name, sampled=False)
        scn = scenarios.get(name)
        checked = 0
        # Tracking errors are recomputed here from O(1) attitudes (round-off ~1e-16), so
        # the finite difference is meaningful only while V is well above that.
        floor = 1e-20 if scn.reference is None else 1e-12
        for i in range(0, r.t.size, 10):
            if r.V[i] < floor:
                break
            rs = None
            if scn.reference is not None:    # the run's own reference (same integrator)
                wd = r.omega_d[i]
                rs = (r.sigma_d[i], wd, body.derivative(r.sigma_d[i], wd, np.zeros(3))[1])
            vdot, V, mu = _vdot(G, body, r.t[i], r.sigma[i], r.omega[i], sch, rs, h=1e-4)
            bound = -G.k * mu ** 2 * V
            assert vdot <= bound + 2e-5 * abs(bound), (name, r.t[i], vdot, bound)
            checked += 1
        assert checked > 100
        early = r.V[r.t < 18.0]
        assert np.all(np.diff(early) < 0)                 # V decreases
    # capped phase: frozen mu, mu_dot = 0, at states of the size seen there
    rng = np.random.default_rng(7)
    for _ in range(100):
        s, w, *_ = rand_state(rng)
        t = rng.uniform(29.85, 60.0)
        assert sch.evaluate(t)[1] == 0.0
        vdot, V, mu = _vdot(G, body, t, 1e-3 * s, 1e-3 * w, sch)
        assert vdot <= -G.k * mu ** 2 * V * (1 - 1e-6)
