"""
The disturbance observer: its gains, its guard, and what it does to the paper's scenarios.

Checked against independent evidence: the error matrix's characteristic polynomial, a
finite-difference Jacobian of the real controller + observer + plant, brute-force
simulation of the nonlinear loop for the critical mu, and the paper's scenarios at 100 Hz
with the disturbances the paper (Fig. 2) and a slow sinusoid give.
"""
import math

from attitude_ftc import guard, scenarios
from attitude_ftc.constants import PAPER_INERTIA
from attitude_ftc.control import ControllerConfig, FiniteTimeController
from attitude_ftc.dynamics import RigidBody
from attitude_ftc.observer import DisturbanceObserver, observer_gains
from attitude_ftc.simulate import simulate, simulate_sampled
import numpy as np
import pytest

J = np.array(PAPER_INERTIA)
H = 0.01
BW = ControllerConfig().observer_bandwidth      # the default bandwidth, rad/s


def with_observer(scn, on=True, **changes):
    """Return the scenario with the disturbance observer switched on (or off)."""
    return scn.replace(controller=scn.controller.replace(disturbance_observer=on, **changes))


def slow_disturbance(t, f=0.01):
    """1 N m at f Hz on each axis, the axes 120 degrees apart (|d| = sqrt(3/2) N m)."""
    return tuple(math.sin(2.0 * math.pi * (f * t + i / 3.0)) for i in range(3))


# -- the observer alone ---------------------------------------------------------------------

@pytest.mark.parametrize('bw', [0.5, BW, 20.0])
def test_gains_place_a_triple_pole_at_exp_minus_bandwidth_h(bw):
    a, l1, l2, l3 = observer_gains(bw, H)
    F = np.array([[1.0, H, H * H / 2.0], [0.0, 1.0, H], [0.0, 0.0, 1.0]])
    L = np.array([[l1], [l2 / H], [l3 / H ** 2]])
    E = (np.eye(3) - L @ np.array([[1.0, 0.0, 0.0]])) @ F      # e+ = (I - L C) F e
    np.testing.assert_allclose(np.poly(E), np.poly([a, a, a]), rtol=0, atol=1e-13)
    assert a == pytest.approx(math.exp(-bw * H), rel=1e-15)


def open_loop_estimate(d, seconds):
    """
    Estimate of d(t) by an observer beside a plant driven by a known torque.

    The torque cancels d but for a slow excitation, so the body turns slowly
    (|omega| < 1e-3 rad/s) and the gyroscopic quadrature's error (of order h^2 |omega|^2
    |omega_dot| J) is far below the tolerances.
    """
    body = RigidBody(J)
    obs = DisturbanceObserver(tuple(J.reshape(9)), BW, H)
    s, w = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for i in range(int(round(seconds / H))):
        t = i * H
        est = obs.estimate_t(t, w)
        dd = d(t + 0.5 * H)          # what closed_loop holds over the period
        u = tuple(0.02 * math.sin(0.7 * t + c) - x for c, x in enumerate(dd))
        obs.applied_t(u)
        s, w = body.step_t(s, w, tuple(a + b for a, b in zip(u, dd)), H, 1)
        assert max(map(abs, w)) < 1e-3
    return obs.estimate, est, t


def test_a_constant_and_a_ramp_disturbance_are_estimated_exactly():
    """
    A constant and a ramp disturbance are estimated exactly once the transient is gone.

    The observer's model is exact for a ramp held at its mid-period value, so after its
    triple pole at 0.98 has decayed (30 s: 0.98^3000 ~ 1e-26, times the polynomial
    factor of a triple pole) only the trapezoidal quadrature of the gyroscopic term while
    the body turns remains (about 2e-11 N m here; 5e-7 N m if it turns at 0.4 rad/s).
    """
    est, _, _ = open_loop_estimate(lambda t: (1.0, -0.5, 0.25), 30.0)
    np.testing.assert_allclose(est, (1.0, -0.5, 0.25), rtol=0, atol=1e-10)
    ramp = lambda t: (0.01 * t, -0.02 * t, 0.5)       # noqa: E731
    est, ff, t = open_loop_estimate(ramp, 30.0)
    np.testing.assert_allclose(est, ramp(t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(ff, ramp(t + 0.5 * H), rtol=0, atol=1e-10)  # mean over the hold


# -- the guard with the observer in the loop ------------------------------------------------

def frozen(mu, observer=True, guard_delay=0, bw=BW):
    """Return a controller whose mu is fixed at ``mu`` (kappa cap reached), with observer."""
    cfg = ControllerConfig(kappa=1.0 - 1.0 / mu, guard=False, control_period=H,
                           disturbance_observer=observer, observer_bandwidth=bw,
                           guard_delay=guard_delay)
    ctl = FiniteTimeController(cfg)
    ctl.arm(-1000.0)
    return ctl


@pytest.mark.parametrize('mu,delay', [(2.0, 0), (9.0, 0), (12.0, 0), (6.0, 1)])
def test_observer_loop_matrix_is_the_jacobian_of_the_real_loop(mu, delay):
    """
    The guard's observer loop matrix is the Jacobian of the real sampled loop.

    The state (sigma, omega, the torques the observer still reads, p^, d^, r^) is set into
    a real controller with the observer, one sample of it and of the RK4 plant is taken,
    and the finite-difference Jacobian of that map matches the guard's matrix.
    """
    M = guard.closed_loop_matrix(J, 8.0, 1.0, 30.0, H, mu, delay, observer_bandwidth=BW)
    n = M.shape[0]
    m = (n - 15) // 3                  # torques in the register
    body = RigidBody(J)

    def step(x):
        ctl = frozen(mu, guard_delay=delay)
        obs = ctl.observer
        t = 10.0
        obs._t_prev = t - H
        obs._have = True
        obs._g_prev = (0.0, 0.0, 0.0)   # (the gyroscopic terms are second order)
        U = [tuple(x[6 + 3 * i:9 + 3 * i]) for i in range(m)]
        for u in reversed(U[:delay + 1]):
            obs.applied_t(u)
        obs.p_hat, obs.d_hat, obs.r_hat = (tuple(x[n - 9:n - 6]), tuple(x[n - 6:n - 3]),
                                           tuple(x[n - 3:]))
        u = ctl.update_t(t, tuple(x[:3]), tuple(x[3:6])).u
        applied = u if delay == 0 else U[delay - 1]
        s, w = body.step_t(tuple(x[:3]), tuple(x[3:6]), applied, H, 1)
        regs = [u] + U[:-1]
        return np.r_[s, w, np.ravel(regs), obs.p_hat, obs.d_hat, obs.r_hat]

    eps = 1e-7
    D = np.empty((n, n))
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = eps
        D[:, j] = (step(dx) - step(-dx)) / (2 * eps)
    np.testing.assert_allclose(D, M, rtol=1e-6, atol=1e-6 * np.abs(M).max())


@pytest.mark.parametrize('delay', [0, 1, 2])
def test_separation_the_exact_observer_leaves_the_critical_mu_unchanged(delay):
    """With the exact model the loop's poles are the observer-free ones and exp(-bw h)."""
    g0 = guard.mu_limit(J, 8.0, 1.0, 30.0, H, delay=delay)
    g1 = guard.mu_limit(J, 8.0, 1.0, 30.0, H, delay=delay, observer_bandwidth=BW)
    assert g1.mu_critical == pytest.approx(g0.mu_critical, rel=2e-6)   # bisection tol 1e-6
    a = math.exp(-BW * H)
    for mu in (2.0, 5.0, 0.9 * g0.mu_critical):
        r0 = guard.spectral_radius(J, 8.0, 1.0, 30.0, H, mu, delay)
        r1 = guard.spectral_radius(J, 8.0, 1.0, 30.0, H, mu, delay, BW)
        assert r1 == pytest.approx(max(r0, a), rel=1e-4)    # a triple pole: ~eps^(1/3)


BF_TOL = 2e-4      # relative tolerance of the brute-force bisection


def brute_force_mu_critical(plant_J=J, delay=0, observer_delay=None, bw=BW, steps=4000):
    """
    Critical mu of the nonlinear 100 Hz loop with the observer, from simulations only.

    The real controller (mu frozen, observer on, assuming ``observer_delay`` periods),
    a plant of inertia ``plant_J`` whose torque is ``delay`` periods late, started
    1e-6 off the target (observer bandwidth ``bw``); stable when the rms state over the
    last 500 samples is below the rms over the 500 samples before the middle of the run
    (the slowest mode decides).
    Bisection on [1.5, 40] to a relative BF_TOL.
    """
    body = RigidBody(plant_J)
    d_o = delay if observer_delay is None else observer_delay

    def stable(mu):
        ctl = frozen(mu, guard_delay=d_o, bw=bw)
        s, w = (1e-6, -2e-6, 1.5e-6), (1e-6, 1e-6, -1e-6)
        torques = [(0.0, 0.0, 0.0)] * delay
        norms = []
        for i in range(steps):
            torques.append(ctl.update_t(i * H, s, w).u)
            s, w = body.step_t(s, w, torques[-1 - delay], H, 1)
            x = np.r_[s, w]
            norms.append(float(x @ x))
            if not math.isfinite(norms[-1]) or norms[-1] > 1.0:
                return False
        half = steps // 2
        return sum(norms[-500:]) < sum(norms[half - 500:half])

    lo, hi = 1.5, 40.0
    assert stable(lo) and not stable(hi)
    while hi / lo > 1.0 + BF_TOL:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return math.sqrt(lo * hi)


@pytest.mark.parametrize('case', ['exact', 'plant J +10 %', 'delay 1', 'plant J -10 %, delay 1'])
def test_guard_critical_mu_with_the_observer_matches_brute_force(case):
    """
    The guard's critical mu of the loop with the observer is the simulated one.

    To the brute-force bisection's tolerance (2e-4; the guard's own is 1e-6): the exact
    model, a plant 10 % heavier or lighter than the controller's J (which couples observer
    and loop), and a delay of one period that the observer knows.
    """
    Jp = {'exact': J, 'plant J +10 %': 1.1 * J, 'delay 1': J,
          'plant J -10 %, delay 1': 0.9 * J}[case]
    delay = 1 if 'delay' in case else 0
    g = guard.mu_limit(J, 8.0, 1.0, 30.0, H, delay=delay, observer_bandwidth=BW,
                       plant_inertia=None if Jp is J else Jp)
    mu_bf = brute_force_mu_critical(Jp, delay)
    assert abs(g.mu_critical / mu_bf - 1.0) <= BF_TOL, (g, mu_bf)


def test_guard_critical_mu_with_a_delay_the_observer_does_not_know():
    """
    A delay the observer does not assume couples it into the loop; the matrix still holds.

    One period of delay in the loop, an observer of bandwidth 20 rad/s that assumes none:
    the loop matrix's critical mu (bisected here on the guard's spectral radius), 7.91,
    is 6 % below the observer-free 8.41 and is the simulated one. (At the default 2 rad/s
    the coupling moves it by 0.02 %; at 50 rad/s two unassumed periods make the loop
    unstable at any mu, docs/CONTROL_LAW.md.)
    """
    def rho(mu):
        return guard.spectral_radius(J, 8.0, 1.0, 30.0, H, mu, 1, 20.0, 0)

    mu_c = guard._bisect(lambda m: rho(m) < 1.0, 2.0, 20.0, tol=1e-7)
    g1 = guard.mu_limit(J, 8.0, 1.0, 30.0, H, delay=1).mu_critical
    assert mu_c < 0.95 * g1                                 # not the observer-free value
    mu_bf = brute_force_mu_critical(J, delay=1, observer_delay=0, bw=20.0)
    assert abs(mu_c / mu_bf - 1.0) <= BF_TOL, (mu_c, mu_bf)


# -- the paper's scenarios at 100 Hz --------------------------------------------------------

def test_fig2_at_100hz_with_the_observer_reaches_the_continuous_time_level():
    """
    Fig. 2 at 100 Hz: the observer takes the residual from 1.09e-6 to round-off.

    The paper's continuous-time |sigma(t_f)| is 3.62e-12; the guarded 100 Hz loop without
    the observer keeps 1.09e-6 (README table); with it |sigma(t_f)| <= 1e-10,
    |omega(t_f)| <= 1e-12 and u(t_f) = -d to 1e-9 N m.
    """
    scn = scenarios.get('fig2_disturbance')
    off = simulate(scn)
    r = simulate(with_observer(scn))
    ns, nw, nu = r.norms()
    assert off.norms()[0][-1] == pytest.approx(1.09e-6, rel=0.01)
    assert r.t[-1] == scn.controller.t_f
    assert ns[-1] <= 1e-10 and nw[-1] <= 1e-12
    np.testing.assert_allclose(r.u[-1], [-1.0, -1.0, -1.0], rtol=0, atol=1e-9)
    assert r.cap_reason == 'guard' and r.guard.mu_cap == off.guard.mu_cap
    # the transient is Fig. 2's: the peak torque is the same (at t = 0, d^ = 0 there)
    assert nu.max() == off.norms()[2].max()


def test_a_slowly_varying_disturbance_is_rejected_100_times_better():
    """
    1 N m at 0.01 Hz on each axis: residual |sigma| over the last 10 s >= 100x smaller.

    Fig. 1's maneuver run for 100 s (one period of the disturbance); the ramp model
    leaves about 3 (2 pi f / bw)^2 of the disturbance (0.3 %: ~330x here).
    """
    scn = scenarios.get('fig1_regulation').replace(duration=100.0)
    tails = []
    for on in (False, True):
        r = simulate_sampled(with_observer(scn, on), disturbance=slow_disturbance)
        ns = r.norms()[0]
        tails.append(ns[r.t >= 90.0 - 1e-9].max())
    assert np.all(np.isfinite(tails))
    assert tails[0] / tails[1] >= 100.0, tails


def rms_sigma_20_30(r):
    ns = r.norms()[0]
    return float(np.sqrt(np.mean(ns[(r.t >= 20.0 - 1e-9) & (r.t <= 30.0 + 1e-9)] ** 2)))


@pytest.mark.parametrize('seed', [0, 1])
def test_fig4_fft_with_the_disturbance_and_the_observer_as_without_the_disturbance(seed):
    """
    Fig. 4 (noise, FFT cap) with d = [1, 1, 1] N m and the observer.

    rms |sigma| over 20-30 s within 10 % of the same loop without the disturbance; without
    the observer the disturbance makes it more than 10x larger (about 16-21x); the
    observer's own noise costs about 20-35 % against the observer-free, disturbance-free
    run (docs/CONTROL_LAW.md).
    """
    scn = scenarios.get('fig4_noise_fft')
    d = (1.0, 1.0, 1.0)
    rms = {(on, dist): rms_sigma_20_30(simulate_sampled(
        with_observer(scn, on).replace(disturbance=d if dist else (0.0, 0.0, 0.0)),
        seed=seed)) for on in (False, True) for dist in (False, True)}
    assert abs(rms[True, True] / rms[True, False] - 1.0) <= 0.10, rms
    assert rms[False, True] / rms[False, False] > 10.0, rms
    assert rms[True, False] / rms[False, False] < 1.5, rms


@pytest.mark.parametrize('scale', [1.1, 0.9, (1.1, 0.9, 1.0)])
def test_a_10_percent_inertia_error_keeps_the_rejection(scale):
    """
    A plant 10 % off the J the controller (and the observer) assume: Fig. 2 still converges.

    At equilibrium the estimate is d whatever J (the momentum does not change), so the
    residual goes to round-off as with the right J; without the observer it is 1.09e-6.
    """
    D = np.diag(np.sqrt(np.broadcast_to(scale, 3)))
    Jp = D @ J @ D
    base = scenarios.get('fig2_disturbance')
    scn = with_observer(base).replace(inertia=tuple(map(tuple, Jp)), inertia_mismatch=True)
    r = simulate(scn)
    ns, nw, nu = r.norms()
    assert ns[-1] <= 1e-10 and nw[-1] <= 1e-12
    np.testing.assert_allclose(r.u[-1], [-1.0, -1.0, -1.0], rtol=0, atol=1e-9)


def test_torque_limit_the_observer_sees_the_applied_torque():
    """
    Fig. 2 limited to 40 N m (saturated for seconds): the observer reads the applied torque.

    So its estimate is not corrupted while saturated and the residual still goes to
    round-off; fed the unlimited torque instead, the estimate would be off by the
    difference for as long as the limit acts.
    """
    scn = scenarios.get('fig2_disturbance')
    scn = with_observer(scn, torque_limit=40.0)
    ctl = FiniteTimeController(scn.controller.replace(control_period=scn.h))
    r = simulate_sampled(scn, controller=ctl)
    ns, nw, nu = r.norms()
    assert nu.max() <= 40.0 * (1 + 1e-12) and ctl.n_saturated > 100
    assert ns[-1] <= 1e-10 and nw[-1] <= 1e-12
    np.testing.assert_allclose(ctl.observer.estimate, (1.0, 1.0, 1.0), rtol=0, atol=1e-9)


def test_tracking_with_a_disturbance():
    """Fig. 3 (tracking Eq. 54) with d = [1, 1, 1] N m: the tracking error to round-off."""
    scn = scenarios.get('fig3_tracking').replace(disturbance=(1.0, 1.0, 1.0))
    off = simulate(scn)
    r = simulate(with_observer(scn))
    assert off.norms()[0][-1] > 1e-7
    ns, nw, nu = r.norms()
    assert ns[-1] <= 1e-10 and nw[-1] <= 1e-12


KAPPAS = (0.85, 0.9, 0.95, 0.99, 0.995)


@pytest.mark.parametrize('t_f', [5, 10, 20, 30, 45, 60])
def test_the_t_f_kappa_grid_with_the_observer_converges(t_f):
    """
    The (t_f, kappa) grid of the simulator's tests (t_f 5..60 s, the five kappas).

    Fig. 2 (d = [1, 1, 1] N m) at 100 Hz with the observer, guard on: every run finite,
    never farther than its start, and at t_f + 10 s below 1e-9 (|sigma|) and 1e-10
    (|omega|), where the observer-free runs keep the guard's fixed-gain residual.
    """
    base = scenarios.get('fig2_disturbance')
    for kappa in KAPPAS:
        scn = with_observer(base, t_f=float(t_f), kappa=kappa).replace(duration=t_f + 10.0)
        r = simulate(scn)
        ns, nw, nu = r.norms()
        assert r.diverged is None and np.all(np.isfinite(nu)), (t_f, kappa)
        assert ns.max() <= 1.0 + 1e-12, (t_f, kappa)
        assert ns[-1] <= 1e-9 and nw[-1] <= 1e-10, (t_f, kappa, ns[-1], nw[-1])


def test_an_invalid_sample_is_skipped_and_the_chain_restarts():
    """A NaN estimate: zero torque, the estimate held; the loop converges all the same."""
    scn = with_observer(scenarios.get('fig2_disturbance'))
    ctl = FiniteTimeController(scn.controller.replace(control_period=H))
    body = RigidBody(J)
    s, w = tuple(scn.sigma0), tuple(scn.omega0)
    before = None
    for i in range(3001):
        t = i * H
        bad = 1500 <= i < 1503
        out = ctl.update_t(t, (math.nan,) * 3 if bad else s, w)
        assert all(map(math.isfinite, out.u))
        if bad:
            assert out.u == (0.0, 0.0, 0.0) and not out.valid
            assert ctl.observer.estimate == before
        before = ctl.observer.estimate
        s, w = body.step_t(s, w, tuple(x + 1.0 for x in out.u), H, 1)
    assert ctl.n_invalid == 3
    assert np.linalg.norm(s) <= 1e-10


def test_retune_keeps_the_estimate_and_the_guard_cap():
    ctl = FiniteTimeController(ControllerConfig(disturbance_observer=True))
    ctl.observer.d_hat = (0.5, 0.25, -1.0)
    cap = ctl.mu_ceiling
    assert not ctl.retune_observer(ctl.config.replace(observer_bandwidth=5.0))
    assert ctl.observer.bandwidth == 5.0 and ctl.observer.estimate == (0.5, 0.25, -1.0)
    assert ctl.mu_ceiling == cap
    assert not ctl.retune_observer(ctl.config.replace(disturbance_observer=False))
    assert ctl.observer is None and ctl.status()['disturbance_estimate'] is None


@pytest.mark.parametrize('changes,words', [
    ({'observer_bandwidth': 0.0}, 'observer_bandwidth'),
    ({'observer_bandwidth': math.nan}, 'observer_bandwidth'),
    ({'observer_bandwidth': 60.0}, '50 rad/s'),
    ({'disturbance_observer': 1}, 'boolean'),
    ({'disturbance_observer': True, 'control_period': 0.0}, 'control_period > 0'),
])
def test_bad_observer_settings_are_refused_with_a_reason(changes, words):
    with pytest.raises(ValueError, match=words):
        ControllerConfig(**changes).validate()


def test_off_by_default_the_paper_scenarios_do_not_see_it():
    for scn in scenarios.SCENARIOS.values():
        assert scn.controller.disturbance_observer is False
    assert FiniteTimeController(ControllerConfig()).observer is None


# -- command lines --------------------------------------------------------------------------

def test_montecarlo_cli_runs_a_campaign_with_the_observer(capsys):
    from attitude_ftc import montecarlo as mc
    argv = ['--scenario', 'fig2_disturbance', '--runs', '2', '--workers', '1', '--quiet',
            '--same-noise']
    assert mc.main(argv + ['--disturbance-observer', '--observer-bandwidth', '3']) == 0
    out = capsys.readouterr().out
    assert 'disturbance observer on, bandwidth 3 rad/s' in out
    camp = mc.Campaign(scenarios.get('fig2_disturbance'), 2)
    off = mc.run_campaign(camp)
    on = mc.run_campaign(camp.replace(scenario=with_observer(camp.scenario,
                                                             observer_bandwidth=3.0)))
    # dispersed plants (5 % inertia) and disturbances: the residual goes to round-off
    assert np.all(on.stats['terminal_sigma'] <= 1e-10)
    assert np.all(off.stats['terminal_sigma'] > 1e-7)


@pytest.mark.parametrize('module,args,words', [
    ('montecarlo', ['--observer-bandwidth', '3'], 'needs --disturbance-observer'),
    ('montecarlo', ['--disturbance-observer', '--observer-bandwidth', '80'], '50 rad/s'),
    ('montecarlo', ['--disturbance-observer', '--observer-bandwidth', '0'], '> 0'),
    ('sweep', ['--disturbance-observer', '--observer-bandwidth', '80'], '50 rad/s'),
    ('simulate', ['--disturbance-observer', '--continuous'], 'sampled-data design'),
    ('simulate', ['--disturbance-observer', '--observer-bandwidth', 'fast'], 'rad/s'),
])
def test_bad_observer_options_are_one_line_errors(module, args, words, capsys):
    import importlib
    main = importlib.import_module('attitude_ftc.' + module).main
    with pytest.raises(SystemExit) as e:
        main(args + ['--quiet'] if module != 'simulate' else args + ['--no-plot'])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err
