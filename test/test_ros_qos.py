"""
QoS: any node of the loop can be replaced by a node written the usual way.

The "user" nodes here are plain rclpy nodes with rclpy's default QoS (``create_publisher(
T, topic, 10)``: RELIABLE, VOLATILE, depth 10) in a context of their own (their own DDS
participant, as a separate process would have). They feed the controller and the
real-time plant, listen to every topic of a running loop as ``ros2 topic echo`` does,
join a waiting lockstep plant late, and read the graph as ``ros2 topic info -v`` does.
"""
import json
from pathlib import Path
import subprocess
import sys
import time

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import ns_to_stamp, stamp_ns
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.sim import NODE_CLASSES
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'
H_NS = 10_000_000
LOOP_NODES = ('plant', 'estimator', 'controller', 'reference')
# every topic of the loop: name -> (type, publishing node)
TOPICS = {
    'truth/attitude': (QuaternionStamped, 'plant'),
    'truth/angular_velocity': (Vector3Stamped, 'plant'),
    'estimate/attitude': (QuaternionStamped, 'estimator'),
    'estimate/angular_velocity': (Vector3Stamped, 'estimator'),
    'reference/attitude': (QuaternionStamped, 'reference'),
    'reference/angular_velocity': (Vector3Stamped, 'reference'),
    'reference/angular_acceleration': (Vector3Stamped, 'reference'),
    'cmd/torque': (Vector3Stamped, 'controller'),
    '/clock': (ClockMsg, 'plant'),
    'controller/status': (String, 'controller'),
    '/diagnostics': (DiagnosticArray, None),
}
# loop inputs: topic -> subscribing node (lockstep)
INPUTS = {
    'truth/attitude': 'estimator', 'truth/angular_velocity': 'estimator',
    'estimate/attitude': 'controller', 'estimate/angular_velocity': 'controller',
    'reference/attitude': 'controller', 'reference/angular_velocity': 'controller',
    'reference/angular_acceleration': 'controller', 'cmd/torque': 'plant',
    '/clock': 'reference',
}
SENSOR = ('truth/attitude', 'truth/angular_velocity', 'estimate/attitude',
          'estimate/angular_velocity')


def spin_all(executors, done, what, timeout=120.0):
    """Spin every executor (one per context) until ``done()``; fail naming ``what``."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError('gave up waiting for %s after %.0f s' % (what, timeout))
        for ex in executors:
            ex.spin_once(timeout_sec=0.005)


def user(ros, name):
    """Return a plain rclpy node in a context of its own, and its executor."""
    ctx = ros.context()
    ex = ros.executor(ctx)
    return ros.add(ex, Node(name, context=ctx)), ex


def _estimate(ns, sigma_xyz=(0.2, -0.1, 0.3), omega=(0.01, 0.02, -0.03)):
    """estimate/attitude + estimate/angular_velocity stamped ``ns`` (an MRP attitude)."""
    s = np.asarray(sigma_xyz)
    s2 = float(s @ s)
    q = np.append(2.0 * s, 1.0 - s2) / (1.0 + s2)
    att = QuaternionStamped()
    att.header.stamp = ns_to_stamp(ns)
    att.quaternion.x, att.quaternion.y, att.quaternion.z, att.quaternion.w = q.tolist()
    rate = Vector3Stamped()
    rate.header.stamp = att.header.stamp
    rate.vector.x, rate.vector.y, rate.vector.z = omega
    return att, rate


def _matched(pubs, subs):
    return all(p.get_subscription_count() > 0 for p in pubs) and \
        all(s.get_publisher_count() > 0 for s in subs)


@pytest.mark.parametrize('lockstep', [True, False])
def test_default_qos_estimator_drives_the_controller(ros, lockstep):
    """
    Feed the controller from a user's estimator with default-QoS publishers.

    A default-QoS subscriber receives one finite torque per estimate, stamped with it.
    Lockstep: one sample at a time, each published once after both sides have matched.
    Real time: estimates stamped with the wall clock at the user's own pace.
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    ctl = ros.add(ex, Controller(context=ctx, parameter_overrides=[
        Parameter('lockstep', value=lockstep), Parameter('stale_timeout', value=10.0)]))
    node, uex = user(ros, 'user_estimator')
    pa = node.create_publisher(QuaternionStamped, 'estimate/attitude', 10)
    pr = node.create_publisher(Vector3Stamped, 'estimate/angular_velocity', 10)
    torques = {}
    sub = node.create_subscription(Vector3Stamped, 'cmd/torque', lambda m: torques.setdefault(
        stamp_ns(m.header.stamp), (m.vector.x, m.vector.y, m.vector.z)), 10)
    ctl_subs = [s for s in ctl.subscriptions if s.topic_name.startswith('/estimate/')]
    assert len(ctl_subs) == 2
    spin_all([ex, uex], lambda: _matched([pa, pr], [sub] + ctl_subs), 'the graph to match')
    sent = []
    if lockstep:
        for k in range(20):
            for m in _estimate(k * H_NS):
                (pa if isinstance(m, QuaternionStamped) else pr).publish(m)
            sent.append(k * H_NS)
            spin_all([ex, uex], lambda: k * H_NS in torques, 'the torque of t = %d h' % k)
    else:
        def fresh():
            ns = node.get_clock().now().nanoseconds
            if not sent or ns - sent[-1] >= 2 * H_NS:     # the user's own 50 Hz
                att, rate = _estimate(ns)
                pa.publish(att)
                pr.publish(rate)
                sent.append(ns)
            return len(torques) >= 20
        spin_all([ex, uex], fresh, '20 torques answering wall-clock estimates')
    assert set(torques) <= set(sent)
    for u in torques.values():
        assert all(np.isfinite(u)) and np.linalg.norm(u) > 0.0, u
    assert ctl.counters['updates'] >= len(torques)
    assert ctl.guard.rejected == 0


def test_default_qos_torque_drives_the_realtime_plant(ros):
    """
    Command the real-time plant from a user's controller with a default-QoS publisher.

    A default-QoS subscriber sees the body spin up along the torque: from rest, omega
    grows with u . omega > 0 (J^-1 is positive definite), and the plant applied
    exactly the commanded torque.
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=false'])
    ex = ros.executor(ctx)
    plant = ros.add(ex, Plant(context=ctx, parameter_overrides=[
        Parameter('lockstep', value=False), Parameter('omega0', value=[0.0, 0.0, 0.0]),
        Parameter('sigma0', value=[0.0, 0.0, 0.0]), Parameter('duration', value=1e6),
        Parameter('torque_timeout', value=10.0)]))
    node, uex = user(ros, 'user_controller')
    pub = node.create_publisher(Vector3Stamped, 'cmd/torque', 10)
    rates = []
    sub = node.create_subscription(Vector3Stamped, 'truth/angular_velocity', lambda m: (
        rates.append(np.array([m.vector.x, m.vector.y, m.vector.z]))), 10)
    spin_all([ex, uex], lambda: _matched([pub], [sub, plant._sub_torque]),
             'the graph to match')
    u = (1.0, -2.0, 3.0)

    last = [0]

    def command():
        now = node.get_clock().now()
        if now.nanoseconds - last[0] >= 2 * H_NS:      # the user's own 50 Hz
            last[0] = now.nanoseconds
            msg = Vector3Stamped()
            msg.header.stamp = now.to_msg()
            msg.vector.x, msg.vector.y, msg.vector.z = u
            pub.publish(msg)
        return rates and float(np.dot(rates[-1], u)) > 1e-3
    spin_all([ex, uex], command, 'omega along the torque')
    assert np.all(np.isfinite(rates[-1]))
    traj = plant.trajectory()
    assert np.array_equal(traj['omega'][0], [0.0, 0.0, 0.0])       # from rest
    assert any(tuple(row) == u for row in traj['u'].tolist())
    assert plant.guard.rejected == 0


def _loop(ros, config, *args):
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / (config + '.yaml'))] +
                      list(args))
    ex = ros.executor(ctx)
    nodes = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    return ex, nodes


def test_echo_style_subscribers_receive_every_loop_topic(ros):
    """
    Echo every topic of a running lockstep loop with default-QoS subscribers.

    As ``ros2 topic echo`` (default QoS: RELIABLE, VOLATILE, depth 10), in another
    participant; Fig. 3 (tracking), so the reference topics are used too.
    """
    node, uex = user(ros, 'echo')
    got = dict.fromkeys(TOPICS, 0)

    def count(topic):
        def cb(msg):
            got[topic] += 1
        return cb
    for topic, (msg_type, _) in TOPICS.items():
        node.create_subscription(msg_type, topic, count(topic), 10)
    ex, nodes = _loop(ros, 'fig3_tracking', '-p', 'duration:=0.0')
    spin_all([ex, uex], lambda: all(got.values()),
             'a message on every topic (so far %r)' % got)
    assert nodes[0].k > 0


def _endpoints(node, topic, publishers):
    topic = '/' + topic.lstrip('/')
    info = (node.get_publishers_info_by_topic if publishers
            else node.get_subscriptions_info_by_topic)(topic)
    return [i for i in info if i.node_name in LOOP_NODES]


@pytest.mark.parametrize('lockstep', [True, False])
def test_graph_shows_no_transient_local_subscription(ros, lockstep):
    """
    Read the loop's QoS from the graph, as ``ros2 topic info -v`` shows it.

    No subscription of the loop requests TRANSIENT_LOCAL (every one accepts a
    default-QoS publisher); lockstep inputs are RELIABLE; in real time truth/* and
    estimate/* are BEST_EFFORT, cmd/torque and reference/* RELIABLE; every loop
    publisher is RELIABLE (loop topics keep a TRANSIENT_LOCAL history of
    qos.LOOP_HISTORY samples for late recorders).
    """
    node, uex = user(ros, 'graph_reader')
    args = [] if lockstep else ['-p', 'lockstep:=false', '-p', 'use_sim_time:=false']
    ex, nodes = _loop(ros, 'fig3_tracking', '-p', 'duration:=0.0', *args)
    inputs = {t: n for t, n in INPUTS.items() if lockstep or t != '/clock'}
    outputs = {t: n for t, (_, n) in TOPICS.items()
               if n is not None and (lockstep or t != '/clock')}

    def present(topics, publishers):
        return all(any(i.node_name == n for i in _endpoints(node, t, publishers))
                   for t, n in topics.items())

    def complete():
        return present(inputs, False) and present(outputs, True)
    spin_all([ex, uex], complete, 'every loop endpoint in the graph')
    for topic, owner in inputs.items():
        subs = _endpoints(node, topic, False)
        for i in subs:
            assert i.qos_profile.durability == DurabilityPolicy.VOLATILE, (
                topic, i.node_name, i.qos_profile)
        want = (ReliabilityPolicy.BEST_EFFORT if not lockstep and topic in SENSOR
                else ReliabilityPolicy.RELIABLE)
        mine = [i.qos_profile.reliability for i in subs if i.node_name == owner]
        # on /clock each sim-time node also has rclpy's own (best-effort) subscription
        assert mine == [want] or topic == '/clock' and want in mine, (topic, mine)
    for topic, owner in outputs.items():
        pubs = _endpoints(node, topic, True)
        assert pubs, topic
        for i in pubs:
            p = i.qos_profile
            assert p.reliability == ReliabilityPolicy.RELIABLE, (topic, i.node_name, p)
            if topic in INPUTS and topic != '/clock':
                assert p.durability == DurabilityPolicy.TRANSIENT_LOCAL, (topic, p)
    # (the history depth is not in the graph: read it off the publishers themselves)
    loop_pubs = [p for n in nodes for p in n.publishers
                 if p.topic_name.lstrip('/') in INPUTS and p.topic_name != '/clock']
    assert len(loop_pubs) == 8
    assert all(p.qos_profile.depth == qos.LOOP_HISTORY for p in loop_pubs)
    spin_all([ex, uex], lambda: nodes[0].k > 10, 'the loop stepping')


# A plain rclpy subscriber with default QoS, in a process of its own (as ``ros2 topic
# echo`` is): it prints the stamps (ns) it received on each topic as one JSON line once
# it has one on every topic.
LATE_SUBSCRIBER = """
import json, sys, time
import rclpy
from rclpy.node import Node
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rosgraph_msgs.msg import Clock

def ns(s):
    return s.sec * 1000000000 + s.nanosec

rclpy.init()
node = Node('late_estimator')
got = {'truth/attitude': [], 'truth/angular_velocity': [], '/clock': []}
node.create_subscription(QuaternionStamped, 'truth/attitude',
                         lambda m: got['truth/attitude'].append(ns(m.header.stamp)), 10)
node.create_subscription(Vector3Stamped, 'truth/angular_velocity',
                         lambda m: got['truth/angular_velocity'].append(ns(m.header.stamp)), 10)
node.create_subscription(Clock, '/clock', lambda m: got['/clock'].append(ns(m.clock)), 10)
deadline = time.monotonic() + float(sys.argv[1])
while not all(got.values()) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps(got), flush=True)
"""


def test_late_default_qos_subscriber_gets_the_pending_initial_state(ros, tmp_path):
    """
    Hand a waiting lockstep plant's initial state to a late default-QoS subscriber.

    The plant alone publishes its initial state before anyone listens (it reports
    waiting for the loop); a volatile subscriber that joins afterwards, in another
    process, still receives the state of t = 0 (the start-up repeater), on both truth
    topics and /clock.
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true',
                       '-p', 'torque_timeout:=0.05'])
    ex = ros.executor(ctx)
    plant = ros.add(ex, Plant(context=ctx))
    ros.spin_until(ex, lambda: plant.counters['unconnected'] >= 2,
                   what='the plant waiting for the loop')
    script = tmp_path / 'late_subscriber.py'
    script.write_text(LATE_SUBSCRIBER)
    proc = subprocess.Popen([sys.executable, str(script), '120'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        ros.spin_until(ex, lambda: proc.poll() is not None, timeout=180.0,
                       what='the late subscriber to finish')
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read()
    got = json.loads(out.strip().splitlines()[-1])
    assert all(got.values()), 'nothing on some topic within 120 s: %s' % out
    assert all(set(v) == {0} for v in got.values()), got
    assert plant.k == 0 and plant.counters['startup_repeats'] >= 1
