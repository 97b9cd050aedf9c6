"""
``colcon test`` accepts the package: the linter tests pass as colcon runs them.

After the session's ``colcon build`` (the ``ros_install`` fixture), ``colcon test`` runs the
package's pytest suite, restricted to the linter tests (``-m linter``, so that this does not
run the whole suite a second time), and ``colcon test-result --verbose`` reads the results
back. Everything colcon writes goes under pytest's temporary directories.
"""
import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

REPO = Path(__file__).resolve().parents[1]
LINTER_TESTS = {'test_flake8', 'test_pep257'}

pytestmark = pytest.mark.ros


def _colcon(args, root, timeout=600):
    colcon = str(Path(sys.executable).with_name('colcon'))
    env = dict(os.environ)
    env.pop('COLCON_DEFAULTS_FILE', None)
    env['PYTHONDONTWRITEBYTECODE'] = '1'    # no __pycache__ in the source tree
    return subprocess.run([colcon, '--log-base', str(root / 'log')] + args, cwd=str(root),
                          env=env, capture_output=True, text=True, timeout=timeout)


def test_colcon_test_runs_and_passes_the_linter_tests(ros_install, tmp_path):
    results = tmp_path / 'test_results'
    test = _colcon(['test', '--base-paths', str(REPO), '--packages-select', 'attitude_ftc',
                    '--return-code-on-test-failure',
                    '--build-base', str(ros_install.root / 'build'),
                    '--install-base', str(ros_install.root / 'install'),
                    '--test-result-base', str(results),
                    '--event-handlers', 'console_direct+', 'desktop_notification-',
                    '--pytest-args', '-m', 'linter'], tmp_path)
    out = test.stdout + test.stderr
    assert test.returncode == 0, 'colcon test failed:\n' + out[-6000:]

    junit = results / 'attitude_ftc' / 'pytest.xml'
    assert junit.is_file(), 'colcon test wrote no %s:\n%s' % (junit, out[-3000:])
    cases = ElementTree.parse(junit).getroot().iter('testcase')
    ran = {c.get('name'): [child.tag for child in c] for c in cases}
    assert set(ran) == LINTER_TESTS, ran
    assert all(not outcome for outcome in ran.values()), ran   # no failure, error or skip

    verdict = _colcon(['test-result', '--test-result-base', str(results), '--verbose'],
                      tmp_path)
    summary = verdict.stdout + verdict.stderr
    assert verdict.returncode == 0, 'colcon test-result failed:\n' + summary
    assert 'Summary: 2 tests, 0 errors, 0 failures, 0 skipped' in summary, summary
