"""
The paths the linter tests (test_flake8.py, test_pep257.py) leave out.

This is the only such list. ``GENERATED`` are the git-ignored folders that builds and
runs write inside a checkout (``scripts/demo`` builds its colcon workspace under
build/); ``PENDING`` are package paths still to be brought through the linters: empty,
both tests check the whole package as the ones ``ros2 pkg create --build-type
ament_python`` writes do.
"""
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]

# Still to be brought through ament_flake8 and ament_pep257 (paths in the package).
PENDING = ()


# Written by builds and runs, never committed (.gitignore), never linted.
GENERATED = ('build', 'install', 'log', 'out')


def exclude_args():
    """Return the linters' ``--exclude`` arguments for the generated and pending paths."""
    return ['--exclude'] + [str(PACKAGE / p) for p in GENERATED + PENDING]
