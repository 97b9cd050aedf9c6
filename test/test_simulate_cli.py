"""The headless simulator's command line: summary table, plots, argument errors."""
import pytest

from attitude_ftc import simulate


def test_cli_prints_summary_and_writes_plot(tmp_path, capsys):
    assert simulate.main(['--scenario', 'fig1_regulation', '--both', '--times', '0,22,30',
                          '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count('Fig. 1') == 2                  # continuous and sampled
    assert 'mu capped at t = 29.850 s (kappa)' in out
    assert 'mu capped at t = 26.900 s (guard)' in out
    assert 'peak |u| = 238.4 N m' in out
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
