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

"""The node scripts' entry points: one line where ROS 2 is missing, the node where it is."""

import ast
from pathlib import Path
import subprocess
import sys

from hydroservo_ros.nodes import entry
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_setup_installs_every_node_through_the_entry_module():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    nodes = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                 and any(getattr(t, 'id', None) == 'NODES' for t in node.targets))
    assert tuple(ast.literal_eval(nodes)) == entry.NODES
    assert "f'{node} = hydroservo_ros.nodes.entry:{node}'" in (ROOT / 'setup.py').read_text()
    assert all(callable(getattr(entry, name)) for name in entry.NODES)


@pytest.mark.parametrize('name', entry.NODES)
def test_without_rclpy_one_line_and_exit_code_1(name):
    # sys.modules[...] = None makes the import fail as on a machine without the ros extra.
    code = ('import sys; sys.modules["rclpy"] = None; '
            f'from hydroservo_ros.nodes import entry; sys.exit(entry.{name}())')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{name}: ROS 2 is not available'), lines
    assert 'ros extra' in lines[0] and 'source' in lines[0]
    assert 'Traceback' not in result.stderr


def test_with_rclpy_the_node_runs():
    pytest.importorskip('rclpy')
    # A bad parameter file: the node itself starts, parses and refuses it (exit code 1 and
    # the node's own message, not the entry module's).
    result = subprocess.run([sys.executable, '-c',
                             'import sys; from hydroservo_ros.nodes import entry; '
                             'sys.exit(entry.reference())', '--ros-args', '-p', 'rate:=-1.0'],
                            capture_output=True, text=True, timeout=120)
    assert 'ROS 2 is not available' not in result.stderr
    assert result.returncode != 0 and 'rate' in result.stdout + result.stderr, result
