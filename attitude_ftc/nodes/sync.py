"""Pairing of messages that belong to one sample (same header stamp)."""
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped

# <prefix>/attitude + <prefix>/angular_velocity (truth/, estimate/, reference/)
STATE_TOPICS = ((QuaternionStamped, 'attitude'), (Vector3Stamped, 'angular_velocity'))
REFERENCE_TOPICS = STATE_TOPICS + ((Vector3Stamped, 'angular_acceleration'),)


class StampSync:
    """
    Collects ``n`` parts per stamp (integer ns) and calls back once all are in.

    Collects ``n`` parts per stamp (integer ns); calls ``callback(ns, parts)`` once all
    parts of a stamp are in. Parts of older stamps are dropped when a newer stamp
    completes, and at most ``keep`` incomplete stamps are buffered. With ``first_wins``
    the first message of a part at a stamp is kept (a second one is ignored), else the
    newest.
    """

    __slots__ = ('n', 'callback', 'keep', '_pending', 'first_wins')

    def __init__(self, n, callback, keep=8, first_wins=False):
        self.n = n
        self.callback = callback
        self.keep = keep
        self.first_wins = first_wins
        self._pending = {}

    def put(self, index, ns, value):
        parts = self._pending.get(ns)
        if parts is not None:
            if self.first_wins and parts[index] is not None:
                return
        else:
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
