"""
The installed executables as separate processes close the loop in lockstep.

Separate processes of the INSTALLED executables (colcon build, the environment its
setup script gives) join one graph and close the loop in lockstep:

    <install>/lib/attitude_ftc/<exe> --ros-args --params-file config/<scenario>.yaml

The plant writes its trajectory (record_path) when it reaches the scenario's duration;
it is compared with the headless core simulation of the same scenario.
"""
import math
from pathlib import Path
import time

from attitude_ftc import mrp
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]


def run_processes(procs, config, nodes, record, extra=()):
    """
    Start ``nodes`` as separate processes and wait for the plant's record.

    Start ``nodes`` as separate processes, the plant last (any order works: the loop
    topics are transient-local), and wait for the plant's record.
    """
    args = ['--ros-args', '--params-file', procs.install.config(config)]
    started = {}
    for exe in nodes:
        more = ['-p', 'record_path:=%s' % record] if exe == 'plant' else []
        started[exe] = procs.start(exe, *(args + more + list(extra)))
    deadline = time.monotonic() + 300.0
    while not Path(record).exists():
        for p in started.values():
            assert p.poll() is None, procs.logs()
        assert time.monotonic() < deadline, 'no record after 300 s\n' + procs.logs()
        time.sleep(0.1)
    rc = {exe: procs.stop(p) for exe, p in started.items()}
    assert rc == dict.fromkeys(started, 0), procs.logs()   # quiet exit on SIGINT
    assert 'Traceback' not in procs.logs()
    data = np.load(record)
    return {k: data[k] for k in data.files}, {exe: procs.log(p)
                                              for exe, p in started.items()}


def check_against_headless(rec, scenario):
    res = simulate(SCENARIOS[scenario], sampled=True)
    assert rec['sigma'].shape == np.asarray(res.sigma).shape
    np.testing.assert_allclose(rec['t'], res.t, rtol=0.0, atol=1e-12)
    for key in ('sigma', 'omega'):
        err = np.max(np.abs(rec[key] - getattr(res, key)))
        assert err <= 1e-9 * np.max(np.abs(getattr(res, key))), (key, err)
    return res


@pytest.mark.parametrize('scenario,config', [('fig1_regulation', 'fig1_regulation'),
                                             ('fig4_noise_fft', 'fig4_noise_fft')])
def test_separate_processes_regulate(ros_processes, tmp_path, scenario, config):
    record = str(tmp_path / 'record.npz')
    rec, logs = run_processes(ros_processes, config, ['estimator', 'controller', 'plant'],
                              record)
    res = check_against_headless(rec, scenario)
    # a timeout (only under heavy load: 0.5 s of wall time without a torque) republishes
    # the state; at most one late torque per timeout is then ignored as stale
    assert int(rec['stale_torques']) <= int(rec['torque_timeouts'])
    final_sigma = np.linalg.norm(rec['sigma'][-1])
    final_omega = np.linalg.norm(rec['omega'][-1])
    assert final_sigma == pytest.approx(np.linalg.norm(res.sigma[-1]), rel=1e-6, abs=1e-15)
    if scenario == 'fig1_regulation':
        # perfect measurements: driven to (numerically) zero before t_f
        assert final_sigma < 1e-10 and final_omega < 1e-10
    else:
        # noisy: a residual set, orders of magnitude below the initial state
        assert final_sigma < 1e-3 and final_omega < 1e-2
    assert 'maneuver armed at t=0.000' in logs['controller']


def test_separate_processes_track_from_the_papers_initial_state(ros_processes, tmp_path):
    record = str(tmp_path / 'record.npz')
    rec, logs = run_processes(ros_processes, 'fig3_tracking',
                              ['reference', 'estimator', 'controller', 'plant'], record)
    # exactly the printed initial state: psi = pi about 1/sqrt(3) [1, 1, 1]
    e = np.ones(3) / math.sqrt(3.0)
    np.testing.assert_allclose(mrp.C(rec['sigma'][0]), mrp.C(e * math.tan(math.pi / 4)),
                               atol=1e-15)
    np.testing.assert_array_equal(rec['omega'][0], [-0.03, 0.04, -0.05])
    check_against_headless(rec, 'fig3_tracking')


def test_sim_executable_runs_the_scenario_and_exits(ros_processes, tmp_path):
    """
    The sim executable runs the scenario and exits by itself.

    `sim --ros-args --params-file` runs all four nodes on one executor in one process
    and exits by itself (status 0) when the plant reaches the scenario's duration.
    """
    record = str(tmp_path / 'record.npz')
    p = ros_processes.start('sim', '--ros-args', '--params-file',
                            ros_processes.install.config('fig3_tracking'),
                            '-p', 'record_path:=%s' % record)
    deadline = time.monotonic() + 300.0
    while p.poll() is None:
        assert time.monotonic() < deadline, ros_processes.logs()
        time.sleep(0.1)
    log = ros_processes.log(p)
    assert p.returncode == 0, log
    assert 'Traceback' not in log
    check_against_headless(dict(np.load(record)), 'fig3_tracking')
