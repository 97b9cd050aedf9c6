"""
``plant``: the rigid spacecraft (Eqs. 2 and 8), integrated by the core's RigidBody.

Publishes truth/attitude (QuaternionStamped, body w.r.t. inertial) and
truth/angular_velocity (Vector3Stamped, rad/s, body), stamped with the time of the state;
subscribes cmd/torque (Vector3Stamped, N m, body). With reaction wheels (``wheel_axes``
set) it steps the hub + wheels body, publishes wheels/state and subscribes
cmd/wheel_torque instead of cmd/torque (sensor_msgs/JointState, :mod:`.wheels`): below,
"torque" is then the wheel torque.

lockstep = true (sim time): the plant owns time. It publishes /clock and the initial
state at t = 0; then, each time cmd/torque stamped with the current state time t_i
arrives, it holds that torque over [t_i, t_i + h) (zero-order hold, ``substeps`` RK4
steps), publishes /clock = t_i + h and the new state. A torque with any other stamp is
counted (``stale_torques``) and ignored, the torque already applied arriving again
(an answer to a repeated state) as ``repeated_torques``. Until the first torque arrives,
the initial state goes out again to every subscription matched after it was published
and on a bounded retry timer (``startup_repeats``, see :mod:`.startup`): the loop's
subscriptions are volatile. If no matching torque arrives within
``torque_timeout`` seconds of wall time, the plant counts a timeout, logs a warning and
publishes the current state again (all nodes de-duplicate by stamp); while no estimator
subscribes or no controller publishes yet it counts and logs that it is waiting
(``unconnected``). A missing node never hangs the loop silently. The loop starting up
is no fault: for ``STARTUP_GRACE_S`` after the initial state went out, a missing first
torque (separate processes still discovering each other) is counted as
``startup_waits`` and logged at INFO; the state goes out again all the same.

The ``plant`` process (not ``sim``, which prints its own) prints the convergence
summary ``sim`` prints when it reaches its duration (``summary``, :mod:`.summary`).

Start gate (lockstep only): with ``start_subscribers`` N > 0 the initial state is
published only once truth/attitude and truth/angular_velocity have at least N matched
subscriptions each (polled every
``GATE_POLL_S`` on the steady clock; logged once when it waits and once when it starts;
/diagnostics ``waiting_subscribers``). Until then nothing of the loop flows, so a
recorder counted in N (with its ``wait_for``) cannot miss the start of the run. Nor
can it fall behind and lose samples later: a gated plant waits every ``ACK_EVERY``
steps until its truth publishers' readers have acknowledged everything published so
far (``wait_for_all_acked``, at most ``ACK_TIMEOUT_S``; a timeout is counted in
``ack_timeouts`` and the loop goes on), so no reader lags more than that many steps,
far fewer than the publishers' history (``qos.LOOP_HISTORY``). In real time the plant
runs on its clock whoever listens, and the parameter is ignored.

lockstep = false (real time): a timer every control period on the node clock advances
the state to the clock's now (the elapsed time, at most 5 periods; late ticks counted)
with the latest torque received held (zero torque, counted, if that torque is older than
``torque_timeout``), and stamps it with that time. /diagnostics reports ``torque_age_*``
(p50 / p99 / max in ms over the last 6000 torques: arrival time - stamp, i.e. from the
estimator's sample to the actuator).

Running forever (duration 0) without a ``record_path``, the plant (lockstep or real
time) keeps no trajectory history: memory stays bounded.

The ``plant`` process exits (status 0) once the plant has reached its duration, after
its final state has been acknowledged by the reliable subscribers (at most 1 s): a
launch file or a recorder sees the end of the run as the plant leaving the graph.

A step whose state is not finite (the loop diverged: in real time, ticks so late that
the held torque destabilises it; or an initial rate whose gyroscopic torque overflows)
is not taken: that state is never published, the plant logs one ERROR, counts
``diverged`` and ends the run there as at its duration, and its process (``plant`` or
``sim``) exits with status 1.
"""
import math
import os
import signal
import time

from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from . import qos
from . import wheels as wheels_glue
from .conversions import period_ns, set_stamp, sigma_to_quat_msg, time_text, vec_to_msg
from .defaults import DEFAULTS
from .diagnostics import OK, publish_periodically, RollingStats, TimingRecord, WARN
from .entry import run
from .input_guard import InputGuard
from .params import (control_period_spec, inertia_spec, INF, lockstep_spec, node_options,
                     ParamGlue, Spec, timing_record_spec)
from .startup import StartupRepeater
from .summary import SummaryCollector
from ..control import saturate_t
from ..dynamics import RigidBody
from ..quaternion import wire_t

_D = DEFAULTS['plant']
#: how often (s, steady clock) a gated lockstep plant counts its truth/attitude readers
GATE_POLL_S = 0.02
# A gated (recorded) lockstep plant waits for its readers' acknowledgements this often.
ACK_EVERY = 500
ACK_TIMEOUT_S = 10.0
# Lockstep: for this long (s, wall time) after the initial state went out, a missing first
# torque is the loop starting up (separate processes discover each other in seconds on a
# loaded machine), logged at INFO; after it, or once the loop has run, a WARN.
STARTUP_GRACE_S = 30.0

SPECS = [
    inertia_spec(_D['inertia'], 'of the body'),
    Spec('sigma0', _D['sigma0'],
         'Initial attitude of the body w.r.t. the inertial frame as an MRP '
         '(sigma = e tan(psi/4), dimensionless; |sigma0| > 1 is mapped to its shadow set). '
         'Start-up only', length=3, read_only=True),
    Spec('omega0', _D['omega0'],
         'Initial body angular velocity (rad/s, body frame). Start-up only',
         length=3, read_only=True),
    Spec('disturbance', _D['disturbance'],
         'Constant external disturbance torque d (N m, body frame)', length=3),
    Spec('substeps', _D['substeps'],
         'RK4 integration sub-steps per control period', range=(1, 100000)),
    control_period_spec(_D['control_period'], 'each torque is held over [t_i, t_i + h)'),
    lockstep_spec(_D['lockstep'],
                  'true: the plant owns time (publishes /clock, advances one period per '
                  'cmd/torque stamped with the current state time; run every node with '
                  'use_sim_time); false: real-time timer'),
    Spec('torque_timeout', _D['torque_timeout'],
         'Wall-clock time (s) to wait for cmd/torque: in lockstep the state is then '
         'published again and a timeout counted; in real time an older torque is '
         'replaced by zero', range=(1e-3, INF)),
    Spec('duration', _D['duration'],
         'Simulated time (s) after which the plant stops advancing (0 = run forever)',
         range=(0.0, INF)),
    Spec('torque_limit', 0.0,
         'Actuator limit on |u| (N m, on the vector norm, direction kept): a larger '
         'commanded torque is scaled down to it before it is applied; 0 = no limit',
         range=(0.0, INF)),
    Spec('record_path', '',
         'If not empty: write the truth trajectory (t, sigma, omega, u) to this .npz '
         'file when the plant stops (duration reached) or shuts down'),
    Spec('start_subscribers', 0,
         'Lockstep only: publish the initial state (t = 0), and so start the loop, only '
         'once truth/attitude has at least this many matched subscriptions (e.g. 2: the '
         'estimator and a recorder); 0 = start at once. Ignored in real time. Start-up only',
         range=(0, 1000), read_only=True),
    timing_record_spec('cmd/torque accepted'),
    Spec('summary', True,
         'The plant process (not sim, which prints its own): at the duration, print the '
         "convergence summary sim prints, from the trajectory and the controller's "
         'controller/status stream (subscribed to for it). Start-up only', read_only=True),
] + wheels_glue.plant_specs()


def _build(v):
    RigidBody(v['inertia'])
    wheels_glue.array_of(v)
    period_ns(v['control_period'])
    return v


# Topics of the node (name as created, type, pub/sub, QoS profile in nodes/qos.py or
# (lockstep, real time) profiles, when, meaning); test_reference_doc.py checks them
# against the live node, docs/REFERENCE.md is generated from them.
TOPICS = (
    ('truth/attitude', 'geometry_msgs/msg/QuaternionStamped', 'pub', 'LOOP', '',
     'true attitude of the body w.r.t. the inertial frame (x, y, z, w), w >= 0'),
    ('truth/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'LOOP', '',
     'true body angular velocity (rad/s, body frame)'),
    ('/clock', 'rosgraph_msgs/msg/Clock', 'pub', 'CLOCK', 'lockstep',
     'sim time: the time of the state just published'),
    ('cmd/torque', 'geometry_msgs/msg/Vector3Stamped', 'sub', 'INPUT', 'no wheels',
     'control torque (N m, body frame) held over [stamp, stamp + h)'),
    ('wheels/state', 'sensor_msgs/msg/JointState', 'pub', 'LOOP', 'wheels',
     'wheel_1..N: velocity = wheel speeds (rad/s, relative to the body) of the state, '
     'effort = motor torques (N m) applied over the step that ended at the stamp'),
    ('cmd/wheel_torque', 'sensor_msgs/msg/JointState', 'sub', 'INPUT', 'wheels',
     'effort = wheel motor torque commands (N m) held over [stamp, stamp + h)'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'pub', 'MONITOR', '',
     'level, message and counters, 1 Hz wall time'),
)


class Plant(Node):
    """
    The rigid body node.

    kwargs go to rclpy.node.Node (context, parameter_overrides, cli_args, namespace, ...).
    """

    def __init__(self, summary=False, **kwargs):
        """``summary``: the plant process's end-of-run summary (:mod:`.summary`) if wanted."""
        super().__init__('plant', **node_options(kwargs))
        self._params = ParamGlue(self, SPECS, _build, self._apply)
        v = self._params.values
        self._body = RigidBody(v['inertia'])
        self._d = v['disturbance']
        self._h = float(v['control_period'])
        self._h_ns = period_ns(self._h)
        self._lockstep = bool(v['lockstep'])
        # The state is what the plant publishes: sigma0 after one quaternion round trip
        # (shadow set, |sigma| <= 1), as in the headless simulator.
        self.sigma = wire_t(tuple(float(x) for x in v['sigma0']))
        self.omega = tuple(v['omega0'])
        self.k = 0                      # steps taken
        self.t0_ns = 0 if self._lockstep else None
        self._state_ns = 0              # time of the current state
        self.done = Future()
        self.counters = {'steps': 0, 'torque_timeouts': 0, 'stale_torques': 0,
                         'bad_torques': 0, 'republished': 0, 'unconnected': 0,
                         'late_ticks': 0, 'saturated': 0, 'repeated_torques': 0,
                         'startup_repeats': 0, 'ack_timeouts': 0, 'startup_waits': 0,
                         'diverged': 0}
        self.exit_status = 0            # the process's exit status (1: the state diverged)
        self._history = []              # (ns, sigma, omega) per state; u per step
        self._u_history = []
        # A plant that runs forever (duration 0) without a record_path keeps no history:
        # it would grow without bound (trajectory() is then empty).
        self._keep_history = self._wants_history(v)
        self._k0 = 0                    # step at which the history starts
        self._torque_age = RollingStats()   # real time: torque stamp -> its arrival
        self.timing = TimingRecord(v['timing_record_path'])
        self._u = self._zero = (0.0, 0.0, 0.0)
        self._u_rx = None               # monotonic time of the last torque (real time)
        self._last_pub = None           # monotonic time of the last state publication
        self._started = None            # monotonic time the initial state went out

        # lockstep: the pending state goes out again until the first torque answers it
        self.startup = StartupRepeater(self, self._send_state, self._lockstep, retry=True)
        self._state_msgs = ()           # (clock, attitude, rate) messages of the state
        pub = self.startup.create_publisher
        self._pub_att = pub(QuaternionStamped, 'truth/attitude', qos.LOOP)
        self._pub_rate = pub(Vector3Stamped, 'truth/angular_velocity', qos.LOOP)
        self._pub_clock = pub(ClockMsg, '/clock', qos.CLOCK) if self._lockstep else None
        # the published messages, filled in place for every state (publish serialises
        # them at once; no allocation per step)
        self._clock_msg = ClockMsg()
        self._att_msg = QuaternionStamped()
        self._att_msg.header.frame_id = 'inertial'
        self._rate_msg = Vector3Stamped()
        self._rate_msg.header.frame_id = 'body'
        # their parts, looked up once (the messages are filled in place, never replaced);
        # the three share one stamp object: one update stamps all of them (publish
        # serialises each message at once)
        stamp = self._att_msg.header.stamp
        self._rate_msg.header.stamp = self._clock_msg.clock = stamp
        self._parts = (stamp, self._att_msg.quaternion, self._rate_msg.vector)
        # reaction wheels (wheel_axes set): their state, wheels/state, cmd/wheel_torque
        self._wheels = None
        wheels = wheels_glue.array_of(v)
        if wheels is not None:
            self._wheels = wheels_glue.PlantWheels(self, wheels, v['inertia'], self.omega,
                                                   v['wheel_speeds0'],
                                                   3 if self._lockstep else 2)
            self._u = self._zero = self._wheels.zero
            self._sub_torque = self.create_subscription(
                wheels_glue.JointState, wheels_glue.COMMAND_TOPIC, self._on_wheel_torque,
                qos.reader(self._lockstep))
        else:
            self._sub_torque = self.create_subscription(Vector3Stamped, 'cmd/torque',
                                                        self._on_torque,
                                                        qos.reader(self._lockstep))
        # cmd/torque is checked first (NaN/Inf, stamps): lockstep, no torque newer than
        # the state; real time, at most one period + 0.1 s newer than the wall clock
        self.guard = (InputGuard(self, self._h, True, tolerance_ns=0,
                                 clock_ns=lambda: self._state_ns) if self._lockstep
                      else InputGuard(self, self._h, False))
        publish_periodically(self, self._diagnostics)
        self._gate = None               # lockstep: timer polling the start_subscribers gate
        self._ack_every = (ACK_EVERY if self._lockstep and v['start_subscribers'] > 0
                           else 0)
        # subscribes to the statuses before the initial state goes out
        self.summary = (SummaryCollector(self) if summary and v['summary'] and
                        v['duration'] > 0.0 else None)
        if self._lockstep:
            self.create_timer(min(0.05, v['torque_timeout'] / 4.0), self._watchdog,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            if v['start_subscribers'] > 0:
                self.get_logger().info('waiting for %d subscribers on %s' % (
                    v['start_subscribers'], self._pub_att.topic_name))
                self._gate = self.create_timer(
                    GATE_POLL_S, self._on_gate, clock=Clock(clock_type=ClockType.STEADY_TIME))
                self._on_gate()
            else:
                self._start()
        else:
            if v['start_subscribers'] > 0:
                self.get_logger().info('start_subscribers applies in lockstep only: '
                                       'ignored in real time')
            self.create_timer(self._h, self._on_tick)

    def _start(self):
        """Lockstep: publish the initial state; the loop answers it."""
        self._publish_state()
        self._started = time.monotonic()
        self.startup.sample()

    def _on_gate(self):
        """Lockstep start gate: start once both truth topics have start_subscribers readers."""
        if self._gate is None:
            return
        count = min(self._pub_att.get_subscription_count(),
                    self._pub_rate.get_subscription_count())
        if count < self._params.values['start_subscribers']:
            return
        self._gate.cancel()
        self.destroy_timer(self._gate)
        self._gate = None
        self.get_logger().info('%d subscribers on %s: starting at t=0' % (
            count, self._pub_att.topic_name))
        self._start()

    # -- parameters ---------------------------------------------------------------------
    def _wants_history(self, v):
        return bool(v['duration'] > 0.0 or v['record_path'])

    def _apply(self, v, changed):
        keep = self._wants_history(v)
        if keep != self._keep_history:  # duration or record_path switched on or off
            self._keep_history = keep
            self._history, self._u_history, self._k0 = [], [], self.k
            if keep and self.t0_ns is not None:
                self._history.append((self._state_ns, self.sigma, self.omega))
        if 'inertia' in changed:
            self._body = RigidBody(v['inertia'])
            if self._wheels is not None:
                self._wheels.rebuild(v['inertia'])
        self._d = v['disturbance']
        if self._done_reached() and not self.done.done():
            self._finish()

    # -- time ---------------------------------------------------------------------------
    @property
    def now_ns(self):
        """Time of the current state (integer ns)."""
        return self._state_ns

    def _done_reached(self):
        duration = self._params.values['duration']
        elapsed = (self._state_ns - (self.t0_ns or 0)) / 1e9
        return duration > 0.0 and elapsed >= duration - 0.5 * self._h

    # -- loop -----------------------------------------------------------------------
    def _on_wheel_torque(self, msg):
        """cmd/wheel_torque: checked (one finite effort per wheel), then as a torque."""
        if self.done.done():
            return
        self._on_checked(*self.guard.check_joint_ns(wheels_glue.COMMAND_TOPIC, msg, 'effort',
                                                    self._wheels.wheels.names))

    def _on_torque(self, msg):
        if self.done.done():
            return
        self._on_checked(*self.guard.check_ns('cmd/torque', msg))    # u: finite

    def _on_checked(self, verdict, ns, u):
        if not verdict:             # rejected (counted, throttled warning): last good u
            self.counters['bad_torques'] += 1
            return
        if not self._lockstep:
            if verdict == 'duplicate':  # the same command again: not a fresh one
                return
            self.timing.add(ns)
            self._torque_age.add(self.get_clock().now().nanoseconds - ns)
            self._u = u
            self._u_rx = time.monotonic()
            return
        if verdict == 'duplicate':      # the torque already applied, again
            self.counters['repeated_torques'] += 1
            return
        if ns != self._state_ns:
            self.counters['stale_torques'] += 1
            return
        self.timing.add(ns)
        self._step(u)

    def _on_tick(self):
        """
        Advance to the node clock's now with the latest torque held (real time).

        By the elapsed time, at most 5 control periods per tick: late ticks are counted.
        """
        if self.done.done():
            return
        now = self.get_clock().now().nanoseconds
        if self.t0_ns is None:          # first tick: t = 0 of the plant is now
            self.t0_ns = self._state_ns = now
            self._publish_state()
            return
        dt = (now - self._state_ns) / 1e9
        if dt <= 0.0:
            return
        if dt > 1.5 * self._h:
            self.counters['late_ticks'] += 1
        u = self._u
        if self._u_rx is None or \
                time.monotonic() - self._u_rx > self._params.values['torque_timeout']:
            u = self._zero
            if self._u_rx is None and self._sub_torque.get_publisher_count() == 0:
                self.counters['unconnected'] += 1     # no controller (yet)
            else:
                self.counters['torque_timeouts'] += 1
        self._step(u, min(dt, 5.0 * self._h), now)

    def _step(self, u, h=None, state_ns=None):
        """
        Hold u (+ d) over h and publish the new state.

        h defaults to the control period; the state is stamped state_ns (default: one
        period later).
        """
        v = self._params.values
        d = self._d
        if self._wheels is not None:    # u: the wheels' motor torque commands
            sigma, omega = self._wheels.step_t(
                self.sigma, self.omega, u, d, self._h if h is None else h, v['substeps'],
                self._keep_history)
            applied = self._wheels.body_torque()    # the body torque the wheels applied
        else:
            u, saturated = saturate_t(u, v['torque_limit'])   # actuator saturation (norm)
            if saturated:
                self.counters['saturated'] += 1
            applied = u
            sigma, omega = self._body.step_t(
                self.sigma, self.omega, (u[0] + d[0], u[1] + d[1], u[2] + d[2]),
                self._h if h is None else h, v['substeps'])
        if not math.isfinite(sigma[0] + sigma[1] + sigma[2] + omega[0] + omega[1]
                             + omega[2]):
            if self._wheels is not None and self._keep_history:
                self._wheels.u_history.pop()        # the step is not taken
            self._diverged()
            return
        if self._keep_history:
            self._u_history.append(applied)
        self.sigma, self.omega = sigma, omega
        self.k += 1
        self._state_ns = self._state_ns + self._h_ns if state_ns is None else state_ns
        self.guard.note_clock(self._state_ns)   # the newest time its stamp rule compares with
        self.counters['steps'] = self.k
        self._publish_state()
        if self.startup.active:        # the first torque has answered: start-up is over
            self.startup.stop()
        if self._done_reached():
            self._finish()

    def _publish_state(self):
        if self._ack_every and self.k and self.k % self._ack_every == 0:
            self._wait_acked()
        ns = self._state_ns
        att, rate = self._att_msg, self._rate_msg
        stamp, att_q, rate_v = self._parts
        set_stamp(stamp, ns)
        if self._pub_clock is not None:
            self._pub_clock.publish(self._clock_msg)
        sigma_to_quat_msg(self.sigma, att_q)
        vec_to_msg(self.omega, rate_v)
        keep = self._keep_history and len(self._history) == self.k - self._k0
        if keep:
            self._history.append((ns, self.sigma, self.omega))
        self._pub_att.publish(att)
        self._pub_rate.publish(rate)
        if self._wheels is not None:
            self._wheels.publish(stamp, self.omega, keep)
        self._last_pub = time.monotonic()
        self._state_msgs = (self._clock_msg if self._pub_clock is not None else None,
                            att, rate)

    def _wait_acked(self):
        """Wait until the truth readers have acknowledged every state published."""
        timeout = Duration(seconds=ACK_TIMEOUT_S)
        for pub in (self._pub_att, self._pub_rate):
            if not pub.wait_for_all_acked(timeout):
                self.counters['ack_timeouts'] += 1

    def _send_state(self, key):
        """
        Publish the pending state (and its /clock) again at start-up.

        On publisher ``key`` (0 attitude, 1 rate, 2 /clock), or (None) on all three.
        """
        self.counters['startup_repeats'] += 1
        c, att, rate = self._state_msgs
        if key in (None, 2) and c is not None:
            self._pub_clock.publish(c)
        if key in (None, 0):
            self._pub_att.publish(att)
        if key in (None, 1):
            self._pub_rate.publish(rate)
        if self._wheels is not None and key in (None, self._wheels.key):
            self._wheels.pub.publish(self._wheels.msg)

    def _watchdog(self):
        """
        Handle a lockstep period without a torque for the current state (torque_timeout).

        While the loop is not connected yet (no truth subscriber or no cmd/torque
        publisher) the plant just waits (counted as ``unconnected``: the start-up
        repeater hands the state to whoever joins); otherwise it counts a timeout, warns
        and publishes the state again.
        """
        if self.done.done() or self._last_pub is None:
            return
        now = time.monotonic()
        timeout = self._params.values['torque_timeout']
        if now - self._last_pub < timeout:
            return
        if self._pub_att.get_subscription_count() == 0 or \
                self._sub_torque.get_publisher_count() == 0:
            self.counters['unconnected'] += 1
            self._last_pub = now
            self.get_logger().info(
                'waiting for the loop at t=%.3f s: %s' % (
                    self.now_ns * 1e-9, 'no truth subscriber (estimator)'
                    if self._pub_att.get_subscription_count() == 0
                    else 'no cmd/torque publisher (controller)'),
                throttle_duration_sec=5.0)
            return
        self.counters['republished'] += 1
        if self.k == 0 and now - self._started < STARTUP_GRACE_S:
            self.counters['startup_waits'] += 1
            self.get_logger().info(
                'starting: no cmd/torque for the initial state (t=%.3f s) yet; publishing '
                'it again' % (self.now_ns * 1e-9), throttle_duration_sec=5.0)
        else:
            self.counters['torque_timeouts'] += 1
            self.get_logger().warning(
                'no cmd/torque stamped t=%.3f s within %.3g s (timeouts: %d); publishing '
                'the state again (is the controller active? `ros2 lifecycle get '
                '/controller`)' % (self.now_ns * 1e-9, timeout,
                                   self.counters['torque_timeouts']),
                throttle_duration_sec=5.0)
        self._publish_state()

    def _diverged(self):
        """
        End the run: the step from the current state gave a non-finite state.

        The loop diverged (e.g. in real time with ticks so late that the held torque
        destabilised it, or from an initial rate whose gyroscopic torque overflows). That
        state is not published (nor kept): the last one published stays the plant's
        state, the run ends as at its duration, and the process exits with status 1.
        """
        self.counters['diverged'] += 1
        self.exit_status = 1
        late = self.counters['late_ticks']
        self.get_logger().error(
            'the state went non-finite in the step from %s: the loop diverged%s; the '
            'plant stops (the last state published is its last finite one)' % (
                self._at(), '' if self._lockstep else ' (%d late ticks so far)' % late))
        self._finish('the run ends early')

    def _at(self):
        if self._lockstep:
            return time_text(self.now_ns, True)
        # plant time from its t = 0, and the ROS time
        return '%s (%s)' % (time_text(self.now_ns - self.t0_ns, True),
                            time_text(self.now_ns, False))

    def _finish(self, why='duration reached'):
        # the run is over: no torque is applied any more, and the controller sees that
        # nobody listens (its watchdog does not take the end of the run for a fault); the
        # subscription goes from a timer, not from within its own callback
        self._end_timer = self.create_timer(0.0, self._stop_listening,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info('%s at %s after %d steps' % (why, self._at(), self.k))
        self._write_record()
        self.done.set_result(self.now_ns)

    def _stop_listening(self):
        self.destroy_timer(self._end_timer)
        self.destroy_subscription(self._sub_torque)

    # -- output -------------------------------------------------------------------------
    def trajectory(self):
        """
        Return the trajectory as a dict of numpy arrays.

        t (N+1,), sigma (N+1, 3), omega (N+1, 3) of the states published, u (N, 3) of the
        torques held over each period (empty for a plant without duration and
        record_path, which keeps no history).
        """
        t = np.array([h[0] for h in self._history], dtype=np.int64)
        out = {
            't_ns': t,
            't': t / 1e9,
            'sigma': np.array([h[1] for h in self._history], dtype=float).reshape(-1, 3),
            'omega': np.array([h[2] for h in self._history], dtype=float).reshape(-1, 3),
            'u': np.array(self._u_history, dtype=float).reshape(-1, 3),
        }
        if self._wheels is not None:
            out.update(self._wheels.trajectory(np))
        return out

    def _write_record(self):
        path = self._params.values['record_path']
        if not path:
            return
        data = self.trajectory()
        data.update({k: np.int64(c) for k, c in self.counters.items()})
        if self._wheels is not None:
            data.update({k: np.int64(c) for k, c in self._wheels.counters().items()})
        tmp = path + '.tmp.npz'
        np.savez(tmp, **data)
        os.replace(tmp, path)

    def _diagnostics(self):
        values = dict(self.counters, t='%.6f' % (self.now_ns * 1e-9), done=self.done.done())
        values['torque_limit'] = self._params.values['torque_limit']
        values['saturation_time'] = self.counters['saturated'] * self._h
        inputs, recent = self.guard.diagnostic_values()
        values.update(inputs)
        values.update(self._torque_age.values('torque_age'))
        values['waiting_subscribers'] = self._gate is not None
        if self._wheels is not None:
            values.update(self._wheels.counters())
        level = WARN if self.counters['torque_timeouts'] or recent else OK
        message = 'done' if self.done.done() else (
            'waiting for subscribers' if self._gate is not None else 'stepping')
        return level, message, values

    def close(self):
        """
        Write the record if not yet done, and the timing record.

        Called once before the node is destroyed.
        """
        if not self.done.done():
            self._write_record()
        else:                       # the final state reaches the subscribers before exit
            for pub in (self._pub_att, self._pub_rate, self._pub_clock,
                        self._wheels and self._wheels.pub):
                if pub is not None and self.context.ok():
                    pub.wait_for_all_acked(Duration(seconds=1.0))
        self.timing.write()


def _until_done(nodes):
    plant = nodes[0]
    plant.done.add_done_callback(_ignore_stop_signals)
    return plant.summary.done if plant.summary is not None else plant.done


def _ignore_stop_signals(_):
    """
    Ignore SIGINT / SIGTERM from now on: the run is complete and the process exits.

    A launch shutting down on this exit, or a test stopping the processes once the
    record is written, must not turn exit status 0 into death by a signal.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def main(args=None):
    """Run the plant process; it exits (status 0) once the plant has reached its duration."""
    return run([lambda: Plant(summary=True)], args, until=_until_done)


if __name__ == '__main__':
    import sys
    sys.exit(main())
