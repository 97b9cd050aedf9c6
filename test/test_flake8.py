"""The package passes ament_flake8 (the ros2 pkg create template's test)."""
from ament_flake8.main import main_with_errors
from lint_scope import exclude_args
import pytest


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=exclude_args())
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
