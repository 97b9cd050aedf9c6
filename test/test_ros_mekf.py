"""The estimator node's ``mekf`` mode: star tracker + gyro + MEKF in the ROS loop."""
import numpy as np
import pytest

from attitude_ftc.estimators import MekfEstimator
from attitude_ftc.simulate import simulate
from attitude_ftc.sensors import StarTrackerConfig

from test_ros_loop import run_loop

pytestmark = pytest.mark.ros


def test_mekf_mode_in_lockstep_equals_headless_mekf_loop(ros):
    plant, est, ctl, ref = run_loop(ros, 'fig4_noise_fft', '-p', 'estimator:mode:=mekf',
                                    '-p', 'estimator:seed:=4',
                                    '-p', 'estimator:mekf_star_dropout_windows:=[12.0, 17.0]')
    assert est._params.values['mode'] == 'mekf'
    traj = plant.trajectory()
    headless = simulate('fig4_noise_fft', seed=4, estimator=MekfEstimator(
        star=StarTrackerConfig(dropout_windows=((12.0, 17.0),)), seed=4))
    np.testing.assert_array_equal(np.asarray(traj['sigma']), headless.sigma)
    np.testing.assert_array_equal(np.asarray(traj['omega']), headless.omega)
    f = est._backend.filter
    # 30 s at 10 Hz minus the 5 s outage, taken or held back while acquiring
    assert f.stats.accepted + f.stats.rejected_acquiring >= 250
    assert f.stats.max_gap == pytest.approx(5.1, abs=0.15)
    ns = np.linalg.norm(headless.sigma[-1])
    assert ns < 1e-4 and headless.cap_reason == 'fft'


def test_mekf_parameters_are_validated(ros, param_client):
    from test_ros_loop import CONFIG
    from attitude_ftc.nodes.estimator import Estimator
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig4_noise_fft.yaml')])
    ex = ros.executor(ctx)
    node = ros.add(ex, Estimator(context=ctx))
    client = param_client(ex, ctx, '/estimator')
    ok = client.set(mode='mekf')
    assert ok[0].successful
    bad = client.set(mekf_star_dropout_windows=[5.0])
    assert not bad[0].successful and 'pairs' in bad[0].reason
    bad = client.set(mekf_star_rate_hz=7.0)          # 100 Hz / 7 Hz is not whole
    assert not bad[0].successful and 'whole number' in bad[0].reason
    assert node._params.values['mekf_star_rate_hz'] == 10.0


def test_mekf_diagnostics_keep_the_timer_figures(ros):
    """Real time, mekf mode: /diagnostics carries the filter's status AND the timer's
    period jitter (the filter's keys once replaced the timer's)."""
    import time
    from attitude_ftc.nodes.estimator import Estimator
    from rclpy.parameter import Parameter
    ctx = ros.context()
    ex = ros.executor(ctx)
    node = ros.add(ex, Estimator(context=ctx, parameter_overrides=[
        Parameter('mode', value='mekf'), Parameter('lockstep', value=False)]))
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
    level, message, values = node._diagnostics()
    assert 'timer_jitter_p99_ms' in values and values['timer_ticks'] >= 2
    assert 'filter_initialized' in values and values['mode'] == 'mekf'
