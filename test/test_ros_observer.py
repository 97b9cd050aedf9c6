"""
The disturbance observer on the ROS loop: lockstep = headless, parameters, live tuning.

Fig. 2 with ``-p disturbance_observer:=true`` on the four nodes in one process and through
the installed ``sim`` executable equals the headless run with the observer and reaches
its residual (|sigma(t_f)| <= 1e-10, |omega(t_f)| <= 1e-12, u -> -d to 1e-9); the
parameters are described, validated without side effects and tuned live through the
services ``ros2 param`` uses.
"""
import json
import subprocess

from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from std_msgs.msg import String
from test_ros_loop import CONFIG

pytestmark = pytest.mark.ros

ON = ['-p', 'disturbance_observer:=true']


def headless_fig2_with_observer():
    scn = SCENARIOS['fig2_disturbance']
    return simulate(scn.replace(controller=scn.controller.replace(disturbance_observer=True)))


def check_fig2_record(rec):
    """Check the lockstep record: the headless run with the observer bit for bit, converged."""
    res = headless_fig2_with_observer()
    assert rec['sigma'].shape == res.sigma.shape
    np.testing.assert_allclose(rec['t'], res.t, rtol=0.0, atol=1e-12)
    for key in ('sigma', 'omega', 'u'):      # bit for bit: the same controller object
        np.testing.assert_array_equal(rec[key], getattr(res, key)[:len(rec[key])], key)
    assert np.linalg.norm(rec['sigma'][-1]) <= 1e-10
    assert np.linalg.norm(rec['omega'][-1]) <= 1e-12
    # the torque held over the last period [t_f - h, t_f)
    np.testing.assert_allclose(rec['u'][-1], [-1.0, -1.0, -1.0], rtol=0, atol=1e-9)
    return res


def test_lockstep_fig2_with_the_observer_equals_headless(ros):
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig2_disturbance.yaml')]
                      + ON)
    ex = ros.executor(ctx)
    plant, _, ctl, _ = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=600.0)
    assert ctl.config.disturbance_observer and ctl._ctrl.observer is not None
    check_fig2_record(plant.trajectory())
    est = ctl.status()['disturbance_estimate']
    np.testing.assert_allclose(est, [1.0, 1.0, 1.0], rtol=0, atol=1e-9)


@pytest.mark.slow
def test_sim_executable_fig2_with_the_observer(ros_processes, tmp_path):
    """
    The installed sim executable runs Fig. 2 with the observer, as headless.

    ``sim --ros-args --params-file config/fig2_disturbance.yaml -p
    disturbance_observer:=true``, as a process.
    """
    record = str(tmp_path / 'record.npz')
    p = ros_processes.start('sim', '--ros-args', '--params-file',
                            ros_processes.install.config('fig2_disturbance'), *ON,
                            '-p', 'record_path:=%s' % record)
    try:
        rc = p.wait(timeout=300.0)          # it exits by itself at the plant's duration
    except subprocess.TimeoutExpired:
        pytest.fail('sim never exited:\n' + ros_processes.logs())
    log = ros_processes.log(p)
    assert rc == 0, log
    assert 'Traceback' not in log and 'unknown parameter' not in log, log
    check_fig2_record(dict(np.load(record)))


def test_observer_parameters_are_described_and_validated(ros, param_client):
    ctx = ros.context()
    ex = ros.executor(ctx)
    node, pc = ros.add(ex, Controller(context=ctx)), param_client(ex, ctx, '/controller')
    desc = pc.describe(['disturbance_observer', 'observer_bandwidth'])
    assert desc['disturbance_observer'].type == ParameterType.PARAMETER_BOOL
    d = desc['observer_bandwidth']
    assert d.type == ParameterType.PARAMETER_DOUBLE and '(rad/s)' in d.description
    assert d.floating_point_range[0].from_value == 0.0 and not d.read_only
    assert pc.get(['disturbance_observer', 'observer_bandwidth']) == {
        'disturbance_observer': False, 'observer_bandwidth': 2.0}
    config, ctrl = node.config, node._ctrl
    for value, words in ((60.0, '50 rad/s'), (0.0, 'observer_bandwidth'),
                         (-1.0, 'observer_bandwidth')):
        r, = pc.set(observer_bandwidth=value)
        assert not r.successful and words in r.reason, r.reason
    r, = pc.set(disturbance_observer='yes')
    assert not r.successful and 'type' in r.reason.lower()
    # rejected: no side effects
    assert node.config is config and node._ctrl is ctrl and ctrl.observer is None
    assert pc.get(['observer_bandwidth']) == {'observer_bandwidth': 2.0}


def test_observer_switched_on_and_retuned_live_on_a_running_loop(ros, param_client):
    """
    ``ros2 param set /controller disturbance_observer true`` on a running Fig. 2 loop.

    Applied without re-arming the maneuver; the estimate then converges to d and a new
    bandwidth keeps it (no bump); switched off, the status says null again.
    """
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig2_disturbance.yaml'),
                       '-p', 'duration:=0.0'])
    ex = ros.executor(ctx)
    plant, _, ctl, _ = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    pc = param_client(ex, ctx, '/controller')
    statuses = []
    pc.node.create_subscription(String, '/controller/status',
                                lambda m: statuses.append(json.loads(m.data)), 1000)
    ros.spin_until(ex, lambda: plant.k >= 100, what='100 lockstep steps')
    assert ctl.status()['disturbance_estimate'] is None
    r, = pc.set(disturbance_observer=True)
    assert r.successful, r.reason
    ros.spin_until(ex, lambda: plant.k >= 2000, timeout=600.0, what='2000 lockstep steps')
    assert ctl.counters['rearms'] == 1                    # the maneuver went on
    est = ctl.status()['disturbance_estimate']
    np.testing.assert_allclose(est, [1.0, 1.0, 1.0], rtol=0, atol=1e-3)
    ros.spin_until(ex, lambda: statuses and statuses[-1]['disturbance_estimate'] is not None,
                   what='a status with the estimate')
    r, = pc.set(observer_bandwidth=5.0)
    assert r.successful, r.reason
    assert ctl._ctrl.observer.bandwidth == 5.0
    assert ctl.status()['disturbance_estimate'] == est   # kept across the retune
    assert ctl.counters['rearms'] == 1
    r, = pc.set(disturbance_observer=False)
    assert r.successful, r.reason
    assert ctl.status()['disturbance_estimate'] is None and ctl.counters['rearms'] == 1
