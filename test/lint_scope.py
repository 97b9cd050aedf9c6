"""
The paths the linter tests (test_flake8.py, test_pep257.py) leave out for now.

This is the only such list: empty, both tests check the whole package exactly as the
ones ``ros2 pkg create --build-type ament_python`` writes do.
"""
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]

# Still to be brought through ament_flake8 and ament_pep257 (paths in the package).
PENDING = (
    'attitude_ftc/nodes',
)


def exclude_args():
    """Return the linters' ``--exclude`` arguments for the pending paths."""
    if not PENDING:
        return []
    return ['--exclude'] + [str(PACKAGE / p) for p in PENDING]
