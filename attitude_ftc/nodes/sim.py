"""``sim``: plant, estimator, controller and reference in one process, on one executor.

    ros2 run attitude_ftc sim --ros-args --params-file config/fig1_regulation.yaml

Node names, topics and parameters are those of the separate executables (a params file
with /plant, /estimator, /controller, /reference sections configures all four). With a
plant ``duration`` > 0 the process exits once the plant has reached it.

The reference node is started only when the controller's ``mode`` is ``track`` at
start-up: no other law reads the reference, and its three messages and its /clock
deliveries would cost every lockstep step (the reference/* topics then do not exist).
Without it the controller refuses a later change of ``mode`` to ``track`` (run ``sim``
with ``mode: track``, or a separate ``reference`` node).
"""
import sys

from rcl_interfaces.msg import SetParametersResult

from .controller import Controller
from .entry import run
from .estimator import Estimator
from .plant import Plant
from .reference import Reference

NODE_CLASSES = (Plant, Estimator, Controller, Reference)


def create_nodes(**kwargs):
    """The four loop nodes (plant first: it publishes the initial state), sharing kwargs
    such as context=... (parameter overrides of a shared params file come from the
    context's --params-file arguments)."""
    return [cls(**kwargs) for cls in NODE_CLASSES]


def _until_done(nodes):
    plant = nodes[0]
    return plant.done if plant._params.values['duration'] > 0.0 else None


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
