"""
rosbag2 bags (MCAP storage) of the loop's topics, without ROS.

The package's one bag writer: the ``recorder`` node hands it the CDR bytes rclpy
received, the headless simulator (``python -m attitude_ftc.simulate --bag DIR``) hands it
the messages the ROS loop would have published. Either way the result is what
``ros2 bag record -s mcap`` writes: a folder with ``metadata.yaml`` (rosbag2 version 9,
``offered_qos_profiles`` per topic) and one ``.mcap`` file, so a headless run and a ROS
run open side by side in Foxglove or ``ros2 bag info``.

Why rosbags: it is maintained, pure Python (installs from PyPI like the rest of the
package, no rosbag2 C++ libraries), and writes rosbag2 version 9 metadata with MCAP
storage and the ROS 2 Jazzy message definitions and type hashes. The tests read the bags
back with mcap-ros2-support, an independent reader.

Bag timestamps (the MCAP log time): the header stamp of a stamped message, i.e. the time
of the state it carries (sim time in lockstep: k h for the k-th plant step), and the
clock value of a /clock message. That is the same in a lockstep ROS run and a headless
run, and does not depend on delivery order. A message without a header (the
controller's status) gets its receive time on the recorder's clock (sim time under
``use_sim_time``), as ``ros2 bag record`` stamps every message; so do the
controller's unstamped signals (std_msgs Float64 / Bool / String) and /diagnostics
(its header stamp is wall time, which would put it decades after a lockstep run's
sim-time messages and stretch the bag's duration accordingly).
"""
from dataclasses import dataclass
import os
import struct
import tempfile

import numpy as np

from .quaternion import from_mrp_t

#: rosbag2 metadata version written (the one of ROS 2 Jazzy)
VERSION = 9
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Topic:
    """
    One recorded topic.

    ``name`` as the nodes publish it (relative names take the namespace), ``msgtype`` the
    ROS 2 type name, ``stamped`` whether the message's std_msgs/Header stamp (or a
    rosgraph_msgs/Clock's clock) is the bag timestamp (else: the receive time).
    """

    name: str
    msgtype: str
    stamped: bool


QUAT = 'geometry_msgs/msg/QuaternionStamped'
VEC = 'geometry_msgs/msg/Vector3Stamped'
F64 = 'std_msgs/msg/Float64'
BOOL = 'std_msgs/msg/Bool'
JOINTS = 'sensor_msgs/msg/JointState'

#: Every topic the recorder knows: the loop, /clock, the controller's monitoring output,
#: /diagnostics. A new topic is one more row.
TOPICS = (
    Topic('truth/attitude', QUAT, True),
    Topic('truth/angular_velocity', VEC, True),
    Topic('estimate/attitude', QUAT, True),
    Topic('estimate/angular_velocity', VEC, True),
    Topic('reference/attitude', QUAT, True),
    Topic('reference/angular_velocity', VEC, True),
    Topic('reference/angular_acceleration', VEC, True),
    Topic('cmd/torque', VEC, True),
    # reaction wheels (attitude_ftc.nodes.wheels; none without wheel_axes)
    Topic('wheels/state', JOINTS, True),
    Topic('cmd/wheel_torque', JOINTS, True),
    Topic('/clock', 'rosgraph_msgs/msg/Clock', True),
    Topic('controller/status', 'std_msgs/msg/String', False),
    # the controller's plottable signals (attitude_ftc.nodes.signals)
    Topic('controller/mu', F64, False),
    Topic('controller/mu_dot', F64, False),
    Topic('controller/t_go', F64, False),
    Topic('controller/lyapunov', F64, False),
    Topic('controller/attitude_error_norm', F64, False),
    Topic('controller/rate_error_norm', F64, False),
    Topic('controller/torque_norm', F64, False),
    Topic('controller/saturated', BOOL, False),
    Topic('controller/mu_capped', BOOL, False),
    Topic('controller/attitude_error', VEC, True),
    Topic('controller/rate_error', VEC, True),
    Topic('controller/cap_reason', 'std_msgs/msg/String', False),
    # stamped on each node's wall clock (1 Hz, also while sim time is paused): at its
    # header stamp a lockstep bag (sim time from 0) would span decades
    Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', False),
)

TOPIC_NAMES = tuple(t.name for t in TOPICS)
BY_NAME = {t.name: t for t in TOPICS}


def absolute(name, namespace='/'):
    """Return the topic ``name`` resolved in ``namespace`` (no ~ or substitutions)."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def check_path(path):
    """
    Return why a bag cannot be written to ``path``, or '' if it can.

    A bag is a new folder: an existing non-empty folder or a file is refused. The folder
    (and missing parents) is made and a file tried in it, then what was made is removed
    again, so a path that cannot be written fails before a run, not after it.
    """
    if not path:
        return 'a bag path is required'
    if os.path.isdir(path):
        if os.listdir(path):
            return '%s exists and is not empty (a bag is written to a new folder)' % path
    elif os.path.lexists(path):
        return '%s exists and is not a folder' % path
    made = []
    folder = os.path.abspath(path)
    while not os.path.isdir(folder):
        if os.path.lexists(folder):
            return 'cannot write a bag to %s: %s is not a folder' % (path, folder)
        made.append(folder)
        folder = os.path.dirname(folder)
    try:
        for d in reversed(made):
            os.mkdir(d)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        return 'cannot write a bag to %s: %s' % (path, exc.strerror or exc)
    finally:
        for d in made:
            try:
                os.rmdir(d)
            except OSError:
                pass
    return ''


def header_stamp_ns(data):
    """
    Return the stamp (integer ns) of a CDR-serialised stamped message.

    The first field of a message with a std_msgs/Header (and of rosgraph_msgs/Clock) is
    a builtin_interfaces/Time: int32 sec, uint32 nanosec right after the 4-byte
    encapsulation header, in the byte order that header names.
    """
    order = '<' if data[1] & 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * NS_PER_S + nanosec


def qos(history, depth, reliability, durability, deadline_ns=0, lifespan_ns=0,
        liveliness=1, lease_ns=0, avoid_ros_namespace_conventions=False):
    """
    Return a rosbags Qos of an offered QoS profile.

    The policies as their rmw enum values (rclpy's HistoryPolicy etc. have the same
    values), the durations as integer ns.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def time(ns):
        return QosTime(*divmod(int(ns), NS_PER_S))

    return Qos(QosHistory(int(history)), int(depth), QosReliability(int(reliability)),
               QosDurability(int(durability)), time(deadline_ns), time(lifespan_ns),
               QosLiveliness(int(liveliness)), time(lease_ns),
               bool(avoid_ros_namespace_conventions))


def loop_qos():
    """
    Return the offered QoS of the loop's publishers: reliable, keep last, transient local.

    Depth 0, as the ROS graph reports a remote publisher's depth (so a headless bag and a
    recorded one say the same).
    """
    return qos(history=1, depth=0, reliability=1, durability=1)


class BagWriter:
    """
    A rosbag2 bag (version 9, MCAP) being written; topics are added as they appear.

    Raises ValueError (one line, :func:`check_path`) if ``path`` is not usable. Use
    :meth:`write_raw` for CDR bytes, :meth:`write` for rosbags message objects, then
    :meth:`close` (idempotent) to finish the MCAP file and write metadata.yaml.
    """

    def __init__(self, path):
        reason = check_path(path)
        if reason:
            raise ValueError(reason)
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        if os.path.isdir(path):         # empty: rosbags creates the folder itself
            os.rmdir(path)
        self.path = path
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(path, version=VERSION, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except OSError as exc:
            raise ValueError('cannot write a bag to %s: %s' % (path, exc.strerror or exc))
        self._connections = {}
        self.counts = {}                # topic -> messages written
        self.closed = False

    def has(self, topic):
        return topic in self._connections

    def add_topic(self, topic, msgtype, offered_qos=()):
        """Register ``topic`` (a resolved name) of ``msgtype`` with its offered QoS."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=list(offered_qos))
        self.counts[topic] = 0

    def write_raw(self, topic, timestamp_ns, data):
        """Append CDR bytes (with their encapsulation header) at ``timestamp_ns``."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def write(self, topic, timestamp_ns, msg):
        """Serialise a rosbags message object and append it."""
        conn = self._connections[topic]
        self.write_raw(topic, timestamp_ns, self.typestore.serialize_cdr(msg, conn.msgtype))

    def close(self):
        """Finish the bag (MCAP summary, metadata.yaml); later calls do nothing."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def summary(self):
        """One line: the bag's path and the messages per topic."""
        total = sum(self.counts.values())
        per = ', '.join('%s %d' % kv for kv in self.counts.items()) or 'no topics'
        return 'bag %s: %d messages (%s)' % (self.path, total, per)


class EstimateTap:
    """
    The estimator seam of the headless loop, keeping what it hands the controller.

    Wraps ``inner`` (an object with ``estimate_t``, or None for perfect measurements:
    the values pass through unchanged, exactly as without an estimator); ``samples``
    are the (sigma, omega) estimates in sample order, what the ROS estimator publishes.
    """

    def __init__(self, inner=None):
        self.inner = inner
        self.samples = []

    def estimate_t(self, t, sigma, omega):
        if self.inner is not None:
            sigma, omega = self.inner.estimate_t(t, sigma, omega)
        self.samples.append((sigma, omega))
        return sigma, omega


def _stamp_of(types, ns):
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def write_run(path, result, estimates, reference=None, namespace='/'):
    """
    Write a headless sampled run as the ROS loop in lockstep would have published it.

    ``result`` a sampled :class:`attitude_ftc.simulate.Result`, ``estimates`` the
    :class:`EstimateTap` samples of that run, ``reference`` a fresh reference of the
    scenario (``attitude_ftc.simulate.reference_of``) or None. Sample k is stamped
    k h (integer ns, as the plant counts): /clock, truth/*, estimate/*, reference/* and
    cmd/torque (the torque computed from that sample, stamped with it); with reaction
    wheels also wheels/state (the speeds of sample k, the motor torques applied over the
    step that ended at it, zero at k = 0) and cmd/wheel_torque (the motor torques
    allocated from sample k's torque and speeds: the ones the plant holds over the next
    step, and at the last sample the ones the controller publishes there). Returns the
    :class:`BagWriter` (closed).
    """
    h_ns = int(round(result.scenario.h * NS_PER_S))
    bag = BagWriter(path)
    try:
        _write_samples(bag, result, estimates, reference, namespace, h_ns)
    finally:
        bag.close()
    return bag


def _write_samples(bag, result, estimates, reference, namespace, h_ns):
    ts = bag.typestore.types
    header = ts['std_msgs/msg/Header']
    quat_stamped, quat = ts[QUAT], ts['geometry_msgs/msg/Quaternion']
    vec_stamped, vec = ts[VEC], ts['geometry_msgs/msg/Vector3']
    clock = ts['rosgraph_msgs/msg/Clock']
    names = ['/clock', 'truth/attitude', 'truth/angular_velocity', 'estimate/attitude',
             'estimate/angular_velocity']
    if reference is not None:
        names += ['reference/attitude', 'reference/angular_velocity',
                  'reference/angular_acceleration']
    names.append('cmd/torque')
    wh = result.wheels
    if wh is not None:
        names += ['wheels/state', 'cmd/wheel_torque']
        joints = ts[JOINTS]
        commands = _wheel_commands(result)
    topic = {n: absolute(n, namespace) for n in names}
    for n in names:
        bag.add_topic(topic[n], BY_NAME[n].msgtype, [loop_qos()])

    def attitude(stamp, frame, sigma):
        x, y, z, w = from_mrp_t((float(sigma[0]), float(sigma[1]), float(sigma[2])))
        return quat_stamped(header=header(stamp=stamp, frame_id=frame),
                            quaternion=quat(x=x, y=y, z=z, w=w))

    def vector(stamp, frame, v):
        return vec_stamped(header=header(stamp=stamp, frame_id=frame),
                           vector=vec(x=float(v[0]), y=float(v[1]), z=float(v[2])))

    h = result.scenario.h
    for k in range(len(result.t)):
        ns = k * h_ns
        stamp = _stamp_of(ts, ns)
        bag.write(topic['/clock'], ns, clock(clock=stamp))
        bag.write(topic['truth/attitude'], ns, attitude(stamp, 'inertial', result.sigma[k]))
        bag.write(topic['truth/angular_velocity'], ns, vector(stamp, 'body', result.omega[k]))
        if k < len(estimates):
            s_est, w_est = estimates[k]
            bag.write(topic['estimate/attitude'], ns, attitude(stamp, 'inertial', s_est))
            bag.write(topic['estimate/angular_velocity'], ns, vector(stamp, 'body', w_est))
        if reference is not None:
            sd, wd, wdd = reference.state_t(k * h)
            bag.write(topic['reference/attitude'], ns, attitude(stamp, 'inertial', sd))
            bag.write(topic['reference/angular_velocity'], ns,
                      vector(stamp, 'reference', wd))
            bag.write(topic['reference/angular_acceleration'], ns,
                      vector(stamp, 'reference', wdd))
        bag.write(topic['cmd/torque'], ns, vector(stamp, 'body', result.u[k]))
        if wh is not None:
            applied = wh.torque[k - 1] if k > 0 else np.zeros(len(wh.names))
            bag.write(topic['wheels/state'], ns, joints(
                header=header(stamp=stamp, frame_id='body'), name=list(wh.names),
                position=np.zeros(0), velocity=wh.speeds[k], effort=applied))
            bag.write(topic['cmd/wheel_torque'], ns, joints(
                header=header(stamp=stamp, frame_id='body'), name=list(wh.names),
                position=np.zeros(0), velocity=np.zeros(0), effort=commands[k]))


def _wheel_commands(result):
    """
    Return the motor torque commands of every sample of a wheel run (samples x wheels).

    The run's own commands for the samples it stepped from; at the last sample, which
    ends the run, the allocation of that sample's torque over its wheel speeds, as the
    controller node computes and publishes it (:meth:`Allocator.allocate_t` is a pure
    function of the two, apart from its counters).
    """
    from .allocation import Allocator
    wh = result.wheels
    out = np.array(wh.command, dtype=float)
    last = len(result.t) - 1
    out[last] = Allocator(wh.wheels).allocate_t(
        tuple(float(x) for x in result.u[last]),
        tuple(float(x) for x in wh.speeds[last])).u_s
    return out
