# Copyright 2026 hydroservo_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Launch the simulated bench: plant_sim, reference and one position controller (and a recorder).

    ros2 launch hydroservo_ros sim.launch.py controller:=smc variant:=sigmoid
        axis:=compression profile:=sine record:=true bag:=runs/sine_smc

Arguments (``ros2 launch hydroservo_ros sim.launch.py --show-args``):

* ``controller``: linear | smc; ``variant``: classic | feedforward | sigmoid (smc only);
* ``axis``: compression | traction, the axis the reference and the controller drive (the
  plant simulates both; the other axis gets no command and holds neutral) | both: a
  reference and a controller per axis, named ``reference_<axis>`` and
  ``<controller>_controller_<axis>``;
* ``profile``: hold | step | sine | trapezoid | excite (``profile.kind`` of the reference node; the
  other profile keys come from config/reference.yaml);
* ``record``: true to record the bench topics; ``recorder``: node (the rosbags recorder
  node, no rosbag2 needed) | ros2bag (``ros2 bag record -s mcap``); ``bag``: output
  directory (empty: a dated name in the working directory);
* ``clock``: realtime | lockstep: plant_sim publishes /clock and advances one sample only
  when the controller(s) answered it, every node runs with use_sim_time and
  ``clock_mode: lockstep``; the recorded bag then equals the in-process ``experiment`` run of
  the same files (docs/ros.md, "Lockstep over ROS");
* ``config_dir``: directory of the parameter files (default: the installed
  share/hydroservo_ros/config); ``controller_params``: another controller parameter file.

plant_sim gets config/bench.yaml (the bench model) and then config/plant_sim.yaml (its node
keys), so the bench numbers exist once. For the other nodes the launch file reads the node's
section of its parameter file and applies the arguments to it, and passes the result as one
parameter dict: rcl lets a node's own section of a parameter file win over ``/**`` overrides
whatever their order, so a file plus an override dict could silently ignore the argument.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'hydroservo_ros'
CONTROLLERS = ('linear', 'smc')
VARIANTS = ('classic', 'feedforward', 'sigmoid')
AXES = ('compression', 'traction')
PROFILES = ('hold', 'step', 'sine', 'trapezoid', 'excite')

ARGUMENTS = (
    ('controller', 'smc', 'position controller: linear | smc'),
    ('variant', 'sigmoid', 'sliding-mode variant (smc only): classic | feedforward | sigmoid'),
    ('axis', 'compression', 'axis driven by the reference and the controller: compression | '
                            'traction | both (a reference and a controller per axis)'),
    ('profile', 'sine', 'reference profile: hold | step | sine | trapezoid | excite'),
    ('record', 'false', 'record the bench topics: true | false'),
    ('recorder', 'node', 'how to record: node (rosbags recorder node) | ros2bag'),
    ('bag', '', 'bag directory to create (empty: a dated name in the working directory)'),
    ('config_dir', '', 'directory of the parameter files (empty: the installed config)'),
    ('controller_params', '', 'controller parameter file (empty: <config_dir>/'
                              '<controller>_controller.yaml)'),
    ('clock', 'realtime', 'realtime | lockstep: plant_sim advances one sample when the '
                          'controllers answered it and publishes /clock; every node runs '
                          'with use_sim_time'),
)
CLOCKS = ('realtime', 'lockstep')


def config_dir(value: str) -> str:
    """Return the directory of the parameter files: ``value``, or the installed config."""
    if value:
        return os.path.abspath(os.path.expanduser(value))
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(PACKAGE), 'config')


def choice(context, name: str, allowed: tuple) -> str:
    """Return the value of launch argument ``name``, checked against ``allowed``."""
    value = LaunchConfiguration(name).perform(context).strip()
    if value not in allowed:
        raise RuntimeError(f'launch argument {name}:={value!r} not allowed; allowed: '
                           f'{", ".join(allowed)}')
    return value


def flag(context, name: str) -> bool:
    """Return the boolean launch argument ``name`` (true/false)."""
    return choice(context, name, ('true', 'false', 'True', 'False', '1', '0')) in (
        'true', 'True', '1')


def node_parameters(path: str, node_name: str, overrides: dict) -> dict:
    """Return the ``node_name`` section of parameter file ``path`` with ``overrides`` applied.

    Nested maps are merged key by key (``{'profile': {'kind': 'step'}}`` changes only
    ``profile.kind``).
    """
    from hydroservo_ros.params import read_ros_params

    def merge(base: dict, extra: dict) -> dict:
        out = dict(base)
        for key, value in extra.items():
            if isinstance(value, dict) and isinstance(out.get(key), dict):
                out[key] = merge(out[key], value)
            else:
                out[key] = value
        return out
    return merge(read_ros_params(path, node_name), overrides)


def clock_parameters(context, clock_mode: bool = True) -> dict:
    """Return the parameters of ``clock:=lockstep`` (use_sim_time, clock_mode), or none."""
    if choice(context, 'clock', CLOCKS) == 'realtime':
        return {}
    return {'use_sim_time': True, **({'clock_mode': 'lockstep'} if clock_mode else {})}


def recording_actions(context, directory: str) -> list:
    """Return the recorder (node or ``ros2 bag record``) if ``record:=true``, else nothing."""
    if not flag(context, 'record'):
        return []
    how = choice(context, 'recorder', ('node', 'ros2bag'))
    bag = LaunchConfiguration('bag').perform(context).strip()
    if how == 'node':
        overrides = {'output': bag} if bag else {}
        overrides.update(clock_parameters(context, clock_mode=False))
        return [Node(package=PACKAGE, executable='recorder', name='recorder', output='screen',
                     parameters=[node_parameters(os.path.join(directory, 'recorder.yaml'),
                                                 'recorder', overrides)])]
    from hydroservo_ros import topics
    cmd = ['ros2', 'bag', 'record', '-s', 'mcap']
    if clock_parameters(context):
        cmd.append('--use-sim-time')
    if bag:
        cmd += ['-o', bag]
    return [ExecuteProcess(cmd=cmd + list(topics.all_topics(AXES)), output='screen',
                           name='ros2_bag_record')]


def controller_actions(context, directory: str) -> list:
    """Return the reference and controller nodes for the chosen axis, controller, profile.

    With ``axis:=both`` one reference and one controller per axis, their node names suffixed
    with the axis (the parameters come as one dict, so the file's section name still fits).
    """
    controller = choice(context, 'controller', CONTROLLERS)
    axis = choice(context, 'axis', AXES + ('both',))
    profile = choice(context, 'profile', PROFILES)
    params_file = (LaunchConfiguration('controller_params').perform(context).strip()
                   or os.path.join(directory, f'{controller}_controller.yaml'))
    executable = f'{controller}_controller'
    actions = []
    for one in AXES if axis == 'both' else (axis,):
        suffix = f'_{one}' if axis == 'both' else ''
        overrides = {'axis': one, **clock_parameters(context)}
        if controller == 'smc':
            overrides['variant'] = choice(context, 'variant', VARIANTS)
        reference = node_parameters(os.path.join(directory, 'reference.yaml'), 'reference',
                                    {'axis': one, 'profile': {'kind': profile},
                                     **clock_parameters(context)})
        actions += [
            Node(package=PACKAGE, executable='reference', name=f'reference{suffix}',
                 output='screen', parameters=[reference]),
            Node(package=PACKAGE, executable=executable, name=f'{executable}{suffix}',
                 output='screen',
                 parameters=[node_parameters(params_file, executable, overrides)]),
        ]
    return actions


def plant_actions(context, directory: str) -> list:
    """Return the simulated bench: plant_sim with bench.yaml, then plant_sim.yaml.

    With ``clock:=lockstep`` it waits for the commands of the axis (or both) the controllers
    drive; these keys are in neither file, so the dict after them takes effect.
    """
    clock = clock_parameters(context)
    if clock:
        clock['lockstep_axes'] = choice(context, 'axis', AXES + ('both',))
    return [Node(package=PACKAGE, executable='plant_sim', name='plant_sim', output='screen',
                 parameters=[os.path.join(directory, 'bench.yaml'),
                             os.path.join(directory, 'plant_sim.yaml')]
                 + ([clock] if clock else []))]


def _setup(context, *args, **kwargs) -> list:
    directory = config_dir(LaunchConfiguration('config_dir').perform(context).strip())
    return (recording_actions(context, directory) + plant_actions(context, directory)
            + controller_actions(context, directory))


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of the simulated bench."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=_setup)])
