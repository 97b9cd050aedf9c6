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
from rclpy.node import Node

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]


def run_processes(procs, config, nodes, record, extra=(), started_up=None, timeout=300.0):
    """
    Start ``nodes`` as separate processes in that order, and wait for the plant's record.

    Any order works: the start-up repeater hands a lockstep sample to subscriptions
    that join late. ``started_up(exe, process)``, if given, is called after each start
    (e.g. to wait until the node is in the graph).
    """
    args = ['--ros-args', '--params-file', procs.install.config(config)]
    started = {}
    for exe in nodes:
        more = ['-p', 'record_path:=%s' % record] if exe == 'plant' else []
        started[exe] = procs.start(exe, *(args + more + list(extra)))
        if started_up is not None:
            started_up(exe, started[exe])
    deadline = time.monotonic() + timeout
    while not Path(record).exists():
        for p in started.values():
            # the plant exits by itself right after writing the record
            assert p.poll() is None or Path(record).exists(), procs.logs()
        assert time.monotonic() < deadline, 'no record after %.0f s (the lockstep loop ' \
            'never reached its duration)\n%s' % (timeout, procs.logs())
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
    assert int(rec['stale_torques']) <= (int(rec['torque_timeouts']) +
                                         int(rec['startup_waits']))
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
    log = ros_processes.wait_exit(p)
    assert p.returncode == 0, log
    assert 'Traceback' not in log
    check_against_headless(dict(np.load(record)), 'fig3_tracking')


# what each executable publishes: in the graph once the process is up
PUBLISHES = {'plant': '/truth/attitude', 'estimator': '/estimate/attitude',
             'controller': '/cmd/torque', 'reference': '/reference/attitude'}


@pytest.mark.parametrize('order', [('plant', 'controller', 'estimator'),
                                   ('estimator', 'controller', 'plant')],
                         ids=['plant_first', 'plant_last'])
def test_lockstep_start_up_in_the_worst_orders(ros, ros_processes, tmp_path, order):
    """
    Start each process only once the one before is in the graph.

    Plant first, estimator last: the initial state went out before any estimator
    subscribed (the loop's subscriptions are volatile). Plant last: its state goes out
    while the estimator's and controller's endpoints are still being matched. Either
    way the lockstep loop runs to its duration, bit for bit the headless run.
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    probe = ros.add(ex, Node('order_probe', context=ctx))

    def in_graph(exe, proc):
        deadline = time.monotonic() + 120.0
        while not any(i.node_name == exe for i in
                      probe.get_publishers_info_by_topic(PUBLISHES[exe])):
            if exe == 'plant' and proc.poll() == 0:     # done already: it exits at its
                return                                  # duration
            assert proc.poll() is None, ros_processes.logs()
            assert time.monotonic() < deadline, '%s never appeared in the graph\n%s' % (
                exe, ros_processes.logs())
            ex.spin_once(timeout_sec=0.05)

    record = str(tmp_path / 'record.npz')
    rec, logs = run_processes(ros_processes, 'fig1_regulation', list(order), record,
                              extra=['-p', 'duration:=2.0'], started_up=in_graph,
                              timeout=120.0)
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    n = len(rec['t'])
    assert n == 201
    np.testing.assert_allclose(rec['t'], res.t[:n], rtol=0.0, atol=1e-12)
    for key in ('sigma', 'omega'):
        err = np.max(np.abs(rec[key] - getattr(res, key)[:n]))
        assert err <= 1e-9 * np.max(np.abs(getattr(res, key)[:n])), (key, err)
    assert int(rec['stale_torques']) <= (int(rec['torque_timeouts']) +
                                         int(rec['startup_waits']))
    assert 'maneuver armed at t=0.000' in logs['controller']
    if order[0] == 'plant':     # the initial state had to go out again
        assert int(rec['startup_repeats']) >= 1
