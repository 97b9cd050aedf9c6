"""
The controller as a managed (lifecycle) node, driven the way ``ros2 lifecycle`` drives it.

A client calls the standard lifecycle services on /controller (lifecycle_msgs/srv
GetState, GetAvailableTransitions, ChangeState), as ros2lifecycle's ``get``, ``list``
and ``set`` verbs do: ``set`` looks the transition up by its label among the available
ones and sends it with ChangeState. Real rclpy nodes over real DDS in one process:

* the transitions and what each leaves behind (entities created by configure, destroyed
  by cleanup; autostart; shutdown);
* lockstep: an inactive controller answers every estimate with zero torque (the loop
  runs on, torque-free) and runs no control law; re-activation re-arms the maneuver at the
  next estimate; a controller under a supervisor (autostart:=false) holds the loop at
  t = 0 until activated, and the run is then the headless one bit for bit, as it is with
  autostart;
* real time: deactivate publishes zero torque once, then no torque until activated.
"""
from pathlib import Path

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import stamp_ns
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
from geometry_msgs.msg import Vector3Stamped
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'
TRANSITIONS = {'unconfigured': ['configure', 'shutdown'],
               'inactive': ['cleanup', 'activate', 'shutdown'],
               'active': ['deactivate', 'shutdown']}


class LifecycleClient:
    """The lifecycle services of one node, called as ``ros2 lifecycle`` calls them."""

    def __init__(self, ros, executor, ctx, target='/controller'):
        self.ros, self.executor = ros, executor
        self.node = ros.add(executor, Node('lifecycle_client', context=ctx))
        self.clients = {name: self.node.create_client(srv, '%s/%s' % (target, name))
                        for name, srv in (('get_state', GetState),
                                          ('get_available_transitions',
                                           GetAvailableTransitions),
                                          ('change_state', ChangeState))}

    def _call(self, name, request):
        client = self.clients[name]
        self.ros.spin_until(self.executor, client.service_is_ready, timeout=60.0,
                            what='the service %s' % client.srv_name)
        return self.ros.wait(self.executor, client.call_async(request), timeout=60.0)

    def get(self):
        """``ros2 lifecycle get``: the current state's label."""
        return self._call('get_state', GetState.Request()).current_state.label

    def list(self):  # noqa: A003 (the ros2 lifecycle verb)
        """``ros2 lifecycle list``: the labels of the available transitions."""
        return [t.transition.label for t in self._call(
            'get_available_transitions',
            GetAvailableTransitions.Request()).available_transitions]

    def set(self, label):  # noqa: A003 (the ros2 lifecycle verb)
        """``ros2 lifecycle set``: the transition of that label; True if successful."""
        available = self._call('get_available_transitions',
                               GetAvailableTransitions.Request()).available_transitions
        transition, = [t.transition for t in available if t.transition.label == label]
        request = ChangeState.Request()
        request.transition = transition
        return self._call('change_state', request).success


def _own_topics(node, kind):
    names = (node.get_publisher_names_and_types_by_node if kind == 'pub'
             else node.get_subscriber_names_and_types_by_node)(node.get_name(),
                                                               node.get_namespace())
    return {t for t, _ in names}


def _loop(ros, *args, controller=()):
    """Plant, estimator and controller of Fig. 1 (lockstep unless args say otherwise)."""
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'fig1_regulation.yaml')]
                      + list(args))
    ex = ros.executor(ctx)
    torques = []
    probe = ros.add(ex, Node('probe', context=ctx))
    probe.create_subscription(
        Vector3Stamped, 'cmd/torque',
        lambda m: torques.append((stamp_ns(m.header.stamp),
                                  (m.vector.x, m.vector.y, m.vector.z))), qos.RECORD)
    plant = ros.add(ex, Plant(context=ctx))
    est = ros.add(ex, Estimator(context=ctx))
    ctl = ros.add(ex, Controller(context=ctx, parameter_overrides=list(controller)))
    return ctx, ex, plant, est, ctl, torques


def test_transitions_through_the_lifecycle_services(ros):
    ctx = ros.context(['--ros-args', '-p', 'autostart:=false', '-p', 'use_sim_time:=true'])
    ex = ros.executor(ctx)
    ctl = ros.add(ex, Controller(context=ctx))
    lc = LifecycleClient(ros, ex, ctx)
    probe = lc.node

    def graph_has(topic, kind, present):
        ros.spin_until(ex, lambda: (topic in _own_topics(ctl, kind)) == present and
                       (topic in {t for t, _ in probe.get_topic_names_and_types()})
                       == present, timeout=60.0,
                       what='%s %s %s' % (topic, kind, 'present' if present else 'gone'))

    # autostart false: unconfigured, nothing but parameters and the lifecycle interface
    assert lc.get() == 'unconfigured' and lc.list() == TRANSITIONS['unconfigured']
    # (/clock: rclpy's time source of a use_sim_time node, /rosout, /parameter_events)
    assert _own_topics(ctl, 'pub') == {'/controller/transition_event', '/parameter_events',
                                       '/rosout'}
    assert _own_topics(ctl, 'sub') == {'/clock'}
    for cycle in range(2):              # configure again after cleanup starts afresh
        assert lc.set('configure') and lc.get() == 'inactive'
        assert lc.list() == TRANSITIONS['inactive']
        graph_has('/cmd/torque', 'pub', True)
        graph_has('/estimate/attitude', 'sub', True)
        assert lc.set('activate') and lc.get() == 'active'
        assert lc.list() == TRANSITIONS['active']
        assert lc.set('deactivate') and lc.get() == 'inactive'
        assert lc.set('cleanup') and lc.get() == 'unconfigured'
        graph_has('/cmd/torque', 'pub', False)
        graph_has('/estimate/attitude', 'sub', False)
        assert _own_topics(ctl, 'sub') == {'/clock'}
    # a transition not available now fails and changes nothing
    request = ChangeState.Request()
    request.transition.label = 'activate'
    assert not lc._call('change_state', request).success and lc.get() == 'unconfigured'
    assert lc.set('configure') and lc.set('activate')
    assert lc.set('shutdown') and lc.get() == 'finalized'
    graph_has('/cmd/torque', 'pub', False)


def test_autostart_is_active_and_a_supervisor_start_holds_the_loop_at_t0(ros):
    # autostart (the default): active, with the statuses saying so
    ctx, ex, plant, est, ctl, torques = _loop(ros, '-p', 'duration:=0.5')
    lc = LifecycleClient(ros, ex, ctx)
    assert lc.get() == 'active' and ctl.status()['lifecycle'] == 'active'
    ros.wait(ex, plant.done, timeout=600.0)
    auto = plant.trajectory()
    ros.dispose(ctx)
    # autostart false: the plant waits at t = 0 (configured but never active: no answer)
    ctx, ex, plant, est, ctl, torques = _loop(ros, '-p', 'duration:=0.5', controller=[
        Parameter('autostart', value=False)])
    lc = LifecycleClient(ros, ex, ctx)
    assert lc.get() == 'unconfigured'
    assert lc.set('configure')
    ros.spin_until(ex, lambda: est.counters['estimates'] == 1 and
                   plant.counters['startup_repeats'] >= 3, what='the loop waiting at t = 0')
    assert plant.k == 0 and torques == [] and ctl.counters['idle'] == 0
    assert lc.set('activate')
    ros.wait(ex, plant.done, timeout=600.0)
    supervised = plant.trajectory()
    assert ctl.armed_at == 0.0 and ctl.counters['rearms'] == 1
    res = simulate(SCENARIOS['fig1_regulation'], sampled=True)
    for traj in (auto, supervised):     # both the headless run, bit for bit
        assert len(traj['t']) == 51
        np.testing.assert_array_equal(traj['sigma'], res.sigma[:51])
        np.testing.assert_array_equal(traj['omega'], res.omega[:51])
        np.testing.assert_array_equal(traj['u'], np.asarray(res.u)[:50])


def test_lockstep_inactive_answers_zero_torque_and_activation_rearms(ros):
    # (a duration: the plant keeps the trajectory)
    ctx, ex, plant, est, ctl, torques = _loop(ros, '-p', 'duration:=1000.0')
    lc = LifecycleClient(ros, ex, ctx)
    ros.spin_until(ex, lambda: plant.k >= 50, what='50 steps')
    assert lc.set('deactivate') and lc.get() == 'inactive'
    updates, k_off = ctl.counters['updates'], plant.k
    # the loop runs on: every state is answered, with zero torque; no control law runs
    ros.spin_until(ex, lambda: plant.k >= k_off + 100, what='100 steps while inactive')
    assert ctl.counters['updates'] == updates and ctl.counters['idle'] >= 100
    assert ctl.status()['lifecycle'] == 'inactive'
    armed_before = ctl.armed_at
    assert lc.set('activate') and lc.get() == 'active'
    k_on = plant.k
    ros.spin_until(ex, lambda: plant.k >= k_on + 20, what='20 steps after activation')
    # (the loop runs on while a service call is served: the steps at which the
    # transitions took effect are read from the torques the plant applied)
    u = np.linalg.norm(plant.trajectory()['u'], axis=1)
    zero = np.flatnonzero(u == 0.0)
    first_off, last_off = zero[0], zero[-1]
    assert 50 <= first_off <= k_off and np.all(u[:first_off] > 0.0)   # Fig. 1's torques
    assert last_off - first_off + 1 == len(zero) >= 100       # zeros only, no gap
    assert last_off + 1 <= k_on and np.all(u[last_off + 1:] > 0.0)
    # re-armed at the first estimate after activation, from the drifted state: the first
    # torque after the zeros is the new maneuver's t = 0 (mu = 1)
    assert ctl.counters['rearms'] == 2 and ctl.armed_at > armed_before
    assert round(ctl.armed_at * 1e9) == (last_off + 1) * 10_000_000
    assert ctl.counters['updates'] > updates
    stamps = [ns for ns, _ in torques]
    assert stamps == sorted(stamps)
    assert plant.counters['torque_timeouts'] == 0


def test_realtime_deactivate_publishes_zero_once_then_nothing(ros):
    ctx, ex, plant, est, ctl, torques = _loop(
        ros, '-p', 'lockstep:=false', '-p', 'use_sim_time:=false', '-p', 'duration:=0.0',
        '-p', 'controller:stale_timeout:=10.0')
    lc = LifecycleClient(ros, ex, ctx)
    ros.spin_until(ex, lambda: len(torques) >= 20, what='20 torques')
    assert lc.set('deactivate')
    n_off = ctl.counters['updates']
    # the torques received from now on: what was in flight, then the one zero torque
    ros.spin_until(ex, lambda: any(u == (0.0, 0.0, 0.0) for _, u in torques),
                   what='the zero torque')
    first_zero = [i for i, (_, u) in enumerate(torques) if u == (0.0, 0.0, 0.0)][0]
    estimates = est.counters['estimates']
    ros.spin_until(ex, lambda: est.counters['estimates'] >= estimates + 30,
                   what='30 estimates while inactive')
    assert len(torques) == first_zero + 1, torques[first_zero:]
    assert ctl.counters['updates'] == n_off and ctl.counters['watchdog_zero'] == 0
    assert lc.set('activate')
    ros.spin_until(ex, lambda: len(torques) >= first_zero + 10, what='torques again')
    assert all(u != (0.0, 0.0, 0.0) for _, u in torques[first_zero + 1:])
    assert ctl.counters['rearms'] == 2
    stamps = [ns for ns, _ in torques]
    assert stamps == sorted(stamps)
