"""
Input sanitising shared by the nodes.

Input sanitising shared by the nodes: every message on a loop input topic is checked
before the node sees it (docs/FAULTS.md has the fault matrix).

Per message, in this order (one verdict, one counter per message):

==================  ==========================================================  =========
fault               rule                                                        verdict
==================  ==========================================================  =========
``bad_stamp``       header nanosec >= 1e9 (not a valid builtin_interfaces/Time)  rejected
``future_stamp``    stamp later than the newest time the node has seen plus a   rejected
                    tolerance: lockstep one period past the newest /clock (the
                    plant: its own state time, no tolerance); real time one
                    period + 0.1 s past the wall clock. Skipped while the node
                    has no clock yet (sim time 0)
``old_stamp``       stamp older than the last accepted message of this topic    rejected
``non_finite``      any NaN or Inf component                                    rejected
``bad_quaternion``  |q|^2 outside 1 +- 0.01 (tf2's rule), or zero               rejected
``bad_shape``       a JointState (wheels) without one value per wheel, or with  rejected
                    joint names other than the wheels' (wheel_1 .. wheel_N)
``normalised``      |q|^2 - 1 within +-0.01 but beyond +-1e-6                   normalised
``duplicate``       the stamp of the last accepted message of this topic again  passed on
==================  ==========================================================  =========

A rejected message is dropped before it reaches the node: the node keeps using its last
good value (the controller's last torque stays applied by the plant in real time; in
lockstep the plant keeps its time and, after ``torque_timeout``, publishes the state
again, so the producer gets another chance) and the loop goes on. A duplicate is passed
on: the node answers a repeated sample with its cached answer (the lockstep
republication protocol) and ignores its content; in a stamp-paired set (attitude +
rate) the first part of a stamp wins. A quaternion within the tolerance is used after
normalisation (the conversion normalises anyway; it is counted above 1e-6 only).

Each (topic, fault) pair logs at most one warning per ``throttle_s`` (5 s) of wall time,
with the number of messages suppressed since the last one. A duplicate is counted but
logged at debug level only: the lockstep protocol repeats samples on purpose (the
start-up repeater, a plant's republication after ``torque_timeout``), so a clean start
would otherwise warn. The counters are in the
node's /diagnostics (``input_<fault>``, ``inputs_rejected``, ``input_warnings``) and, for
the controller, in its ``~/status`` JSON (``inputs``).

A rogue publisher that sends finite, unit-norm, plausibly stamped data cannot be told
apart from the real producer; that is outside this fault model. So is a rogue /clock
publisher beyond what the reference node sees (rclpy's time source takes /clock as is);
an older /clock never lowers the newest time used for the ``future_stamp`` rule.
"""
import math
import time

from geometry_msgs.msg import QuaternionStamped

from .conversions import NS_PER_S, stamp_ns
from .sync import StampSync

REJECTED = ('bad_stamp', 'future_stamp', 'old_stamp', 'non_finite', 'bad_quaternion',
            'bad_shape')
KINDS = REJECTED + ('normalised', 'duplicate')
# Counted, not warned: the lockstep protocol's own repeats.
QUIET = frozenset(('duplicate',))
QUAT_REJECT_TOL = 0.01      # on |q|^2 - 1, as tf2 rejects denormalised quaternions
QUAT_COUNT_TOL = 1e-6       # below: plain round-off, used as is without counting
REALTIME_SLACK_NS = 100_000_000


_TEXT = {
    'bad_stamp': 'invalid header stamp (nanosec >= 1e9)',
    'future_stamp': 'stamp in the future',
    'old_stamp': 'stamp older than the last accepted one',
    'non_finite': 'non-finite components',
    'bad_quaternion': 'zero or far-from-unit quaternion',
    'bad_shape': "not one value per wheel, or joint names other than the wheels'",
    'normalised': 'quaternion not of unit norm (normalised)',
    'duplicate': 'stamp of the last accepted message again (content ignored)',
}


class FirstWinsSync(StampSync):
    """
    StampSync in which the first message of a part at a stamp wins.

    StampSync in which the first message of a part at a stamp wins (a second one of
    the same stamp, e.g. a rogue duplicate, cannot replace it).
    """

    __slots__ = ()

    def __init__(self, n, callback, keep=8):
        StampSync.__init__(self, n, callback, keep, first_wins=True)


class InputGuard:
    """
    Checks a node's input messages (see the module docstring).

    ``period`` (s) is the sample period of the inputs; ``clock_ns`` returns the node's
    current time in integer ns, or None while it has none (default: the node's clock,
    None while it reads 0, i.e. sim time before the first /clock); ``tolerance_ns``
    overrides the future-stamp tolerance.
    """

    def __init__(self, node, period, lockstep, clock_ns=None, tolerance_ns=None,
                 throttle_s=5.0):
        self.node = node
        self.counters = dict.fromkeys(KINDS, 0)
        self.by_topic = {}
        self.warnings = 0
        self.throttle_s = float(throttle_s)
        h_ns = int(round(period * NS_PER_S))
        if tolerance_ns is None:
            tolerance_ns = h_ns if lockstep else h_ns + REALTIME_SLACK_NS
        self.tolerance_ns = int(tolerance_ns)
        if clock_ns is None:
            now = node.get_clock().now      # the node's clock object is never replaced

            def clock_ns():
                return now().nanoseconds or None
        self._clock_ns = clock_ns
        self._newest_ns = None       # newest time seen (an older /clock never lowers it)
        self._last_ns = {}           # topic -> stamp of the last accepted message
        self._warned = {}            # (topic, kind) -> [monotonic time, suppressed]
        self._reported = 0

    # -- verdicts ---------------------------------------------------------------------
    def _count(self, topic, kind, detail=''):
        self.counters[kind] += 1
        per = self.by_topic.setdefault(topic, dict.fromkeys(KINDS, 0))
        per[kind] += 1
        if kind in QUIET:
            self.node.get_logger().debug('input %s: %s %s' % (topic, _TEXT[kind], detail))
            return
        key = (topic, kind)
        now = time.monotonic()
        w = self._warned.get(key)
        if w is not None and now - w[0] < self.throttle_s:
            w[1] += 1
            return
        suppressed = w[1] if w is not None else 0
        self._warned[key] = [now, 0]
        self.warnings += 1
        more = ' (%d more since the last warning)' % suppressed if suppressed else ''
        self.node.get_logger().warning('%s %s: %s%s; %s so far%s' % (
            'rejected' if kind in REJECTED else 'input', topic, _TEXT[kind],
            (' ' + detail) if detail else '', per[kind], more))

    def _stamp(self, topic, stamp):
        """(ns, verdict): verdict '' (new stamp), 'duplicate', or a rejection kind."""
        if stamp.nanosec >= NS_PER_S:
            return None, 'bad_stamp'
        ns = stamp_ns(stamp)
        if not self._cleared(ns) and self._newest_ns is not None:
            return ns, 'future_stamp'
        last = self._last_ns.get(topic)
        if last is not None:
            if ns < last:
                return ns, 'old_stamp'
            if ns == last:
                return ns, 'duplicate'
        return ns, ''

    def _cleared(self, ns):
        """
        Whether stamp ``ns`` is within the tolerance of the newest time the node has seen.

        The node's clock is read only when the newest time known so far does not already
        clear the stamp (it never decreases, so a stamp within the tolerance of it is not
        in the future): in lockstep every other sample, not per message. False also while
        the node has no clock (the future-stamp rule is then skipped).
        """
        newest = self._newest_ns
        if newest is not None and ns <= newest + self.tolerance_ns:
            return True
        now = self._clock_ns()
        if now is not None and (newest is None or now > newest):
            self._newest_ns = newest = now
        return newest is not None and ns <= newest + self.tolerance_ns

    def note_clock(self, now_ns):
        """Take a reading of the node's clock the node made itself (0: no clock yet)."""
        if now_ns and (self._newest_ns is None or now_ns > self._newest_ns):
            self._newest_ns = now_ns

    def check(self, topic, msg):
        """
        Return 'new' or 'duplicate' if ``msg`` may be used, '' if it is rejected.

        'new' or 'duplicate' if ``msg`` (QuaternionStamped or Vector3Stamped) may be
        used, '' if it is rejected. A quaternion within the tolerance is normalised in
        place.
        """
        return self.check_ns(topic, msg)[0]

    def check_ns(self, topic, msg):
        """
        Check ``msg`` as :meth:`check` does; return (verdict, stamp ns, components).

        The stamp is None for an invalid one (``bad_stamp``). The components are the
        payload's floats as checked: (x, y, z, w) of a quaternion (normalised if it was),
        (x, y, z) of a vector, finite; None for a rejected message. A node takes them
        from here instead of reading the message again.
        """
        # The usual message (valid stamp, newer than the last one of the topic and within
        # the tolerance of the newest time known, finite, |q|^2 within QUAT_COUNT_TOL of
        # 1) passes this short test with the outcome of the rules below (no counter, no
        # normalisation: only the topic's last stamp moves on); every other message goes
        # through all the rules. The clock is read as in the stamp rule: only when the
        # newest time already known does not clear the stamp.
        stamp = msg.header.stamp
        nanosec = stamp.nanosec
        ns = stamp.sec * NS_PER_S + nanosec
        last = self._last_ns.get(topic)
        if nanosec < NS_PER_S and last is not None and last < ns:
            newest = self._newest_ns       # _cleared's first test, inline: the usual case
            if (newest is not None and ns <= newest + self.tolerance_ns) or self._cleared(ns):
                if isinstance(msg, QuaternionStamped):
                    q = msg.quaternion
                    v = x, y, z, w = q.x, q.y, q.z, q.w
                    # NaN and Inf fail this test too
                    clean = abs(x * x + y * y + z * z + w * w - 1.0) <= QUAT_COUNT_TOL
                else:
                    q = msg.vector
                    v = x, y, z = q.x, q.y, q.z
                    # 0 for finite components; NaN for NaN, Inf (and for a sum that
                    # overflows, which the rules below then accept)
                    clean = (x + y + z) * 0.0 == 0.0
                if clean:
                    self._last_ns[topic] = ns
                    return 'new', ns, v
        ns, verdict = self._stamp(topic, stamp)
        if verdict and verdict != 'duplicate':
            self._count(topic, verdict, 't=%.9f s' % (ns / NS_PER_S) if ns is not None
                        else '')
            return '', ns, None
        isfinite = math.isfinite
        if isinstance(msg, QuaternionStamped):
            q = msg.quaternion
            v = (q.x, q.y, q.z, q.w)
            finite = isfinite(v[0]) and isfinite(v[1]) and isfinite(v[2]) and isfinite(v[3])
        else:
            q = msg.vector
            v = (q.x, q.y, q.z)
            finite = isfinite(v[0]) and isfinite(v[1]) and isfinite(v[2])
        if not finite:
            self._count(topic, 'non_finite', repr(v))
            return '', ns, None
        if len(v) == 4:
            n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]
            if not abs(n2 - 1.0) <= QUAT_REJECT_TOL:
                self._count(topic, 'bad_quaternion', '|q| = %.6g' % math.sqrt(n2))
                return '', ns, None
            if abs(n2 - 1.0) > QUAT_COUNT_TOL:
                n = math.sqrt(n2)
                v = (v[0] / n, v[1] / n, v[2] / n, v[3] / n)
                q.x, q.y, q.z, q.w = v
                self._count(topic, 'normalised', '|q| = %.6g' % n)
        if verdict == 'duplicate':
            self._count(topic, 'duplicate', 't=%.9f s' % (ns / NS_PER_S))
        self._last_ns[topic] = ns
        return verdict or 'new', ns, v

    def check_joint_ns(self, topic, msg, field, names):
        """
        Check a sensor_msgs/JointState whose ``field`` carries one value per joint.

        The stamp rules, then the shape (``field``, e.g. 'velocity' or 'effort', has
        exactly ``len(names)`` values; ``msg.name`` is empty or ``names`` in order), then
        finiteness. Returns (verdict, stamp ns, values) as :meth:`check_ns` does.
        """
        ns, verdict = self._stamp(topic, msg.header.stamp)
        if verdict and verdict != 'duplicate':
            self._count(topic, verdict, 't=%.9f s' % (ns / NS_PER_S) if ns is not None
                        else '')
            return '', ns, None
        v = tuple(getattr(msg, field))
        if len(v) != len(names) or (len(msg.name) and tuple(msg.name) != tuple(names)):
            self._count(topic, 'bad_shape', '(%d %s values for %d wheels, names %s)' % (
                len(v), field, len(names), list(msg.name)))
            return '', ns, None
        isfinite = math.isfinite
        if not all(isfinite(x) for x in v):
            self._count(topic, 'non_finite', repr(v))
            return '', ns, None
        if verdict == 'duplicate':
            self._count(topic, 'duplicate', 't=%.9f s' % (ns / NS_PER_S))
        self._last_ns[topic] = ns
        return verdict or 'new', ns, v

    def check_stamp(self, topic, stamp):
        """Stamp rules only (e.g. /clock): (ok, ns, duplicate)."""
        ns, verdict = self._stamp(topic, stamp)
        if verdict and verdict != 'duplicate':
            self._count(topic, verdict)
            return False, ns, False
        if verdict == 'duplicate':
            self._count(topic, 'duplicate', 't=%.9f s' % (ns / NS_PER_S))
        self._last_ns[topic] = ns
        return True, ns, verdict == 'duplicate'

    # -- wiring -----------------------------------------------------------------------
    def subscribe_synced(self, prefix, topics, callback, qos_profile):
        """
        Subscribe ``prefix``/<name> for each (type, name) in ``topics``, paired by stamp.

        Subscribe ``prefix``/<name> for each (type, name) in ``topics``; ``callback(ns,
        parts)`` once all messages of a stamp are in, every message checked first (first
        part of a stamp wins), each part a (message, components) pair of a message and
        the components the check returned. Returns the sync object.
        """
        sync = FirstWinsSync(len(topics), callback)
        for i, (msg_type, name) in enumerate(topics):
            topic = prefix + '/' + name
            on_msg = self._synced_callback(topic, i, sync.put)
            self.node.create_subscription(msg_type, topic, on_msg, qos_profile)
        return sync

    def _synced_callback(self, topic, index, put):
        """Subscription callback of one synced topic: check the message, then ``put`` it."""
        check = self.check_ns

        def on_msg(m):
            verdict, ns, v = check(topic, m)
            if verdict:
                put(index, ns, (m, v))

        return on_msg

    # -- reporting ----------------------------------------------------------------------
    @property
    def rejected(self):
        return sum(self.counters[k] for k in REJECTED)

    def summary(self):
        """Counters for the status JSON: every kind, ``rejected`` and ``warnings``."""
        return dict(self.counters, rejected=self.rejected, warnings=self.warnings)

    def diagnostic_values(self):
        """
        Return the flat /diagnostics values and the rejections since the last call.

        Flat /diagnostics values; also returns how many inputs were rejected since
        the previous call (the nodes report WARN while that is not 0).
        """
        values = {'input_' + k: n for k, n in self.counters.items()}
        values['inputs_rejected'] = self.rejected
        values['input_warnings'] = self.warnings
        recent = self.rejected - self._reported
        self._reported = self.rejected
        return values, recent
