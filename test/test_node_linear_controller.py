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

"""linear_controller on real rclpy: parameters, topics, control, safety, logging, shutdown.

In-process tests build the real node class with the command line ``ros2 run`` gives it
(``ros`` fixture) and talk to it over DDS only; the shutdown and start-up tests run the
console script as a real process (``processes`` fixture), driven by the same probe.
"""

from collections import Counter
import math
import signal
import time

from hydroservo_ros import topics
from hydroservo_ros.control.linear import LinearController, LinearParams
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.nodes.linear_controller import LinearControllerNode
from hydroservo_ros.nodes.options import CONTROLLER_READ_ONLY, ControllerNodeOptions
from node_checks import (check_defaults_match_yaml, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, ControllerRig, joint_state,
                         node_statuses, params_file, RIG_PARAMS, ros_args)
import pytest

YAML = CONFIG / 'linear_controller.yaml'
NAME = 'linear_controller'
AXIS = 'compression'
#: Long enough that a loaded test machine never makes the inputs stale by itself.
CALM = {'stale_timeout': 2.0, **RIG_PARAMS}


def _running(rig):
    """Run samples until the node computes (recovery_time after its start); fail if not."""
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0), \
        'the controller never left neutral'


def _neutral_warnings(ros):
    return ros.logs(name=NAME, severity='WARN', contains='neutral command')


def test_parameters_and_defaults_match_yaml(ros):
    node = ros.start(LinearControllerNode, YAML)
    check_parameters(node, [ControllerNodeOptions, LinearParams], [(YAML, NAME)],
                     CONTROLLER_READ_ONLY)
    check_defaults_match_yaml(ControllerNodeOptions, YAML, NAME)
    assert node.controller.name == 'linear'


def test_topics_types_and_qos_match_the_table(ros):
    node = ros.start(LinearControllerNode, YAML, axis='traction')
    axis = 'traction'
    assert node.axis == axis
    check_endpoints(
        ros, node,
        publishes={topics.valve_cmd(axis), topics.DIAGNOSTICS, topics.CONFIG},
        subscribes={topics.position(axis), topics.reference(axis)})   # what the law reads


def test_measurement_leads_to_the_core_controllers_command(ros, tmp_path):
    node = ros.start(LinearControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros, pressures=False)
    rig.p1 = rig.p2 = rig.pump = math.nan   # the P-PI law needs the position only
    positions = [0.2 + 2.0e-5 * k for k in range(300)]
    for k, position in enumerate(positions):
        rig.position = position
        assert rig.step(), f'no command for sample {k}'
    ros.spin_for(0.3)
    # One command per position sample, in order (the watchdog's neutral only comes before).
    commands = rig.commands()[-len(positions):]
    assert len(rig.commands()) >= len(positions)
    start = next(k for k, u in enumerate(commands) if u != 0.0)
    assert start >= 1
    running = commands[start:]
    assert len(running) >= 100
    core = LinearController(node.controller.config, node.controller.control_period)
    core.reset()
    expected = [core.update(0.0, AxisMeasurement(0.0, p, 0.0, 0.0, 0.0, 0.0),
                            Reference(rig.reference, 0.0)) for p in positions[start:]]
    assert running == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert len(set(running)) > 10        # the ramp changes the command: a real comparison


def test_stale_measurement_gives_neutral_and_warns(ros):
    ros.start(LinearControllerNode, YAML, **RIG_PARAMS, diagnostics_period=0.1)
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros, pressures=False)
    _running(rig)
    text = 'neutral command: no position for more than 0.05 s'
    logged = len(ros.logs(name=NAME, severity='WARN', contains=text))   # also at the start
    rig.send_position = False
    assert ros.spin_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    assert ros.spin_until(lambda: any(s['level'] == 1 and 'no position' in s['message']
                                      for s in node_statuses(diagnostics, NAME)), 5.0)
    assert ros.spin_until(
        lambda: len(ros.logs(name=NAME, severity='WARN', contains=text)) > logged, 5.0)


def test_nan_position_gives_neutral(ros):
    ros.start(LinearControllerNode, YAML, **RIG_PARAMS, diagnostics_period=0.1)
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros, pressures=False)
    _running(rig)
    rig.position = math.nan
    rig.steps(3)
    count = len(rig.commands())
    rig.steps(10)
    assert set(rig.commands()[count:]) == {0.0}
    assert ros.wait_for_log('neutral command: position not finite', name=NAME)
    assert rig.run_until(lambda: any(s['level'] == 2 and 'position not finite' in s['message']
                                     for s in node_statuses(diagnostics, NAME)))


def test_fault_latch_is_reset_only_when_auto_reset_allows(ros, tmp_path):
    # CALM: no samples flow during the parameter service calls, and with auto_reset off a
    # stale position would keep the node neutral before the fault is even seen.
    node = ros.start(LinearControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros, pressures=False)
    _running(rig)
    assert ros.set_parameter(NAME, 'auto_reset', False) == 'Set parameter successful'
    node.controller.state[0] = 1.0   # the latched fault flag (kinds.FAULT), as a NaN leaves it
    assert rig.run_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    rig.run(0.3)                     # good data, but auto_reset is off: stays neutral
    assert rig.commands()[-1] == 0.0 and node.controller.fault
    assert ros.wait_for_log('neutral command: controller fault', name=NAME)
    assert ros.set_parameter(NAME, 'auto_reset', True) == 'Set parameter successful'
    _running(rig)
    assert not node.controller.fault


def test_invalid_updates_are_refused_with_the_reason(ros):
    node = ros.start(LinearControllerNode, YAML)
    out = ros.set_parameter(NAME, 'kv', -0.1)
    assert out.startswith('Setting parameter failed') and 'kv' in out
    out = ros.set_parameter(NAME, 'command_limit', 0.15)
    assert out.startswith('Setting parameter failed') and 'command_limit' in out
    out = ros.set_parameter(NAME, 'stale_timeout', 0.0)
    assert out.startswith('Setting parameter failed') and 'stale_timeout' in out
    out = ros.set_parameter(NAME, 'kp', 2)   # an integer for a double
    assert out.startswith('Setting parameter failed: Wrong parameter type')
    assert node.controller.config == LinearParams(**{
        k: node.get_parameter(k).value for k in LinearParams.__dataclass_fields__})
    assert node.get_parameter('kp').value == 1.0 and node.get_parameter('kv').value == 0.108
    assert node.get_parameter('stale_timeout').value == 0.05
    out = ros.set_parameter(NAME, 'kp', 2.0)
    assert out == 'Set parameter successful' and node.controller.config.kp == 2.0


def test_valid_update_takes_effect_and_keeps_the_integrator(ros, tmp_path):
    node = ros.start(LinearControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros, pressures=False)
    _running(rig)
    rig.steps(30)
    ros.spin_for(0.3)                    # a sample the rig sent ahead is computed by now
    state = node.controller.state.copy()
    assert any(state[1:] != 0.0)     # the PI and the filters hold something to keep
    assert ros.set_parameter(NAME, 'kv', 0.2) == 'Set parameter successful'
    assert node.controller.config.kv == 0.2
    assert list(node.controller.state) == list(state)
    core = LinearController(node.controller.config, node.controller.control_period)
    core.state[:] = state
    expected = core.update(0.0, AxisMeasurement(0.0, rig.position, 0.0, 0.0, 0.0, 0.0),
                           Reference(rig.reference, 0.0))
    assert rig.step()
    assert rig.commands()[-1] == pytest.approx(expected, rel=1e-12)


def test_stale_timeout_update_reschedules_the_watchdog(ros):
    node = ros.start(LinearControllerNode, YAML, **RIG_PARAMS)
    assert ros.set_parameter(NAME, 'stale_timeout', 0.2) == 'Set parameter successful'
    periods = sorted(t.timer_period_ns for t in node.timers if not t.is_canceled())
    assert periods == [50_000_000, 1_000_000_000]   # min(0.05, 0.2 / 2) s and 1 Hz
    # ... and the node really waits 0.2 s now before it calls a position stale.
    rig = ControllerRig(ros, pressures=False)
    _running(rig)
    rig.send_position = False
    stopped = time.monotonic()
    assert ros.spin_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    assert time.monotonic() - stopped >= 0.2
    assert ros.wait_for_log('neutral command: no position for more than 0.2 s', name=NAME)


# -- logging of the neutral reasons ------------------------------------------------------------
@pytest.mark.slow
def test_alternating_reasons_are_each_logged_once(ros):
    # The traction axis without a traction reference, position samples with gaps longer
    # than stale_timeout: each sample says "reference stale", the watchdog between samples
    # "no position". Once seen in the field: 98 warnings in 37 s, one per switch.
    axis = 'traction'
    ros.start(LinearControllerNode, YAML, **RIG_PARAMS, axis=axis)
    rig = ControllerRig(ros, axis, pressures=False)
    for _ in range(25):
        ros.publish(topics.position(axis), joint_state(axis, 0.2))
        ros.spin_for(0.12)
    assert len(rig.commands()) > 50 and set(rig.commands()) == {0.0}
    warnings = Counter(_neutral_warnings(ros))
    assert warnings == {'neutral command: reference stale': 1,
                        'neutral command: no position for more than 0.05 s': 1}, warnings


def test_reasons_are_logged_again_after_a_recovery(ros, tmp_path):
    ros.start(LinearControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros, pressures=False)
    _running(rig)

    def episode(attribute, reason):
        good = getattr(rig, attribute)
        setattr(rig, attribute, math.nan)
        assert rig.run_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
        rig.run(0.05)
        setattr(rig, attribute, good)
        _running(rig)
        return Counter(_neutral_warnings(ros))[f'neutral command: {reason}']
    assert episode('reference', 'reference not finite') == 1
    assert episode('position', 'position not finite') == 1   # a new reason: logged
    rig.run(1.1)                        # past the throttle of the repeats of one reason
    assert episode('reference', 'reference not finite') == 2


# -- the console script as a real process --------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_process_with_a_final_neutral_command(ros, processes, tmp_path,
                                                               signum):
    # The shipped file, then CALM: a loaded machine must not make the node neutral just
    # before the signal (the final neutral command would then prove nothing).
    calm = tmp_path / 'calm.yaml'
    calm.write_text(f'{NAME}:\n  ros__parameters:\n    stale_timeout: 2.0\n'
                    '    timing_monitor: false\n')
    proc = processes([NAME, *ros_args(YAML, calm)])
    rig = ControllerRig(ros, timeout=30.0, pressures=False)
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0, timeout=30.0), \
        proc.output()
    code = rig.stop_while_driven(proc, signum)
    output = proc.output()
    assert code == 0, output
    assert 'Traceback' not in output, output
    assert 'shutdown: neutral published' in output
    assert rig.commands()[-1] == 0.0
    assert any(u != 0.0 for u in rig.commands()[-20:-1]), 'the node was not computing'


@pytest.mark.parametrize('old, new, name', [('kp: 1.0', "kp: '1.0'", 'parameter kp'),
                                            ('kv: 0.108', 'kvv: 0.108', 'kvv')])
def test_invalid_parameter_file_exits_1_naming_the_parameter(processes, tmp_path, old, new,
                                                             name):
    bad = tmp_path / 'linear.yaml'
    bad.write_text(YAML.read_text().replace(old, new))
    assert bad.read_text() != YAML.read_text()
    proc = processes([NAME, *ros_args(bad)])
    assert proc.proc.wait(timeout=60) == 1, proc.output()
    fatal = [line for line in proc.output().splitlines() if '[FATAL]' in line]
    assert fatal and name in fatal[0], proc.output()
    assert 'Traceback' not in proc.output()
