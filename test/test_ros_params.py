"""
Parameters through the rcl_interfaces services that ``ros2 param`` uses.

Parameters through the rcl_interfaces services that ``ros2 param`` uses
(/<node>/describe_parameters, get_parameters, set_parameters, set_parameters_atomically,
list_parameters): descriptors, validation, all-or-nothing atomic sets, re-arming,
use_sim_time and the dump / load round trip.
"""
import json
import math

from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.reference import Reference
from attitude_ftc.nodes.sim import NODE_CLASSES
import pytest
from rcl_interfaces.msg import ParameterType
from std_msgs.msg import String
from std_srvs.srv import Trigger
import yaml

pytestmark = pytest.mark.ros

CONTROLLER_PARAMS = ('t_f', 'lambda', 'k', 'kappa', 'inertia', 'mode', 'mu_cap', 'fft_window',
                     'fft_split_hz', 'control_period', 'guard', 'guard_margin', 'torque_limit',
                     'pd_K', 'pd_P', 'stale_timeout', 'lockstep')


@pytest.fixture
def controller(ros, param_client):
    """Start a lone controller node and a parameter client on one executor."""
    ctx = ros.context()
    ex = ros.executor(ctx)
    node = ros.add(ex, Controller(context=ctx))
    return node, param_client(ex, ctx, '/controller')


def test_list_and_describe(controller):
    node, pc = controller
    names = pc.list()
    for n in CONTROLLER_PARAMS + ('use_sim_time',):
        assert n in names
    desc = pc.describe(CONTROLLER_PARAMS)
    for n in CONTROLLER_PARAMS:
        assert desc[n].description, n
    assert '(s)' in desc['t_f'].description
    assert desc['t_f'].type == ParameterType.PARAMETER_DOUBLE
    assert desc['inertia'].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert desc['fft_window'].type == ParameterType.PARAMETER_INTEGER
    assert desc['mode'].type == ParameterType.PARAMETER_STRING
    kr = desc['kappa'].floating_point_range[0]
    assert (kr.from_value, kr.to_value) == (0.0, 1.0)
    ir = desc['fft_window'].integer_range[0]
    assert (ir.from_value, ir.to_value) == (8, 65536)
    assert desc['t_f'].floating_point_range[0].from_value == 0.0
    assert 'regulate' in desc['mode'].additional_constraints
    assert desc['control_period'].read_only and desc['lockstep'].read_only
    assert not desc['t_f'].read_only
    # float defaults are doubles, not integers
    got = pc.get(['t_f', 'lambda', 'k', 'kappa', 'torque_limit'])
    assert all(isinstance(v, float) for v in got.values()), got


@pytest.mark.parametrize('cls,name', [(Plant, '/plant'), (Estimator, '/estimator'),
                                      (Reference, '/reference')])
def test_other_nodes_describe(ros, param_client, cls, name):
    ctx = ros.context()
    ex = ros.executor(ctx)
    ros.add(ex, cls(context=ctx))
    pc = param_client(ex, ctx, name)
    own = [n for n in pc.list() if n not in ('use_sim_time', 'start_type_description_service')]
    assert own
    for n, d in pc.describe(own).items():
        assert d.description, (name, n)


def _reject(pc, node, **values):
    before = pc.get(list(values))
    rearms = node.counters['rearms']
    config = node.config
    results = pc.set(**values)
    assert len(results) == len(values)
    for r in results:
        assert not r.successful
        assert r.reason
    assert pc.get(list(values)) == before
    assert node.counters['rearms'] == rearms
    assert node.config is config
    return [r.reason for r in results]


def test_invalid_values_are_rejected_with_a_reason(controller):
    node, pc = controller
    reason, = _reject(pc, node, t_f=math.nan)
    assert 't_f' in reason
    reason, = _reject(pc, node, t_f=-1.0)
    assert 't_f' in reason
    reason, = _reject(pc, node, kappa=1.5)
    assert 'kappa' in reason and '1.0' in reason
    reason, = _reject(pc, node, kappa=1.0)         # inside the range, but validate() says no
    assert 'kappa' in reason
    reason, = _reject(pc, node, t_f='fast')
    assert 'type' in reason.lower()
    reason, = _reject(pc, node, fft_window=2.5)
    assert 'type' in reason.lower()
    reason, = _reject(pc, node, mode='bang-bang')
    assert 'regulate' in reason and 'track' in reason
    reason, = _reject(pc, node, inertia=[1.0] * 8)
    assert '9' in reason
    reason, = _reject(pc, node, inertia=[1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    assert 'inertia' in reason
    reason, = _reject(pc, node, inertia=[1.0, 0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 0.0, 1.0])
    assert 'inertia' in reason
    reason, = _reject(pc, node, control_period=0.02)     # read-only
    assert 'read-only' in reason


def test_valid_set_applies_and_rearms(ros, param_client):
    """
    A valid set is applied and re-arms the maneuver.

    On a running lockstep loop: a valid t_f change is applied and the maneuver
    restarts (t = 0, mu = 1) at the first estimate after it, from the current state.
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true'])
    ex = ros.executor(ctx)
    plant, _, ctl, _ = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    pc = param_client(ex, ctx, '/controller')
    statuses = []
    pc.node.create_subscription(String, '/controller/status',
                                lambda m: statuses.append(json.loads(m.data)), 1000)
    ros.spin_until(ex, lambda: plant.k >= 50)
    assert ctl.counters['rearms'] == 1 and ctl.armed_at == 0.0
    k_change = plant.k
    r, = pc.set(t_f=20.0)
    assert r.successful, r.reason
    assert pc.get(['t_f']) == {'t_f': 20.0}
    assert ctl.config.t_f == 20.0
    ros.spin_until(ex, lambda: ctl.counters['rearms'] == 2 and statuses and
                   statuses[-1]['counters']['rearms'] == 2)
    assert ctl.armed_at >= k_change * 0.01 - 1e-12
    first = [s for s in statuses if s['counters']['rearms'] == 2][0]
    assert first['t'] == ctl.armed_at and first['maneuver_time'] == 0.0
    assert first['mu'] == 1.0 and first['t_go'] == 20.0
    # a change of a parameter that is not a gain does not re-arm
    r, = pc.set(torque_limit=500.0)
    assert r.successful, r.reason
    assert ctl.config.torque_limit == 500.0
    ros.spin_until(ex, lambda: plant.k >= k_change + 20)
    assert ctl.counters['rearms'] == 2
    # ~/start re-arms too
    cli = pc.node.create_client(Trigger, '/controller/start')
    res = ros.wait(ex, cli.call_async(Trigger.Request()))
    assert res.success
    ros.spin_until(ex, lambda: statuses[-1]['counters']['rearms'] == 3)
    first = [s for s in statuses if s['counters']['rearms'] == 3][0]
    assert first['maneuver_time'] == 0.0 and first['mu'] == 1.0


def test_atomic_set_is_all_or_nothing(controller):
    node, pc = controller
    before = pc.get(['t_f', 'kappa', 'k'])
    res = pc.set_atomically(t_f=25.0, kappa=1.0, k=0.7)
    assert not res.successful and 'kappa' in res.reason
    assert pc.get(['t_f', 'kappa', 'k']) == before
    res = pc.set_atomically(t_f=25.0, kappa=math.nan)
    assert not res.successful
    assert pc.get(['t_f', 'kappa', 'k']) == before
    res = pc.set_atomically(t_f=25.0, kappa=0.9, k=0.7)
    assert res.successful, res.reason
    assert pc.get(['t_f', 'kappa', 'k']) == {'t_f': 25.0, 'kappa': 0.9, 'k': 0.7}
    assert (node.config.t_f, node.config.kappa, node.config.k) == (25.0, 0.9, 0.7)
    # non-atomic: each parameter on its own (standard ROS 2 semantics)
    ok, bad = pc.set(k=0.8, kappa=2.0)
    assert ok.successful and not bad.successful
    assert pc.get(['k', 'kappa']) == {'k': 0.8, 'kappa': 0.9}


def test_use_sim_time_can_be_set(controller):
    node, pc = controller
    r, = pc.set(use_sim_time=True)
    assert r.successful, r.reason
    assert node.get_clock().ros_time_is_active
    r, = pc.set(use_sim_time=False)
    assert r.successful, r.reason
    assert not node.get_clock().ros_time_is_active


def test_other_nodes_validate(ros, param_client):
    ctx = ros.context()
    ex = ros.executor(ctx)
    for cls in NODE_CLASSES:
        ros.add(ex, cls(context=ctx))
    plant = param_client(ex, ctx, '/plant')
    r, = plant.set(inertia=[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0])
    assert not r.successful and 'positive definite' in r.reason
    r, = plant.set(disturbance=[1.0, 1.0, 1.0])
    assert r.successful, r.reason
    r, = plant.set(substeps=0)
    assert not r.successful
    est = param_client(ex, ctx, '/estimator')
    r, = est.set(mode='kalman')
    assert not r.successful and 'noise' in r.reason
    r, = est.set(rate_noise_std=-1.0)
    assert not r.successful
    r, = est.set(rate_noise_std=0.002)
    assert r.successful, r.reason
    ref = param_client(ex, ctx, '/reference')
    r, = ref.set(sigma_d0=[0.1, math.nan, 0.0])
    assert not r.successful and 'finite' in r.reason
    r, = ref.set(hold=False)
    assert r.successful, r.reason


@pytest.mark.parametrize('cls', NODE_CLASSES, ids=lambda c: c.__name__)
def test_dump_load_round_trip(ros, param_client, tmp_path, cls):
    """
    Dumped parameters load into a fresh node unchanged.

    Values read back through the parameter services, written as `ros2 param dump`
    writes them, load into a fresh node unchanged (non-default values included).
    """
    name = '/' + cls.__name__.lower()
    overrides = {
        '/controller': ['t_f:=25.0', 'kappa:=0.9', 'mode:=track', 'fft_window:=128'],
        '/plant': ['disturbance:=[1.0,1.0,1.0]', 'duration:=12.5'],
        '/estimator': ['attitude_noise_std:=9.7e-6', 'seed:=7'],
        '/reference': ['hold:=false', 'omega_d0:=[0.01,0.01,0.01]'],
    }[name]
    args = ['--ros-args'] + [a for o in overrides for a in ('-p', o)]
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    ros.add(ex, cls(context=ctx))
    pc = param_client(ex, ctx, name)
    text = pc.dump()
    first = yaml.safe_load(text)[name]['ros__parameters']
    path = tmp_path / 'dump.yaml'
    path.write_text(text)

    ctx2 = ros.context(['--ros-args', '--params-file', str(path)])
    ex2 = ros.executor(ctx2)
    ros.add(ex2, cls(context=ctx2))
    pc2 = param_client(ex2, ctx2, name)
    second = yaml.safe_load(pc2.dump())[name]['ros__parameters']
    assert second == first
    assert yaml.safe_load(text) == yaml.safe_load(pc2.dump())
