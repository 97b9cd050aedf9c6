"""
``recorder``: a rosbag2 bag (MCAP) of the loop's topics, written by the core's bag writer.

    ros2 run attitude_ftc recorder --ros-args -p path:=run1 [-p use_sim_time:=true]

writes the folder ``run1`` (metadata.yaml + run1.mcap, as ``ros2 bag record -s mcap``
does) with every topic of :data:`attitude_ftc.bag.TOPICS` (``topics`` selects some):
truth/*, estimate/*, reference/*, cmd/torque, wheels/state and cmd/wheel_torque (a
reaction-wheel loop), /clock, controller/status and the controller's signal topics,
/diagnostics.
Relative names take the node's namespace. The CDR bytes rclpy receives go into the bag
as they are (``raw=True`` subscriptions: no deserialise / serialise round trip); a
topic enters the bag with its first message, with the QoS its publishers offer.

Subscriptions are RELIABLE, VOLATILE, KEEP_LAST 10000 (:data:`QUEUE`). The recorder has
what is published after it matched a publisher (as ``ros2 bag record``). With
``wait_for`` (topics), it subscribes to every recorded topic but truth/attitude at once,
and to truth/attitude only when each ``wait_for`` topic has a matched publisher (the
subscriptions' publisher counts, polled on the steady clock; logged once): a lockstep
plant with ``start_subscribers`` counting the recorder publishes its initial state only
then, so the bag has the run from t = 0 (the launch file's ``record:=`` does this).
The ``wait_for`` topics and truth/attitude are then read TRANSIENT_LOCAL
(:data:`QUEUE_HISTORY`): they are the loop's own publishers, which keep a history
(``qos.LOOP_HISTORY``), so a publisher that matches the recorder's reader a little later
than the reader matched it still delivers what it published meanwhile (a VOLATILE
reader would miss it). A VOLATILE publisher on such a topic is incompatible with it:
``wait_for`` is for a loop of this package's nodes.

Bag timestamps: the header stamp (see :mod:`attitude_ftc.bag`), the receive time on the
node clock for messages without a header and for /diagnostics (wall-clock stamps).

The bag is closed (metadata.yaml written) and the process exits with status 0 on
SIGINT / SIGTERM, and once the publishers of ``until_topic`` (default truth/attitude:
the plant, whose process exits when it reaches its duration), after there were some,
are all gone (the subscription's matched publisher count, not the graph's node list,
which can lag and flicker). Then the recorder waits until no loop message (any but
/diagnostics) has been received for ``linger`` seconds (the last estimate and torque,
and any backlog), at most 60 s. At exit it prints one line: the path and the messages
per topic (and it logs each change of a topic's matched publishers). An unusable
``path`` (missing, an existing non-empty folder, not writable) is one line on stderr and
exit status 2.
"""
import importlib
import time

from rcl_interfaces.msg import ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.task import Future

from .entry import run
from .params import ParamGlue, Spec, StartupError
from .. import bag as bag_mod

#: the longest wait for the last messages once the plant has left (s, wall time): a
#: safety net should something keep publishing; a backlog drains well within it
MAX_LINGER = 60.0
#: The reader queue: reliable volatile (compatible with transient-local and volatile
#: publishers) and deep enough for 100 s of the loop at 100 Hz, should this process fall
#: behind a lockstep loop running many times faster than real time.
QUEUE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
#: The ``wait_for`` topics' and truth/attitude's, when gated: the same, TRANSIENT_LOCAL.
QUEUE_HISTORY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


# Topics of the node, in the nodes' TOPICS format (name as created, type, pub/sub, QoS
# profile, when, meaning): every row of the bag's table, subscribed (docs/REFERENCE.md).
TOPICS = tuple((t.name, t.msgtype, 'sub', 'recorder.QUEUE', '',
                'recorded; bag timestamp: %s' % ('header stamp' if t.stamped
                                                 else 'receive time'))
               for t in bag_mod.TOPICS)


#: the topic whose subscription waits for the ``wait_for`` topics: a gated lockstep plant
#: counts its readers (start_subscribers) before it publishes the initial state
GATED = 'truth/attitude'


class _StringArraySpec(Spec):
    """A string-array parameter (``Spec`` types arrays of doubles only)."""

    @property
    def type(self):  # noqa: A003 (the name Spec uses)
        return ParameterType.PARAMETER_STRING_ARRAY

    def constraints(self):
        return 'names from: ' + ', '.join(bag_mod.TOPIC_NAMES)

    def normalize(self, value):
        return tuple(str(x) for x in value)


class _TopicListSpec(_StringArraySpec):
    """
    A string-array parameter whose default is empty.

    rclpy types an empty list as a byte array, which a string array then does not
    override: the descriptor allows dynamic typing, and :meth:`check` requires strings.
    """

    def constraints(self):
        return 'names of recorded topics (of topics), but %s' % GATED

    def descriptor(self, extra=''):
        d = super().descriptor(extra)
        d.dynamic_typing = True
        return d

    def normalize(self, value):
        if isinstance(value, (list, tuple)) and all(isinstance(x, str) for x in value):
            return tuple(value)
        return value                    # not a list of strings: check() rejects it

    def check(self, value):
        if not isinstance(value, tuple):
            return '%s must be a list of topic names, got %r' % (self.name, value)
        return ''


SPECS = [
    Spec('path', '',
         'Folder of the bag to write (rosbag2, MCAP storage); required. It must not exist, '
         'or be an empty folder. Start-up only', read_only=True),
    _StringArraySpec('topics', bag_mod.TOPIC_NAMES,
                     'Topics to record (names as the nodes publish them: relative ones take '
                     'the namespace); default all. Start-up only', read_only=True),
    Spec('until_topic', 'truth/attitude',
         'Close the bag and exit once every publisher of this recorded topic, after it had '
         'one, is gone (default: the plant, which exits at its duration); empty: record '
         'until SIGINT / SIGTERM. Start-up only', read_only=True),
    _TopicListSpec('wait_for', [],
                   'Subscribe to truth/attitude only once each of these recorded topics '
                   'has a matched publisher (the other topics are subscribed at once): a '
                   'lockstep plant with start_subscribers counting the recorder starts the '
                   'loop only then, so the bag has the run from t = 0. Default empty: '
                   'subscribe to all at once. Start-up only', read_only=True),
    Spec('linger', 0.5,
         'After until_topic lost its publishers: close once no message arrived for this '
         'long (s, wall time; at most %g s in all)' % MAX_LINGER, range=(0.0, 10.0)),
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
    outside = [t for t in v['wait_for'] if t not in v['topics']]
    if outside:
        raise ValueError('wait_for topics %s are not recorded topics' % ', '.join(outside))
    if v['wait_for'] and GATED not in v['topics']:
        raise ValueError('wait_for needs %s among the recorded topics' % GATED)
    if GATED in v['wait_for']:
        raise ValueError('wait_for cannot name %s: it is subscribed once the others are '
                         'matched' % GATED)
    if v['until_topic'] and v['until_topic'] not in v['topics']:
        raise ValueError('until_topic %s is not one of the recorded topics'
                         % v['until_topic'])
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
        self._seen = False              # until_topic had a publisher or a message
        self._left = None               # monotonic time its publishers were found gone
        self._until = None              # its subscription
        self._last_rx = time.monotonic()
        self._subs = []
        self._matched = []              # publishers per subscription
        self._by_name = {}              # recorded topic -> its subscription
        self._waiting = {}              # wait_for topic -> its subscription
        try:
            self._start(v)
        except BaseException as exc:   # noqa: B902 (rclpy's RCLError is not public API)
            # SIGINT / SIGTERM during start-up (a KeyboardInterrupt, or the context shut
            # down between two subscriptions): the process is stopping. The bag is
            # closed here (run() closes only the nodes it got); start-up ends as a
            # shutdown.
            if not isinstance(exc, KeyboardInterrupt) and self.context.ok():
                raise
            self.close()
            raise ExternalShutdownException() from None

    def _start(self, v):
        """Subscribe to the recorded topics (but truth/attitude with wait_for)."""
        gated = bool(v['wait_for'])
        for name in v['topics']:
            if not (gated and name == GATED):
                self._subscribe(name)
        if gated:
            self._waiting = {n: self._by_name[n] for n in v['wait_for']}
            self.get_logger().info('waiting for a publisher on each of %s before '
                                   'subscribing to %s' % (', '.join(v['wait_for']), GATED))
        self.create_timer(0.1, self._watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if gated:
            self._gate = self.create_timer(0.02, self._on_gate,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _subscribe(self, name):
        topic = bag_mod.BY_NAME[name]
        sub = self.create_subscription(
            _message_class(topic.msgtype), name,
            lambda data, t=topic, s=len(self._subs): self._on_message(t, s, data),
            QUEUE_HISTORY if self._history_topic(name) else QUEUE, raw=True)
        self._subs.append(sub)
        self._by_name[name] = sub
        self._matched.append(0)
        if name == self._params.values['until_topic']:
            self._until = sub

    def _history_topic(self, name):
        """Return True if ``name`` is read TRANSIENT_LOCAL (a gated run's loop topics)."""
        wait_for = self._params.values['wait_for']
        return bool(wait_for) and (name in wait_for or name == GATED)

    def _on_gate(self):
        """Subscribe to truth/attitude once every wait_for topic has a matched publisher."""
        if not self._waiting or self.bag.closed:
            return
        if any(s.get_publisher_count() == 0 for s in self._waiting.values()):
            return
        self._waiting = {}
        self._gate.cancel()
        self.destroy_timer(self._gate)
        self.get_logger().info('every wait_for topic has a publisher: subscribing to %s'
                               % GATED)
        self._subscribe(GATED)

    def _on_message(self, topic, index, data):
        if self.bag.closed:
            return
        if topic.name != '/diagnostics':   # 1 Hz wall time from every node: not the loop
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
        for sub, n in zip(self._subs, self._matched):
            count = sub.get_publisher_count()
            if count != n:
                self.get_logger().info('%s: %d publisher%s' % (
                    sub.topic_name, count, '' if count == 1 else 's'))
        self._matched = [sub.get_publisher_count() for sub in self._subs]
        if self._until is None or self.done.done():
            return
        now = time.monotonic()
        if self._left is None:
            name = self._until.topic_name
            if self._until.get_publisher_count() > 0 or self.bag.counts.get(name):
                if not self._seen:
                    self._seen = True
                    self.get_logger().info('recording until the publishers of %s are gone'
                                           % name)
                elif self._until.get_publisher_count() == 0:
                    self._left = now
                    self.get_logger().info('%s has no publisher any more: closing the bag'
                                           % name)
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
