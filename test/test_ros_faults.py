"""
Faults at the ROS level, in one process.

Faults at the ROS level, in one process: malformed input on every loop topic from a
rogue rclpy publisher, normalised quaternions, the reference's /clock guard, stale input
(estimator or controller gone), actuator limits through the nodes, and a hypothesis fuzz
of the controller's (and the plant's) message handling. Every test records its figures
for docs/FAULTS.md (test/fault_matrix.py).
"""
import json
import math
from pathlib import Path
import time

from attitude_ftc.nodes import qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import ns_to_stamp, stamp_ns
from attitude_ftc.nodes.estimator import Estimator
from attitude_ftc.nodes.reference import Reference
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
import basilisk_pd
from diagnostic_msgs.msg import DiagnosticArray
from fault_matrix import record, worst
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'
H_NS = 10_000_000

QUAT_TOPICS = ('truth/attitude', 'estimate/attitude', 'reference/attitude')
VEC_TOPICS = ('truth/angular_velocity', 'estimate/angular_velocity',
              'reference/angular_velocity', 'reference/angular_acceleration', 'cmd/torque')
OWNER = {'truth': 'estimator', 'estimate': 'controller', 'reference': 'controller',
         'cmd': 'plant'}
VEC_CASES = ('nan', 'inf', 'old', 'duplicate', 'future', 'bad_stamp')
QUAT_CASES = VEC_CASES + ('zero', 'far')
# case -> the guard's counter
KIND = {'nan': 'non_finite', 'inf': 'non_finite', 'zero': 'bad_quaternion',
        'far': 'bad_quaternion', 'old': 'old_stamp', 'duplicate': 'duplicate',
        'future': 'future_stamp', 'bad_stamp': 'bad_stamp'}


class Rogue(Node):
    """
    Publish malformed messages on the loop's input topics, one per new /clock time.

    Publishes malformed messages on the loop's input topics, round robin, one per new
    /clock time (one per plant step: how many it sends does not depend on how fast the
    machine runs the loop). Stamps follow the plant's /clock (which it leaves alone):
    'race' stamps are the current time t (the sample the loop is working on:
    a rejected message must not displace the real one); 'duplicate' ones the newest
    sample the receiving node has certainly processed (the estimator: the newest
    estimate; the controller: the newest torque; the plant: t - h), 'old' ones five
    periods before that, both with valid but wrong content.
    """

    def __init__(self, context):
        super().__init__('rogue', context=context)
        self.pubs = {t: self.create_publisher(QuaternionStamped, t, qos.LOOP)
                     for t in QUAT_TOPICS}
        self.pubs.update({t: self.create_publisher(Vector3Stamped, t, qos.LOOP)
                          for t in VEC_TOPICS})
        self.plan = [(t, c) for t in QUAT_TOPICS for c in QUAT_CASES] + \
            [(t, c) for t in VEC_TOPICS for c in VEC_CASES]
        self.sent = {}
        self.clock_ns = None
        self.newest = {'estimate': 0, 'torque': 0}
        self._i = 0
        self.create_subscription(ClockMsg, '/clock', self._on_clock, qos.RECORD)
        self.create_subscription(QuaternionStamped, 'estimate/attitude',
                                 lambda m: self._on_output('estimate', m), qos.RECORD)
        self.create_subscription(Vector3Stamped, 'cmd/torque',
                                 lambda m: self._on_output('torque', m), qos.RECORD)

    def _on_clock(self, m):
        ns = stamp_ns(m.clock)
        if self.clock_ns is None or ns > self.clock_ns:
            self.clock_ns = ns
            self._tick()

    def _on_output(self, what, m):
        if m.header.frame_id != 'rogue':
            self.newest[what] = max(self.newest[what], stamp_ns(m.header.stamp))

    def _tick(self):
        if self.clock_ns is None or self.clock_ns < 10 * H_NS:
            return
        topic, case = self.plan[self._i % len(self.plan)]
        self._i += 1
        done = {'truth': self.newest['estimate'], 'cmd': self.clock_ns - H_NS}.get(
            topic.split('/')[0], self.newest['torque'])
        ns = {'old': done - 5 * H_NS, 'duplicate': done,
              'future': self.clock_ns + 50 * H_NS}.get(case, self.clock_ns)
        quat = topic in QUAT_TOPICS
        msg = QuaternionStamped() if quat else Vector3Stamped()
        msg.header.stamp = ns_to_stamp(max(ns, 0))
        msg.header.frame_id = 'rogue'
        if case == 'bad_stamp':
            msg.header.stamp.nanosec = 1_500_000_000
        n = self.sent.get((topic, case), 0)
        if quat:
            q = {'nan': (math.nan, 0.0, 0.0, 1.0), 'inf': (0.0, -math.inf, 0.0, 1.0),
                 'zero': (0.0, 0.0, 0.0, 0.0),
                 'far': (0.0, 0.0, 0.0, 2.0) if n % 2 else (0.3, 0.0, 0.0, 0.3)}.get(
                     case, (0.6, 0.0, 0.0, 0.8))           # valid, but not the truth
            msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w = q
        else:
            v = {'nan': (0.0, math.nan, 0.0), 'inf': (math.inf, 0.0, 0.0)}.get(
                case, (500.0, -500.0, 500.0))            # valid, but not the loop's
            msg.vector.x, msg.vector.y, msg.vector.z = v
        self.pubs[topic].publish(msg)
        self.sent[(topic, case)] = n + 1


class Probe(Node):
    """Collects /diagnostics and the controller's status."""

    def __init__(self, context):
        super().__init__('probe', context=context)
        self.diag = {}
        self.status = []
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, qos.MONITOR)
        self.create_subscription(String, 'controller/status',
                                 lambda m: self.status.append(json.loads(m.data)),
                                 qos.MONITOR)

    def _on_diag(self, msg):
        for st in msg.status:
            self.diag[st.name] = (st.level, st.message, {kv.key: kv.value for kv in st.values})


def test_rogue_publisher_on_every_input_topic_changes_nothing(ros):
    """
    A rogue publisher on every input topic changes nothing in the Fig. 3 loop.

    Fig. 3 (tracking: every loop topic is used) in lockstep with a rogue publisher
    flooding all eight input topics with NaN / Inf components, zero and far-from-unit
    quaternions, older, duplicate, future and invalid stamps. Every one is rejected (or,
    a duplicate, ignored) with a counter in status and /diagnostics and throttled
    warnings, and the trajectory is the headless one exactly: none of it reached the
    loop.
    """
    path = str(CONFIG / 'fig3_tracking.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'torque_timeout:=0.05'])
    ex = ros.executor(ctx)
    probe = ros.add(ex, Probe(ctx))
    rogue = ros.add(ex, Rogue(ctx))
    t0 = time.monotonic()           # before the nodes exist: no warning comes earlier
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=300.0)
    guards = {'plant': plant.guard, 'estimator': est.guard, 'controller': ctl.guard}
    # /diagnostics (1 Hz) of every node shows the counters
    ros.spin_until(ex, lambda: all(
        int(probe.diag.get('/' + n, (0, '', {}))[2].get('inputs_rejected', 0)) > 0
        for n in guards), what='the rejections on /diagnostics')
    wall = time.monotonic() - t0    # covers every warning the guards have logged so far

    res = simulate(SCENARIOS['fig3_tracking'], sampled=True)
    traj = plant.trajectory()
    assert len(traj['t']) == len(res.t)
    for key in ('sigma', 'omega', 'u'):
        a, b = traj[key], np.asarray(getattr(res, key))[:len(traj[key])]
        assert np.array_equal(a, b), key            # bit for bit: nothing got through

    sent = sum(rogue.sent.values())
    assert sent > 5 * len(rogue.plan)
    for topic, case in rogue.plan:
        assert rogue.sent.get((topic, case), 0) > 0, (topic, case)
        per = guards[OWNER[topic.split('/')[0]]].by_topic[topic]
        # a duplicate of a sample the node has processed is older than the newest one
        # if the loop has moved on meanwhile
        got = per[KIND[case]] + (per['old_stamp'] if case == 'duplicate' else 0)
        assert got > 0, (topic, case, per)
    for name, g in guards.items():
        assert g.rejected > 0
        # throttled: at most one warning per (topic, fault) per throttle_s of wall time,
        # so over the `wall` seconds in which they were logged at most 1 + wall /
        # throttle_s per pair, however many messages (and however fast the machine)
        pairs = [(t, k) for t, per in g.by_topic.items() for k, n in per.items() if n]
        assert g.warnings <= len(pairs) * (1 + wall / g.throttle_s), (name, g.warnings)
        level, message, values = probe.diag['/' + name]
        assert int(values['inputs_rejected']) > 0
    st = probe.status[-1]
    assert st['inputs']['rejected'] > 0 and st['inputs']['non_finite'] > 0
    assert ctl.counters['updates'] >= plant.k

    norms = res.norms()               # tracking errors (the trajectory is the headless one)
    fig = dict(worst(traj), dsigma_end=float(norms[0][-1]), domega_end=float(norms[1][-1]))
    counts = {n: {k: v for k, v in g.summary().items() if v} for n, g in guards.items()}
    for case in QUAT_CASES:
        behaviour = {
            'duplicate': 'passed on, content ignored (the sample was answered already; '
                         'first part of a stamp wins); trajectory = headless bit for bit',
        }.get(case, 'rejected, counted (%s), throttled warning; last good value kept; '
                    'trajectory = headless bit for bit' % KIND[case])
        record('rogue_' + case, 'rogue rclpy publisher on the 8 input topics, one '
               'malformed message per plant step, round robin (Fig. 3 lockstep, in '
               'process); case %s' % case, behaviour, fig, counters=counts, sent=sent,
               wall_s=wall, plant_torque_timeouts=plant.counters['torque_timeouts'])


def test_slightly_denormalised_quaternion_is_normalised(ros):
    """
    A slightly denormalised quaternion is normalised, a worse one rejected.

    A lone estimator fed by a test publisher: |q|^2 = 1.008 is normalised (counted),
    |q|^2 = 1.02 rejected (counted), both with the same stamp rules.
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=false'])
    ex = ros.executor(ctx)
    est = ros.add(ex, Estimator(context=ctx))
    feed = ros.add(ex, Node('feed', context=ctx))
    pa = feed.create_publisher(QuaternionStamped, 'truth/attitude', qos.LOOP)
    pr = feed.create_publisher(Vector3Stamped, 'truth/angular_velocity', qos.LOOP)
    out = []
    feed.create_subscription(QuaternionStamped, 'estimate/attitude',
                             lambda m: out.append(m), qos.RECORD)
    q = np.array([0.1, -0.2, 0.3, 0.9])
    q /= np.linalg.norm(q)

    def send(i, scale):
        a = QuaternionStamped()
        a.header.stamp = ns_to_stamp(i * H_NS)
        a.quaternion.x, a.quaternion.y, a.quaternion.z, a.quaternion.w = (q * scale).tolist()
        r = Vector3Stamped()
        r.header.stamp = a.header.stamp
        pa.publish(a)
        pr.publish(r)

    ros.spin_until(ex, lambda: pa.get_subscription_count() > 0)
    send(1, math.sqrt(1.008))
    ros.spin_until(ex, lambda: len(out) >= 1)
    got = out[-1].quaternion
    np.testing.assert_allclose([got.x, got.y, got.z, got.w], q, atol=1e-12)
    assert est.guard.counters['normalised'] == 1
    send(2, math.sqrt(1.02))
    ros.spin_until(ex, lambda: est.guard.counters['bad_quaternion'] == 1)
    send(3, 1.0)
    ros.spin_until(ex, lambda: len(out) >= 2)
    assert stamp_ns(out[-1].header.stamp) == 3 * H_NS
    assert est.counters['estimates'] == 2
    record('quaternion_denormalised', 'test publisher on truth/attitude: |q|^2 = 1.008, '
           'then 1.02', '1.008 normalised and used (counted normalised); 1.02 rejected '
           '(bad_quaternion); the next good sample is used', {},
           counters=est.guard.summary())


def test_reference_rejects_bad_clock_stamps(ros):
    """
    The reference node rejects older and invalid /clock stamps.

    The reference node's /clock input: older and invalid stamps are rejected, a
    repeated tick gets the same reference again.
    """
    ctx = ros.context(['--ros-args', '-p', 'use_sim_time:=true'])
    ex = ros.executor(ctx)
    ref = ros.add(ex, Reference(context=ctx))
    feed = ros.add(ex, Node('feed', context=ctx))
    pc = feed.create_publisher(ClockMsg, '/clock', qos.CLOCK)
    got = []
    feed.create_subscription(QuaternionStamped, 'reference/attitude',
                             lambda m: got.append(stamp_ns(m.header.stamp)), qos.RECORD)
    ros.spin_until(ex, lambda: pc.get_subscription_count() > 0)

    def handled():
        """
        Count the /clock ticks the reference has dealt with.

        /clock ticks the reference has dealt with: each one is rejected by the guard,
        published, repeated or dropped as out of order (exactly one of these).
        """
        c, r = ref.guard.counters, ref.counters
        return (c['old_stamp'] + c['bad_stamp'] + c['future_stamp'] + r['published'] +
                r['repeated'] + r['out_of_order'])

    def tick(ns, nanosec=None):
        n = handled()
        c = ClockMsg()
        c.clock = ns_to_stamp(ns)
        if nanosec is not None:
            c.clock.nanosec = nanosec
        pc.publish(c)
        ros.spin_until(ex, lambda: handled() == n + 1, what='the reference handling it')
        # and what it published has arrived
        ros.spin_until(ex, lambda: len(got) == ref.counters['published'] +
                       ref.counters['repeated'], what='the references it published')

    tick(1_000_000_000)
    tick(500_000_000)                 # older: rejected
    tick(1_000_000_000)               # repeated: the same reference again
    tick(2_000_000_000, nanosec=2_000_000_000)   # invalid
    tick(1_010_000_000)
    assert got == [1_000_000_000, 1_000_000_000, 1_010_000_000]
    c = ref.guard.counters
    assert c['old_stamp'] == 1 and c['bad_stamp'] == 1 and c['duplicate'] == 1
    assert ref.counters['repeated'] == 1 and ref.counters['published'] == 2
    record('clock_bad_stamps', 'test publisher on /clock to a lone reference node: older '
           'stamp, repeated stamp, nanosec >= 1e9', 'older and invalid rejected (counted, '
           'warned); repeated answered with the same reference', {},
           counters=ref.guard.summary())


def _fig1_through_the_nodes(ros, *params):
    """
    Run Fig. 1 in lockstep through the nodes with ``-p`` overrides.

    Fig. 1 in lockstep, all four nodes on one executor, with ``-p`` overrides; returns
    (plant, controller, the controller's status messages). The loop is torn down before
    returning: its nodes would otherwise still be subscribed when the next loop of the
    same test starts, and its samples (the final state at t = 30 s, /clock) could reach
    that loop, whose estimator then rejects the new t = 0 state as older.
    """
    args = ['--ros-args', '--params-file', str(CONFIG / 'fig1_regulation.yaml')]
    for p in params:
        args += ['-p', p]
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    probe = ros.add(ex, Probe(ctx))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=300.0)
    ros.spin_until(ex, lambda: probe.status and probe.status[-1]['t'] >= 29.99 - 1e-9)
    status = list(probe.status)
    ros.dispose(ctx)
    return plant, ctl, status


def test_torque_limited_finite_time_beats_pd_by_1e6_through_the_nodes(ros):
    """
    Torque-limited, the finite-time law beats the PD mode by 1e6 through the nodes.

    With |u| limited to the peak of Basilisk's PD on Fig. 1 (test/basilisk_pd.py) in
    the controller AND the plant, the finite-time law ends >= 1e6 times closer to the
    target at t = 30 s than the PD mode, both through the ROS nodes at 100 Hz (the PD
    mode through the nodes is Basilisk's run); the status reports the limit, the
    saturated time and the duty.
    """
    limit = basilisk_pd.peak_torque()
    ftc_plant, ftc_ctl, ftc_status = _fig1_through_the_nodes(
        ros, 'torque_limit:=%r' % limit)        # both nodes declare it
    pd_plant, pd_ctl, _ = _fig1_through_the_nodes(ros, 'controller:mode:=pd')
    ftc, pd = ftc_plant.trajectory(), pd_plant.trajectory()
    assert ftc['t'][-1] == pytest.approx(30.0) and pd['t'][-1] == pytest.approx(30.0)
    s_ftc = float(np.linalg.norm(ftc['sigma'][-1]))
    s_pd = float(np.linalg.norm(pd['sigma'][-1]))
    assert s_pd == pytest.approx(basilisk_pd.sigma_30(), rel=1e-9)
    assert s_ftc * 1e6 <= s_pd, (s_ftc, s_pd)
    u_ftc = np.linalg.norm(ftc['u'], axis=1)
    assert u_ftc.max() <= limit * (1 + 1e-12)
    assert np.linalg.norm(pd['u'], axis=1).max() == pytest.approx(limit, rel=1e-9)
    st = ftc_status[-1]
    assert st['torque_limit'] == limit
    assert 0.05 < st['saturation_duty'] < 0.5
    updates = round(st['maneuver_time'] / 0.01) + 1
    assert st['saturation_time'] == pytest.approx(st['saturation_duty'] * updates * 0.01,
                                                  rel=1e-9)
    # the controller's limit acts first: the plant's clips at most round-off (1 ulp)
    assert ftc_plant.counters['saturated'] <= ftc_ctl.counters['updates']
    record('actuator_limit_pd_peak', "torque_limit %.4g N m (the peak of Basilisk's PD "
           'on Fig. 1) in controller and plant (Fig. 1, lockstep, nodes in one process) '
           'vs the PD mode' % limit, '/sigma(30)/ FTC %.3g vs PD %.4f (ratio %.3g); '
           'saturated %.2f s (duty %.1f %%)' % (
               s_ftc, s_pd, s_pd / s_ftc, st['saturation_time'],
               100 * st['saturation_duty']),
           worst(ftc), pd=worst(pd), ratio=s_pd / s_ftc,
           plant_saturated_steps=ftc_plant.counters['saturated'])


def test_plant_enforces_its_own_torque_limit(ros):
    """
    The plant enforces its own torque limit when the controller has none.

    The plant's actuator limit acts even when the controller has none: |u| applied
    <= 10 N m, counted, the state stays finite (10 N m is too little for the 30 s
    maneuver: the figures record how far it gets).
    """
    plant, ctl, status = _fig1_through_the_nodes(ros, 'plant:torque_limit:=10.0')
    traj = plant.trajectory()
    u = np.linalg.norm(traj['u'], axis=1)
    assert u.max() <= 10.0 * (1 + 1e-12)
    assert plant.counters['saturated'] > 0
    assert status[-1]['torque_limit'] == 0.0 and status[-1]['saturation_time'] == 0.0
    assert np.all(np.isfinite(traj['sigma']))
    fig = worst(traj)
    record('plant_limit_10', 'plant torque_limit 10 N m, controller unlimited (Fig. 1 '
           'lockstep)', 'applied |u| <= 10 N m, %d saturated steps; |sigma(30)| = %.3g' % (
               plant.counters['saturated'], fig['sigma_end']), fig)


class WireProbe(Node):
    """Keep every truth/angular_velocity and cmd/torque vector received, in order."""

    def __init__(self, context):
        super().__init__('wire_probe', context=context)
        self.rates, self.torques = [], []
        self.create_subscription(Vector3Stamped, 'truth/angular_velocity',
                                 lambda m: self.rates.append(_xyz(m.vector)), qos.RECORD)
        self.create_subscription(Vector3Stamped, 'cmd/torque',
                                 lambda m: self.torques.append(_xyz(m.vector)), qos.RECORD)


def _xyz(v):
    return (v.x, v.y, v.z)


#: an initial rate whose gyroscopic torque omega x J omega overflows in the first step
OVERFLOW_OMEGA0 = 'plant:omega0:=[1e300, 1e300, 1e300]'


def test_a_state_that_goes_non_finite_is_not_published_and_ends_the_run(ros):
    """
    The plant never publishes a non-finite state: a diverged step ends the run.

    Fig. 1 in lockstep with omega0 = 1e300 rad/s per axis: the first step overflows (the
    gyroscopic torque is about 1e600). The plant does not publish that state: it logs one
    ERROR, ends the run at t = 0 with no step taken (``diverged`` counted, exit status 1
    for its process), and its last published state is its initial one; the controller's
    torque on the wire is finite.
    """
    args = ['--ros-args', '--params-file', str(CONFIG / 'fig1_regulation.yaml'), '-p',
            OVERFLOW_OMEGA0]
    ctx = ros.context(args)
    ex = ros.executor(ctx)
    probe = ros.add(ex, WireProbe(ctx))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=300.0)
    ros.spin_until(ex, lambda: probe.rates and probe.torques,
                   what='the initial state and the torque that answered it')
    assert plant.k == 0 and plant.counters['diverged'] == 1 and plant.exit_status == 1
    assert plant.omega == (1e300, 1e300, 1e300) and plant.now_ns == 0
    assert set(probe.rates) == {(1e300, 1e300, 1e300)}
    assert all(math.isfinite(x) for u in probe.torques for x in u), probe.torques
    traj = plant.trajectory()
    assert len(traj['t']) == 1 and len(traj['u']) == 0
    record('state_diverged', 'plant omega0 = 1e300 rad/s per axis (Fig. 1 lockstep, nodes '
           'in one process): the first step overflows', 'the non-finite state not '
           'published; one ERROR, the run ended at t = 0 (diverged counted, exit status '
           '1); every torque on the wire finite')


def test_sim_exits_with_status_1_when_the_state_diverges(ros_processes):
    """
    ``sim`` whose plant diverged exits by itself with status 1 and one ERROR line.

    No traceback, no hang: the same run as above through the executable.
    """
    p = ros_processes.start('sim', '--ros-args', '--params-file',
                            ros_processes.install.config('fig1_regulation'), '-p',
                            OVERFLOW_OMEGA0)
    log = ros_processes.wait_exit(p)
    assert p.returncode == 1, log
    assert 'Traceback' not in log
    errors = [line for line in log.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and 'the loop diverged' in errors[0], log


def test_the_stale_watchdog_logs_at_either_severity_without_failing(ros):
    """
    STALE with a plant listening (a WARNING), then with none (INFO), from one controller.

    rclpy refuses (ValueError) a logging call site whose severity changes from one call to
    the next; the watchdog logs each severity from a call site of its own. Real time, the
    controller's callbacks called directly on its sim clock: an estimate, silence past
    stale_timeout with cmd/torque subscribed, an estimate, silence with nobody subscribed.
    """
    ctx = ros.context()
    ctl = Controller(context=ctx, parameter_overrides=[
        Parameter('lockstep', value=False), Parameter('stale_timeout', value=0.3),
        Parameter('use_sim_time', value=True)])
    ros.nodes.append(ctl)               # never spun: its callbacks are called here
    on = {s.topic_name: s.callback for s in ctl.subscriptions}
    (watchdog,) = [t.callback for t in ctl.timers if t.timer_period_ns == 50_000_000]
    (pub_u,) = [p for p in ctl.publishers if p.topic_name == '/cmd/torque']
    listener = Node('torque_listener', context=ctx)
    ex = ros.executor(ctx)
    ros.add(ex, listener)
    sub = listener.create_subscription(Vector3Stamped, 'cmd/torque', lambda m: None,
                                       qos.RECORD)
    ros.spin_until(ex, lambda: pub_u.get_subscription_count() == 1, what='a cmd/torque reader')
    clock = ctl.get_clock()

    def at(ns):
        clock.set_ros_time_override(Time(nanoseconds=ns))

    def estimate(ns):
        at(ns)
        att, rate = QuaternionStamped(), Vector3Stamped()
        att.header.stamp = rate.header.stamp = ns_to_stamp(ns)
        att.quaternion.w = 1.0
        on['/estimate/attitude'](att)
        on['/estimate/angular_velocity'](rate)

    estimate(1_000_000_000)
    at(1_500_000_000)
    watchdog()                          # STALE, the plant listening: WARNING
    assert ctl.counters['watchdog_zero'] == 1
    listener.destroy_subscription(sub)
    ros.spin_until(ex, lambda: pub_u.get_subscription_count() == 0, what='no reader')
    estimate(2_000_000_000)
    at(2_500_000_000)
    watchdog()                          # STALE, nobody listening: INFO, same call
    assert ctl.counters['watchdog_zero'] == 2


def test_pd_handover_after_the_residual_set_through_the_nodes(ros):
    """
    The PD handover after the residual set works through the nodes, bit for bit.

    Fig. 4 (fixed kappa = 0.85, noisy) with pd_handover: the controller node switches
    to the PD law at kappa t_f = 25.5 s (status handover_time, mode pd) and the loop is
    the headless one with the same controller bit for bit; the torque after the switch
    drops to the PD level.
    """
    from attitude_ftc.control import FiniteTimeController
    path = str(CONFIG / 'fig4_noise_fkm.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p',
                       'controller:pd_handover:=true'])
    ex = ros.executor(ctx)
    probe = ros.add(ex, Probe(ctx))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=300.0)
    ros.spin_until(ex, lambda: probe.status and probe.status[-1]['t'] >= 29.99 - 1e-9)
    st = probe.status[-1]
    assert st['handover_time'] == pytest.approx(25.5) and st['law'] == 'pd'
    assert st['mode'] == 'regulate'                 # the configured mode
    scn = SCENARIOS['fig4_noise_fkm']
    core = FiniteTimeController(scn.controller.replace(pd_handover=True,
                                                       control_period=scn.h, guard=True))
    res = simulate(scn, sampled=True, controller=core)
    traj = plant.trajectory()
    assert np.array_equal(traj['sigma'], np.asarray(res.sigma))
    base = simulate(scn, sampled=True)
    u, u0 = np.linalg.norm(traj['u'], axis=1), base.norms()[2][:-1]
    after = traj['t'][:-1] > 26.0
    assert u[after].max() < 0.1 * u0[after].max()
    record('after_tf_pd_handover', 'Fig. 4 FKM (noise, kappa 0.85) with controller '
           'pd_handover:=true (lockstep, nodes in one process)', 'switched to PD at '
           't = %.2f s; max |u| after 26 s %.3g N m (without hand-over %.3g N m); '
           'trajectory = headless with the same controller' % (
               st['handover_time'], u[after].max(), u0[after].max()), worst(traj),
           u_max_after_26s=float(u[after].max()), u_max_after_26s_without=float(
               u0[after].max()))
