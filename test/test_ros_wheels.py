"""
Reaction wheels on the ROS loop: wheels/state, cmd/wheel_torque, rw_slew in lockstep.

``rw_slew`` (config/rw_slew.yaml: four HR16-class wheels fly the planned eigen-axis slew)
through the four nodes in one process (as ``sim`` runs them) and as separate processes of
the installed executables: bit for bit the headless sampled run, |sigma| <= 1e-10 by t_f,
and no wheel ever over its torque or speed limit, read from the wheels/state messages a
probe received. A maneuver far too fast for the wheels: the arming warning once,
saturation counted, nothing non-finite. Malformed wheel messages and wheel parameters:
counted rejections and one-line errors.
"""
import math
import os
from pathlib import Path
import time

from attitude_ftc import plan
from attitude_ftc.nodes import launch_plan, qos
from attitude_ftc.nodes.controller import Controller
from attitude_ftc.nodes.conversions import ns_to_stamp, stamp_ns
from attitude_ftc.nodes.params import StartupError
from attitude_ftc.nodes.plant import Plant
from attitude_ftc.nodes.sim import NODE_CLASSES
from attitude_ftc.scenarios import SCENARIOS
from attitude_ftc.simulate import simulate
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[1] / 'config'
RW = SCENARIOS['rw_slew']
H_NS = 10_000_000
#: a probe of wheels/state in another process than the plant: the plant's publisher keeps
#: its history (qos.LOOP), so a reader matched a little late still gets the start
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


class WheelProbe(Node):
    """
    Record every wheels/state message: stamp ns -> (names, velocity, effort).

    ``gate``: once its wheels/state reader has matched the plant's publisher, it also
    reads truth/attitude and truth/angular_velocity, so that a plant with
    ``start_subscribers`` counting it starts the run only then (the recorder's
    ``wait_for``): it cannot miss the start, however slow discovery is.
    """

    def __init__(self, context, profile=qos.RECORD, gate=False):
        super().__init__('wheel_probe', context=context)
        self.states = {}
        self.profile = profile
        self.sub = self.create_subscription(JointState, 'wheels/state', self._on_state,
                                            profile)
        if gate:
            self._gate = self.create_timer(0.02, self._on_gate, clock=Clock(
                clock_type=ClockType.STEADY_TIME))

    def _on_gate(self):
        if self.sub.get_publisher_count() == 0:
            return
        self._gate.cancel()
        self.create_subscription(QuaternionStamped, 'truth/attitude', lambda m: None,
                                 self.profile)
        self.create_subscription(Vector3Stamped, 'truth/angular_velocity', lambda m: None,
                                 self.profile)

    def _on_state(self, m):
        self.states.setdefault(stamp_ns(m.header.stamp),
                               (tuple(m.name), tuple(m.velocity), tuple(m.effort)))

    def arrays(self):
        keys = sorted(self.states)
        return (np.array(keys, dtype=np.int64),
                np.array([self.states[k][1] for k in keys], dtype=float),
                np.array([self.states[k][2] for k in keys], dtype=float))


def headless(scn=RW):
    return simulate(scn, sampled=True)


def check_wheel_run(traj, res, probe_arrays, scn=RW):
    """
    Check that the lockstep run equals the headless one bit for bit and the limits hold.

    Returns the measured figures (for the report and the docs).
    """
    w = res.wheels
    n = len(res.t)
    assert len(traj['t']) == n
    np.testing.assert_array_equal(traj['t_ns'], np.arange(n, dtype=np.int64) * H_NS)
    np.testing.assert_array_equal(traj['sigma'], res.sigma)
    np.testing.assert_array_equal(traj['omega'], res.omega)
    np.testing.assert_array_equal(traj['wheel_speed'], w.speeds)
    np.testing.assert_array_equal(traj['wheel_momentum'], w.momentum)
    np.testing.assert_array_equal(traj['wheel_command'], w.command[:-1])
    np.testing.assert_array_equal(traj['wheel_torque'], w.torque[:-1])
    # what the wheels/state messages said: every state, the plant's own numbers
    stamps, speed, effort = probe_arrays
    np.testing.assert_array_equal(stamps, traj['t_ns'])
    np.testing.assert_array_equal(speed, traj['wheel_speed'])
    np.testing.assert_array_equal(effort[1:], traj['wheel_torque'])
    np.testing.assert_array_equal(effort[0], np.zeros(len(scn.wheel_axes)))
    wheels = scn.wheels
    peak_torque = np.abs(effort).max(axis=0)
    peak_speed = np.abs(speed).max(axis=0)
    assert np.all(peak_torque <= np.asarray(wheels.u_max)), peak_torque
    assert np.all(peak_speed <= np.asarray(wheels.speed_max)), peak_speed
    i_f = int(round(scn.controller.t_f / scn.h))
    sigma_tf = float(np.max(np.linalg.norm(traj['sigma'][i_f:], axis=1)))
    return {'sigma_after_tf': sigma_tf, 'peak_torque': peak_torque, 'peak_speed': peak_speed}


def test_rw_slew_in_one_process_equals_headless(ros):
    """
    rw_slew on one executor, as ``sim`` runs it: the headless run bit for bit.

    |sigma| <= 1e-10 from t_f on, every wheels/state message within the wheels' limits,
    no saturation anywhere (the plan keeps 10 % margin), no arming warning.
    """
    path = str(CONFIG / 'rw_slew.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path])
    ex = ros.executor(ctx)
    probe = ros.add(ex, WheelProbe(ctx))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=900.0)
    ros.spin_until(ex, lambda: len(probe.states) == plant.k + 1 and
                   ctl.counters['updates'] == plant.k, what='every wheel state and update')
    figures = check_wheel_run(plant.trajectory(), headless_result(), probe.arrays())
    print('rw_slew in one process: %r' % figures)
    assert figures['sigma_after_tf'] <= 1e-10
    st = ctl.status()['wheels']
    assert st['allocations'] == plant.k
    assert st['wheel_torque_saturated'] == 0 and st['wheel_speed_saturated'] == 0
    assert st['infeasible_armings'] == 0 and st['feasible']
    assert plant.counters['bad_torques'] == 0
    assert plant._wheels.counters() == {'wheel_torque_limited': 0, 'wheel_speed_limited': 0}
    assert ctl.counters['rearms'] == 1 and ref.counters['published'] >= plant.k


@pytest.mark.slow
def test_rw_slew_in_separate_processes_equals_headless(ros, ros_processes, tmp_path):
    """
    rw_slew through the installed executables, one process each, as ``ros2 run`` starts them.

    A probe in this process records wheels/state (a transient-local reader of the
    plant's publisher, which keeps its history) and holds the plant's start gate until
    it has matched that publisher (``WheelProbe`` with ``gate``): it has the run from
    t = 0 however slow discovery is. Bit for bit the headless run; the limits hold in
    every message.
    """
    ctx = ros.context()
    ex = ros.executor(ctx)
    probe = ros.add(ex, WheelProbe(ctx, PROBE_QOS, gate=True))
    record = tmp_path / 'record.npz'
    args = ['--ros-args', '--params-file', ros_processes.install.config('rw_slew')]
    started = {}
    for exe in ('reference', 'estimator', 'controller', 'plant'):
        more = ['-p', 'record_path:=%s' % record, '-p', 'start_subscribers:=2'] \
            if exe == 'plant' else []
        started[exe] = ros_processes.start(exe, *(args + more))
    n = len(headless_result().t)
    deadline = time.monotonic() + 900.0
    while not record.exists() or len(probe.states) < n:
        for p in started.values():
            assert p.poll() is None or record.exists(), ros_processes.logs()
        assert time.monotonic() < deadline, 'no record / wheel states after 900 s\n%s' % (
            ros_processes.logs())
        ex.spin_once(timeout_sec=0.05)
    rc = {exe: ros_processes.stop(p) for exe, p in started.items()}
    assert rc == dict.fromkeys(started, 0), ros_processes.logs()
    logs = {exe: ros_processes.log(p) for exe, p in started.items()}
    assert 'Traceback' not in ros_processes.logs()
    traj = dict(np.load(record))
    figures = check_wheel_run(traj, headless_result(), probe.arrays())
    print('rw_slew in separate processes: %r' % figures)
    assert figures['sigma_after_tf'] <= 1e-10
    assert 'maneuver armed at t=0.000' in logs['controller']
    assert 'infeasible' not in logs['controller'] and 'arming check' not in logs['controller']
    assert int(traj['wheel_torque_limited']) == 0 and int(traj['wheel_speed_limited']) == 0


_HEADLESS = {}


def headless_result():
    """Return the headless rw_slew run (computed once per test session)."""
    if 'rw' not in _HEADLESS:
        _HEADLESS['rw'] = headless()
    return _HEADLESS['rw']


def test_maneuver_far_too_fast_for_the_wheels(ros):
    """
    The same slew in 10 s instead of the plan's: saturation counted, one warning, no NaN.

    t_f = slew_time = 10 s (plan.scaled): the arming check (with the reference node's
    own reference, read through its parameter service) flags it once; the allocator
    scales every sample it cannot give and counts it; the plant never applies more than
    a wheel's limit; all finite, and still bit for bit the headless run of the same
    scenario.
    """
    fast = plan.scaled(RW, 10.0)
    path = str(CONFIG / 'rw_slew.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path,
                       '-p', 'controller:t_f:=10.0', '-p', 'reference:slew_time:=10.0',
                       '-p', 'plant:duration:=%r' % fast.duration])
    ex = ros.executor(ctx)
    probe = ros.add(ex, WheelProbe(ctx))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=600.0)
    ros.spin_until(ex, lambda: len(probe.states) == plant.k + 1 and
                   ctl.counters['updates'] == plant.k and
                   ctl.status()['wheels']['infeasible_armings'] == 1,
                   what='every wheel state, every update and the arming verdict')
    res = simulate(fast, sampled=True)
    traj = plant.trajectory()
    for key in ('sigma', 'omega', 'wheel_speed'):
        assert np.all(np.isfinite(traj[key])), key
    check_wheel_run(traj, res, probe.arrays(), fast)
    st = ctl.status()['wheels']
    assert st['infeasible_armings'] == 1 and not st['feasible']
    assert 'infeasible maneuver' in st['feasibility'] and 'wheel_' in st['feasibility']
    assert st['arming_check_errors'] == 0
    assert st['wheel_torque_saturated'] == res.wheels.n_torque_saturated > 0
    assert st['wheel_speed_saturated'] == res.wheels.n_speed_saturated
    # the diagnostics carry the counters too
    values = ctl._diagnostics()[2]
    assert values['wheel_torque_saturated'] == st['wheel_torque_saturated']
    assert values['infeasible_armings'] == 1


class Rogue(Node):
    """
    Malformed wheel messages, one per new /clock time, stamped with that time.

    cmd/wheel_torque to the plant, wheels/state to the controller: a wrong number of
    values, NaN / Inf, joint names other than the wheels', an invalid stamp. Stamped
    with the sample the loop is working on, so a rejected message must not displace the
    real one.
    """

    CASES = ('short', 'long', 'nan', 'inf', 'names', 'bad_stamp')

    def __init__(self, context, n):
        super().__init__('rogue', context=context)
        self.n = n
        self.pubs = {t: self.create_publisher(JointState, t, qos.LOOP)
                     for t in ('cmd/wheel_torque', 'wheels/state')}
        self.plan = [(t, c) for t in self.pubs for c in self.CASES]
        self.sent = {}
        self.clock_ns = None
        self._i = 0
        self.create_subscription(ClockMsg, '/clock', self._on_clock, qos.RECORD)

    def _on_clock(self, m):
        ns = stamp_ns(m.clock)
        if self.clock_ns is not None and ns <= self.clock_ns:
            return
        self.clock_ns = ns
        if ns < 5 * H_NS:
            return
        topic, case = self.plan[self._i % len(self.plan)]
        self._i += 1
        msg = JointState()
        msg.header.stamp = ns_to_stamp(ns)
        if case == 'bad_stamp':
            msg.header.stamp.nanosec = 1_500_000_000
        values = [0.1] * self.n
        if case == 'short':
            values = values[:-1]
        elif case == 'long':
            values = values + [0.1]
        elif case == 'nan':
            values[1] = math.nan
        elif case == 'inf':
            values[0] = -math.inf
        msg.name = ['wheel_%d' % (i + 1) for i in range(self.n)]
        if case == 'names':
            msg.name = list(reversed(msg.name))
        field = 'effort' if topic == 'cmd/wheel_torque' else 'velocity'
        setattr(msg, field, values)
        self.pubs[topic].publish(msg)
        self.sent[(topic, case)] = self.sent.get((topic, case), 0) + 1


KIND = {'short': 'bad_shape', 'long': 'bad_shape', 'names': 'bad_shape', 'nan': 'non_finite',
        'inf': 'non_finite', 'bad_stamp': 'bad_stamp'}


def test_malformed_wheel_messages_are_counted_rejections(ros):
    """
    Every malformed wheel message is rejected and counted; the loop stays bit-identical.

    On a 2 s lockstep rw_slew a rogue sends each malformed case on cmd/wheel_torque and
    wheels/state: the plant's and the controller's input guards reject each one (by its
    kind, per topic), nothing reaches the wheels, and the run equals the headless one.
    """
    path = str(CONFIG / 'rw_slew.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'plant:duration:=2.0'])
    ex = ros.executor(ctx)
    rogue = ros.add(ex, Rogue(ctx, len(RW.wheel_axes)))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.spin_until(ex, lambda: rogue.pubs['cmd/wheel_torque'].get_subscription_count() and
                   rogue.pubs['wheels/state'].get_subscription_count(),
                   what='the rogue matched')
    ros.wait(ex, plant.done, timeout=300.0)
    ros.spin_until(ex, lambda: ctl.counters['updates'] == plant.k, what='the last update')
    sent = dict(rogue.sent)
    guards = {'cmd/wheel_torque': plant.guard, 'wheels/state': ctl.guard}
    ros.spin_until(ex, lambda: all(
        guards[t].by_topic.get(t, {}).get(KIND[c], 0) >= 1 for t, c in sent),
        what='every case counted')
    for topic, guard in guards.items():
        got = guard.by_topic[topic]
        for kind in set(KIND.values()):
            want = sum(k for (t, c), k in sent.items() if t == topic and KIND[c] == kind)
            assert got[kind] == want, (topic, kind, got, sent)
    assert plant.counters['bad_torques'] == sum(
        k for (t, _), k in sent.items() if t == 'cmd/wheel_torque')
    assert ctl.status()['wheels']['bad_wheel_states'] == sum(
        k for (t, _), k in sent.items() if t == 'wheels/state')
    assert ctl.status()['inputs']['bad_shape'] >= 1
    res = simulate(RW.replace(duration=2.0), sampled=True)
    traj = plant.trajectory()
    np.testing.assert_array_equal(traj['sigma'], res.sigma)
    np.testing.assert_array_equal(traj['wheel_speed'], res.wheels.speeds)


@pytest.mark.parametrize('cls', [Plant, Controller], ids=['plant', 'controller'])
@pytest.mark.parametrize('overrides,reason', [
    ([('wheel_axes', [1.0, 0.0, 0.0, 0.0, 1.0])], 'rows of 3'),
    ([('wheel_axes', [1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0])], 'unit vector'),
    ([('wheel_axes', [1.0, 0.0, 0.0, 0.0, 1.0, 0.0])], 'span the body'),
    ([('wheel_axes', [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, math.nan])], 'finite'),
    ([('wheel_axes', [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
      ('wheel_inertia', 0.0)], 'wheel_inertia'),
], ids=['not_rows_of_3', 'not_unit', 'rank_2', 'nan', 'zero_inertia'])
def test_bad_wheel_parameters_are_refused_at_start_up(ros, cls, overrides, reason):
    ctx = ros.context()
    with pytest.raises(StartupError, match=reason):
        cls(context=ctx, parameter_overrides=[Parameter(n, value=v) for n, v in overrides])


def test_wheel_speeds0_needs_one_speed_per_wheel(ros):
    ctx = ros.context()
    with pytest.raises(StartupError, match='one speed per wheel'):
        Plant(context=ctx, parameter_overrides=[
            Parameter('wheel_axes', value=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
            Parameter('wheel_speeds0', value=[1.0, 2.0])])


def test_wheel_parameters_are_start_up_only(ros, param_client):
    """The wheel parameters are read-only: a change at run time is refused, nothing moves."""
    path = str(CONFIG / 'rw_slew.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path])
    ex = ros.executor(ctx)
    ros.add(ex, Plant(context=ctx, parameter_overrides=[Parameter('lockstep', value=False)]))
    pc = param_client(ex, ctx, '/plant')
    before = pc.get(['wheel_axes', 'wheel_max_torque'])
    r, = pc.set(wheel_max_torque=0.3)
    assert not r.successful
    r, = pc.set(wheel_axes=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    assert not r.successful
    assert pc.get(['wheel_axes', 'wheel_max_torque']) == before


def test_the_bags_of_a_wheel_run_carry_the_wheel_topics(ros, tmp_path):
    """
    wheels/state and cmd/wheel_torque in the recorder's bag and in ``simulate --bag``'s.

    The first 2 s of rw_slew in one process with the recorder beside the nodes, gated as
    the launch file's ``record:=`` gates it (the plant starts once the recorder reads
    truth/attitude, which it does once it has matched the publishers of ``wait_for``, the
    launch's list for a wheel loop), and the same 2 s headless with ``--bag``: both bags
    carry every sample of both wheel topics at its stamp (a sample the plant published
    again at start-up is the same message again), with the same names, speeds and
    torques, and those are the headless run's wheel histories.
    """
    import subprocess
    import sys
    from attitude_ftc.nodes.recorder import Recorder
    from test_ros_bag import read_bag, stamp
    scn = RW.replace(duration=2.0)
    res = simulate(scn, sampled=True)
    n = len(res.t)
    ctx = ros.context(['--ros-args', '--params-file', str(CONFIG / 'rw_slew.yaml'),
                       '-p', 'plant:duration:=%r' % scn.duration,
                       '-p', 'plant:start_subscribers:=%d' % launch_plan.START_SUBSCRIBERS])
    ex = ros.executor(ctx)
    wait_for = list(launch_plan.published_topics('track', wheels=True))
    topics = ['truth/attitude'] + wait_for
    rec = ros.add(ex, Recorder(context=ctx, parameter_overrides=[
        Parameter('path', value=str(tmp_path / 'ros')), Parameter('topics', value=topics),
        Parameter('wait_for', value=wait_for)]))
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=600.0)
    wheel_topics = ['/wheels/state', '/cmd/wheel_torque']
    ros.spin_until(ex, lambda: all(rec.bag.counts.get(t, 0) >= n for t in wheel_topics),
                   what='every wheel sample in the bag (%r)' % rec.bag.counts)
    rec.close()
    headless = subprocess.run(
        [sys.executable, '-m', 'attitude_ftc.simulate', '--scenario', 'rw_slew',
         '--duration', repr(scn.duration), '--bag', str(tmp_path / 'headless'),
         '--no-plot'], cwd=str(tmp_path), capture_output=True, text=True, timeout=300,
        env=dict(os.environ, PYTHONPATH=str(CONFIG.parent)))
    assert headless.returncode == 0, headless.stderr
    _, ros_bag = read_bag(tmp_path / 'ros')
    _, head_bag = read_bag(tmp_path / 'headless')
    w = res.wheels
    applied = np.vstack([np.zeros((1, len(w.names))), w.torque[:-1]])
    for bag in (ros_bag, head_bag):
        for topic in wheel_topics:
            entries = _one_per_stamp(bag[topic])
            bag[topic] = entries
            assert [t for t, _, _ in entries] == [k * H_NS for k in range(n)], topic
            assert {s for _, s, _ in entries} == {'sensor_msgs/msg/JointState'}
            for t, _, m in entries:
                assert stamp(m) == t and m.header.frame_id == 'body'
                assert list(m.name) == list(w.names)
        state = bag['/wheels/state']
        np.testing.assert_array_equal([m.velocity for _, _, m in state], w.speeds)
        np.testing.assert_array_equal([m.effort for _, _, m in state], applied)
        cmd = np.array([m.effort for _, _, m in bag['/cmd/wheel_torque']])
        np.testing.assert_array_equal(cmd[:-1], w.command[:-1])
    # the last command (the run ends there, no step holds it): the same on both
    np.testing.assert_array_equal(ros_bag['/cmd/wheel_torque'][-1][2].effort,
                                  head_bag['/cmd/wheel_torque'][-1][2].effort)


def _one_per_stamp(entries):
    """Return a topic's bag entries in stamp order, a repeated sample (equal) once."""
    out = {}
    for t, s, m in entries:
        if t in out:
            assert (list(m.velocity), list(m.effort)) == (
                list(out[t][2].velocity), list(out[t][2].effort)), t
        else:
            out[t] = (t, s, m)
    return [out[t] for t in sorted(out)]


def test_without_wheel_axes_the_nodes_have_no_wheel_topics(ros, tmp_path):
    """
    No wheel_axes, wheel_axes: '' (as `ros2 param dump` writes it) or null: no wheels.

    The plant subscribes cmd/torque and publishes no wheels/state; the controller has
    neither wheel topic.
    """
    path = tmp_path / 'null.yaml'
    path.write_text("/plant:\n  ros__parameters:\n    wheel_axes: ''\n"
                    '/controller:\n  ros__parameters:\n    wheel_axes: null\n')
    for args in ([], ['--ros-args', '--params-file', str(path)]):
        ctx = ros.context(args)
        ex = ros.executor(ctx)
        plant = ros.add(ex, Plant(context=ctx))
        ctl = ros.add(ex, Controller(context=ctx))
        assert plant._wheels is None and ctl._wheels is None
        assert plant._params.values['wheel_axes'] == ()
        topics = {t for t, _ in plant.get_topic_names_and_types()}
        ros.spin_until(ex, lambda: '/cmd/torque' in {
            t for t, _ in plant.get_topic_names_and_types()}, what='the graph')
        topics = {t for t, _ in plant.get_topic_names_and_types()}
        assert '/wheels/state' not in topics and '/cmd/wheel_torque' not in topics
        ros.dispose(ctx)


@pytest.mark.parametrize('exe,value,says', [
    ('plant', '[1.0,0.0,0.0,0.0,1.0,0.0]', 'span the body'),
    ('controller', '[1.0,0.0,0.0,0.0,1.0]', 'rows of 3'),
    ('controller', '[]', 'empty list'),        # rcl reads [] as no value at all
    ('plant', '[1,0,0,0,1,0,0,0,1]', 'list of doubles'),
], ids=['rank_2', 'not_rows_of_3', 'empty_list', 'integers'])
def test_bad_wheel_axes_exit_2_with_one_line(ros_processes, exe, value, says):
    """The installed node with bad wheel axes: one line on stderr, exit 2."""
    p = ros_processes.start(exe, '--ros-args', '-p', 'wheel_axes:=%s' % value)
    p.wait(120.0)
    log = ros_processes.log(p)
    assert p.returncode == 2, log
    assert 'Traceback' not in log
    lines = [ln for ln in log.splitlines() if ln.strip()]
    assert len(lines) == 1 and says in lines[0], log


def test_report_of_a_wheel_run_has_wheel_panels_and_lines(ros, tmp_path):
    """
    The report of a wheel plant's record: a wheel line in the summary, six panels.

    The record the plant writes (record_path) of a 1 s rw_slew loads into the report:
    its summary names each wheel's peaks against the limits, its plot has the wheel
    speed and motor torque panels under the attitude ones.
    """
    from attitude_ftc.nodes import report
    record = tmp_path / 'plant.npz'
    path = str(CONFIG / 'rw_slew.yaml')
    ctx = ros.context(['--ros-args', '--params-file', path, '-p', 'plant:duration:=1.0',
                       '-p', 'plant:record_path:=%s' % record])
    ex = ros.executor(ctx)
    plant, est, ctl, ref = [ros.add(ex, cls(context=ctx)) for cls in NODE_CLASSES]
    ros.wait(ex, plant.done, timeout=300.0)
    rec = report.load_record(str(record))
    assert rec['wheel_speed'].shape == (101, 4) and rec['wheel_torque'].shape == (100, 4)
    text = report.summary(rec, {})
    last = text.splitlines()[-1]
    assert last.startswith('wheels (limits 0.2 N m, 628.3 rad/s): wheel_1 peak |u_s|'), text
    assert 'wheel_torque_limited 0' in text
    png = report.plot(rec, {}, str(tmp_path / 'rw.png'), 'rw_slew')
    import matplotlib.image
    assert matplotlib.image.imread(png).shape[0] > 1200        # 13 in at 110 dpi: 6 panels
    diff = report.compare_headless(rec, 'rw_slew')
    assert diff == {'sigma': 0.0, 'omega': 0.0, 'wheel speed': 0.0}


def test_wheels_and_the_disturbance_observer_are_refused_together(ros):
    """The observer models the ideal actuator: with wheels, one line (as the headless loop)."""
    axes = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    ctx = ros.context()
    with pytest.raises(StartupError, match='does not model reaction wheels'):
        Controller(context=ctx, parameter_overrides=[
            Parameter('wheel_axes', value=axes), Parameter('disturbance_observer', value=True)])
