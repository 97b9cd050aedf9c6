"""
The shell scripts: bootstrap's shell options, demo's help and scenario check.

scripts/bootstrap leaves the caller's shell options as they were; scripts/demo answers
-h/--help and checks its scenario name before it builds anything.
"""
import hashlib
import os
from pathlib import Path
import subprocess
import sys

from attitude_ftc.scenarios import SCENARIOS
import pytest

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(SCENARIOS)


@pytest.fixture
def ready_venv(tmp_path):
    """
    Make a virtual environment that bootstrap takes as up to date.

    Its python and the stamp of requirements.txt + requirements-nodeps.txt, so sourcing it
    installs nothing.
    """
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    (venv / 'bin' / 'python').symlink_to(sys.executable)
    digest = hashlib.sha256((ROOT / 'requirements.txt').read_bytes()
                            + (ROOT / 'requirements-nodeps.txt').read_bytes()).hexdigest()
    (venv / '.requirements.sha256').write_text(digest + '\n')
    return venv


SHOW = ('case $- in *u*) echo nounset=on;; *) echo nounset=off;; esac; '
        'shopt -qo pipefail && echo pipefail=on || echo pipefail=off; '
        'case $- in *e*) echo errexit=on;; *) echo errexit=off;; esac; '
        'echo "venv=$VIRTUAL_ENV"; declare -F | grep -c _attitude_ftc || true')


@pytest.mark.parametrize('options, want', [
    ('set +u +o pipefail', ['nounset=off', 'pipefail=off', 'errexit=off']),
    ('set -u -o pipefail', ['nounset=on', 'pipefail=on', 'errexit=off']),
    ('set -euo pipefail', ['nounset=on', 'pipefail=on', 'errexit=on']),
], ids=['none', 'nounset-pipefail', 'errexit-too'])
def test_sourced_bootstrap_restores_the_callers_options(ready_venv, options, want):
    script = '%s; . "%s"; %s' % (options, ROOT / 'scripts' / 'bootstrap', SHOW)
    r = subprocess.run(['bash', '-c', script], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, ATTITUDE_FTC_VENV=str(ready_venv)))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[:3] == want
    assert lines[3] == 'venv=%s' % ready_venv
    assert lines[4] == '0'                  # no helper function left in the shell
    assert r.stderr == ''                   # nothing (re)installed


def _demo(*args):
    return subprocess.run([str(ROOT / 'scripts' / 'demo'), *args], capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_demo_help_prints_usage_without_building(flag):
    r = _demo(flag)
    assert r.returncode == 0 and r.stderr == ''      # the build would say 'colcon build'
    assert r.stdout.startswith('usage: scripts/demo [-h] [SCENARIO]')
    assert 'one of: %s (default fig4_noise_fft)' % ' '.join(NAMES) in r.stdout


@pytest.mark.parametrize('args, says', [
    (['fig4_fft'], "demo: unknown scenario 'fig4_fft'; choose from: " + ' '.join(NAMES)),
    (['fig1'], "demo: unknown scenario 'fig1'; choose from: "),
    (['--bogus'], "demo: unknown option '--bogus'"),
    (['fig1_regulation', 'fig2_disturbance'], 'demo: one scenario at most, got 2'),
], ids=['fig4_fft', 'fig1', 'option', 'two'])
def test_demo_rejects_bad_arguments_before_building(args, says):
    r = _demo(*args)
    assert r.returncode == 2 and r.stdout == ''
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(says), r.stderr
