"""The package passes ament_pep257 (the ros2 pkg create template's test)."""
from ament_pep257.main import main
from lint_scope import exclude_args
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['.', 'test'] + exclude_args())
    assert rc == 0, 'Found code style errors / warnings'
