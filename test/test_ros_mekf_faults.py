"""
The estimator node's ``mekf`` mode under a saturating gyro.

The estimator node's ``mekf`` mode under a saturating gyro: the fault settings as
parameters (with descriptors), the filter's rejections per cause in /diagnostics.
"""
import math

from attitude_ftc.estimators import MekfEstimator
from attitude_ftc.mekf import MekfConfig
from attitude_ftc.sensors import GyroConfig
from attitude_ftc.simulate import simulate
import numpy as np
import pytest
from test_ros_loop import CONFIG, run_loop

pytestmark = pytest.mark.ros


def test_saturating_gyro_in_lockstep_equals_headless_and_is_reported(ros):
    """
    A saturating gyro in lockstep equals the headless loop and is reported.

    A 20 deg/s gyro range in the Fig. 4 loop (which reaches 27 deg/s): the ROS loop
    equals the headless loop with the same sensors bit for bit, and /diagnostics counts
    the saturated readings (the same count as the headless filter's).
    """
    plant, est, ctl, ref = run_loop(ros, 'fig4_noise_fft', '-p', 'estimator:mode:=mekf',
                                    '-p', 'estimator:seed:=2',
                                    '-p', 'estimator:mekf_gyro_range_deg_s:=20.0')
    headless_est = MekfEstimator(gyro=GyroConfig(range_deg_s=20.0), seed=2)
    headless = simulate('fig4_noise_fft', seed=2, estimator=headless_est)
    traj = plant.trajectory()
    np.testing.assert_array_equal(np.asarray(traj['sigma']), headless.sigma)
    np.testing.assert_array_equal(np.asarray(traj['omega']), headless.omega)
    saturated = headless_est.filter.stats.gyro_saturated
    assert saturated > 100
    level, message, values = est._diagnostics()
    assert values['filter_gyro_saturated'] == saturated
    assert values['filter_gyro_nonfinite'] == 0 and values['filter_gyro_implausible'] == 0
    assert values['filter_lost_lock'] == 0 and not values['filter_acquiring']
    assert np.linalg.norm(headless.sigma[-1]) < 1e-4        # the loop still converges


def test_fault_settings_are_parameters_with_descriptors(ros, param_client):
    from attitude_ftc.nodes.estimator import Estimator
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig4_noise_fft.yaml')])
    ex = ros.executor(ctx)
    node = ros.add(ex, Estimator(context=ctx))
    client = param_client(ex, ctx, '/estimator')
    assert client.set(mode='mekf')[0].successful
    cfg = MekfConfig()
    v = node._params.values
    assert v['mekf_rate_accel_sigma'] == cfg.rate_accel_sigma
    assert v['mekf_acquire_fixes'] == cfg.acquire_fixes
    assert v['mekf_lost_lock_after'] == cfg.lost_lock_after
    assert v['mekf_gyro_range_deg_s'] == GyroConfig().range_deg_s
    d = client.describe(['mekf_rate_accel_sigma', 'mekf_gyro_range_deg_s',
                         'mekf_acquire_fixes'])
    assert 'rad/s^2' in d['mekf_rate_accel_sigma'].description
    assert d['mekf_rate_accel_sigma'].floating_point_range[0].from_value == 0.0
    assert 'deg/s' in d['mekf_gyro_range_deg_s'].description
    assert d['mekf_acquire_fixes'].integer_range[0].from_value == 1
    f = node._backend.filter
    assert not client.set(mekf_acquire_fixes=0)[0].successful            # range
    assert not client.set(mekf_gyro_gate_false_alarm=0.9)[0].successful  # range
    assert node._backend.filter is f                      # rejected: nothing rebuilt
    assert all(r.successful for r in client.set(mekf_acquire_fixes=1,
                                                mekf_rate_accel_sigma=0.02))
    c = node._backend.filter.config
    assert c.acquire_fixes == 1 and c.rate_accel_sigma == 0.02
    assert c.gyro_range == pytest.approx(math.radians(GyroConfig().range_deg_s))
