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
  the same files (docs/ros.md, "Lockstep over ROS"). With ``record:=true recorder:=node``
  sample 0 waits until the recorder has matched the plant's, the references' and the
  controllers' publishers (``lockstep_wait_for: recorder``, the recorder's
  ``await_publishers``), so the bag starts at sample 0;
* ``config_dir``: directory of the parameter files (default: the installed
  share/hydroservo_ros/config); ``controller_params``: another controller parameter file;
* ``process``: composed (default): plant_sim, the reference(s) and the controller(s) in one
  process on one executor (``sim_graph``, the same nodes, names, topics and parameters; the
  layout that keeps 1 kHz on two cores, docs/ros.md) | separate: one process per node. The
  recorder stays a process of its own.

Which nodes, named how, with which parameters is :mod:`hydroservo_ros.graph`, for both
process layouts: plant_sim gets config/bench.yaml (the bench model) and then
config/plant_sim.yaml (its node keys), so the bench numbers exist once. For the other nodes
the node's section of its parameter file is read, the arguments are applied to it, and the
result is passed as one parameter dict: rcl lets a node's own section of a parameter file
win over ``/**`` overrides whatever their order, so a file plus an override dict could
silently ignore the argument.
"""

import os

from hydroservo_ros import graph
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'hydroservo_ros'
CONTROLLERS = graph.CONTROLLERS
VARIANTS = graph.VARIANTS
AXES = ('compression', 'traction')
PROFILES = graph.PROFILES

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
    ('realtime_priority', '', 'SCHED_FIFO priority (1-99) of plant_sim, the reference(s) '
                              'and the controller(s): every thread of their processes (root, '
                              'CAP_SYS_NICE or an rtprio limit, else a warning); 0: the '
                              "default scheduler; '': the nodes' default (50; lockstep: the "
                              'default scheduler)'),
    ('cpu_affinity', '', "CPUs (taskset -c form: '1', '0-1') of every thread of plant_sim, "
                         "the reference(s) and the controller(s); '': every CPU (docs/ros.md: "
                         'what pinning changes on 2 cores)'),
    ('recorder_cpu_affinity', '', "CPUs of the recorder node's threads; '': every CPU"),
    ('process', 'composed', 'composed: plant_sim, reference(s) and controller(s) in one '
                            'process on one executor (sim_graph; the same nodes and topics) '
                            '| separate: one process per node'),
)
CLOCKS = graph.CLOCKS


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


#: The launch arguments of the graph's nodes, by their hydroservo_ros.graph keyword.
GRAPH_ARGUMENTS = {'controller': CONTROLLERS, 'variant': VARIANTS, 'axis': AXES + ('both',),
                   'profile': PROFILES, 'clock': CLOCKS}


def graph_choices(context) -> dict:
    """Return the graph's choices (controller, variant, axis, profile, clock), checked."""
    return {name: choice(context, name, allowed) for name, allowed in GRAPH_ARGUMENTS.items()}


def realtime_priority(context) -> int | None:
    """Return ``realtime_priority`` as an int (None: ''), or raise naming it and its range."""
    from hydroservo_ros.scheduling import check_realtime_priority
    text = LaunchConfiguration('realtime_priority').perform(context).strip()
    if not text:
        return None
    try:
        return check_realtime_priority(int(text) if text.lstrip('-').isdigit() else text,
                                       f'realtime_priority:={text!r}')
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None


def cpu_affinity(context, name: str = 'cpu_affinity') -> str:
    """Return the CPU list of launch argument ``name``, or raise naming it and what is allowed."""
    from hydroservo_ros.scheduling import parse_cpu_list
    text = LaunchConfiguration(name).perform(context).strip()
    try:
        parse_cpu_list(text, f'{name}:={text!r}')
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    return text


def clock_parameters(context, clock_mode: bool = True) -> dict:
    """Return the parameters of ``clock:=lockstep`` (use_sim_time, clock_mode), or none."""
    return graph.clock_parameters(choice(context, 'clock', CLOCKS), clock_mode)


#: ``recorder`` choices: the rosbags recorder node, or ``ros2 bag record``.
RECORDERS = ('node', 'ros2bag')


def records_lockstep(context) -> bool:
    """Whether the recorder node records a lockstep run (then sample 0 waits for it)."""
    return (flag(context, 'record') and choice(context, 'recorder', RECORDERS) == 'node'
            and bool(clock_parameters(context)))


def recording_actions(context, directory: str) -> list:
    """Return the recorder (node or ``ros2 bag record``) if ``record:=true``, else nothing."""
    if not flag(context, 'record'):
        return []
    how = choice(context, 'recorder', RECORDERS)
    bag = LaunchConfiguration('bag').perform(context).strip()
    if how == 'node':
        overrides = {'output': bag} if bag else {}
        overrides.update(clock_parameters(context, clock_mode=False))
        if cpu_affinity(context, 'recorder_cpu_affinity'):
            overrides['cpu_affinity'] = cpu_affinity(context, 'recorder_cpu_affinity')
        if records_lockstep(context):
            overrides['await_publishers'] = graph.recorder_awaits(
                choice(context, 'axis', graph.AXIS_CHOICES))
        return [Node(package=PACKAGE, executable='recorder', name='recorder', output='screen',
                     parameters=[graph.node_parameters(os.path.join(directory, 'recorder.yaml'),
                                                       'recorder', overrides)])]
    from hydroservo_ros import topics
    cmd = ['ros2', 'bag', 'record', '-s', 'mcap']
    if clock_parameters(context):
        cmd.append('--use-sim-time')
    if bag:
        cmd += ['-o', bag]
    return [ExecuteProcess(cmd=cmd + list(topics.all_topics(AXES)), output='screen',
                           name='ros2_bag_record')]


def controller_params(context) -> str:
    """Return the ``controller_params`` argument ('': the config directory's file)."""
    return LaunchConfiguration('controller_params').perform(context).strip()


def spec_nodes(specs) -> list:
    """Return one launch_ros ``Node`` per :class:`hydroservo_ros.graph.NodeSpec`."""
    return [Node(package=PACKAGE, executable=spec.executable, name=spec.name, output='screen',
                 parameters=list(spec.parameters))
            for spec in specs]


def controller_specs(context, directory: str, period: float | None = None) -> list:
    """Return the reference(s) and controller(s) alone (rig.launch.py: the bus is the plant).

    As :class:`hydroservo_ros.graph.NodeSpec`; with ``period`` [s] the controllers are
    discretized at it and the references publish at its rate
    (:func:`hydroservo_ros.graph.at_sample_period`).
    """
    specs = graph.controller_specs(directory, controller_params=controller_params(context),
                                   **graph_choices(context))
    if period is not None:
        specs = graph.at_sample_period(specs, period)
    return graph.with_scheduling(specs, realtime_priority(context), cpu_affinity(context))


def graph_actions(context, directory: str) -> list:
    """Return plant_sim, the reference(s) and the controller(s), as one or several processes.

    ``process:=separate``: one ``Node`` per :class:`hydroservo_ros.graph.NodeSpec`.
    ``process:=composed``: one ``sim_graph`` process with the same choices, which builds the
    same specs in one process.
    """
    choices = graph_choices(context)
    extra = controller_params(context)
    wait_for = 'recorder' if records_lockstep(context) else ''
    if choice(context, 'process', graph.PROCESSES) == 'composed':
        arguments = [f'--{name.replace("_", "-")}={value}' for name, value in choices.items()]
        arguments.append(f'--config-dir={directory}')
        if wait_for:
            arguments.append(f'--lockstep-wait-for={wait_for}')
        if realtime_priority(context) is not None:
            arguments.append(f'--realtime-priority={realtime_priority(context)}')
        if cpu_affinity(context):
            arguments.append(f'--cpu-affinity={cpu_affinity(context)}')
        if extra:
            arguments.append(f'--controller-params={extra}')
        # No name, no parameters: a node name or a dict given to the process would reach
        # every node in it (global arguments); sim_graph gives each node its own.
        return [Node(package=PACKAGE, executable='sim_graph', output='screen',
                     arguments=arguments)]
    return spec_nodes(graph.with_scheduling(
        graph.sim_specs(directory, controller_params=extra, wait_for=wait_for, **choices),
        realtime_priority(context), cpu_affinity(context)))


def _setup(context, *args, **kwargs) -> list:
    directory = config_dir(LaunchConfiguration('config_dir').perform(context).strip())
    return recording_actions(context, directory) + graph_actions(context, directory)


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of the simulated bench."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=_setup)])
