"""Monte Carlo batch engine: each run of a batch equals its single run through
simulate_sampled bit for bit, results do not depend on batch size or workers, and a
campaign seed fixes every run."""
import csv

import numpy as np
import pytest

from attitude_ftc import montecarlo as mc
from attitude_ftc import mrp
from attitude_ftc import scenarios as S
from attitude_ftc.simulate import simulate_sampled

HISTORIES = ('sigma', 'omega', 'u', 'dsigma', 'domega', 'mu')


def _dispersed(name, runs, seed=3, **changes):
    camp = mc.Campaign(S.get(name).replace(**changes), runs, seed)
    return [camp.run_scenario(i) for i in range(runs)]


def _assert_batch_equals_single(scns, guard=True):
    """Exact equality (np.array_equal) of every recorded history and every statistic."""
    b = mc.simulate_batch(scns, guard=guard, record=True)
    stats = b.stats()
    for j, scn in enumerate(scns):
        r = simulate_sampled(scn, guard=guard)
        for key in HISTORIES:
            assert np.array_equal(getattr(r, key), getattr(b, key)[j]), (scn.name, key)
        if r.sigma_d is not None:
            assert np.array_equal(r.sigma_d, b.sigma_d[j])
        for key, v in mc.result_stats(r).items():
            assert np.array_equal(v, stats[key][j:j + 1], equal_nan=True), (scn.name, key)
    return b


@pytest.mark.slow
def test_fft_batch_equals_single_runs():
    b = _assert_batch_equals_single(_dispersed('fig4_noise_fft', 3, duration=14.0))
    assert np.all(np.isfinite(b.fft_time))                    # the detector fired in all
    assert np.all(b.cap_code == mc.CAP_REASONS.index('fft'))
    assert np.all(b.cap_time > b.fft_time)                    # capped from the next sample


@pytest.mark.slow
def test_kappa_and_guard_caps_batch_equals_single_runs():
    b = _assert_batch_equals_single(_dispersed('fig4_noise_fkm', 2))
    assert np.all(b.cap_code == mc.CAP_REASONS.index('kappa'))
    b = _assert_batch_equals_single(_dispersed('fig2_disturbance', 2))
    assert np.all(b.cap_code == mc.CAP_REASONS.index('guard'))


def test_tracking_pd_and_torque_limit_batch_equals_single_runs():
    fig3 = S.get('fig3_tracking')
    _assert_batch_equals_single(_dispersed('fig3_tracking', 2, duration=4.0))
    _assert_batch_equals_single(_dispersed(
        'fig3_tracking', 2, duration=3.0,
        controller=fig3.controller.replace(mode='pd', torque_limit=20.0)))
    b = _assert_batch_equals_single(_dispersed(
        'fig2_disturbance', 2, duration=3.0,
        controller=S.get('fig2_disturbance').controller.replace(torque_limit=40.0)))
    peak = np.linalg.norm(b.u, axis=2).max()
    assert 40.0 * (1 - 1e-12) <= peak <= 40.0 * (1 + 1e-12)      # the limit was active


@pytest.mark.slow
def test_tracking_with_noise_and_fft_cap_batch_equals_single_runs():
    fig3, fig4 = S.get('fig3_tracking'), S.get('fig4_noise_fft')
    b = _assert_batch_equals_single(_dispersed(
        'fig3_tracking', 2, duration=13.0, attitude_std=fig4.attitude_std, rate_std=fig4.rate_std,
        controller=fig3.controller.replace(mu_cap='fft')))
    assert np.all(np.isfinite(b.fft_time))       # fired on |delta omega|


def test_substeps_and_no_noise_batch_equals_single_runs():
    _assert_batch_equals_single(_dispersed('fig1_regulation', 2, duration=2.0, substeps=3))


@pytest.mark.slow
def test_diverged_runs_are_flagged_like_single_runs():
    scns = _dispersed('fig1_regulation', 2)
    b = mc.simulate_batch(scns, guard=False)          # no guard: unstable at 100 Hz
    assert b.diverged.all() and not b.met.any()
    for scn in scns:
        single = mc.single_run_stats(scn, guard=False)
        assert single['diverged'][0] and np.isnan(single['terminal_sigma'][0])
    for key, v in b.stats().items():
        assert np.array_equal(v, np.concatenate(
            [mc.single_run_stats(s, guard=False)[key] for s in scns]), equal_nan=True)


@pytest.fixture(scope='module')
def campaign():
    return mc.Campaign(S.get('fig4_noise_fft').replace(duration=13.0), 5, seed=11)


@pytest.fixture(scope='module')
def reference_result(campaign):
    return mc.run_campaign(campaign, workers=1, batch_size=5)


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key


@pytest.mark.slow
@pytest.mark.parametrize('workers, batch_size', [(1, 1), (1, 2), (2, 3), (2, None)])
def test_batch_size_and_worker_invariance(campaign, reference_result, workers, batch_size):
    res = mc.run_campaign(campaign, workers=workers, batch_size=batch_size)
    _assert_same(res.stats, reference_result.stats)


def test_same_seed_same_results_other_seed_differs(campaign, reference_result):
    again = mc.run_campaign(campaign, workers=1)
    _assert_same(again.stats, reference_result.stats)
    other = mc.run_campaign(campaign.replace(seed=12), workers=1)
    assert not np.array_equal(other.stats['terminal_sigma'],
                              reference_result.stats['terminal_sigma'])


def test_campaign_equals_single_runs_of_its_dispersed_scenarios(campaign, reference_result):
    for i in range(campaign.runs):
        single = mc.single_run_stats(campaign.run_scenario(i), tolerance=campaign.tolerance)
        for key, v in single.items():
            assert np.array_equal(v, reference_result.stats[key][i:i + 1],
                                  equal_nan=True), (i, key)


def test_run_scenario_depends_only_on_seed_and_index():
    base = S.get('fig4_noise_fft')
    small, large = mc.Campaign(base, 3, seed=4), mc.Campaign(base, 1000, seed=4)
    assert small.run_scenario(2) == large.run_scenario(2)
    assert small.run_scenario(1) != small.run_scenario(2)
    assert mc.Campaign(base, 3, seed=5).run_scenario(2) != small.run_scenario(2)
    off = mc.Dispersion(0.0, 0.0, 0.0, 0.0, noise_seed=False)
    plain = mc.Campaign(base, 3, seed=4, dispersion=off).run_scenario(2)
    assert plain.replace(name=base.name) == base
    # switching one dispersion off leaves the others' draws as they were
    no_rate = mc.Campaign(base, 3, seed=4, dispersion=mc.Dispersion(rate_std=0.0))
    assert no_rate.run_scenario(2).sigma0 == small.run_scenario(2).sigma0
    assert no_rate.run_scenario(2).omega0 == base.omega0


def test_dispersion_statistics():
    base = S.get('fig1_regulation')
    d = mc.Dispersion(attitude_std=0.05, rate_std=0.01, inertia_std=0.05,
                      disturbance_std=0.2)
    camp = mc.Campaign(base, 4000, seed=9, dispersion=d)
    scns = [camp.run_scenario(i) for i in range(camp.runs)]
    dw = np.array([s.omega0 for s in scns]) - np.array(base.omega0)
    dd = np.array([s.disturbance for s in scns])
    J = np.array([s.inertia for s in scns])
    J0 = np.array(base.inertia)
    rel = J[:, [0, 1, 2], [0, 1, 2]] / np.diag(J0) - 1.0
    for x, std in ((dw, 0.01), (dd, 0.2), (rel, 0.05)):
        assert np.all(np.abs(x.mean(axis=0)) < 4 * std / np.sqrt(len(x)))
        assert np.all(np.abs(x.std(axis=0) / std - 1.0) < 0.05)
    assert np.allclose(J, J.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(J) > 0.0)
    ang = np.array([mrp.angle(mrp.relative(s.sigma0, base.sigma0)) for s in scns[:500]])
    # the angle of a 3-D N(0, s^2 I) rotation vector is Maxwell: mean 2 s sqrt(2/pi)
    assert abs(ang.mean() / (2 * 0.05 * np.sqrt(2 / np.pi)) - 1.0) < 0.1
    assert len({s.seed for s in scns}) == camp.runs


def test_summary_and_csv(tmp_path, reference_result):
    sm = reference_result.summary()
    assert 0.0 <= sm['fraction_met'] <= 1.0 and sm['runs'] == 5
    p = sm['percentiles']['terminal_sigma']
    assert list(p.values()) == sorted(p.values())
    assert sum(sm['cap_reasons'].values()) == 5
    text = reference_result.format()
    assert 'met tolerance' in text and 'terminal_sigma' in text
    rows = list(csv.DictReader(open(reference_result.to_csv(tmp_path / 'mc.csv'))))
    assert len(rows) == 5 and rows[3]['run'] == '3'
    assert float(rows[3]['terminal_sigma']) == reference_result.stats['terminal_sigma'][3]


def test_command_line(tmp_path, capsys):
    out = tmp_path / 'runs.csv'
    assert mc.main(['--scenario', 'fig4_noise_fkm', '--runs', '3', '--seed', '2', '--duration',
                    '1.0', '--workers', '1', '--tolerance', '1,1', '--csv', str(out)]) == 0
    text = capsys.readouterr().out
    assert '3 runs, seed 2' in text and '100.0 % (3/3)' in text
    assert len(out.read_text().splitlines()) == 4


def test_validation():
    base = S.get('fig1_regulation')
    with pytest.raises(ValueError):
        mc.run_campaign(mc.Campaign(base, 0))
    with pytest.raises(ValueError):
        mc.run_campaign(mc.Campaign(base, 2), engine='spark')
    with pytest.raises(ValueError):
        mc.Campaign(base, 2, dispersion=mc.Dispersion(rate_std=-1.0)).validate()
    with pytest.raises(ValueError):
        mc.simulate_batch([base, base.replace(h=0.02)])
    with pytest.raises(ValueError):
        mc.simulate_batch([])


def test_batch_refuses_the_pd_handover_it_does_not_model():
    scn = S.get('fig4_noise_fkm')
    scn = scn.replace(controller=scn.controller.replace(pd_handover=True), duration=1.0)
    with pytest.raises(ValueError, match='pd_handover'):
        mc.simulate_batch([scn])
