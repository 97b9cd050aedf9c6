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

from rcl_interfaces.msg import SetParametersResult

from .controller import Controller
from .entry import run
from .estimator import Estimator
from .plant import Plant
from .reference import Reference
from .summary import SummaryCollector

NODE_CLASSES = (Plant, Estimator, Controller, Reference)


def create_nodes(**kwargs):
    """
    Create the four loop nodes (plant first: it publishes the initial state).

    They share kwargs such as context=... (parameter overrides of a shared params file
    come from the context's --params-file arguments).
    """
    return [cls(**kwargs) for cls in NODE_CLASSES]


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
