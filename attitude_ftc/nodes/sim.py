"""``sim``: plant, estimator, controller and reference in one process, on one executor.

    ros2 run attitude_ftc sim --ros-args --params-file config/fig1_regulation.yaml

Node names, topics and parameters are those of the separate executables (a params file
with /plant, /estimator, /controller, /reference sections configures all four). With a
plant ``duration`` > 0 the process exits once the plant has reached it.
"""
import sys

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


def main(args=None):
    return run(NODE_CLASSES, args, until=_until_done)


if __name__ == '__main__':
    sys.exit(main())
