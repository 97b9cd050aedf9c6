"""
The estimator node's ``mekf`` mode: star tracker + gyro + MEKF in the ROS loop.

The filter's figures are read where a user reads them: /diagnostics (``filter_*``).
"""
from attitude_ftc.estimators import MekfEstimator
from attitude_ftc.nodes import qos
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.sensors import GyroConfig, GyroFault, StarTrackerConfig
from attitude_ftc.simulate import simulate
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from test_ros_loop import CONFIG

pytestmark = pytest.mark.ros


def diagnostics_of(ros, executor, ctx, name):
    """
    Return a probe collecting the /diagnostics values of node ``name``.

    A probe on ``ctx`` collecting the /diagnostics values of node ``name``, newest
    last (each report a dict of strings).
    """
    reports = []
    probe = ros.add(executor, Node('diagnostics_probe', context=ctx))
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: reports.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status if s.name == name),
        qos.MONITOR)
    return reports


def test_mekf_mode_in_lockstep_equals_headless_mekf_loop(ros):
    args = ['--ros-args', '--params-file', str(CONFIG / 'fig4_noise_fft.yaml'),
            '-p', 'estimator:mode:=mekf', '-p', 'estimator:seed:=4',
            '-p', 'estimator:mekf_star_dropout_windows:=[12.0, 17.0]']
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    reports = diagnostics_of(ros, ex, ctx, '/estimator')
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=600.0)
    assert est.get_parameter('mode').value == 'mekf'
    traj = plant.trajectory()
    headless = simulate('fig4_noise_fft', seed=4, estimator=MekfEstimator(
        star=StarTrackerConfig(dropout_windows=((12.0, 17.0),)), seed=4))
    np.testing.assert_array_equal(np.asarray(traj['sigma']), headless.sigma)
    np.testing.assert_array_equal(np.asarray(traj['omega']), headless.omega)
    ns = np.linalg.norm(headless.sigma[-1])
    assert ns < 1e-4 and headless.cap_reason == 'fft'
    # the filter's figures once every state is estimated: a report that counts them all
    n = plant.k + 1
    ros.spin_until(ex, lambda: reports and int(reports[-1]['estimates']) == n,
                   what='a /diagnostics report after the last estimate')
    final = reports[-1]
    assert final['mode'] == 'mekf' and final['filter_initialized'] == 'true'
    # 30 s at 10 Hz minus the 5 s outage, taken or held back while acquiring
    assert int(final['filter_accepted']) + int(final['filter_rejected_acquiring']) >= 250
    assert float(final['filter_max_gap']) == pytest.approx(5.1, abs=0.15)


def test_mekf_parameters_are_validated(ros, param_client):
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig4_noise_fft.yaml')])
    ex = ros.executor(ctx)
    ros.add(ex, Estimator(context=ctx))
    client = param_client(ex, ctx, '/estimator')
    ok = client.set(mode='mekf')
    assert ok[0].successful
    bad = client.set(mekf_star_dropout_windows=[5.0])
    assert not bad[0].successful and 'pairs' in bad[0].reason
    bad = client.set(mekf_star_rate_hz=7.0)          # 100 Hz / 7 Hz is not whole
    assert not bad[0].successful and 'whole number' in bad[0].reason
    assert client.get(['mode', 'mekf_star_rate_hz']) == {'mode': 'mekf',
                                                         'mekf_star_rate_hz': 10.0}


def test_mekf_diagnostics_keep_the_timer_figures(ros):
    """
    The mekf mode's diagnostics keep the timer's figures.

    Real time, mekf mode: /diagnostics carries the filter's status AND the timer's
    period jitter (the filter's keys once replaced the timer's).
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    reports = diagnostics_of(ros, ex, ctx, '/estimator')
    ros.add(ex, Estimator(context=ctx, parameter_overrides=[
        Parameter('mode', value='mekf'), Parameter('lockstep', value=False)]))
    ros.spin_until(ex, lambda: reports and int(reports[-1].get('timer_ticks', 0)) >= 2,
                   what='a /diagnostics report with the timer figures')
    values = reports[-1]
    assert 'timer_jitter_p99_ms' in values and values['mode'] == 'mekf'
    assert 'filter_initialized' in values


def messages_of(ros, executor, ctx, name):
    """Return a probe collecting the /diagnostics messages of node ``name``, newest last."""
    out = []
    probe = ros.add(executor, Node('diagnostics_message_probe', context=ctx))
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda m: out.extend(
        s.message for s in m.status if s.name == name), qos.MONITOR)
    return out


def test_mekf_warning_before_the_first_gyro_sample(ros):
    """With no truth yet, the warning says there is no gyro sample (no zero counts)."""
    ctx = ros.context()
    ex = ros.executor(ctx)
    messages = messages_of(ros, ex, ctx, '/estimator')
    ros.add(ex, Estimator(context=ctx, parameter_overrides=[Parameter('mode', value='mekf')]))
    ros.spin_until(ex, lambda: messages, what='a /diagnostics report')
    assert 'no gyro sample yet' in messages[0], messages[0]
    assert '0 non-finite' not in messages[0]


@pytest.fixture
def frozen_gyro_mode():
    """Register an estimator mode: the mekf sensors with the gyro frozen in [2, 4) s."""
    from attitude_ftc.nodes import estimator

    def factory(v):
        gyro = GyroConfig(faults=(GyroFault(2.0, 4.0, 'frozen'),))
        return MekfEstimator(gyro=gyro, seed=v['seed'])
    estimator.register_backend('mekf_frozen_gyro', factory)
    yield 'mekf_frozen_gyro'
    del estimator.BACKENDS['mekf_frozen_gyro']


def test_mekf_warning_names_the_counters_that_moved(ros, frozen_gyro_mode):
    """
    A frozen gyro in the lockstep loop: /diagnostics names gyro_stuck, with its count.

    The Fig. 4 loop through the nodes with the estimator's gyro frozen for 2 s: a
    /diagnostics report after the fault names the counter that moved (gyro_stuck, +n, and
    the total), none reads "0 non-finite, 0 saturated, 0 implausible", and the last total
    named is the filter's own count (200: every sample of the fault).
    """
    args = ['--ros-args', '--params-file', str(CONFIG / 'fig4_noise_fft.yaml'),
            '-p', 'estimator:mode:=' + frozen_gyro_mode, '-p', 'estimator:seed:=4']
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    messages = messages_of(ros, ex, ctx, '/estimator')
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=600.0)
    stuck = est._backend.filter.stats.gyro_stuck
    assert stuck == 200
    ros.spin_until(ex, lambda: any('gyro_stuck +' in m and '(%d in all)' % stuck in m
                                   for m in messages),
                   what='a /diagnostics report naming gyro_stuck with its total')
    named = [m for m in messages if 'gyro_stuck +' in m]
    assert all('0 non-finite' not in m for m in messages)
    total = sum(int(m.split('gyro_stuck +')[1].split(' ')[0]) for m in named)
    assert total <= stuck and named[-1].count('gyro_stuck') == 1
