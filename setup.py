"""ament_python build script for attitude_ftc (colcon build / pip install)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'attitude_ftc'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml'))),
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
    entry_points={
        'console_scripts': [
            'plant = attitude_ftc.nodes.plant:main',
            'estimator = attitude_ftc.nodes.estimator:main',
            'controller = attitude_ftc.nodes.controller:main',
            'reference = attitude_ftc.nodes.reference:main',
            'sim = attitude_ftc.nodes.sim:main',
        ],
    },
)
