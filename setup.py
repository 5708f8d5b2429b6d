"""Packaging for colcon (ament_python) and pip."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'hydroservo_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.dbc')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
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
    ],
    extras_require={
        # The flake8 plugins a ROS 2 dev machine has, so test_style checks what ament_flake8
        # does; ament-lint-pep257 (ament_pep257 on PyPI) runs test_pep257 off ROS too.
        'test': ['pytest>=7.0', 'flake8>=6.0', 'flake8-blind-except', 'flake8-builtins',
                 'flake8-class-newline', 'flake8-comprehensions', 'flake8-deprecated',
                 'flake8-docstrings', 'flake8-import-order', 'flake8-quotes',
                 'pydocstyle>=6.0', 'ament-lint-pep257', 'python-can[multicast]>=4.3'],
        'tuning': ['control>=0.10'],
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
        'console_scripts': [
            'hydroservo = hydroservo_ros.__main__:main',
            'plant_sim = hydroservo_ros.nodes.plant_sim:main',
            'reference = hydroservo_ros.nodes.reference:main',
            'linear_controller = hydroservo_ros.nodes.linear_controller:main',
            'smc_controller = hydroservo_ros.nodes.smc_controller:main',
            'recorder = hydroservo_ros.nodes.recorder:main',
            'can_bridge = hydroservo_ros.nodes.can_bridge:main',
        ],
    },
)
