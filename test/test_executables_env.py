"""
An installed executable started without its install space says what to source.

Outside a sourced shell (no install space on PYTHONPATH, no AMENT_PREFIX_PATH) each node
executable prints one line naming `source install/setup.bash` and exits with status 2,
without a traceback; from a sourced environment it starts.
"""
import os
import subprocess

from attitude_ftc.nodes import reference_doc
import pytest

pytestmark = pytest.mark.ros

EXECUTABLES = [exe for _, _, exe in reference_doc.NODE_MODULES] + ['sim']


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_unsourced_executable_says_what_to_source(ros_install, tmp_path, exe):
    env = {'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path), 'LANG': 'C.UTF-8'}
    r = subprocess.run([ros_install.exe(exe), '--ros-args', '-p', 'duration:=1.0'],
                       env=env, cwd=str(tmp_path), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert 'Traceback' not in r.stderr and r.stdout == '', r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(exe + ': ') and 'source install/setup.bash' in lines[0], \
        lines[0]


def test_sourced_executable_starts(ros_install, tmp_path):
    """The same wrapper in a sourced environment runs the node (sim, 0.1 s of Fig. 1)."""
    env = dict(ros_install.env)
    assert str(ros_install.prefix) in env['AMENT_PREFIX_PATH'].split(os.pathsep)
    r = subprocess.run([ros_install.exe('sim'), '--ros-args', '--params-file',
                        ros_install.config('fig1_regulation'), '-p', 'duration:=0.1'],
                       env=env, cwd=str(tmp_path), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert 'plant: steps 10,' in r.stdout, r.stdout
