"""
``sim``: plant, estimator, controller and reference in one process, on one executor.

    ros2 run attitude_ftc sim --ros-args --params-file config/fig1_regulation.yaml

Node names, topics and parameters are those of the separate executables (a params file
with /plant, /estimator, /controller, /reference sections configures all four). With a
plant ``duration`` > 0 the process prints the demo's convergence summary (|sigma|,
|omega|, |u| and mu at a few times, mean torque and residuals over the last 10 s, the mu
cap, the plant's counters) from the plant's trajectory and the controller's updates
(taken in the process, see :class:`SummaryCollector`) once the plant has reached it, and
exits.

The reference node is started only when the controller's ``mode`` is ``track`` at
start-up: no other law reads the reference, and its three messages and its /clock
deliveries would cost every lockstep step (the reference/* topics then do not exist).
Without it the controller refuses a later change of ``mode`` to ``track`` (run ``sim``
with ``mode: track``, or a separate ``reference`` node).

Like every executable of the package, it freezes its start-up heap before it spins
(see :func:`attitude_ftc.nodes.entry.run`).
"""
import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.task import Future

from .controller import _json_safe, Controller
from .conversions import ns_to_sec
from .entry import run
from .estimator import Estimator
from .plant import Plant
from .reference import Reference
from .report import summary

NODE_CLASSES = (Plant, Estimator, Controller, Reference)

# A run of the paper's length (30 s) gets the demo's summary times (report.summary's
# defaults, up to DEMO_END); any other one the headless simulator's round times up to its
# end (e.g. rw_slew's 118 s).
DEMO_END = 29.99
PAPER_RUN = 30.0
# Bounded wait (wall time) for the update of the last state after the plant is done; a
# guard against hangs only.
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
    """Return the demo's summary of a plant trajectory and the controller's statuses."""
    end = float(rec['t'][-1])
    if DEMO_END <= end <= PAPER_RUN + 1e-9:
        return summary(rec, statuses)
    from ..simulate import table_times
    return summary(rec, statuses, times=table_times(end))


class SummaryCollector:
    """
    Collect the controller's updates in ``sim``; print the summary when done.

    In one process the collector takes each control update from the controller directly
    (its ``update_hook``: the update's stamp and ControlOutput), not from the
    ``controller/status`` stream, so the controller does not serialise a JSON status per
    update for it; the statuses the summary reads are built from those outputs with the
    controller's own ``status`` once the plant is done (the same dicts the stream
    carries, for the fields taken from the update). ``done`` completes once the plant
    has reached its duration and (lockstep) the update of its final state is in (or
    after DRAIN_TIMEOUT s), after the summary is printed.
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
        self._updates = {}              # stamp (ns) -> ControlOutput of its update
        controller.update_hook = self._on_update
        plant.create_timer(0.02, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_update(self, ns, out):
        self._updates[ns] = out

    def _statuses(self):
        c = self.controller
        return {ns: _json_safe(c.status(ns_to_sec(ns), out))
                for ns, out in sorted(self._updates.items())}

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
                                           or self._last_ns not in self._updates):
            return
        if n == 0:
            self.text = 'sim: no torque was applied, no summary'
        else:
            rec.update(self.plant.counters)
            self.statuses = self._statuses()
            self.text = format_summary(rec, self.statuses)
        print(self.text, file=self._out or sys.stdout, flush=True)
        self.done.set_result(True)


def _until_done(nodes):
    plant, controller = nodes[0], nodes[2]
    done = None
    if plant.get_parameter('duration').value > 0.0:
        done = SummaryCollector(plant, controller).done
    return done


def _no_track(params):
    """On-set check of the controller in a ``sim`` without a reference node."""
    for p in params:
        if p.name == 'mode' and p.value == 'track':
            return SetParametersResult(
                successful=False, reason='mode track needs the reference node, which this '
                'sim did not start (its controller mode was not track at start-up)')
    return SetParametersResult(successful=True)


def factories():
    """Plant, estimator, controller, and the reference only for a tracking controller."""
    made = []

    def keep(cls):
        def factory():
            made.append(cls())
            return made[-1]
        return factory

    def reference():
        controller = made[2]
        if controller.config.mode == 'track':
            return Reference()
        controller.add_on_set_parameters_callback(_no_track)
        controller.get_logger().info('mode %s: the reference node is not started'
                                     % controller.config.mode)
        return None

    return [keep(Plant), keep(Estimator), keep(Controller), reference]


def main(args=None):
    return run(factories(), args, until=_until_done)


if __name__ == '__main__':
    sys.exit(main())
