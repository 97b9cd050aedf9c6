"""The paper's Figs. 1-4 as the test oracle (continuous as the paper, and 100 Hz sampled)."""
from attitude_ftc import scenarios
from attitude_ftc.constants import MACHINE_ZERO
from attitude_ftc.simulate import simulate
import numpy as np
import pytest

cache = {}


def run(name, sampled, seed=None):
    key = (name, sampled, seed)
    if key not in cache:
        cache[key] = simulate(name, sampled=sampled, seed=seed)
    return cache[key]


def after(res, t0):
    return res.t >= t0 - 1e-9


@pytest.mark.parametrize('sampled', [False, True], ids=['continuous', 'sampled100Hz'])
def test_fig1_regulation_reaches_machine_zero_by_22s(sampled):
    r = run('fig1_regulation', sampled)
    ns, nw, nu = r.norms()
    m = after(r, 22.0)
    assert ns[m].max() < 1e-14 and nw[m].max() < 1e-14
    assert nu[m].max() < 1e-9            # u -> 0
    assert nu[-1] < 1e-12
    assert np.all(np.isfinite(nu))
    # convergence is monotone in V before the machine-zero floor
    early = (r.t < 15.0)
    assert np.all(np.diff(r.V[early]) < 0)


def test_fig2_disturbance_rejection_continuous():
    r = run('fig2_disturbance', False)
    ns, nw, nu = r.norms()
    assert ns[-1] <= 1e-10                # paper: |sigma(t_f)| = 3.62e-12
    assert ns[-1] > 1e-13                 # ... and not exactly zero: a disturbance remains
    np.testing.assert_allclose(r.u[-1], [-1.0, -1.0, -1.0], atol=1e-6)
    # omega at machine zero before t_f
    assert nw[r.at(29.9)] < MACHINE_ZERO and nw[-1] < MACHINE_ZERO


def test_fig2_sampled_is_limited_by_the_guard():
    """
    At 100 Hz Fig. 2 is limited by the guard: a small, bounded residual error.

    At 100 Hz mu may not exceed the guard cap (~9.7), so the residual attitude error
    is the fixed-gain one, d / (gain mu^4): bounded, small, reported in the README.
    """
    r = run('fig2_disturbance', True)
    ns, nw, nu = r.norms()
    assert r.cap_reason == 'guard'
    assert 1e-8 < ns[-1] < 1e-5
    np.testing.assert_allclose(r.u[-1], [-1.0, -1.0, -1.0], atol=1e-6)
    assert nw[-1] < 1e-15


@pytest.mark.parametrize('sampled', [False, True], ids=['continuous', 'sampled100Hz'])
def test_fig3_tracking(sampled):
    r = run('fig3_tracking', sampled)
    scn = scenarios.get('fig3_tracking')
    # exactly the printed initial state
    np.testing.assert_array_equal(scn.reference[0], -np.ones(3) / np.sqrt(3))
    np.testing.assert_array_equal(scn.reference[1], [0.01, 0.01, 0.01])
    ns, nw, nu = r.norms()
    assert np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.dsigma))
    assert ns[0] < 1e-15                  # sigma(0) and sigma_d(0) are shadow sets
    m = after(r, 22.0)
    if not sampled:
        assert ns[m].max() < 1e-14 and nw[m].max() < 1e-14
    else:
        # Sampled, the O(1) attitudes carry ~1e-16 of round-off that the mu-capped
        # gain phi mu^2 (~230) turns into ~1e-14 of rate error: the floor of double
        # precision for this loop.
        assert ns[m].max() < 1e-15 and nw[m].max() < 1e-13


def test_continuous_and_sampled_agree_before_the_gains_grow():
    for name in ('fig1_regulation', 'fig3_tracking'):
        a, b = run(name, False), run(name, True)
        i = a.at(5.0)
        ea = np.linalg.norm(a.dsigma[i] - b.dsigma[i])
        assert ea < 0.01 * np.linalg.norm(a.dsigma[i])


N_SEEDS = 20


@pytest.fixture(scope='module')
def fig4():
    out = {'fft': [], 'fkm': []}
    for seed in range(N_SEEDS):
        out['fft'].append(simulate('fig4_noise_fft', seed=seed))
        out['fkm'].append(simulate('fig4_noise_fkm', seed=seed))
    return out


def test_fig4_fft_cap_time(fig4):
    caps = np.array([r.cap_time for r in fig4['fft']])
    assert all(r.cap_reason == 'fft' for r in fig4['fft'])
    # paper: 12.22 s (one run, k unprinted); ours over 20 seeds: mean ~11.97 s, std ~0.07 s
    assert abs(caps.mean() - 12.22) < 0.5
    assert caps.std(ddof=1) < 0.3
    # FKM with kappa = 0.85 caps at kappa t_f = 25.5 s (paper: gains grow until 25.5 s)
    assert all(r.cap_time == pytest.approx(25.5) for r in fig4['fkm'])


def test_fig4_paper_claims(fig4):
    fft = [r.summary() for r in fig4['fft']]
    fkm = [r.summary() for r in fig4['fkm']]

    def mean(rows, key):
        return np.mean([x[key] for x in rows])

    # 1. FKM needs more mean torque than FFT over the last 10 s
    assert mean(fkm, 'mean_torque_last') > 2 * mean(fft, 'mean_torque_last')
    # 2. FKM's delta-sigma residual is smaller ...
    assert mean(fkm, 'rms_dsigma_last') < mean(fft, 'rms_dsigma_last')
    # 3. ... and its delta-omega residual larger than FFT's
    assert mean(fkm, 'rms_domega_last') > mean(fft, 'rms_domega_last')
    # the noisy loop stays in a small residual set
    for x in fft + fkm:
        assert x['rms_dsigma_last'] < 1e-3 and x['rms_domega_last'] < 1e-2


def test_noise_model_statistics_and_seeding():
    """
    The noise model's statistics and seeding, for one run and for a batch.

    Sample k uses normals 6k..6k+5 of its seed's generator (3 attitude, 3 rate),
    whatever the model draws ahead, and the error rotation is composed on the body side:
    checked against scipy over 1100 samples (past the model's 512-sample blocks), for
    one run and for the runs of a batch (one seed each).
    """
    from attitude_ftc.sensors import NoiseModel
    from scipy.spatial.transform import Rotation as R
    s0, w0 = (0.2, -0.4, 0.1), (0.01, -0.02, 0.03)
    n = 1100
    one, batch = NoiseModel(seed=3), NoiseModel(seed=[5, 3])
    for k, z in enumerate(np.random.default_rng(3).standard_normal((n, 6))):
        s, w = one.measure_t(s0, w0)
        sb, wb = batch.measure_t(tuple(np.full(2, x) for x in s0),
                                 tuple(np.full(2, x) for x in w0))
        want = (R.from_mrp(s0) * R.from_rotvec(9.7e-6 * z[:3])).as_mrp()
        np.testing.assert_allclose(s, want, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(w, np.array(w0) + 0.002 * z[3:])
        np.testing.assert_array_equal([c[1] for c in sb], s)      # run 1 of the batch: seed 3
        np.testing.assert_array_equal([c[1] for c in wb], w)
    m = NoiseModel(seed=4)
    s0 = np.zeros(3)
    errs = []
    rates = []
    for _ in range(20000):
        s, w = m.measure(s0, s0)
        errs.append(4 * np.arctan(np.linalg.norm(s)) * s / max(np.linalg.norm(s), 1e-300))
        rates.append(w)
    errs = np.array(errs)
    rates = np.array(rates)
    np.testing.assert_allclose(errs.std(axis=0), 9.7e-6, rtol=0.03)
    np.testing.assert_allclose(rates.std(axis=0), 0.002, rtol=0.03)
