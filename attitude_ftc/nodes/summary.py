"""
The end-of-run convergence summary, printed once by ``sim`` or by the ``plant`` process.

The summary (:func:`attitude_ftc.nodes.report.summary`: |sigma|, |omega|, |u| and mu at
a few times, mean torque and residuals over the last 10 s, the mu cap, the plant's
counters) is made from the plant's trajectory (every state and torque it applied) and the
controller's update of each state. A :class:`SummaryCollector` gets the updates

* in ``sim`` from the controller in the same process (its ``update_hook``: the update's
  stamp and ControlOutput, turned into the controller's own status dicts at the end, so
  the controller serialises no JSON per update for it);
* in the ``plant`` process (``ros2 run`` or the launch file, separate processes) from
  ``controller/status`` (the JSON status stream, relative to the plant's namespace), to
  which the plant subscribes before it publishes its initial state. The controller
  serialises a status per update only while someone subscribes; ``summary:=false`` on
  the plant turns the summary and the subscription off. A status published before the
  controller had matched the plant's subscription (discovery) never reaches it: its mu
  is then shown as ``-``; the columns from the trajectory are complete.

``done`` completes once the plant has reached its duration and the update of its final
state is in (lockstep; bounded by :data:`DRAIN_TIMEOUT`, and by :data:`QUIET` s without
a status in the plant process), or after :data:`REALTIME_DRAIN` s (real time), after the
summary has been printed. Real time: times from the plant's t = 0, and each state's mu is
that of the newest status stamped at or before it (the statuses carry the estimator's
sample times).
"""
import json
import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from std_msgs.msg import String

from . import qos
from .conversions import ns_to_sec
from .report import summary

# A run this long (the scenarios' 30 s) gets the demo's summary times (report.summary's
# defaults); any other the headless simulator's round times up to its end.
DEMO_END = 29.99
DEMO_LAST = 30.01
# Bounded wait (wall time) for the update of the last state after the plant is done; a
# guard against hangs only.
DRAIN_TIMEOUT = 10.0
REALTIME_DRAIN = 0.2
# The plant process: the statuses are done once none came for this long (s, wall time),
# e.g. an inactive controller, which answers the final state with zero torque only.
QUIET = 1.0


def format_summary(rec, statuses):
    """Return the demo's summary of a plant trajectory and the controller's statuses."""
    end = float(rec['t'][-1])
    if DEMO_END <= end <= DEMO_LAST:
        return summary(rec, statuses)
    from ..simulate import table_times
    return summary(rec, statuses, times=table_times(end))


def _on_states(statuses, state_ns):
    """
    Real time: key each plant state by the newest status stamped at or before it.

    The controller's statuses carry the estimator's sample times, not the plant's state
    times; the summary looks mu up at the state times.
    """
    if not statuses:
        return {}
    keys = np.array(sorted(statuses), dtype=np.int64)
    idx = np.searchsorted(keys, state_ns, side='right') - 1
    return {int(ns): statuses[int(keys[i])] for ns, i in zip(state_ns, idx) if i >= 0}


class SummaryCollector:
    """
    Collect the controller's updates of a plant's run; print the summary when done.

    ``controller``: a Controller in the same process (sim), or None: subscribe to
    ``controller/status`` on the plant node (the plant process).
    """

    def __init__(self, plant, controller=None, out=None):
        self.plant = plant
        self.controller = controller
        self.statuses = {}
        self.text = None
        self.done = Future()
        self._out = out
        self._drain_deadline = None
        self._last_ns = None
        self._updates = {}              # stamp (ns) -> ControlOutput of its update (sim)
        self._received = {}             # stamp (ns) -> status dict (plant process)
        self._last_rx = None            # monotonic time of the last status received
        self._done_at = None
        self._lockstep_empty = False
        if controller is not None:
            controller.update_hook = self._on_update
        else:
            self._sub = plant.create_subscription(String, 'controller/status',
                                                  self._on_status, qos.RECORD)
        plant.create_timer(0.02, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_update(self, ns, out):
        self._updates[ns] = out

    def _on_status(self, msg):
        try:
            d = json.loads(msg.data)
            t = d.get('t')
        except (ValueError, AttributeError):     # not a status of this package
            return
        if isinstance(t, (int, float)):
            self._received[round(t * 1e9)] = d
            self._last_rx = time.monotonic()

    def _statuses(self):
        if self.controller is None:
            return dict(sorted(self._received.items()))
        from .controller import _json_safe
        c = self.controller
        return {ns: _json_safe(c.status(ns_to_sec(ns), out))
                for ns, out in sorted(self._updates.items())}

    def _drained(self, now):
        """Lockstep: the update of the final state is in (or no status came for QUIET s)."""
        if self._last_ns is None:       # real time: the short drain; lockstep: no step
            return self._lockstep_empty
        if self.controller is not None:
            return self._last_ns in self._updates
        if self._last_ns in self._received:
            return True
        return now - max(self._last_rx or 0.0, self._done_at) > QUIET

    def _poll(self):
        if self.done.done() or not self.plant.done.done():
            return
        rec = self.plant.trajectory()
        n = len(rec['u'])
        now = time.monotonic()
        if self._drain_deadline is None:
            # lockstep: the controller answers the final state too; wait for that status
            # (bounded). Real time: a short drain for the statuses in flight.
            lockstep = self.plant.get_parameter('lockstep').value
            self._drain_deadline = now + (DRAIN_TIMEOUT if lockstep else REALTIME_DRAIN)
            self._last_ns = int(rec['t_ns'][-1]) if lockstep and n else None
            self._lockstep_empty = lockstep and not n
            self._done_at = now
        if now < self._drain_deadline and not self._drained(now):
            return
        if n == 0:
            self.text = 'no torque was applied, no summary'
        else:
            rec.update(self.plant.counters)
            self.statuses = self._statuses()
            if not self.plant.get_parameter('lockstep').value:
                self.statuses = _on_states(self.statuses, rec['t_ns'])
                t0 = int(rec['t_ns'][0])  # times from the plant's t = 0
                rec['t_ns'] = rec['t_ns'] - t0
                rec['t'] = rec['t_ns'] / 1e9
                self.statuses = {ns - t0: st for ns, st in self.statuses.items()}
            self.text = format_summary(rec, self.statuses)
        print(self.text, file=self._out or sys.stdout, flush=True)
        self.done.set_result(True)
