"""ament_python build script for attitude_ftc (colcon build / pip install)."""
from glob import glob
import os

from setuptools import find_packages, setup
from setuptools.command.install_scripts import install_scripts

package_name = 'attitude_ftc'

# The executables colcon installs to lib/attitude_ftc: setuptools' entry-point scripts
# look the distribution up by name (importlib.metadata) and fail with a traceback when
# the install space is not on the Python path; these say in one line what to source.
WRAPPER = """{shebang}
# {name}: `ros2 run attitude_ftc {name}` (written by attitude_ftc's setup.py)
import sys

try:
    from {module} import {func}
except ImportError as exc:
    if (getattr(exc, 'name', None) or '').split('.')[0] == 'attitude_ftc':
        sys.stderr.write('{name}: the attitude_ftc package is not on the Python path: '
                         'after `colcon build`, `source install/setup.bash` (or run '
                         '`ros2 run attitude_ftc {name}` from a sourced shell)\\n')
    else:
        sys.stderr.write('{name}: cannot import {module}: %s\\n' % exc)
    sys.exit(2)
sys.exit({func}())
"""


class InstallScripts(install_scripts):
    """install_scripts that writes :data:`WRAPPER` for every console script."""

    def run(self):
        super().run()
        for line in self.distribution.entry_points['console_scripts']:
            name, target = (x.strip() for x in line.split('='))
            module, func = target.split(':')
            path = os.path.join(self.install_dir, name)
            with open(path) as f:
                shebang = f.readline().rstrip('\n')
            with open(path, 'w') as f:
                f.write(WRAPPER.format(shebang=shebang, name=name, module=module,
                                       func=func))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
        # the Foxglove layout of a recorded bag (docs/ROS_launch_record.md)
        ('share/' + package_name + '/foxglove', ['config/foxglove/attitude_loop.json']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy'],
    zip_safe=True,
    maintainer='attitude_ftc developers',
    maintainer_email='dev@attitude-ftc.invalid',
    description='Finite-time spacecraft attitude control in a simulated ROS 2 loop.',
    license='Apache-2.0',
    extras_require={
        'test': [
            'pytest',
        ],
    },
    cmdclass={'install_scripts': InstallScripts},
    entry_points={
        'console_scripts': [
            'plant = attitude_ftc.nodes.plant:main',
            'estimator = attitude_ftc.nodes.estimator:main',
            'controller = attitude_ftc.nodes.controller:main',
            'reference = attitude_ftc.nodes.reference:main',
            'sim = attitude_ftc.nodes.sim:main',
            'recorder = attitude_ftc.nodes.recorder:main',
        ],
    },
)
