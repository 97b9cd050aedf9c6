"""
What the command lines print and draw.

Summaries that say what they cover, in words;
aligned tables; sweep headers that say what is swept and what is fixed; the paper's
figures (Fig. 4 overlaid with cap markers, Fig. 2's torque components, a machine-zero
floor, |sigma| or |delta sigma| as the run is), checked through the matplotlib objects;
progress bars on a terminal only.
"""
import fcntl
import os
from pathlib import Path
import pty
import re
import struct
import subprocess
import sys
import termios

from attitude_ftc import montecarlo as mc
from attitude_ftc import scenarios as S
from attitude_ftc import simulate, sweep
from attitude_ftc.constants import MACHINE_ZERO
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_table_times_fit_any_duration():
    assert simulate.table_times(30.0) == (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
    assert simulate.table_times(3.0) == (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
    assert simulate.table_times(7.0) == tuple(float(i) for i in range(8))
    assert simulate.table_times(45.0) == (0.0, 10.0, 20.0, 30.0, 40.0, 45.0)
    assert simulate.table_times(0.0) == (0.0,)


def test_short_run_summary_says_what_it_covers(tmp_path, capsys):
    assert simulate.main(['--duration', '3', '--no-plot']) == 0
    out = capsys.readouterr().out
    rows = [line.split()[0] for line in out.splitlines()
            if line[:8].strip().replace('.', '').isdigit()]
    assert rows == ['0.00', '0.50', '1.00', '1.50', '2.00', '2.50', '3.00']
    assert 'over t = 0..3 s (the whole run): mean |u| = ' in out
    assert 'last 10 s' not in out
    assert 'mu never capped' in out                 # the guard caps at 26.9 s
    assert '|sigma| and |omega| never stayed below 1e-14 up to t = 3 s' in out
    assert 't = never' not in out and 'never s (' not in out and '(-)' not in out


def test_full_run_summary_names_its_tail_and_its_errors(capsys):
    assert simulate.main(['--scenario', 'fig3_tracking', '--no-plot']) == 0
    out = capsys.readouterr().out
    head = out.splitlines()[1].split()
    assert head[2:6] == ['|delta', 'sigma|', '|delta', 'omega|']
    assert 'over t = 20..30 s: mean |u| = ' in out
    assert 'mu capped at t = 26.900 s (guard)' in out


def test_montecarlo_table_is_aligned():
    camp = mc.Campaign(S.get('fig1_regulation').replace(duration=0.5), 2, seed=1)
    text = mc.run_campaign(camp).report().splitlines()
    table = [x for x in text if x.startswith(('metric',) + mc.METRICS)]
    assert len(table) == 1 + len(mc.METRICS)

    def ends(line):         # where each of the last 9 cells ends: runs, p0 .. p100
        return [m.end() for m in re.finditer(r'\S+', line)][-9:]
    assert len({len(line) for line in table}) == 1, table     # same width, every row
    assert all(ends(line) == ends(table[0]) for line in table), table
    assert table[0].split()[-9:] == ['runs'] + ['p%d' % q for q in mc.PERCENTILES]
    assert text[1].startswith('1-sigma dispersion of initial attitude 0.1 rad')


def test_sweep_says_what_is_swept_and_what_is_fixed(tmp_path, capsys):
    assert sweep.main(['--t-f', '1', '--k', '1', '--kappa', '0.8,0.9', '--runs', '1',
                       '--workers', '1', '--duration-factor', '0.5', '--out',
                       str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == ('sweep of Fig. 4 (FKM) (fig4_noise_fkm) over t_f = 1 s x k = 1 1/s x '
                      'kappa = 0.8, 0.9: 2 grid points x 1 runs, seed 0')
    assert out[1].startswith('fixed: lambda = 8, h = 0.01 s, noisy measurements')
    assert 'kappa' not in out[1].replace('mu capped at kappa t_f', '')
    rows = [{'t_f': 1.0, 'k': 1.0, 'kappa': q, 'terminal_sigma_p50': 1e-3, 'peak_torque_p50': 5.0}
            for q in (0.8, 0.9)]
    fig = sweep.figure(rows, 'title')
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel().startswith('log10')]
    assert labels == ['log10 median terminal |sigma|']
    assert [ax.get_ylabel() for ax in sweep.figure(rows, 't', True).axes
            if ax.get_ylabel().startswith('log10')] == ['log10 median terminal |delta sigma|']


@pytest.fixture(scope='module')
def fig4():
    return [simulate.simulate('fig4_noise_fkm'), simulate.simulate('fig4_noise_fft')]


def _labels(ax):
    return [line.get_label() for line in ax.get_lines()]


def test_fig4_overlay_has_two_labelled_curves_and_cap_markers(fig4):
    fig = simulate.figure(fig4)
    ax = fig.axes[0]
    assert ax.get_ylabel() == '|sigma|'
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[:2] == ['Fig. 4 (FKM), sampled 100 Hz, guard',
                          'Fig. 4 (FFT), sampled 100 Hz, guard']
    curves = [line for line in ax.get_lines() if line.get_label() in legend[:2]]
    assert len(curves) == 2
    assert [len(c.get_xdata()) for c in curves] == [3001, 3001]
    # a cap marker per run, at its cap time, in its curve's colour, named in the legend
    for res, curve in zip(fig4, curves):
        marker = [line for line in ax.get_lines()
                  if line.get_label().endswith('mu capped at %.2f s (%s)'
                                               % (res.cap_time, res.cap_reason))]
        assert len(marker) == 1
        assert list(marker[0].get_xdata()) == [res.cap_time, res.cap_time]
        assert marker[0].get_color() == curve.get_color()
    assert fig4[0].cap_reason == 'kappa' and fig4[1].cap_reason == 'fft'
    assert any('FKM' in t and 'mu capped at 25.50 s (kappa)' in t for t in legend)
    assert fig._suptitle.get_text() == '\n'.join(r.scenario.description for r in fig4)


def test_compare_writes_one_overlaid_plot(tmp_path, capsys):
    assert simulate.main(['--scenario', 'fig1_regulation', '--compare', 'fig2_disturbance',
                          '--duration', '1', '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count('Fig. 1:') == 1 and out.count('Fig. 2:') == 1
    png = tmp_path / 'fig1_regulation_vs_fig2_disturbance.png'
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == [png.name]


def test_fig2_shows_the_torque_components_reaching_minus_d():
    res = simulate.simulate('fig2_disturbance')
    fig = simulate.figure([res])
    assert len(fig.axes) == 4
    ax = fig.axes[3]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert {'u_x', 'u_y', 'u_z', '-d = -1 N m'} <= set(lines)
    assert list(lines['-d = -1 N m'].get_ydata()) == [-1.0, -1.0]
    for c in 'xyz':         # the drawn data end at -d (the paper: u -> [-1, -1, -1])
        assert abs(lines['u_' + c].get_ydata()[-1] + 1.0) < 1e-6
    assert len(simulate.figure([simulate.simulate('fig1_regulation')]).axes) == 3


def test_values_below_machine_zero_sit_on_a_drawn_floor():
    res = simulate.simulate('fig1_regulation')
    assert np.nanmin(res.norms()[0]) < MACHINE_ZERO       # the data do go below it
    fig = simulate.figure([res])
    for ax in fig.axes:
        floor = [line for line in ax.get_lines() if line.get_label().startswith(
            'machine zero 2.2e-16')]
        assert len(floor) == 1
        assert list(floor[0].get_ydata()) == [MACHINE_ZERO, MACHINE_ZERO]
        curve = ax.get_lines()[0]
        y = np.asarray(curve.get_ydata())
        assert np.isfinite(y).all() and y.min() == MACHINE_ZERO
        assert ax.get_ylim()[0] < MACHINE_ZERO
    assert any(t.get_text().startswith('machine zero 2.2e-16: smaller values drawn on it')
               for t in fig.axes[0].get_legend().get_texts())


def test_labels_follow_regulation_or_tracking():
    fig = simulate.figure([simulate.simulate(S.get('fig3_tracking').replace(duration=1.0))])
    assert [ax.get_ylabel() for ax in fig.axes] == [
        '|delta sigma|', '|delta omega| [rad/s]', '|u| [N m]']
    assert fig._suptitle.get_text() == S.get('fig3_tracking').description


def _on_a_terminal(argv):
    """Run argv with stderr on a pseudo-terminal of 120 columns; (rc, stdout, stderr)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 40, 120, 0, 0))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=slave, env=env)
    os.close(slave)
    err = b''
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:                     # EIO: the child closed the terminal
            break
        if not chunk:
            break
        err += chunk
    os.close(master)
    out = proc.stdout.read()
    proc.wait(timeout=120)
    return proc.returncode, out.decode(), err.decode(errors='replace')


MC_RUN = [sys.executable, '-m', 'attitude_ftc.montecarlo', '--scenario', 'fig1_regulation',
          '--runs', '2', '--duration', '0.2', '--workers', '1']


def test_progress_bar_on_a_terminal_only():
    rc, out, err = _on_a_terminal(MC_RUN)
    assert rc == 0 and 'fig1_regulation' in err and '0/2' in err
    assert 'fig1_regulation' not in out.splitlines()[0]      # the bar is not on stdout
    rc, out, err = _on_a_terminal(MC_RUN + ['--quiet'])
    assert rc == 0 and err.strip() == ''
    piped = subprocess.run(MC_RUN, capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert piped.returncode == 0 and piped.stderr == ''
    assert 'met tolerance' in piped.stdout


def test_campaign_progress_advances_within_a_batch_and_adds_up_to_the_runs():
    camp = mc.Campaign(S.get('fig1_regulation').replace(duration=1.0), 3, seed=2)
    steps = []
    res = mc.run_campaign(camp, workers=1, batch_size=3, progress=steps.append)
    assert len(steps) > 10                      # not one jump at the end of the batch
    assert sum(steps) == pytest.approx(3.0, abs=1e-9) and min(steps) > 0.0
    plain = mc.run_campaign(camp, workers=1, batch_size=3)
    for key in plain.stats:                     # reporting changes nothing
        assert np.array_equal(plain.stats[key], res.stats[key], equal_nan=True), key
