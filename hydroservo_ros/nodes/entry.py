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

"""Console-script entry points of the nodes: usage on -h, one line where ROS 2 is missing.

pip installs ``plant_sim`` and the other node scripts into the environment's bin/ whether or
not rclpy is there. Each node's entry point answers ``-h``/``--help`` (outside
``--ros-args``) with its usage and starts nothing (sim_graph's own parser answers it);
otherwise it checks for rclpy and the message packages,
then imports the node module and runs its ``main``.
"""

from __future__ import annotations

import importlib
import sys
import textwrap

#: The node modules (hydroservo_ros.nodes.<name>), one console script each.
#: sim_graph is no node of its own: plant_sim, reference(s), controller(s) in one process.
NODES = ('plant_sim', 'reference', 'linear_controller', 'smc_controller', 'recorder',
         'can_bridge', 'sim_graph')
HINT = ("install the package's ros extra (pip install '.[ros]', which brings rclpy from "
        'PyPI) or source a ROS 2 Jazzy install (source /opt/ros/jazzy/setup.bash)')


#: What each node does and the shipped parameter files it is started with (docs/ros.md).
USAGE = {
    'plant_sim': ('the simulated bench: publishes the sensor topics, integrates the model '
                  'with the valve commands', 'bench.yaml plant_sim.yaml'),
    'reference': ('publishes the position set-point /<axis>/reference of one axis',
                  'reference.yaml'),
    'linear_controller': ('P-PI cascade of one axis: /<axis>/position -> /<axis>/valve_cmd',
                          'linear_controller.yaml'),
    'smc_controller': ('sliding-mode controller of one axis: /<axis>/position -> '
                       '/<axis>/valve_cmd', 'smc_controller.yaml'),
    'recorder': ('records the topic table to a rosbag2 bag (output: its directory)',
                 'recorder.yaml'),
    'can_bridge': ("lifecycle node: the rig's CAN bus behind the sensor and valve topics; "
                   'unconfigured until configure and activate, or -p autostart:=true',
                   'can_bridge.yaml'),
}


def wants_help(args: list[str]) -> bool:
    """Return True if ``-h`` or ``--help`` is among ``args`` outside a ``--ros-args`` section."""
    in_ros = False
    for arg in args:
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif not in_ros and arg in ('-h', '--help'):
            return True
    return False


def usage(name: str) -> str:
    """Return the ``--help`` text of node ``name``."""
    text, files = USAGE[name]
    config = ' '.join(f'--params-file $CONFIG/{f}' for f in files.split())
    paragraphs = [
        f'{name}: {text}.',
        'Run it with its parameter file(s), where $CONFIG is the config/ folder of the clone '
        'or share/hydroservo_ros/config of the install:',
        f'  {name} --ros-args {config}',
        'Give -p after the parameter files to override what they set. A bad value stops the '
        'node with the parameter, its value and the allowed range.',
        'Parameters, topics and launch files: docs/ros.md of the package source.']
    return '\n\n'.join(
        [f'usage: {name} [-h] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]']
        + [p if p.startswith(' ') else textwrap.fill(p, 79) for p in paragraphs])


def run_node(name: str) -> int:
    """Run node ``name``'s main; exit code 1 with one line on stderr if ROS 2 is missing."""
    if name in USAGE and wants_help(sys.argv[1:]):
        print(usage(name))
        return 0
    try:
        importlib.import_module('rclpy')
        importlib.import_module('rcl_interfaces.msg')
    except ImportError as exc:
        print(f'{name}: ROS 2 is not available ({exc}): {HINT}', file=sys.stderr)
        return 1
    return importlib.import_module(f'hydroservo_ros.nodes.{name}').main()


def plant_sim() -> int:
    """Entry point of ``plant_sim``."""
    return run_node('plant_sim')


def reference() -> int:
    """Entry point of ``reference``."""
    return run_node('reference')


def linear_controller() -> int:
    """Entry point of ``linear_controller``."""
    return run_node('linear_controller')


def smc_controller() -> int:
    """Entry point of ``smc_controller``."""
    return run_node('smc_controller')


def recorder() -> int:
    """Entry point of ``recorder``."""
    return run_node('recorder')


def can_bridge() -> int:
    """Entry point of ``can_bridge``."""
    return run_node('can_bridge')


def sim_graph() -> int:
    """Entry point of ``sim_graph`` (the composed graph, one process)."""
    return run_node('sim_graph')
