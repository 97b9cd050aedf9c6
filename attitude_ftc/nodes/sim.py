"""
``sim``: plant, estimator, controller and reference in one process, on one executor.

    ros2 run attitude_ftc sim --ros-args --params-file config/fig1_regulation.yaml

Node names, topics and parameters are those of the separate executables (a params file
with /plant, /estimator, /controller, /reference sections configures all four). With a
plant ``duration`` > 0 the process prints the demo's convergence summary (|sigma|,
|omega|, |u| and mu at a few times, mean torque and residuals over the last 10 s, the mu
cap, the plant's counters) from the plant's trajectory and the controller's status
stream once the plant has reached it, and exits.
"""
import json
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from std_msgs.msg import String

from . import qos
from .controller import Controller
from .entry import run
from .estimator import Estimator
from .plant import Plant
from .report import summary
from .reference import Reference

NODE_CLASSES = (Plant, Estimator, Controller, Reference)

# A run this long gets the demo's summary times (report.summary's defaults); a shorter
# one the headless simulator's round times up to its end.
DEMO_END = 29.99
# Bounded waits (wall time) for the status subscription to match before the loop starts
# and for the last status after the plant is done; a guard against hangs only.
MATCH_TIMEOUT = 10.0
DRAIN_TIMEOUT = 10.0
REALTIME_DRAIN = 0.2


def create_nodes(**kwargs):
    """
    Create the four loop nodes (plant first: it publishes the initial state).

    They share kwargs such as context=... (parameter overrides of a shared params file
    come from the context's --params-file arguments).
    """
    return [cls(**kwargs) for cls in NODE_CLASSES]


def format_summary(rec, statuses):
    """Return the demo's summary of a plant trajectory and the status stream."""
    end = float(rec['t'][-1])
    if end >= DEMO_END:
        return summary(rec, statuses)
    from ..simulate import table_times
    return summary(rec, statuses, times=table_times(end))


class SummaryCollector:
    """
    Collect the controller's status stream in ``sim``; print the summary when done.

    The subscription lives on the controller node (``controller/status``, the recorder's
    QoS); ``done`` completes once the plant has reached its duration and (lockstep) the
    status of its final state is in (or after DRAIN_TIMEOUT s), after the summary is
    printed.
    """

    def __init__(self, plant, controller, out=None):
        self.plant = plant
        self.controller = controller
        self.statuses = {}
        self.text = None
        self.done = Future()
        self._out = out
        self._drain_deadline = None
        self._last_ns = None
        controller.create_subscription(String, '~/status', self._on_status, qos.RECORD)
        self._wait_for_match(controller.resolve_topic_name('~/status'))
        plant.create_timer(0.02, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _wait_for_match(self, topic):
        # the controller serialises its status only while someone subscribes: wait (DDS
        # discovery within one process) until its publisher sees this subscription, so
        # the first status (t = 0) is not skipped
        pubs = [p for p in self.controller.publishers if p.topic_name == topic]
        deadline = time.monotonic() + MATCH_TIMEOUT
        while pubs and pubs[0].get_subscription_count() == 0 \
                and time.monotonic() < deadline:
            time.sleep(0.01)

    def _on_status(self, msg):
        d = json.loads(msg.data)
        if d.get('t') is not None:
            self.statuses[round(d['t'] * 1e9)] = d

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
        if now < self._drain_deadline and (self._last_ns is None
                                           or self._last_ns not in self.statuses):
            return
        if n == 0:
            self.text = 'sim: no torque was applied, no summary'
        else:
            rec.update(self.plant.counters)
            self.text = format_summary(rec, self.statuses)
        print(self.text, file=self._out or sys.stdout, flush=True)
        self.done.set_result(True)


def _until_done(nodes):
    plant, controller = nodes[0], nodes[2]
    if plant.get_parameter('duration').value <= 0.0:
        return None
    return SummaryCollector(plant, controller).done


def main(args=None):
    return run(NODE_CLASSES, args, until=_until_done)


if __name__ == '__main__':
    sys.exit(main())
