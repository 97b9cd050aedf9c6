"""
colcon build of the package and the installed executables' start-up behaviour.

colcon build of the package (PyPI-only toolchain) and the installed executables'
start-up behaviour: everything `ros2 run attitude_ftc <exe>` relies on.
"""
import os
from pathlib import Path
import subprocess

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ('plant', 'estimator', 'controller', 'reference', 'sim')

pytestmark = pytest.mark.ros

CONFIGS = ('fig1_regulation', 'fig2_disturbance', 'fig3_tracking', 'fig4_noise_fkm',
           'fig4_noise_fft')


def test_colcon_build_installs_the_package(ros_install):
    for exe in EXECUTABLES:
        path = ros_install.lib / exe
        assert path.is_file(), path
        assert os.access(path, os.X_OK), path
    marker = ros_install.prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / \
        'attitude_ftc'
    assert marker.is_file()
    assert (ros_install.share / 'package.xml').is_file()
    for name in CONFIGS:
        installed = ros_install.share / 'config' / (name + '.yaml')
        assert installed.read_text() == (REPO / 'config' / (name + '.yaml')).read_text()
    assert (ros_install.site / 'attitude_ftc' / 'nodes' / 'controller.py').is_file()
    # colcon's environment hooks: what `. install/setup.bash` adds
    hooks = (ros_install.share / 'hook' / 'pythonpath.dsv').read_text()
    assert 'PYTHONPATH' in hooks and 'site-packages' in hooks
    assert (ros_install.share / 'hook' / 'ament_prefix_path.dsv').is_file()


def test_installed_package_is_found_through_the_ament_index(ros_install, tmp_path):
    code = ('from ament_index_python.packages import get_package_share_directory as g, '
            'get_package_prefix as p; import attitude_ftc.nodes.plant as m; '
            'print(g("attitude_ftc")); print(p("attitude_ftc")); print(m.__file__)')
    out = subprocess.run([_python(ros_install), '-c', code], env=ros_install.env,
                         cwd=str(tmp_path), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    share, prefix, module = out.stdout.split()
    assert share == str(ros_install.share)
    assert prefix == str(ros_install.prefix)
    assert module.startswith(str(ros_install.site))


def _python(install):
    """Return the interpreter in the executables' shebang line."""
    first = (install.lib / 'plant').read_text().splitlines()[0]
    assert first.startswith('#!')
    return first[2:].strip()


def _run(install, exe, *args):
    return subprocess.run([install.exe(exe)] + list(args), env=install.env,
                          capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('content,exe,words', [
    ({'/controller': {'ros__parameters': {'kappa': 1.5}}}, 'controller', ['kappa']),
    ({'/controller': {'ros__parameters': {'k': -1.0}}}, 'controller', ['k']),
    ({'/controller': {'ros__parameters': {'t_f': 30}}}, 'controller', ['t_f', 'double']),
    ({'/controller': {'ros__parameters': {'mode': 'fast'}}}, 'controller', ['mode']),
    ({'/plant': {'ros__parameters': {'inertia': [1.0] * 9}}}, 'plant', ['inertia']),
    ({'/estimator': {'ros__parameters': {'mode': 'kalman'}}}, 'estimator', ['mode']),
    ({'/reference': {'ros__parameters': {'sigma_d0': [0.1, 0.2]}}}, 'reference',
     ['sigma_d0']),
    ({'/controller': {'ros__parameters': {'kappa': 1.5}}}, 'sim', ['kappa']),
], ids=['kappa-range', 'k-negative', 'int-for-double', 'bad-choice', 'singular-inertia',
        'unknown-estimator', 'short-array', 'sim'])
def test_bad_params_file_exits_with_a_clear_message(ros_install, tmp_path, content, exe,
                                                    words):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(content))
    out = _run(ros_install, exe, '--ros-args', '--params-file', str(path))
    assert out.returncode == 2, (out.returncode, out.stdout, out.stderr)
    assert 'Traceback' not in out.stderr + out.stdout
    line = out.stderr.strip().splitlines()[-1]
    assert 'invalid parameters' in line
    for w in words:
        assert w in line, line


def test_unparsable_params_file_exits_with_a_clear_message(ros_install, tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('/controller:\n  ros__parameters:\n    kappa: [0.9\n')
    out = _run(ros_install, 'controller', '--ros-args', '--params-file', str(path))
    assert out.returncode != 0
    assert 'Traceback' not in out.stderr + out.stdout
    assert 'controller' in out.stderr
    missing = _run(ros_install, 'plant', '--ros-args', '--params-file',
                   str(tmp_path / 'missing.yaml'))
    assert missing.returncode != 0
    assert 'Traceback' not in missing.stderr + missing.stdout
