"""
One closed loop, one implementation: every batch run equals its single run bit for bit.

One closed loop, one implementation: every run of a Monte Carlo batch
(montecarlo.simulate_batch, arrays over the runs) is bit-identical to its single run
(simulate.simulate_sampled, Python floats): every recorded history (np.array_equal)
and every statistic, over 104 dispersed runs (sigma0, omega0, plant inertia, disturbance
and noise seed of each drawn by the campaign) that cover the laws (regulate, track, pd),
the mu caps (kappa, guard, fft), noise on and off (the paper's noise model, or one MEKF
estimator per run), the hand-over to PD on and off (also runs of one batch handing over
at different times), the torque limit on and off, the disturbance observer on and off,
RK4 sub-steps and runs that diverge (no guard). Both batch paths are checked: the compiled
kernel (attitude_ftc.batch_kernel, numba) on every case it implements (all but the
per-run estimators and the disturbance observer, which it refuses:
test_compiled_kernel_refuses_what_it_does_not_implement), and the numpy path (the core
objects on arrays) on all.
"""
from attitude_ftc import montecarlo as mc
from attitude_ftc import scenarios as S
from attitude_ftc.constants import PAPER_ATTITUDE_STD, PAPER_RATE_STD
from attitude_ftc.estimators import MekfEstimator
from attitude_ftc.schedule import CAP_REASONS
from attitude_ftc.simulate import simulate_sampled
import numpy as np
import pytest

RUNS = 8
HISTORIES = ('sigma', 'omega', 'u', 'dsigma', 'domega', 'mu', 'V')
NOISE = {'attitude_std': PAPER_ATTITUDE_STD, 'rate_std': PAPER_RATE_STD}


def _ctl(name, **changes):
    return S.get(name).controller.replace(**changes)


# (label, base scenario, scenario changes, guard, what the runs exercise): RUNS dispersed
# runs each. A short t_f brings the mu caps (and the divergence without the guard) into
# a few seconds: with t_f = 10 s the FFT detector fires after about 6-8 s.
CASES = [
    ('regulate, fft cap, noise', 'fig4_noise_fft',
     {'duration': 9.0, 'controller': _ctl('fig4_noise_fft', t_f=10.0)}, True,
     {'law': 'regulate', 'cap': 'fft', 'noise': True}),
    ('regulate, fft cap, noise, pd_handover', 'fig4_noise_fft',
     {'duration': 9.0, 'controller': _ctl('fig4_noise_fft', t_f=10.0, pd_handover=True)},
     True, {'law': 'regulate', 'cap': 'fft', 'noise': True, 'handover': 'apart'}),
    ('regulate, kappa cap, noise, pd_handover, torque limit', 'fig4_noise_fkm',
     {'duration': 6.0,
      'controller': _ctl('fig4_noise_fkm', t_f=6.0, pd_handover=True, torque_limit=15.0)},
     True,
     {'law': 'regulate', 'cap': 'kappa', 'noise': True, 'handover': 'together', 'limit': True}),
    ('regulate, guard cap, disturbance, torque limit', 'fig2_disturbance',
     {'duration': 5.0, 'controller': _ctl('fig2_disturbance', t_f=5.0, torque_limit=40.0)},
     True, {'law': 'regulate', 'cap': 'guard', 'limit': True}),
    ('track, guard cap', 'fig3_tracking',
     {'duration': 5.0, 'controller': _ctl('fig3_tracking', t_f=5.0)}, True,
     {'law': 'track', 'cap': 'guard'}),
    ('track, fft cap, noise', 'fig3_tracking',
     {'duration': 8.0, 'controller': _ctl('fig3_tracking', t_f=10.0, mu_cap='fft'), **NOISE},
     True, {'law': 'track', 'cap': 'fft', 'noise': True}),
    ('pd, track, torque limit', 'fig3_tracking',
     {'duration': 3.0, 'controller': _ctl('fig3_tracking', mode='pd', torque_limit=5.0)},
     True, {'law': 'pd', 'limit': True}),
    ('pd, regulate, noise', 'fig4_noise_fkm',
     {'duration': 3.0, 'controller': _ctl('fig4_noise_fkm', mode='pd')}, True,
     {'law': 'pd', 'noise': True}),
    ('regulate, 3 RK4 sub-steps', 'fig1_regulation', {'duration': 2.0, 'substeps': 3}, True,
     {'law': 'regulate'}),
    ('regulate, no guard: diverges', 'fig1_regulation',
     {'duration': 5.0, 'controller': _ctl('fig1_regulation', t_f=5.0)}, False,
     {'law': 'regulate', 'diverges': True}),
    ('regulate, guard cap, MEKF estimator', 'fig4_noise_fft',
     {'duration': 9.0, 'controller': _ctl('fig4_noise_fft', t_f=10.0)}, True,
     {'law': 'regulate', 'cap': 'guard', 'noise': True, 'mekf': True}),
    # the disturbance observer (per-run estimates, the applied torque after the limit)
    ('regulate, guard cap, disturbance observer, torque limit', 'fig2_disturbance',
     {'duration': 5.0, 'controller': _ctl('fig2_disturbance', t_f=5.0, torque_limit=40.0,
                                          disturbance_observer=True)},
     True, {'law': 'regulate', 'cap': 'guard', 'limit': True, 'observer': True}),
    ('track, fft cap, noise, disturbance observer, pd_handover', 'fig3_tracking',
     {'duration': 8.0, 'disturbance': (1.0, 1.0, 1.0), **NOISE,
      'controller': _ctl('fig3_tracking', t_f=10.0, mu_cap='fft', pd_handover=True,
                         disturbance_observer=True, observer_bandwidth=5.0)},
     True, {'law': 'track', 'cap': 'fft', 'noise': True, 'handover': 'apart',
            'observer': True}),
]


def _runs(name, changes, seed):
    camp = mc.Campaign(S.get(name).replace(**changes), RUNS, seed)
    return [camp.run_scenario(i) for i in range(RUNS)]


_SINGLES = {}


def _singles(k):
    """Return the single runs of case k (computed once, shared by both batch paths)."""
    if k not in _SINGLES:
        label, name, changes, guard, features = CASES[k]
        scns = _runs(name, changes, seed=100 + k)
        if features.get('mekf'):    # the star tracker and gyro of each run, seeded by run
            runs = [simulate_sampled(s, guard=guard, estimator=e)
                    for s, e in zip(scns, _mekf())]
        else:
            runs = [simulate_sampled(s, guard=guard) for s in scns]
        _SINGLES[k] = scns, runs
    return _SINGLES[k]


def _mekf():
    return [MekfEstimator(seed=j) for j in range(RUNS)]


# every case on the numpy path; on the compiled kernel every case but the per-run
# estimators and the observer, which it refuses (test_compiled_kernel_refuses_...)
REFUSED = ('mekf', 'observer')
PATHS = [(k, kernel) for k in range(len(CASES)) for kernel in ('compiled', 'numpy')
         if not (kernel == 'compiled' and any(CASES[k][4].get(f) for f in REFUSED))]


@pytest.fixture(scope='module', params=PATHS,
                ids=['%s, %s' % (CASES[k][0], kernel) for k, kernel in PATHS])
def case(request):
    k, kernel = request.param
    label, _, _, guard, features = CASES[k]
    scns, runs = _singles(k)
    est = _mekf() if features.get('mekf') else None
    batch = mc.simulate_batch(scns, guard=guard, record=True, estimators=est, kernel=kernel)
    assert batch.kernel == kernel
    return label, features, scns, batch, runs


def test_compiled_kernel_refuses_what_it_does_not_implement():
    k = next(i for i, c in enumerate(CASES) if c[4].get('mekf'))
    scns, _ = _singles(k)
    with pytest.raises(ValueError, match='numpy path'):
        mc.simulate_batch(scns, estimators=_mekf(), kernel='compiled')
    assert mc.simulate_batch(scns[:2], estimators=_mekf()[:2]).kernel == 'numpy'   # auto
    k = next(i for i, c in enumerate(CASES) if c[4].get('observer'))
    scns, _ = _singles(k)
    with pytest.raises(ValueError, match='disturbance_observer'):
        mc.simulate_batch(scns, kernel='compiled')


def test_every_run_of_the_batch_equals_its_single_run(case):
    label, _, scns, b, singles = case
    stats = b.stats()
    for j, (scn, r) in enumerate(zip(scns, singles)):
        for key in HISTORIES:
            assert np.array_equal(getattr(r, key), getattr(b, key)[j], equal_nan=True), \
                (label, j, key)
        if r.sigma_d is not None:
            assert np.array_equal(r.sigma_d, b.sigma_d[j], equal_nan=True), (label, j)
        for key, v in mc.result_stats(r).items():
            assert np.array_equal(v, stats[key][j:j + 1], equal_nan=True), (label, j, key)


def test_the_cases_cover_what_they_say(case):
    """Each case exercises its features in its runs (else the equality proves little)."""
    label, f, scns, b, singles = case
    assert all(s.inertia_mismatch for s in scns)               # dispersed plants
    for key in ('plant_inertia', 'sigma0', 'omega0', 'disturbance', 'seed'):
        assert len({getattr(s, key) for s in scns}) == RUNS, key
    assert {s.controller.mode for s in scns} == {f['law']}
    assert scns[0].noisy == f.get('noise', False)
    assert scns[0].controller.disturbance_observer == f.get('observer', False)
    codes = {CAP_REASONS[c] for c in b.cap_code}
    if 'cap' in f:
        assert codes == {f['cap']}
    if f.get('cap') == 'fft':
        assert np.isfinite(b.fft_time).all() and len(set(b.fft_time)) > 1   # fire apart
    ho = b.handover_time
    if f.get('handover') == 'apart':     # for a while some runs are on PD, others not yet
        assert np.isfinite(ho).all() and len(set(ho)) > 1
        np.testing.assert_allclose(ho, b.fft_time + scns[0].h, rtol=0, atol=1e-9)  # next sample
    elif f.get('handover') == 'together':
        assert np.all(ho == ho[0]) and ho[0] == pytest.approx(0.85 * 6.0)   # kappa t_f
    else:
        assert np.isnan(ho).all()
    limit = scns[0].controller.torque_limit
    if f.get('limit'):
        peak = np.linalg.norm(b.u, axis=2).max(axis=1)
        assert np.all(peak <= limit * (1 + 1e-12)) and np.any(peak >= limit * (1 - 1e-12))
    else:
        assert limit == 0.0
    assert b.diverged.all() if f.get('diverges') else not b.diverged.any()
    if f.get('mekf'):                   # the MEKF, not the noise model, made the estimates
        assert not np.array_equal(simulate_sampled(scns[0]).u, singles[0].u)
    assert all((r.diverged is not None) == bool(f.get('diverges')) for r in singles)
