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

"""smc_controller on real rclpy: parameters, topics, control, safety, shutdown.

In-process tests build the real node class with the command line ``ros2 run`` gives it
(``ros`` fixture) and talk to it over DDS only; the shutdown and start-up tests run the
console script as a real process (``processes`` fixture), driven by the same probe.
"""

import math
import time

from hydroservo_ros import topics
from hydroservo_ros.control.smc import SmcController, SmcParams
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.nodes.options import CONTROLLER_READ_ONLY, ControllerNodeOptions
from hydroservo_ros.nodes.smc_controller import SmcControllerNode
from node_checks import (check_defaults_match_yaml, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, ControllerRig, joint_state, node_statuses,
                         params_file, RIG_PARAMS, ros_args, SIGNAL_CASES, SPUN)
import pytest

YAML = CONFIG / 'smc_controller.yaml'
NAME = 'smc_controller'
AXIS = 'compression'
#: Long enough that a loaded test machine never makes the inputs stale by itself.
CALM = {'stale_timeout': 2.0, **RIG_PARAMS}
NS = 1_000_000_000


def _running(rig):
    """Run samples until the node computes (recovery_time after its start); fail if not."""
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0), \
        'the controller never left neutral'


def test_parameters_and_defaults_match_yaml(ros):
    node = ros.start(SmcControllerNode, YAML)
    check_parameters(node, [ControllerNodeOptions, SmcParams], [(YAML, NAME)],
                     CONTROLLER_READ_ONLY)
    check_defaults_match_yaml(ControllerNodeOptions, YAML, NAME)
    assert node.controller.config.variant == 'sigmoid'
    assert node.controller.name == 'smc_ff_sigmoid'


def test_topics_types_and_qos_match_the_table(ros):
    node = ros.start(SmcControllerNode, YAML)
    check_endpoints(
        ros, node,
        publishes={topics.valve_cmd(AXIS), topics.DIAGNOSTICS, topics.CONFIG},
        # What the feed-forward law reads: not the load cell.
        subscribes={topics.position(AXIS), topics.pressure_bottom(AXIS),
                    topics.pressure_rod(AXIS), topics.PUMP_PRESSURE, topics.reference(AXIS)})


def test_axis_from_the_command_line(ros):
    # The file leaves axis unset, so -p axis:=... works wherever it stands.
    node = ros.start(SmcControllerNode, YAML, axis='traction')
    assert node.axis == 'traction'
    check_endpoints(
        ros, node,
        publishes={'/traction/valve_cmd', topics.DIAGNOSTICS, topics.CONFIG},
        subscribes={'/traction/position', '/traction/pressure/bottom', '/traction/pressure/rod',
                    topics.PUMP_PRESSURE, '/traction/reference'})


def test_measurement_leads_to_the_core_controllers_command(ros, tmp_path):
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros)
    positions = [0.2 + 2.0e-5 * k for k in range(300)]
    for k, position in enumerate(positions):
        rig.position = position
        assert rig.step(), f'no command for sample {k}'
    ros.spin_for(0.3)                    # the last commands in flight
    # One command per position sample, in order; before the first one the watchdog sends
    # neutral every 0.05 s (never after: stale_timeout is 2 s).
    commands = rig.commands()[-len(positions):]
    assert len(rig.commands()) >= len(positions)
    start = next(k for k, u in enumerate(commands) if u != 0.0)
    assert start >= 1                    # neutral until recovery_time of fresh data
    running = commands[start:]
    assert len(running) >= 100
    # Same law, same inputs: the node's commands are the core controller's, sample by sample,
    # from the reset at the end of the recovery on.
    core = SmcController(node.controller.config, node.controller.control_period)
    core.reset()
    expected = [core.update(0.0, AxisMeasurement(0.0, p, rig.p1, rig.p2, rig.pump, 0.0),
                            Reference(rig.reference, 0.0)) for p in positions[start:]]
    assert running == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert len(set(running)) > 10        # the ramp changes the command: a real comparison
    assert all(u > 0.0 for u in running)  # reference above the position: extend
    diagnostics = collect_diagnostics(ros)
    assert rig.run_until(lambda: any(s['message'] == 'running' and s['level'] == 0
                                     for s in node_statuses(diagnostics, NAME)))


def test_each_command_carries_the_stamp_of_the_sample_it_answers(ros, tmp_path):
    """The stamp lets plant_sim and can_bridge age a command by its sample (issue 15 item 1)."""
    ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros)
    rig.position_stamp_ns = 1_700_000_000 * 1_000_000_000
    rig.stamp_step_ns = 1_000_000
    before = len(rig.commands())
    for k in range(200):
        rig.position = 0.2 + 2.0e-5 * k
        assert rig.step(), f'no command for sample {k}'
    ros.spin_for(0.3)
    sent = [rig.position_stamp_ns - (199 - k) * 1_000_000 for k in range(200)]
    answered = [s for s in rig.command_stamps()[before:] if s in set(sent)]
    assert answered == sent                          # one per sample, in order, its stamp
    # The first position is logged, once (a restarted controller's wait for data shows).
    assert len(ros.logs(name=NAME, contains=f'first /{AXIS}/position sample received')) == 1
    assert any(u != 0.0 for u in rig.commands()[-100:])   # the neutral ones and the computed


def test_lockstep_computes_once_per_sample_when_all_its_inputs_are_in(ros, tmp_path):
    """clock_mode lockstep: inputs matched by stamp, in any order (issue 10 item 3).

    The inputs are those the law reads: the position, the three pressures, the reference;
    the node does not subscribe to the load cell.
    """
    from sensor_msgs.msg import FluidPressure
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **CALM),
                     clock_mode='lockstep')
    rig = ControllerRig(ros)           # matched publishers of every input, a command reader
    p1, p2, pump = 4.8e6, 5.3e6, 1.01e7

    def stamped(msg, stamp_ns):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS)
        return msg

    def inputs(k, x):
        s = (k + 1) * 1_000_000
        return [
            (topics.pressure_bottom(AXIS), stamped(FluidPressure(fluid_pressure=p1), s)),
            (topics.reference(AXIS), joint_state(AXIS, 0.21, 0.0, s)),
            (topics.PUMP_PRESSURE, stamped(FluidPressure(fluid_pressure=pump), s)),
            (topics.position(AXIS), joint_state(AXIS, x, None, s)),
            (topics.pressure_rod(AXIS), stamped(FluidPressure(fluid_pressure=p2), s)),
        ]
    core = SmcController(node.controller.config, node.controller.control_period)
    core.reset()
    before = len(rig.commands())
    got = []
    for k in range(40):
        x = 0.2 + 1e-5 * k
        msgs = inputs(k, x)
        order = [(k + j) % len(msgs) for j in range(len(msgs))]   # the position anywhere
        for j in order[:-1]:
            ros.publish(*msgs[j])
        ros.spin_for(0.02)
        assert len(rig.commands()) == before + k, f'sample {k} computed before it was whole'
        ros.publish(*msgs[order[-1]])
        assert ros.spin_until(lambda: len(rig.commands()) == before + k + 1, 10.0), k
        got.append((rig.command_stamps()[-1], rig.commands()[-1]))
        expected = core.update(k * 1e-3, AxisMeasurement(k * 1e-3, x, p1, p2, pump, 0.0),
                               Reference(0.21, 0.0))
        assert got[-1] == ((k + 1) * 1_000_000, pytest.approx(expected, rel=1e-12)), k
    assert got[0][1] != 0.0       # from the first complete sample on, as the offline run
    # The same sample again (plant_sim publishes a sample again when its best-effort command
    # did not arrive): its command again, the same, not computed twice.
    ros.publish(*inputs(39, 0.2)[3])
    assert ros.spin_until(lambda: len(rig.commands()) == before + 41, 10.0)
    assert (rig.command_stamps()[-1], rig.commands()[-1]) == got[-1]
    assert node._counts['resent'] == 1 and node._counts['computed'] == 40
    before += 1
    assert node._timing_on is False
    # A neutral that answers no computed sample (here the shutdown's) takes the stamp of the
    # sample the plant waits for, never an answered one: the next sample's, then the newest
    # incomplete one's.
    for stamp in (41_000_000, 42_000_000):
        if stamp == 42_000_000:
            ros.publish(*inputs(41, 0.2)[3])   # its position only
            ros.spin_for(0.1)
        node.on_shutdown()
        assert ros.spin_until(lambda: len(rig.commands()) == before + 41, 10.0), stamp
        assert (rig.command_stamps()[-1], rig.commands()[-1]) == (stamp, 0.0)
        before += 1


def _count(ros, text):
    return len(ros.logs(name=NAME, severity='WARN', contains=text))


def test_stale_position_gives_neutral_and_warns(ros):
    ros.start(SmcControllerNode, YAML, **RIG_PARAMS)
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    _running(rig)
    text = 'neutral command: no position for more than 0.05 s'
    logged = _count(ros, text)          # the watchdog says it at the start, too
    rig.send_position = False
    # The watchdog notices within stale_timeout (0.05 s) plus its period.
    assert ros.spin_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    assert ros.spin_until(lambda: any(s['level'] == 1 and 'no position' in s['message']
                                      for s in node_statuses(diagnostics, NAME)), 5.0)
    assert ros.spin_until(lambda: _count(ros, text) > logged, timeout=5.0)


def test_stale_reference_gives_neutral(ros):
    ros.start(SmcControllerNode, YAML, **RIG_PARAMS)
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    _running(rig)
    logged = _count(ros, 'neutral command: reference stale')
    rig.send_reference = False
    assert rig.run_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    count = len(rig.commands())
    rig.steps(20)
    assert set(rig.commands()[count:]) == {0.0}
    assert rig.run_until(lambda: _count(ros, 'neutral command: reference stale') > logged, 5.0)
    assert rig.run_until(lambda: any(s['level'] == 1 and 'reference stale' in s['message']
                                     for s in node_statuses(diagnostics, NAME)))


@pytest.mark.slow
def test_nan_gives_neutral_then_recovers_after_recovery_time(ros, tmp_path):
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, recovery_time=1.0,
                                                    diagnostics_period=0.1, **CALM))
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    _running(rig)
    rig.p1 = math.nan
    rig.steps(3)     # a command of the last good sample may still be in flight
    count = len(rig.commands())
    rig.run(0.2)
    assert set(rig.commands()[count:]) == {0.0}
    assert ros.wait_for_log('neutral command: pressure_bottom not finite', name=NAME,
                            severity='WARN')
    assert rig.run_until(lambda: any(s['level'] == 2 and 'not finite' in s['message']
                                     for s in node_statuses(diagnostics, NAME)))  # ERROR
    rig.p1 = 4.8e6
    restored = time.monotonic()
    rig.run(0.3)                         # fresh and finite, but shorter than recovery_time
    assert rig.commands()[-1] == 0.0
    assert rig.run_until(lambda: rig.commands()[-1] != 0.0, timeout=20.0)
    assert time.monotonic() - restored >= 1.0
    assert not node.controller.fault
    assert ros.wait_for_log('control resumed', name=NAME)


def test_nan_reference_gives_neutral(ros):
    ros.start(SmcControllerNode, YAML, **RIG_PARAMS)
    rig = ControllerRig(ros)
    _running(rig)
    rig.reference = math.nan
    rig.steps(3)     # a command of the last good sample may still be in flight
    count = len(rig.commands())
    rig.steps(10)
    assert set(rig.commands()[count:]) == {0.0}
    assert ros.wait_for_log('neutral command: reference not finite', name=NAME)


def test_classic_variant_ignores_missing_pressures(ros):
    node = ros.start(SmcControllerNode, YAML, **RIG_PARAMS)
    rig = ControllerRig(ros)
    rig.send_pressures = False
    rig.run(0.3)       # the feed-forward variant needs the pressures: neutral
    assert set(rig.commands()) == {0.0}
    assert ros.wait_for_log('neutral command: pressure_bottom stale', name=NAME)
    assert ros.set_parameter(NAME, 'variant', 'classic') == 'Set parameter successful'
    assert node.controller.name == 'smc'
    _running(rig)
    # The classic law reads no pressure: the node no longer subscribes to them, and
    # subscribes again when the variant goes back to a feed-forward one.
    pressures = {topics.pressure_bottom(AXIS), topics.pressure_rod(AXIS),
                 topics.PUMP_PRESSURE}
    assert not pressures & {s.topic_name for s in node.subscriptions}
    assert ros.set_parameter(NAME, 'variant', 'sigmoid') == 'Set parameter successful'
    assert pressures <= {s.topic_name for s in node.subscriptions}
    rig.send_pressures = True   # stale until they arrive (neutral), then recovery_time
    count = len(rig.commands())
    assert rig.run_until(lambda: 0.0 in rig.commands()[count:] and rig.commands()[-1] != 0.0)


def test_invalid_updates_are_refused_with_the_reason(ros):
    node = ros.start(SmcControllerNode, YAML)
    out = ros.set_parameter(NAME, 'kp', -1.0)
    assert out.startswith('Setting parameter failed') and 'kp' in out
    out = ros.set_parameter(NAME, 'area_rod', 0.1)
    assert out.startswith('Setting parameter failed')
    assert 'area_rod' in out and 'area_bottom' in out
    out = ros.set_parameter(NAME, 'variant', 'fuzzy')
    assert out.startswith('Setting parameter failed') and 'variant' in out
    out = ros.set_parameter(NAME, 'axis', 'traction')
    assert out.startswith('Setting parameter failed') and 'read-only parameter: axis' in out
    out = ros.set_parameter(NAME, 'kp', 5)            # an integer for a double
    assert out.startswith('Setting parameter failed: Wrong parameter type')
    assert node.get_parameter('kp').value == 4.5
    assert node.controller.config.kp == 4.5
    assert node.get_parameter('axis').value == 'compression'


def test_valid_gain_update_takes_effect_and_keeps_state(ros, tmp_path):
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **CALM))
    rig = ControllerRig(ros)
    _running(rig)
    rig.steps(20)
    ros.spin_for(0.3)                    # a sample the rig sent ahead is computed by now
    before = rig.commands()[-1]
    state = node.controller.state.copy()
    assert ros.set_parameter(NAME, 'kp', 9.0) == 'Set parameter successful'
    assert node.controller.config.kp == 9.0 and node.get_parameter('kp').value == 9.0
    assert list(node.controller.state) == list(state)        # integrators, filters kept
    core = SmcController(node.controller.config, node.controller.control_period)
    core.state[:] = state
    expected = core.update(0.0, AxisMeasurement(0.0, rig.position, rig.p1, rig.p2, rig.pump,
                                                0.0), Reference(rig.reference, 0.0))
    assert rig.step()
    assert rig.commands()[-1] == pytest.approx(expected, rel=1e-12)
    assert rig.commands()[-1] != pytest.approx(before, rel=1e-6)   # the gain matters
    assert ros.wait_for_log('parameters updated: kp', name=NAME)
    assert ros.set_parameter(NAME, 'variant', 'classic') == 'Set parameter successful'
    assert node.controller.name == 'smc'


def test_exception_in_a_callback_publishes_neutral_and_propagates(ros, monkeypatch):
    node = ros.start(SmcControllerNode, YAML, **RIG_PARAMS)
    rig = ControllerRig(ros)
    _running(rig)

    def broken(*args):
        raise RuntimeError('law exploded')
    monkeypatch.setattr(node.controller, 'update', broken)
    with pytest.raises(RuntimeError, match='law exploded'):
        rig.steps(5)
    assert ros.spin_until(lambda: rig.commands()[-1] == 0.0, timeout=5.0)
    assert ros.wait_for_log('neutral published', name=NAME, severity='ERROR')


# -- the console script as a real process --------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize('signum, executor', SIGNAL_CASES)
def test_signal_stops_the_process_with_a_final_neutral_command(ros, processes, tmp_path,
                                                               signum, executor):
    # The shipped file, then CALM: a loaded machine must not make the node neutral just
    # before the signal (the final neutral command would then prove nothing).
    calm = tmp_path / 'calm.yaml'
    calm.write_text(f'{NAME}:\n  ros__parameters:\n    stale_timeout: 2.0\n'
                    '    timing_monitor: false\n')
    proc = processes([NAME, *ros_args(YAML, calm, executor=executor)])
    rig = ControllerRig(ros, timeout=30.0)
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0, timeout=30.0), \
        proc.output()
    code = rig.stop_while_driven(proc, signum)
    output = proc.output()
    assert code == 0, output                   # never 139 (SIGSEGV at exit)
    assert 'Traceback' not in output, output
    assert f'executor {executor}: spinning {SPUN[executor]}' in output, output
    assert 'shutdown: neutral published' in output
    # Samples kept coming until the end: the last command is the one of the shutdown.
    assert rig.commands()[-1] == 0.0
    assert any(u != 0.0 for u in rig.commands()[-20:-1]), 'the node was not computing'


def test_invalid_parameter_file_exits_1_naming_the_parameter(processes, tmp_path):
    bad = tmp_path / 'smc.yaml'
    bad.write_text(YAML.read_text().replace('kp: 4.5', 'kpp: 4.5'))
    proc = processes([NAME, *ros_args(bad)])
    assert proc.proc.wait(timeout=60) == 1, proc.output()
    fatal = [line for line in proc.output().splitlines() if '[FATAL]' in line]
    assert fatal and 'kpp' in fatal[0], proc.output()
    assert 'Traceback' not in proc.output()
