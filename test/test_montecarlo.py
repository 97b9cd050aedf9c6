"""
Monte Carlo campaigns: reproducible, independent of batch size and workers.

Results do not depend on batch size or workers, a campaign seed
fixes every run, the dispersions have their stated statistics (the batch engine's runs
equal their single runs bit for bit: test_batch_equals_single.py).
"""
import csv

from attitude_ftc import montecarlo as mc
from attitude_ftc import mrp
from attitude_ftc import scenarios as S
import numpy as np
import pytest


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
    J = np.array([s.plant_inertia for s in scns]).reshape(-1, 3, 3)
    J0 = np.reshape(base.plant_inertia, (3, 3))
    # a stated model mismatch: the controller and the reference body keep the nominal J0
    assert all(s.inertia_mismatch for s in scns)
    assert {s.controller_inertia for s in scns} == {s.reference_body_inertia for s in scns} \
        == {base.controller_inertia}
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
    text = reference_result.report()
    assert 'met tolerance' in text and 'terminal_sigma' in text
    rows = list(csv.DictReader(open(reference_result.to_csv(tmp_path / 'mc.csv'))))
    assert len(rows) == 5 and rows[3]['run'] == '3'
    assert float(rows[3]['terminal_sigma']) == reference_result.stats['terminal_sigma'][3]


def test_parquet_table_and_report(tmp_path, reference_result):
    import pyarrow.parquet as pq
    t = pq.read_table(reference_result.to_parquet(tmp_path / 'mc.parquet'))
    assert t.num_rows == 5 and t.column('run').to_pylist() == list(range(5))
    for key in mc.METRICS:
        assert np.array_equal(t.column(key).to_numpy(), reference_result.stats[key],
                              equal_nan=True), key
    assert t.column('cap_reason').to_pylist() == ['fft'] * 5
    assert t.schema.metadata[b'scenario'] == b'fig4_noise_fft'
    from attitude_ftc import campaign_report
    png = campaign_report.plot(reference_result, tmp_path / 'mc.png')
    assert open(png, 'rb').read(8) == b'\x89PNG\r\n\x1a\n'


def test_kernels_give_the_same_campaign(campaign, reference_result):
    assert mc.simulate_batch([campaign.run_scenario(0)]).kernel == 'compiled'    # auto
    res = mc.run_campaign(campaign.replace(kernel='numpy'), workers=1)
    _assert_same(res.stats, reference_result.stats)


def test_command_line_table_and_report(tmp_path, capsys):
    base = tmp_path / 'report'
    assert mc.main(['--scenario', 'fig4_noise_fkm', '--runs', '4', '--seed', '2', '--duration',
                    '2.0', '--workers', '1', '--quiet', '--parquet', str(tmp_path / 'r.parquet'),
                    '--report', str(base) + '.png', '--kernel', 'numpy']) == 0
    out = capsys.readouterr().out
    assert 'per-run parquet' in out and 'report: ' in out
    assert (tmp_path / 'r.parquet').stat().st_size > 0 and (tmp_path / 'report.png').exists()
    assert (tmp_path / 'report.txt').read_text().startswith('Fig. 4 (FKM)')
    with pytest.raises(SystemExit) as e:
        mc.main(['--runs', '2', '--report', str(tmp_path / 'x.pdf')])
    assert e.value.code == 2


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
