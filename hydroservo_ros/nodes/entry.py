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

"""Console-script entry points of the nodes: one line, not a traceback, where ROS 2 is missing.

pip installs ``plant_sim`` and the other node scripts into the environment's bin/ whether or
not rclpy is there. Each entry point checks for rclpy and the message packages first, then
imports the node module and runs its ``main``.
"""

from __future__ import annotations

import importlib
import sys

#: The node modules (hydroservo_ros.nodes.<name>), one console script each.
#: sim_graph is no node of its own: plant_sim, reference(s), controller(s) in one process.
NODES = ('plant_sim', 'reference', 'linear_controller', 'smc_controller', 'recorder',
         'can_bridge', 'sim_graph')
HINT = ("install the package's ros extra (pip install '.[ros]', which brings rclpy from "
        'PyPI) or source a ROS 2 Jazzy install (source /opt/ros/jazzy/setup.bash)')


def run_node(name: str) -> int:
    """Run node ``name``'s main; exit code 1 with one line on stderr if ROS 2 is missing."""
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
