"""
The messaging floor of the lockstep loop: three bare nodes, the loop's messages, no math.

The same topology as plant -> estimator -> controller -> plant: per 10 ms step the
plant publishes /clock, truth/attitude (QuaternionStamped) and truth/angular_velocity
(Vector3Stamped); the estimator pairs the two by stamp and publishes estimate/attitude
and estimate/angular_velocity; the controller pairs those and publishes cmd/torque
(Vector3Stamped); a torque stamped with the current step starts the next one. Same
QoS (the package's loop profiles and reader queues), ``use_sim_time`` on every node as
in the package's params files (each node's time source takes /clock), rclpy's
EventsExecutor from attitude_ftc.nodes.entry.make_executor. The messages carry zeros
and the step's stamp: nothing is computed, converted or checked, and every node fills
its published messages in place (no allocation per step), as the package's nodes do.

In one process: :func:`make_nodes` (the bench puts them on one executor). Separate
processes: ``python bench/floor_chain.py {plant,estimator,controller} [--steps N]
[--record OUT.npz] --ros-args ...``; the plant writes the CLOCK_MONOTONIC time of every
accepted torque to OUT.npz and exits after N steps.
"""
import argparse
import os
import sys
import time

import benchlib  # noqa: F401  (puts the repository on sys.path)
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from attitude_ftc.nodes import qos  # noqa: I100 (after benchlib: the repository path)

H_NS = 10_000_000
NS_PER_S = 1_000_000_000
SIM_TIME = [Parameter('use_sim_time', value=True)]
READER = qos.reader(lockstep=True)      # the package's lockstep subscriptions


class FloorPlant(Node):
    """Publish /clock and the truth pair; the next step on each matching torque."""

    def __init__(self, steps, **kwargs):
        super().__init__('floor_plant', parameter_overrides=SIM_TIME, **kwargs)
        self.steps = steps
        self.k = 0
        self._ns = 0
        self.done = Future()
        self.mono = []                  # CLOCK_MONOTONIC ns of every accepted torque
        self._clock, self._att, self._rate = ClockMsg(), QuaternionStamped(), Vector3Stamped()
        self._att.quaternion.w = 1.0
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
        self._pub_att = self.create_publisher(QuaternionStamped, 'truth/attitude', qos.LOOP)
        self._pub_rate = self.create_publisher(Vector3Stamped, 'truth/angular_velocity',
                                               qos.LOOP)
        self.create_subscription(Vector3Stamped, 'cmd/torque', self._on_torque,
                                 READER)
        # as the package's plant: a steady-clock watchdog publishes the state again if no
        # torque came within 0.5 s (start-up in any order)
        self._last_pub = 0.0
        self.create_timer(0.05, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish()

    def _watchdog(self):
        if not self.done.done() and time.monotonic() - self._last_pub > 0.5:
            self._publish()

    def _publish(self):
        self._last_pub = time.monotonic()
        sec, nanosec = divmod(self._ns, NS_PER_S)
        for stamp in (self._clock.clock, self._att.header.stamp, self._rate.header.stamp):
            stamp.sec, stamp.nanosec = sec, nanosec
        self._pub_clock.publish(self._clock)
        self._pub_att.publish(self._att)
        self._pub_rate.publish(self._rate)

    def _on_torque(self, msg):
        s = msg.header.stamp
        if self.done.done() or s.sec * NS_PER_S + s.nanosec != self._ns:
            return
        self.mono.append(time.monotonic_ns())
        self.k += 1
        self._ns += H_NS
        self._publish()
        if self.k >= self.steps:
            self.done.set_result(self.k)


class _Pair(Node):
    """Subscribe prefix/attitude + prefix/angular_velocity; on_pair(stamp) per stamp."""

    def __init__(self, name, prefix, **kwargs):
        super().__init__(name, parameter_overrides=SIM_TIME, **kwargs)
        self._got = [None, None]
        for i, (typ, topic) in enumerate(((QuaternionStamped, 'attitude'),
                                          (Vector3Stamped, 'angular_velocity'))):
            def cb(m, i=i):
                s = m.header.stamp
                key = (s.sec, s.nanosec)
                self._got[i] = key
                if self._got[1 - i] == key:
                    self.on_pair(s)

            self.create_subscription(typ, prefix + '/' + topic, cb, READER)


class FloorEstimator(_Pair):
    """Pass the truth pair's stamp on as an estimate pair."""

    def __init__(self, **kwargs):
        super().__init__('floor_estimator', 'truth', **kwargs)
        self._pub_att = self.create_publisher(QuaternionStamped, 'estimate/attitude',
                                              qos.LOOP)
        self._pub_rate = self.create_publisher(Vector3Stamped, 'estimate/angular_velocity',
                                               qos.LOOP)
        self._att, self._rate = QuaternionStamped(), Vector3Stamped()
        self._att.quaternion.w = 1.0

    def on_pair(self, stamp):
        self._att.header.stamp = stamp
        self._rate.header.stamp = stamp
        self._pub_att.publish(self._att)
        self._pub_rate.publish(self._rate)


class FloorController(_Pair):
    """Answer each estimate pair with a zero torque of its stamp."""

    def __init__(self, **kwargs):
        super().__init__('floor_controller', 'estimate', **kwargs)
        self._pub_u = self.create_publisher(Vector3Stamped, 'cmd/torque', qos.LOOP)
        self._u = Vector3Stamped()

    def on_pair(self, stamp):
        self._u.header.stamp = stamp
        self._pub_u.publish(self._u)


def make_nodes(steps, **kwargs):
    """Estimator, controller, plant (the plant last: it starts the loop)."""
    return [FloorEstimator(**kwargs), FloorController(**kwargs), FloorPlant(steps, **kwargs)]


def rtf(mono_ns, h=H_NS * 1e-9):
    """Real-time factor from the first to the last accepted torque."""
    return (len(mono_ns) - 1) * h / ((mono_ns[-1] - mono_ns[0]) * 1e-9)


def main():
    import rclpy

    from attitude_ftc.nodes.entry import make_executor, spin
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('node', choices=('plant', 'estimator', 'controller'))
    ap.add_argument('--steps', type=int, default=3000)
    ap.add_argument('--record', default='')
    argv = rclpy.utilities.remove_ros_args(sys.argv)[1:]
    a = ap.parse_args(argv)
    rclpy.init(args=sys.argv)
    ex = make_executor()
    node = {'plant': lambda: FloorPlant(a.steps), 'estimator': FloorEstimator,
            'controller': FloorController}[a.node]()
    ex.add_node(node)
    try:
        spin(ex, node.done if a.node == 'plant' else None)
    except KeyboardInterrupt:
        pass
    finally:
        if a.node == 'plant' and a.record:
            tmp = a.record + '.tmp.npz'
            np.savez(tmp, monotonic_ns=np.array(node.mono, dtype=np.int64))
            os.replace(tmp, a.record)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
