"""Pairing of messages that belong to one sample (same header stamp)."""
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped

# <prefix>/attitude + <prefix>/angular_velocity (truth/, estimate/, reference/)
STATE_TOPICS = ((QuaternionStamped, 'attitude'), (Vector3Stamped, 'angular_velocity'))
REFERENCE_TOPICS = STATE_TOPICS + ((Vector3Stamped, 'angular_acceleration'),)


class StampSync:
    """Collects ``n`` parts per stamp (integer ns); calls ``callback(ns, parts)`` once all
    parts of a stamp are in. Parts of older stamps are dropped when a newer stamp
    completes, and at most ``keep`` incomplete stamps are buffered."""

    __slots__ = ('n', 'callback', 'keep', '_pending')

    def __init__(self, n, callback, keep=8):
        self.n = n
        self.callback = callback
        self.keep = keep
        self._pending = {}

    def put(self, index, ns, value):
        parts = self._pending.get(ns)
        if parts is None:
            if len(self._pending) >= self.keep:
                del self._pending[min(self._pending)]
            parts = self._pending[ns] = [None] * self.n
        parts[index] = value
        for p in parts:
            if p is None:
                return
        pending = self._pending
        if len(pending) == 1:           # the usual case: only this stamp is pending
            pending.clear()
        else:
            for old in [s for s in pending if s <= ns]:
                del pending[old]
        self.callback(ns, parts)

    def clear(self):
        self._pending.clear()
