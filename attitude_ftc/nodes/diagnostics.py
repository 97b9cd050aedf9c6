"""
/diagnostics publication shared by the nodes, and the nodes' timing figures.

/diagnostics (diagnostic_msgs/DiagnosticArray) publication shared by the nodes, and
the nodes' timing figures.
"""
import collections
import os
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy.clock import Clock, ClockType

from . import qos

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN


def diagnostic_status(node, level, message, values):
    """Return a DiagnosticStatus named after the node's fully qualified name."""
    st = DiagnosticStatus()
    st.level = level
    st.name = node.get_fully_qualified_name()
    st.message = message
    st.hardware_id = 'attitude_ftc'
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return st


def _fmt(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def publish_periodically(node, report, period=1.0):
    """
    Publish ``report()`` on /diagnostics every ``period`` seconds of wall time.

    Publish ``report() -> (level, message, values)`` on /diagnostics every ``period``
    seconds of wall (steady) time, also while sim time is paused.
    """
    pub = node.create_publisher(DiagnosticArray, '/diagnostics', qos.MONITOR)

    def tick():
        level, message, values = report()
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.status = [diagnostic_status(node, level, message, values)]
        pub.publish(msg)

    return node.create_timer(period, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))


class RollingStats:
    """
    p50 / p99 / max of the last ``n`` samples of a duration.

    p50 / p99 / max of the last ``n`` samples of a duration (integer ns in, ms out)
    for /diagnostics: timer jitter, latencies, sample ages. A numpy ring buffer: O(1) per
    sample on the control path, and a partial sort (not a Python sort of n objects, which
    took 1.4 ms per report and held the executor) when reported.
    """

    __slots__ = ('_a', 'count')

    def __init__(self, n=6000):
        self._a = np.zeros(int(n), dtype=np.int64)
        self.count = 0                  # all samples ever added

    def add(self, ns):
        self._a[self.count % len(self._a)] = ns
        self.count += 1

    def __len__(self):
        return min(self.count, len(self._a))

    def values(self, prefix):
        """
        Return {prefix_p50_ms, prefix_p99_ms, prefix_max_ms}, or {} while empty.

        {prefix_p50_ms, prefix_p99_ms, prefix_max_ms} (nearest-rank percentiles of
        the samples held), or {} while there are none.
        """
        n = len(self)
        if not n:
            return {}
        # nearest rank: the ceil(percent / 100 * n)-th smallest (1-based)
        k50, k99 = (max(0, -(-pc * n // 100) - 1) for pc in (50, 99))
        x = np.partition(self._a[:n], (k50, k99, n - 1))
        return {prefix + '_p50_ms': int(x[k50]) * 1e-6, prefix + '_p99_ms': int(x[k99]) * 1e-6,
                prefix + '_max_ms': int(x[n - 1]) * 1e-6}


class TimingRecord:
    """
    (stamp, CLOCK_MONOTONIC) of one event per sample, written as .npz.

    (stamp, CLOCK_MONOTONIC) of one event per sample (an estimate published, a torque
    published or received), kept in memory (the last ``n``) and written as .npz
    (``stamp_ns``, ``monotonic_ns``) by :meth:`write`. CLOCK_MONOTONIC is one clock for all
    processes of a machine, so records of different nodes joined by stamp give per-sample
    latencies across processes without a listener in the loop. Off (no cost but a test)
    when ``path`` is empty.
    """

    __slots__ = ('path', '_x')

    def __init__(self, path, n=360_000):
        self.path = path
        self._x = collections.deque(maxlen=n) if path else None

    def add(self, stamp_ns):
        if self._x is not None:
            self._x.append((stamp_ns, time.monotonic_ns()))

    def write(self):
        if self._x is None:
            return
        a = np.array(self._x, dtype=np.int64).reshape(-1, 2)
        tmp = self.path + '.tmp.npz'
        np.savez(tmp, stamp_ns=a[:, 0], monotonic_ns=a[:, 1])
        os.replace(tmp, self.path)
