"""
``sim``, and the ``plant`` process of a loop of separate processes, print the summary.

The installed ``sim`` runs Fig. 1 (lockstep) as a process; its summary (table rows,
torque and residual line, mu cap, plant counters) must be the one the report's summary
function gives for the headless core simulation of the same scenario and duration (the
lockstep loop reproduces it bit for bit). The same loop as the separate processes
``ros2 run`` (and the launch file) starts prints the same summary once, from the plant
process, and nothing from the others.
"""

from attitude_ftc.nodes.summary import format_summary
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
import numpy as np
import pytest

pytestmark = pytest.mark.ros


def _log_at_exit(ros_processes, p):
    """Wait (bounded) until process ``p`` exits by itself; return its output."""
    log = ros_processes.wait_exit(p)
    assert p.returncode == 0, log
    assert 'Traceback' not in log
    return log


def _run_sim(ros_processes, *extra):
    return _log_at_exit(ros_processes, ros_processes.start(
        'sim', '--ros-args', '--params-file', ros_processes.install.config('fig1_regulation'),
        *extra))


def _summary_lines(log):
    lines = log.splitlines()
    start = [i for i, line in enumerate(lines) if line.lstrip().startswith('t [s]')]
    assert len(start) == 1, 'no summary table in the output of sim:\n' + log
    return [line for line in lines[start[0]:] if not line.startswith('[')]


def _headless(duration):
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    n = int(round(duration / 0.01))        # control period of fig1_regulation.yaml
    rec = {'t': res.t[:n + 1], 'sigma': res.sigma[:n + 1], 'omega': res.omega[:n + 1],
           'u': res.u[:n], 'steps': n}
    statuses = {round(t * 1e9): {'mu': mu} for t, mu in zip(res.t[:n + 1], res.mu[:n + 1])}
    return n, format_summary(rec, statuses).splitlines()


def test_plant_process_prints_the_summary_once(ros_processes):
    """
    plant, estimator and controller as separate processes: the plant prints the summary.

    Its rows are the headless run's. The mu column comes from controller/status, which
    the plant subscribes to; a status sent before discovery matched it may be missing
    (shown '-'), the final one is there.
    """
    args = ['--ros-args', '--params-file', ros_processes.install.config('fig1_regulation')]
    others = [ros_processes.start(exe, *args) for exe in ('controller', 'estimator')]
    plant = ros_processes.start('plant', *(args + ['-p', 'duration:=5.0']))
    got = _summary_lines(_log_at_exit(ros_processes, plant))
    n, want = _headless(5.0)
    rows = [line for line in got if not line.startswith('plant:')]
    assert len(rows) == len(want) - 1, '\n'.join(got)
    for line, ref in zip(rows, want):
        if line.split()[-1] == '-' and ref[0] == ' ':     # a table row without its mu
            assert line.split()[:-1] == ref.split()[:-1], (line, ref)
        else:
            assert line == ref, '\n'.join(got)
    assert rows[-2] == want[-3]                # the final state's row has its mu
    # (the counters after the steps depend on discovery and the machine's load)
    plant_line = [x for x in got if x.startswith('plant:')]
    assert len(plant_line) == 1 and plant_line[0].startswith('plant: steps %d,' % n), got
    for p in others:
        assert ros_processes.stop(p) == 0
        assert 't [s]' not in ros_processes.log(p)


@pytest.mark.parametrize('duration', [5.0, 30.0])
def test_sim_prints_the_summary_of_the_headless_run(ros_processes, duration):
    log = _run_sim(ros_processes, '-p', 'duration:=%r' % duration)
    got = _summary_lines(log)
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    n, want = _headless(duration)
    rows = [line for line in got if not line.startswith(('mu capped', 'plant:'))]
    assert rows == want[:-1], '\n'.join(got)
    plant = [line for line in got if line.startswith('plant:')]
    assert len(plant) == 1 and plant[0].startswith('plant: steps %d,' % n), got
    capped = [line for line in got if line.startswith('mu capped')]
    s = res.summary()
    if duration < s['cap_time']:
        assert capped == [], got
    else:
        # the guard caps mu at 26.90 s (README table, bench/paper_table.py)
        assert s['cap_reason'] == 'guard' and abs(s['cap_time'] - 26.90) < 0.005
        assert capped == ['mu capped at maneuver time %.2f s (guard), mu = %.4g' % (
            s['cap_time'], res.mu[-1])], got


@pytest.mark.parametrize('end, last_row', [(30.0, 29.99), (60.0, 60.0), (5.0, 5.0)])
def test_summary_table_reaches_the_end_of_any_run(end, last_row):
    """The scenarios' 30 s runs get the demo's times; others rows up to their end."""
    n = int(round(end / 0.01))
    t = np.arange(n + 1) * 0.01
    rec = {'t': t, 'sigma': np.ones((n + 1, 3)), 'omega': np.ones((n + 1, 3)),
           'u': np.ones((n, 3)), 'steps': n}
    rows = format_summary(rec, {}).splitlines()
    assert float(rows[-3].split()[0]) == last_row, rows
