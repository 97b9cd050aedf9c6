"""
``recorder``: a rosbag2 bag (MCAP) of the loop's topics, written by the core's bag writer.

    ros2 run attitude_ftc recorder --ros-args -p path:=run1 [-p use_sim_time:=true]

writes the folder ``run1`` (metadata.yaml + run1.mcap, as ``ros2 bag record -s mcap``
does) with every topic of :data:`attitude_ftc.bag.TOPICS` (``topics`` selects some):
truth/*, estimate/*, reference/*, cmd/torque, /clock, controller/status, /diagnostics.
Relative names take the node's namespace. The CDR bytes rclpy receives go into the bag
as they are (``raw=True`` subscriptions: no deserialise / serialise round trip); a
topic enters the bag with its first message, with the QoS its publishers offer.

Subscriptions are RELIABLE, VOLATILE, KEEP_LAST 1000: compatible with transient-local
and volatile publishers, and a short stall of this process loses nothing.

Bag timestamps: the header stamp (see :mod:`attitude_ftc.bag`), the receive time on the
node clock for messages without a header.

The bag is closed (metadata.yaml written) and the process exits with status 0 on
SIGINT / SIGTERM, and once the node ``until_node`` (default ``plant``, in the same
namespace) that was in the graph has left it: the plant process exits when it reaches
its duration. Then the recorder waits until no message has arrived for ``linger``
seconds (the last estimate and torque), at most 10 s. At exit it prints one line:
the path and the messages per topic. An unusable ``path`` (missing, an existing
non-empty folder, not writable) is one line on stderr and exit status 2.
"""
import importlib
import time

from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

from . import qos
from .entry import run
from .params import ParamGlue, Spec, StartupError
from .. import bag as bag_mod

#: the longest wait for the last messages once the plant has left (s, wall time)
MAX_LINGER = 10.0


class _StringArraySpec(Spec):
    """A string-array parameter (``Spec`` types arrays of doubles only)."""

    @property
    def type(self):  # noqa: A003 (the name Spec uses)
        return ParameterType.PARAMETER_STRING_ARRAY

    def constraints(self):
        return 'names from: ' + ', '.join(bag_mod.TOPIC_NAMES)

    def normalize(self, value):
        return tuple(str(x) for x in value)


SPECS = [
    Spec('path', '',
         'Folder of the bag to write (rosbag2, MCAP storage); required. It must not exist, '
         'or be an empty folder. Start-up only', read_only=True),
    _StringArraySpec('topics', bag_mod.TOPIC_NAMES,
                     'Topics to record (names as the nodes publish them: relative ones take '
                     'the namespace); default all. Start-up only', read_only=True),
    Spec('until_node', 'plant',
         'Close the bag and exit once this node (same namespace), after it was seen in '
         'the graph, has left it (the plant exits at its duration); empty: record until '
         'SIGINT / SIGTERM. Start-up only', read_only=True),
    Spec('linger', 0.5,
         'After until_node left: close once no message arrived for this long (s, wall '
         'time; at most %g s in all)' % MAX_LINGER, range=(0.0, MAX_LINGER)),
]


def _build(v):
    if not v['path']:
        raise ValueError('parameter path is required: the folder of the bag to write, '
                         'e.g. -p path:=run1')
    unknown = [t for t in v['topics'] if t not in bag_mod.BY_NAME]
    if unknown:
        raise ValueError('unknown topics %s; known: %s' % (
            ', '.join(unknown), ', '.join(bag_mod.TOPIC_NAMES)))
    if not v['topics']:
        raise ValueError('topics is empty: nothing to record')
    return v


def _message_class(msgtype):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module('%s.%s' % (pkg, kind)), name)


def _offered(info):
    """Return the rosbags Qos of a publisher's TopicEndpointInfo."""
    p = info.qos_profile
    return bag_mod.qos(p.history.value, p.depth, p.reliability.value, p.durability.value,
                       p.deadline.nanoseconds, p.lifespan.nanoseconds, p.liveliness.value,
                       p.liveliness_lease_duration.nanoseconds,
                       p.avoid_ros_namespace_conventions)


class Recorder(Node):
    """The bag recorder node. kwargs go to rclpy.node.Node (context, namespace, ...)."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self._params = ParamGlue(self, SPECS, _build, lambda v, changed: None)
        v = self._params.values
        try:
            self.bag = bag_mod.BagWriter(v['path'])
        except ValueError as exc:
            raise StartupError('path: %s' % exc) from None
        self.done = Future()
        self._seen = False              # until_node was in the graph
        self._left = None               # monotonic time it was found gone
        self._last_rx = time.monotonic()
        self._subs = []
        for name in v['topics']:
            topic = bag_mod.BY_NAME[name]
            sub = self.create_subscription(
                _message_class(topic.msgtype), name,
                lambda data, t=topic, s=len(self._subs): self._on_message(t, s, data),
                qos.RECORD, raw=True)
            self._subs.append(sub)
        self.create_timer(0.1, self._watch, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_message(self, topic, index, data):
        if self.bag.closed:
            return
        self._last_rx = time.monotonic()
        name = self._subs[index].topic_name
        if not self.bag.has(name):
            self.bag.add_topic(name, topic.msgtype, [
                _offered(i) for i in self.get_publishers_info_by_topic(name)])
        if topic.stamped:
            ns = bag_mod.header_stamp_ns(data)
        else:
            ns = self.get_clock().now().nanoseconds
        self.bag.write_raw(name, ns, data)

    def _watch(self):
        until = self._params.values['until_node']
        if not until or self.done.done():
            return
        now = time.monotonic()
        if self._left is None:
            present = (until, self.get_namespace()) in self.get_node_names_and_namespaces()
            if present:
                self._seen = True
            elif self._seen:
                self._left = now
                self.get_logger().info('%s left the graph: closing the bag' % until)
            return
        linger = self._params.values['linger']
        if now - self._last_rx >= linger and now - self._left >= linger or \
                now - self._left >= MAX_LINGER:
            self.done.set_result(True)

    def close(self):
        """Close the bag and print its summary (once, before the node is destroyed)."""
        self.bag.close()
        print('recorder: %s' % self.bag.summary(), flush=True)


def _until_done(nodes):
    return nodes[0].done


def main(args=None):
    return run([Recorder], args, until=_until_done)


if __name__ == '__main__':
    import sys
    sys.exit(main())
