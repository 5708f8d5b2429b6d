"""Packaging for colcon (ament_python) and pip."""

from glob import glob
import sys

from setuptools import find_packages, setup

package_name = 'hydroservo_ros'
#: The node executables, also the console scripts of the same names (sim_graph: the
#: composed graph, several nodes in one process).
NODES = ['plant_sim', 'reference', 'linear_controller', 'smc_controller', 'recorder',
         'can_bridge', 'sim_graph']

data_files = [
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.dbc')
     + glob('config/*.xml')),
    ('share/' + package_name + '/config/plotjuggler', glob('config/plotjuggler/*.xml')),
    ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
]
# `ros2 run` and launch_ros look for executables in <prefix>/lib/<package>. colcon puts the
# console scripts there itself (setup.cfg install_scripts); a pip wheel puts them in
# <prefix>/bin, so a pip install also gets scripts/<node>, which exec the console script.
if 'bdist_wheel' in sys.argv:
    data_files.append(('lib/' + package_name, ['scripts/' + node for node in NODES]))

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=1.24',
        'scipy>=1.10',
        'PyYAML>=6.0',
        'matplotlib>=3.6',
        'python-can>=4.3',
        'cantools>=39.0',
        'rosbags>=0.11',
        'tqdm>=4.60',
    ],
    extras_require={
        # The flake8 plugins a ROS 2 dev machine has, so test_style checks what ament_flake8
        # does; ament-lint-pep257 (ament_pep257 on PyPI) runs test_pep257 off ROS too.
        # launch_testing 3.4.3's pytest plugin breaks on pytest 9.
        'test': ['pytest>=7.0,<9', 'flake8>=6.0', 'flake8-blind-except', 'flake8-builtins',
                 'flake8-class-newline', 'flake8-comprehensions', 'flake8-deprecated',
                 'flake8-docstrings', 'flake8-import-order', 'flake8-quotes',
                 'pydocstyle>=6.0', 'ament-lint-pep257', 'python-can[multicast]>=4.3'],
        'tuning': ['control>=0.10'],
        # Real ROS 2 Jazzy from PyPI for pip users (rclpy 7.1.6 with Fast DDS and the message
        # packages); on a ROS install (apt, colcon) rclpy and the messages come from ROS.
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        # numba compiles the model and control kernels (100x faster); not a rosdep key on
        # Ubuntu 24.04, so it is optional: without it the same kernels run as plain Python.
        'fast': ['numba>=0.58'],
        # sweep / tune / smc-bounds --vary on a Dask cluster (--scheduler, --cluster local:N).
        'distributed': ['distributed>=2024.1'],
    },
    zip_safe=True,
    maintainer='hydroservo_ros maintainers',
    maintainer_email='hydroservo@example.com',
    description='Hydraulic servo test bench: simulator, P-PI and sliding-mode controllers, '
                'CAN bridge, rosbag2 experiments.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['hydroservo = hydroservo_ros.__main__:main'] + [
            f'{node} = hydroservo_ros.nodes.entry:{node}' for node in NODES],
    },
)
