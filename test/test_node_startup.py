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

"""Starting a node on real rclpy: --help, parameter files as the offline loader reads them.

The console scripts run as real processes (fixture ``processes``); the parameter values are
read from nodes built in-process on real rclpy (fixture ``ros``) and compared with what the
offline loader makes of the same file.
"""

from pathlib import Path
import subprocess
import sys

from hydroservo_ros.control.smc import SmcParams
from hydroservo_ros.nodes import entry
from hydroservo_ros.nodes.options import ControllerNodeOptions
from hydroservo_ros.params import flatten, load_split, ParameterError, read_ros_params
from node_checks import CONFIG, ros_args
import pytest
from ros_harness import BIN

SMC = CONFIG / 'smc_controller.yaml'
SHIPPED_KP = 4.5     # config/smc_controller.yaml


def _lines(text):
    return [line for line in text.splitlines() if line.strip()]


# -- --help -------------------------------------------------------------------------------------
@pytest.mark.parametrize('name', sorted(entry.USAGE))
def test_help_prints_usage_and_starts_nothing(name, tmp_path):
    for flag in ('--help', '-h'):
        result = subprocess.run([str(BIN / name), flag], capture_output=True, text=True,
                                cwd=tmp_path, timeout=60, stdin=subprocess.DEVNULL)
        assert result.returncode == 0, result.stderr
        assert result.stdout.startswith(f'usage: {name} '), result.stdout
        for path in entry.USAGE[name][1].split():
            assert f'$CONFIG/{path}' in result.stdout
        assert 'docs/ros.md' in result.stdout and result.stderr == ''
    assert list(tmp_path.iterdir()) == []      # the recorder made no bag folder


@pytest.mark.parametrize('name', sorted(entry.USAGE))
def test_help_never_imports_rclpy(name):
    code = (f'import sys; sys.argv = ["{name}", "--help"]; '
            'from hydroservo_ros.nodes import entry; '
            f'code = entry.{name}(); '
            'sys.exit(3 if "rclpy" in sys.modules else code)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result


def test_help_only_outside_ros_args():
    assert entry.wants_help(['-h'])
    assert entry.wants_help(['--ros-args', '-p', 'a:=1', '--', '--help'])
    assert not entry.wants_help(['--ros-args', '--help'])
    assert not entry.wants_help(['--ros-args', '--params-file', 'x.yaml'])


def test_sim_graph_help(tmp_path):
    result = subprocess.run([str(BIN / 'sim_graph'), '--help'], capture_output=True,
                            text=True, cwd=tmp_path, timeout=120, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('usage: sim_graph') and 'docs/ros.md' in result.stdout


# -- parameter files the node refuses, in one line, as the offline loader does -----------------
BROKEN = {
    'missing': None,
    'broken_yaml': 'reference:\n  ros__parameters:\n    rate: [1,\n',
    'empty': '',
    'section_less': 'rate: 500.0\n',
    'other_node': 'plant_sim:\n  ros__parameters:\n    command_timeout: 0.1\n',
}
REASON = {'missing': 'cannot read the parameter file', 'broken_yaml': 'not valid YAML',
          'empty': 'not a ROS parameter file', 'section_less': 'not a ROS parameter file',
          'other_node': 'no section for node'}


@pytest.mark.parametrize('case', sorted(BROKEN))
def test_bad_parameter_file_one_line_exit_1(case, processes, tmp_path):
    path = tmp_path / f'{case}.yaml'
    if BROKEN[case] is not None:
        path.write_text(BROKEN[case])
    with pytest.raises(ParameterError) as offline:
        read_ros_params(path, 'reference')
    proc = processes(['reference', *ros_args(path)])
    assert proc.proc.wait(timeout=60) == 1
    lines = _lines(proc.output())
    assert len(lines) == 1, lines
    assert lines[0].startswith('reference: invalid parameter file: ') and str(path) in lines[0]
    assert REASON[case] in lines[0] and REASON[case] in str(offline.value)
    if case != 'other_node':     # the same words; the node names itself with its namespace
        assert lines[0].endswith(str(offline.value)), (lines[0], str(offline.value))


def test_recorder_output_that_cannot_be_made_one_line_exit_1(processes, tmp_path):
    proc = processes(['recorder', '--ros-args', '-p', 'output:=/proc/forbidden/x'],
                     cwd=tmp_path)
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    errors = [line for line in _lines(out) if not line.startswith('[INFO]')]
    assert len(errors) == 1, out
    assert errors[0].startswith('[FATAL]') and "output = '/proc/forbidden/x'" in errors[0]
    assert '/proc/forbidden does not exist' in errors[0]
    assert 'Traceback' not in out


# -- one file, the same values for the node and the offline loader ------------------------------
def _smc_file(tmp_path: Path, **lines: str) -> Path:
    text = SMC.read_text()
    for key, value in lines.items():
        old = next(line for line in text.splitlines() if line.startswith(f'    {key}:'))
        text = text.replace(old, f'    {key}: {value}')
    path = tmp_path / 'smc_controller.yaml'
    path.write_text(text)
    return path


def test_node_and_offline_read_ints_and_exponents_alike(ros, tmp_path):
    from hydroservo_ros.nodes.smc_controller import SmcControllerNode
    # An int where a float is declared, and floats PyYAML alone would read as strings.
    path = _smc_file(tmp_path, kp='5', tank_pressure='1.5e5', min_pressure_drop='2e5')
    node = ros.start(SmcControllerNode, path)
    _, law = load_split(path, 'smc_controller', ControllerNodeOptions, SmcParams)
    assert (law.kp, law.tank_pressure, law.min_pressure_drop) == (5.0, 1.5e5, 2e5)
    for name, value in flatten(law).items():
        got = node.get_parameter(name).value
        assert got == value and type(got) is type(value), (name, got, value)
    # -p takes an int for a float parameter too; out of range it is refused by name.
    other = ros.start(SmcControllerNode, SMC, kp=6)
    assert other.get_parameter('kp').value == 6.0
    with pytest.raises(ParameterError, match=r'parameter kp.*allowed'):
        ros.start(SmcControllerNode, SMC, kp=-6)


def test_node_and_offline_refuse_a_quoted_number(ros, tmp_path):
    from hydroservo_ros.nodes.smc_controller import SmcControllerNode
    path = _smc_file(tmp_path, tank_pressure="'1.5e5'")
    with pytest.raises(ParameterError) as offline:
        load_split(path, 'smc_controller', ControllerNodeOptions, SmcParams)
    with pytest.raises(ParameterError) as online:
        ros.start(SmcControllerNode, path)
    for info in (offline, online):
        assert 'tank_pressure' in str(info.value) and '1.5e5' in str(info.value)


# -- -p and --params-file: which value wins ------------------------------------------------------
#: docs/ros.md's rule: every -p goes into a /** section, a file's entries into its sections;
#: the last value within a section wins, and of two sections the one that appeared later.
ORDERS = [(['--params-file', str(SMC), '-p', 'kp:=5.0'], 5.0),
          (['-p', 'kp:=6.0', '--params-file', str(SMC)], SHIPPED_KP),
          (['-p', 'kp:=6.0', '--params-file', str(SMC), '-p', 'kp:=7.0'], SHIPPED_KP),
          (['--params-file', str(SMC), '-p', 'kp:=6.0', '-p', 'kp:=7.0'], 7.0),
          (['--params-file', str(SMC), '--params-file', 'SECOND'], 2.0),
          (['--params-file', str(SMC), '-p', 'kp:=6.0', '--params-file', 'SECOND'], 6.0)]


def _args(args, tmp_path):
    second = tmp_path / 'second.yaml'
    second.write_text('smc_controller:\n  ros__parameters:\n    kp: 2.0\n')
    return [str(second) if a == 'SECOND' else a for a in args]


@pytest.mark.parametrize('args, kp', ORDERS)
def test_file_and_p_order_in_the_node_command_line(ros, args, kp, tmp_path):
    from hydroservo_ros.nodes.smc_controller import SmcControllerNode
    node = SmcControllerNode(context=ros.context,
                             cli_args=['--ros-args', *_args(args, tmp_path)])
    ros.nodes.append(node)
    assert node.get_parameter('kp').value == kp


@pytest.mark.parametrize('args, kp', ORDERS)
def test_file_and_p_order_in_the_process_command_line(args, kp, tmp_path):
    # The command line of `ros2 run` / the console script: rcl's global arguments.
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from hydroservo_ros.nodes.smc_controller import SmcControllerNode
    context = Context()
    rclpy.init(args=['smc_controller', '--ros-args', *_args(args, tmp_path)], context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = SmcControllerNode(context=context)
        try:
            assert node.get_parameter('kp').value == kp
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
