"""
``reference``: the desired trajectory for tracking (Eq. 54) or a constant target.

Publishes reference/attitude (QuaternionStamped, desired frame w.r.t. inertial),
reference/angular_velocity (Vector3Stamped, rad/s, desired frame) and
reference/angular_acceleration (Vector3Stamped, rad/s^2, desired frame), all stamped
with the time they describe.

hold = false: the torque-free rigid body of Eq. 54 from sigma_d0, omega_d0 (the core's
TorqueFreeReference on the control-period grid). hold = true: the constant target
sigma_d0 with zero rate and acceleration (attitude hold / slew to an arbitrary
set-point with the controller in 'track' mode). slew_time T > 0: the planner's
rest-to-rest eigen-axis slew from sigma_d0 to sigma = 0 in T seconds (the core's
SlewReference, :mod:`attitude_ftc.plan`; it holds 0 after T), e.g. config/rw_slew.yaml.

Reference time is the time since the first tick: in lockstep the first /clock sample
(t = 0 of the plant), in real time the first timer tick.

lockstep = true: one reference per /clock tick (a repeated tick gets the same messages
again; the first reference also goes out again to subscriptions matched after it was
published, until the next tick: ``startup_repeats``, see :mod:`.startup`).
lockstep = false: a timer every control period on the node clock.
"""
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from . import qos
from .conversions import ns_to_stamp, sigma_to_quat_msg, vec_to_msg
from .defaults import DEFAULTS
from .diagnostics import OK, publish_periodically, WARN
from .entry import run
from .input_guard import InputGuard
from .params import (control_period_spec, inertia_spec, INF, lockstep_spec, node_options,
                     ParamGlue, Spec)
from .startup import StartupRepeater
from ..plan import SlewReference
from ..reference import HoldReference, TorqueFreeReference

_D = DEFAULTS['reference']

SPECS = [
    inertia_spec(_D['inertia'], 'of the reference body in Eq. 54'),
    Spec('sigma_d0', _D['sigma_d0'],
         'Desired attitude at reference time 0 (MRP of the desired frame w.r.t. inertial), '
         'or the constant target when hold = true', length=3),
    Spec('omega_d0', _D['omega_d0'],
         'Desired angular velocity at reference time 0 (rad/s, desired frame); ignored '
         'when hold = true', length=3),
    Spec('hold', _D['hold'],
         'true: constant target sigma_d0 (zero rate); false: torque-free motion of Eq. 54'),
    control_period_spec(_D['control_period'], 'the grid step of the reference integration '
                        'and the real-time publication period'),
    Spec('substeps', _D['substeps'], 'RK4 sub-steps per grid step', range=(1, 100000)),
    Spec('slew_time', 0.0,
         'Slew time T (s) > 0: the planned eigen-axis slew from sigma_d0 to sigma = 0 in T '
         '(python -m attitude_ftc.plan; overrides hold); 0 = none', range=(0.0, INF)),
    lockstep_spec(_D['lockstep'], 'true: one reference per /clock tick (sim time); false: '
                  'timer every control_period'),
]


def _build(v):
    if v.get('slew_time', 0.0) > 0.0:
        return SlewReference(v['sigma_d0'], v['slew_time'], v['control_period'])
    if v['hold']:
        return HoldReference(v['sigma_d0'])
    return TorqueFreeReference(v['inertia'], v['sigma_d0'], v['omega_d0'],
                               h=v['control_period'], substeps=v['substeps'])


# Topics of the node (name as created, type, pub/sub, QoS profile in nodes/qos.py or
# (lockstep, real time) profiles, when, meaning); test_reference_doc.py checks them
# against the live node, docs/REFERENCE.md is generated from them.
TOPICS = (
    ('reference/attitude', 'geometry_msgs/msg/QuaternionStamped', 'pub', 'LOOP', '',
     'desired attitude of the desired frame w.r.t. the inertial frame'),
    ('reference/angular_velocity', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'LOOP', '',
     'desired angular velocity (rad/s, desired frame)'),
    ('reference/angular_acceleration', 'geometry_msgs/msg/Vector3Stamped', 'pub', 'LOOP',
     '', 'desired angular acceleration (rad/s^2, desired frame)'),
    ('/clock', 'rosgraph_msgs/msg/Clock', 'sub', 'INPUT', 'lockstep',
     'one reference per sim-time tick'),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'pub', 'MONITOR', '',
     'level, message and counters, 1 Hz wall time'),
)


class Reference(Node):
    """kwargs go to rclpy.node.Node (context, parameter_overrides, cli_args, ...)."""

    def __init__(self, **kwargs):
        super().__init__('reference', **node_options(kwargs))
        self._params = ParamGlue(self, SPECS, _build, self._apply)
        v = self._params.values
        self._ref = _build(v)
        self._lockstep = v['lockstep']
        self._epoch = None
        self._last = None               # (ns, messages)
        self.counters = {'published': 0, 'repeated': 0, 'out_of_order': 0,
                         'startup_repeats': 0}
        # lockstep: the first reference goes out again to controllers matched after it
        self.startup = StartupRepeater(self, self._send_last, self._lockstep)
        pub = self.startup.create_publisher
        self._pub_att = pub(QuaternionStamped, 'reference/attitude', qos.LOOP)
        self._pub_rate = pub(Vector3Stamped, 'reference/angular_velocity', qos.LOOP)
        self._pub_acc = pub(Vector3Stamped, 'reference/angular_acceleration', qos.LOOP)
        # /clock stamps are checked first (invalid nanosec, older than the last one)
        self.guard = InputGuard(self, v['control_period'], self._lockstep,
                                clock_ns=lambda: None)
        if self._lockstep:
            self.create_subscription(ClockMsg, '/clock', self._on_clock,
                                     qos.reader(self._lockstep))
        else:
            self.create_timer(v['control_period'],
                              lambda: self._tick(self.get_clock().now().nanoseconds))
        publish_periodically(self, self._diagnostics)

    def _apply(self, v, changed):
        self._ref = _build(v)
        self._last = None
        self.get_logger().info('reference restarted (%s)' % (
            'slew' if v['slew_time'] > 0.0 else 'hold' if v['hold'] else 'torque-free'))

    def reference_time(self, ns):
        """Return the reference time (s) of stamp ns (the core snaps it to its grid of h)."""
        if self._epoch is None:
            self._epoch = ns
        return (ns - self._epoch) / 1e9

    def _on_clock(self, msg):
        ok, ns, _ = self.guard.check_stamp('/clock', msg.clock)
        if ok:
            self._tick(ns)

    def _tick(self, ns):
        if self._last is not None:
            if ns == self._last[0]:
                self.counters['repeated'] += 1
                for pub, m in zip((self._pub_att, self._pub_rate, self._pub_acc),
                                  self._last[1]):
                    pub.publish(m)
                return
            if ns < self._last[0]:
                self.counters['out_of_order'] += 1
                return
        sigma_d, omega_d, omega_d_dot = self._ref.state_t(self.reference_time(ns))
        stamp = ns_to_stamp(ns)
        att = QuaternionStamped()
        att.header.stamp = stamp
        att.header.frame_id = 'inertial'
        sigma_to_quat_msg(sigma_d, att.quaternion)
        rate = Vector3Stamped()
        rate.header.stamp = stamp
        rate.header.frame_id = 'reference'
        vec_to_msg(omega_d, rate.vector)
        acc = Vector3Stamped()
        acc.header.stamp = stamp
        acc.header.frame_id = 'reference'
        vec_to_msg(omega_d_dot, acc.vector)
        self._last = (ns, (att, rate, acc))
        self.counters['published'] += 1
        self._pub_att.publish(att)
        self._pub_rate.publish(rate)
        self._pub_acc.publish(acc)
        if self.startup.active:
            self.startup.sample()

    def _send_last(self, key):
        """Publish the first reference again on publisher ``key`` (0-2; None: all)."""
        if self._last is None:          # restarted by a parameter change meanwhile
            return
        self.counters['startup_repeats'] += 1
        for i, (pub, m) in enumerate(zip((self._pub_att, self._pub_rate, self._pub_acc),
                                         self._last[1])):
            if key is None or key == i:
                pub.publish(m)

    def _diagnostics(self):
        inputs, recent = self.guard.diagnostic_values()
        return (WARN if recent else OK,
                'rejected %d malformed inputs in the last period' % recent if recent
                else 'running', dict(self.counters, hold=self._params.values['hold'],
                                     **inputs))


def main(args=None):
    return run([Reference], args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
