"""The headless simulator's command line: summary table, plots, argument errors."""
import math

from attitude_ftc import simulate
from attitude_ftc.control import FiniteTimeController
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import wire_t
import pytest


def test_cli_prints_summary_and_writes_plot(tmp_path, capsys):
    assert simulate.main(['--scenario', 'fig1_regulation', '--both', '--times', '0,22,30',
                          '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count('Fig. 1') == 2                  # continuous and sampled
    assert 'mu capped at t = 29.850 s (kappa)' in out
    assert 'mu capped at t = 26.900 s (guard)' in out
    # the peak torque of each run, as the core computes it: the first one (Eq. 35 at the
    # initial state, mu = 1), in both runs
    ctl = FiniteTimeController(SCENARIOS['fig1_regulation'].controller)
    scn = SCENARIOS['fig1_regulation']
    u0 = math.hypot(*ctl.update_t(0.0, wire_t(scn.sigma0), scn.omega0).u)
    peaks = []
    for sampled in (False, True):
        nu = simulate.simulate(scn, sampled=sampled).norms()[2]
        assert nu.max() == pytest.approx(u0, rel=1e-12) and nu.argmax() == 0
        peaks.append('peak |u| = %.4g N m' % nu.max())
    assert [line.split(',')[0] for line in out.splitlines()
            if line.startswith('peak |u|')] == peaks
    rows = [line for line in out.splitlines() if line.strip().startswith('22.00')]
    assert len(rows) == 2 and all(float(r.split()[1]) < 1e-14 for r in rows)
    png = tmp_path / 'fig1_regulation.png'
    assert png.exists() and png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_cli_noisy_scenario_skips_continuous(tmp_path, capsys):
    assert simulate.main(['--scenario', 'fig4_noise_fft', '--continuous', '--no-plot']) == 0
    err = capsys.readouterr().err
    assert 'perfect measurements' in err


@pytest.mark.parametrize('args', [['--scenario', 'fig9'], ['--times', 'a,b']])
def test_cli_rejects_bad_arguments(args, capsys):
    with pytest.raises(SystemExit) as e:
        simulate.main(args + ['--no-plot'])
    assert e.value.code == 2
