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

"""can_bridge lifecycle node on real rclpy, over python-can's in-process virtual bus.

In-process tests (``ros`` fixture): the node is built from its class with the command line
``ros2 run`` gives it and is talked to through DDS only: lifecycle transitions through its
``change_state``/``get_state`` services, valve commands published by the probe node, sensor
topics, /diagnostics and /rosout received by it. Every test uses its own virtual channel and
reads what the node puts on the bus from a second virtual Bus on that channel (decoded with
the codec). Waits poll with generous timeouts; nothing leaves the machine.

Process tests (``processes`` fixture) start the ``can_bridge`` console script with
``--params-file`` and stop it with SIGINT or SIGTERM. A virtual bus does not cross processes,
so what the node sent is read back from its raw frame log (``raw_log_file``), which records
every frame it put on the bus.
"""

import dataclasses
import functools
import math
import re
import time
import uuid

import can
from hydroservo_ros import topics
from hydroservo_ros.can.bridge import BridgeParams, BridgeState, load_bridge_params
from hydroservo_ros.can.codec import FrameCodec, load_database
from hydroservo_ros.can.emulator import EmulatorParams, RigEmulator
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.nodes.can_bridge import CanBridgeNode
from hydroservo_ros.nodes.common import lifecycle_state, sensor_outputs
from hydroservo_ros.nodes.options import BRIDGE_READ_ONLY, BridgeNodeOptions
from hydroservo_ros.nodes.plant_sim import PlantSimNode
from hydroservo_ros.params import flatten_mapping, ParameterError, read_ros_params
from node_checks import (BUILTIN_TOPICS, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, diagnostics_levels, LifecycleClient,
                         SIGNAL_CASES, SPUN, valve_command)
import pytest
from rclpy.lifecycle import LifecyclePublisher
from sensor_msgs.msg import JointState
import yaml

NODE = '/can_bridge'
TRANSITION_EVENT = '/can_bridge/transition_event'      # the lifecycle node's own publisher
DIAG_NAME = 'can_bridge: CAN bus'
YAML = CONFIG / 'can_bridge.yaml'
DBC = CONFIG / 'bench.dbc'
CMD = {'compression': ('ValveCmdCompression', 'ValvePwmCompression'),
       'traction': ('ValveCmdTraction', 'ValvePwmTraction')}
PERIOD = 1.0 / BridgeParams().command_rate_hz      # 2 ms tick
PWM_LSB = 3.0518509475997192e-05                   # valve PWM resolution of the DBC


# -- helpers --------------------------------------------------------------------------------------

def channel(tag):
    return f'node-{tag}-{uuid.uuid4().hex[:8]}'


def bridge_file(tmp_path, ch, **changes):
    """Write can_bridge.yaml with the virtual interface on ``ch`` (and ``changes``)."""
    doc = yaml.safe_load(YAML.read_text())
    section = doc['can_bridge']['ros__parameters']
    section.update(interface='virtual', channel=ch, dbc_file=str(DBC))
    for dotted, value in changes.items():
        node = section
        *parents, leaf = dotted.split('.')
        for part in parents:
            node = node[part]
        node[leaf] = value
    path = tmp_path / f'can_bridge_{ch}.yaml'
    path.write_text(yaml.safe_dump({'can_bridge': doc['can_bridge']}, sort_keys=False))
    return path


def start(ros, path, threaded_rx=True):
    """Build the (unconfigured) node in the graph; return it and a lifecycle client."""
    node = ros.start(functools.partial(CanBridgeNode, threaded_rx=threaded_rx), path)
    return node, LifecycleClient(ros, NODE)


def command_inputs(ros):
    """Create the probe's valve_cmd publishers and wait until the node subscribes to them."""
    for axis in AXES:
        ros.publisher(topics.valve_cmd(axis), JointState)
        ros.wait_for_subscribers(topics.valve_cmd(axis))


def send_command(ros, axis, value, stamp_ns=None):
    """Publish a command stamped ``stamp_ns`` (None: now, as answering a fresh sample)."""
    stamp_ns = time.time_ns() if stamp_ns is None else stamp_ns
    ros.publish(topics.valve_cmd(axis), valve_command(axis, value, stamp_ns))


def drive(ros, seconds, **commands):
    """Publish ``commands`` (axis=value) about once per tick for ``seconds``, spinning.

    Returns the wall time (time.time, the virtual bus' clock) just before the last publish:
    the node cannot have received the last command earlier.
    """
    end = time.monotonic() + seconds
    last = time.time()
    while time.monotonic() < end:
        last = time.time()
        for axis, value in commands.items():
            send_command(ros, axis, value)
        ros.spin_for(PERIOD)
    return last


def ignore_commands(ros, node, count, value):
    """Publish ``count`` compression commands one by one; each must be counted as ignored."""
    for _ in range(count):
        before = node._counts['commands_ignored_inactive']
        send_command(ros, 'compression', value)
        assert ros.spin_until(lambda: node._counts['commands_ignored_inactive'] == before + 1)
        ros.spin_for(PERIOD)                  # a tick: it must not send anything either


def peer(ch):
    return can.Bus(interface='virtual', channel=ch, receive_own_messages=False,
                   ignore_config=True)


def new_codec():
    return FrameCodec(load_database(DBC), BridgeParams().e2e)


def drain(bus):
    out = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        out.append(msg)
    return out


def command_frames(codec, frames, axis):
    """(frame, PWM) of the valid command frames of ``axis`` among ``frames``."""
    name, signal_name = CMD[axis]
    fid = codec.frame_id(name)
    out = []
    for msg in frames:
        if msg.arbitration_id == fid:
            res = codec.decode(msg, check_counter=False)
            assert res.ok, res.detail
            out.append((msg, res.signals[signal_name]))
    return out


def command_values(codec, frames, axis):
    """PWM of the valid command frames of ``axis`` among ``frames``."""
    return [v for _, v in command_frames(codec, frames, axis)]


def bus_is_closed(bus):
    try:
        bus.send(can.Message(arbitration_id=0x7FF, data=b'', is_extended_id=False))
    except can.CanOperationError:
        return True
    return False


def own_topics(endpoints):
    """Return {topic: (type, QoS)} of a node's endpoints but the built-in ones."""
    table = {e.topic_name: (e.msg_type, e.qos_profile) for e in endpoints
             if e.topic_name not in BUILTIN_TOPICS + (TRANSITION_EVENT,)}
    return table


def bridge_statuses(arrays):
    return [s for s in diagnostics_levels(arrays) if s['name'] == DIAG_NAME]


# -- parameters -----------------------------------------------------------------------------------

def test_parameters_are_declared_from_the_specs_with_the_yaml_values(ros, tmp_path):
    path = bridge_file(tmp_path, channel('params'))
    node, lc = start(ros, path)
    check_parameters(node, [BridgeParams, BridgeNodeOptions], [(path, 'can_bridge')],
                     read_only=BRIDGE_READ_ONLY)
    assert node.params == dataclasses.replace(load_bridge_params(), interface='virtual',
                                              channel=node.params.channel, dbc_file=str(DBC))
    # the shipped file's values (other than the bus) are what the node runs with
    shipped = flatten_mapping(read_ros_params(YAML, 'can_bridge'))
    for name, value in shipped.items():
        if name not in ('interface', 'channel', 'dbc_file'):
            assert node.get_parameter(name).value == value, name
    desc = node.describe_parameter('interface')
    for choice in ("'virtual'", "'socketcan'"):
        assert choice in desc.additional_constraints
    assert lc.state() == 'unconfigured'
    assert node.core is None                               # nothing touches the bus yet
    assert not own_topics(node.publishers)
    assert not list(node.subscriptions) and not list(node.timers)


# -- autostart: the lifecycle without ros2 lifecycle or launch ------------------------------------

def test_autostart_configures_and_activates_at_start(ros, tmp_path):
    path = bridge_file(tmp_path, channel('auto'), autostart=True)
    node, lc = start(ros, path)
    assert lifecycle_state(node) == 'active' and lc.state() == 'active'
    command_inputs(ros)                      # its valve_cmd subscriptions are there
    assert ros.wait_for_log('active: publishing sensors', name='can_bridge')


def test_autostart_that_cannot_open_the_bus_fails_the_start(ros, tmp_path):
    path = bridge_file(tmp_path, channel('auto'), autostart=True, interface='socketcan',
                       channel='hs_no_such_can9')
    with pytest.raises(ParameterError, match=r'autostart = True: configure failed: .+'):
        ros.start(CanBridgeNode, path)


@pytest.mark.slow
def test_autostart_from_the_console_script(ros, processes, tmp_path):
    path = bridge_file(tmp_path, channel('auto'), realtime_priority=0)
    proc = processes(['can_bridge', '--ros-args', '--params-file', str(path),
                      '-p', 'autostart:=true'])
    assert proc.wait_for_output('active: publishing sensors', timeout=60.0), proc.output()
    assert LifecycleClient(ros, NODE, timeout=60.0).state() == 'active'
    assert proc.stop() == 0, proc.output()


def test_rig_launch_turns_autostart_off(tmp_path):
    # The launch file configures and activates the bridge itself; a bridge file that asks for
    # autostart must not make it configure twice. Its command line, resolved by launch_ros,
    # read by real rclpy.
    import importlib.util
    pytest.importorskip('launch_ros', reason='needs launch_ros (../shared/ros2-jazzy)')
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from launch import LaunchContext
    from launch.utilities import perform_substitutions
    from launch_ros.actions import LifecycleNode
    spec = importlib.util.spec_from_file_location('rig_launch',
                                                  CONFIG.parent / 'launch' / 'rig.launch.py')
    rig = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rig)
    context = LaunchContext()
    for name, default, _ in rig.ARGUMENTS:
        context.launch_configurations[name] = default
    context.launch_configurations['bridge_params'] = str(
        bridge_file(tmp_path, channel('launch'), autostart=True))
    bridge = next(a for a in rig.bridge_actions(context, str(CONFIG))
                  if isinstance(a, LifecycleNode))
    bridge._perform_substitutions(context)
    context.extend_locals({'ros_specific_arguments': {'ns': '__ns:=/',
                                                      'name': '__node:=can_bridge'}})
    args = [perform_substitutions(context, part) for part in bridge.cmd[1:]]
    assert args[0] == '--ros-args' and args.count('--params-file') == 2, args
    ros_context = Context()
    rclpy.init(args=['can_bridge', *args], context=ros_context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = CanBridgeNode(context=ros_context)
        try:
            assert node.get_parameter('autostart').value is False
            assert lifecycle_state(node) == 'unconfigured'
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ros_context)


@pytest.mark.parametrize('changes, needle', [
    ({'command_timeout': 0.001}, 'command_timeout'),            # below one command period
    ({'e2e.checksum_algorithm': 'crc32'}, 'e2e.checksum_algorithm'),
    ({'mapping.compression.position.signal': 'NoSuchSignal'},
     'mapping.compression.position.signal'),
    ({'dbc_file': '/nonexistent/bench.dbc'}, 'dbc_file'),
    ({'bitrate': 500000.0}, 'bitrate'),                         # a double for an integer
    ({'comand_timeout': 0.05}, 'comand_timeout'),               # a typo: unknown parameter
])
def test_invalid_parameters_are_refused_at_start_with_a_clear_error(ros, tmp_path, changes,
                                                                    needle):
    path = bridge_file(tmp_path, channel('bad'), **changes)
    with pytest.raises(ParameterError, match=re.escape(needle)):
        ros.start(CanBridgeNode, path)


@pytest.mark.parametrize('changes, needle', [
    ({'command_timeout': 0.001}, 'command_timeout'),
    ({'comand_timeout': 0.05}, 'comand_timeout'),
])
def test_process_with_invalid_parameters_exits_1_with_a_fatal_message(processes, tmp_path,
                                                                      changes, needle):
    path = bridge_file(tmp_path, channel('badproc'), **changes)
    proc = processes(['can_bridge', '--ros-args', '--params-file', str(path)])
    rc = proc.proc.wait(timeout=60)
    out = proc.output()
    assert rc == 1, out
    fatal = [line for line in out.splitlines() if '[FATAL]' in line]
    assert fatal and 'invalid parameters' in fatal[-1] and needle in fatal[-1], out
    assert 'Traceback' not in out, out


def test_parameters_change_only_while_unconfigured(ros, tmp_path):
    node, lc = start(ros, bridge_file(tmp_path, channel('set')))
    assert ros.set_parameter(NODE, 'command_timeout', 0.08) == 'Set parameter successful'
    assert node.params.command_timeout == 0.08
    assert ros.set_parameter(NODE, 'command_timeout', 0.001).startswith(
        'Setting parameter failed')
    assert node.params.command_timeout == 0.08
    assert lc.change('configure')
    assert node.core.params.command_timeout == 0.08
    out = ros.set_parameter(NODE, 'command_timeout', 0.06)
    assert out.startswith('Setting parameter failed') and 'cleanup' in out, out
    assert lc.change('cleanup')
    assert ros.set_parameter(NODE, 'command_timeout', 0.06) == 'Set parameter successful'
    assert lc.change('shutdown') and lc.state() == 'finalized'


# -- lifecycle and the bus ------------------------------------------------------------------------

def test_lifecycle_transitions_open_and_close_the_bus(ros, tmp_path):
    node, lc = start(ros, bridge_file(tmp_path, channel('lc')))
    assert lc.state() == 'unconfigured' and node.core is None
    assert not lc.change('activate')                  # not available from unconfigured
    assert lc.state() == 'unconfigured' and node.core is None
    assert lc.change('configure')
    assert lc.state() == 'inactive'
    bus = node.core.bus
    assert bus is not None and node.core.state is BridgeState.CONNECTED
    assert not node.core.active
    periods = sorted(t.timer_period_ns * 1e-9 for t in node.timers)
    assert periods == [pytest.approx(PERIOD), pytest.approx(1.0)]
    assert lc.change('activate') and lc.state() == 'active' and node.core.active
    assert lc.change('deactivate') and lc.state() == 'inactive'
    assert node.core.bus is bus and not bus_is_closed(bus)        # deactivate keeps it open
    assert lc.change('cleanup') and lc.state() == 'unconfigured'
    assert node.core is None and bus_is_closed(bus)
    assert not own_topics(node.publishers)
    assert not list(node.subscriptions) and not list(node.timers)
    assert lc.change('configure')                                # configure again: new bus
    second = node.core.bus
    assert second is not bus and not bus_is_closed(second)
    assert lc.change('activate')
    assert lc.change('shutdown') and lc.state() == 'finalized'
    assert node.core is None and bus_is_closed(second)
    assert ros.wait_for_log('finalized: neutral sent, bus closed', name='can_bridge')


def test_configure_fails_cleanly_when_the_bus_cannot_be_opened(ros, tmp_path, monkeypatch):
    node, lc = start(ros, bridge_file(tmp_path, channel('nobus')))
    from hydroservo_ros.can import bridge as bridge_module

    def refuse(*args, **kwargs):
        raise OSError('No such device')
    monkeypatch.setattr(bridge_module, 'open_bus', refuse)
    assert not lc.change('configure')
    assert lc.state() == 'unconfigured'
    assert node.core is None and not own_topics(node.publishers)
    errors = ros.wait_for_log('configure failed', name='can_bridge', severity='ERROR')
    assert errors and 'No such device' in errors[-1], errors


def test_on_error_sends_neutral_and_closes(ros, tmp_path, monkeypatch):
    ch = channel('err')
    node, lc = start(ros, bridge_file(tmp_path, ch))
    rx = peer(ch)
    codec = new_codec()
    try:
        assert lc.change('configure')
        bus = node.core.bus

        def broken(*args, **kwargs):
            raise RuntimeError('injected failure in on_activate')
        monkeypatch.setattr(node.core, 'activate', broken)
        assert not lc.change('activate')
        assert lc.state() == 'unconfigured'                     # on_error succeeded
        assert ros.wait_for_log('injected failure in on_activate', name='can_bridge',
                                severity='ERROR')               # logged by the node itself
        assert node.core is None and bus_is_closed(bus)
        frames = drain(rx)
        for axis in AXES:
            assert command_values(codec, frames, axis) == [0.0], axis
    finally:
        rx.shutdown()


# -- topics ---------------------------------------------------------------------------------------

def test_topics_types_and_qos_match_plant_sim_exactly(ros, tmp_path):
    sim = ros.start(PlantSimNode, CONFIG / 'bench.yaml', CONFIG / 'plant_sim.yaml', add=False)
    bridge, lc = start(ros, bridge_file(tmp_path, channel('topics')))
    assert lc.change('configure')
    pubs, subs = own_topics(bridge.publishers), own_topics(bridge.subscriptions)
    assert pubs == own_topics(sim.publishers)
    assert subs == own_topics(sim.subscriptions)
    assert len(pubs) == len(topics.sensor_topics(AXES)) + 2        # + diagnostics, config
    check_endpoints(ros, bridge,
                    publishes=set(topics.sensor_topics(AXES)) | {topics.DIAGNOSTICS,
                                                                 topics.CONFIG},
                    subscribes={topics.valve_cmd(axis) for axis in AXES},
                    ignore=(TRANSITION_EVENT,))
    for pub in bridge.publishers:
        if pub.topic_name in pubs:     # only the sensor topics follow the lifecycle state
            managed = isinstance(pub, LifecyclePublisher)
            assert managed == (pub.topic_name in topics.sensor_topics(AXES)), pub.topic_name
    assert lc.change('shutdown')


# -- valve commands -------------------------------------------------------------------------------

def test_valve_cmd_reaches_the_bus_only_while_active(ros, tmp_path):
    ch = channel('cmd')
    # the watchdog has its own test: here a timeout long enough for a loaded machine
    node, lc = start(ros, bridge_file(tmp_path, ch, command_timeout=1.0))
    rx = peer(ch)
    codec = new_codec()
    try:
        assert lc.change('configure')
        command_inputs(ros)
        ignore_commands(ros, node, 20, 0.5)                  # inactive: ignored
        assert drain(rx) == []
        assert lc.change('activate')
        drive(ros, 0.3, compression=0.5, traction=-0.25)
        frames = drain(rx)
        comp = command_values(codec, frames, 'compression')
        trac = command_values(codec, frames, 'traction')
        assert len(comp) == len(trac) >= 10            # one frame per axis and tick
        # before the first command arrived the tick sends neutral; then the command
        commanded = comp[comp.index(next(v for v in comp if v)):]
        assert all(v == pytest.approx(0.5, abs=PWM_LSB) for v in commanded), comp
        assert trac[-1] == pytest.approx(-0.25, abs=PWM_LSB), trac
        assert node.core.last_sent('compression') == 0.5
        assert node._counts['commands_forwarded'] > 0
        assert lc.change('deactivate')
        frames = drain(rx)
        assert command_values(codec, frames, 'compression')[-1] == 0.0
        assert command_values(codec, frames, 'traction')[-1] == 0.0
        ignore_commands(ros, node, 20, 0.7)                  # inactive again: ignored
        assert node._counts['commands_ignored_inactive'] == 40
        assert drain(rx) == []
        assert lc.change('activate')                          # no command since: neutral
        ros.spin_for(10 * PERIOD)
        frames = drain(rx)
        assert frames and set(command_values(codec, frames, 'compression')) == {0.0}
        assert lc.change('shutdown')
    finally:
        rx.shutdown()


def test_stopping_commands_gives_neutral_after_command_timeout_with_a_warning_on_rosout(
        ros, tmp_path):
    ch = channel('wd')
    # 0.5 s: on a loaded 2-core machine the executor can lag commands by 0.2 s
    node, lc = start(ros, bridge_file(tmp_path, ch, command_timeout=0.5))
    timeout = node.params.command_timeout
    rx = peer(ch)
    codec = new_codec()
    try:
        assert lc.change('configure') and lc.change('activate')
        command_inputs(ros)
        last_command = drive(ros, 0.1, compression=0.4)   # the bus stamps with time.time
        ros.spin_for(timeout + 0.3)
        frames = command_frames(codec, drain(rx), 'compression')
        seen = [(msg.timestamp, v) for msg, v in frames]
        start_4 = next(i for i, (_, v) in enumerate(seen) if v)
        first_neutral = next(t for t, v in seen[start_4:] if v == 0.0)
        assert all(v == pytest.approx(0.4, abs=PWM_LSB) for t, v in seen[start_4:]
                   if t < first_neutral)
        assert all(v == 0.0 for t, v in seen if t >= first_neutral)
        # never early: the node received the last command after it was published; the upper
        # bound is the watchdog's timeout plus an allowance for a loaded 2-core machine
        assert timeout - 1e-3 <= first_neutral - last_command <= timeout + 0.25
        diag = node.core.diagnostics()
        assert diag['values']['watchdog.compression'] == 'TIMEOUT'
        assert diag['values']['count.watchdog_timeout'] >= 1
        # the core's report reaches the node's logger, hence /rosout
        warnings = ros.wait_for_log('valve command of compression timed out',
                                    name='can_bridge', severity='WARN')
        assert warnings and 'sending neutral' in warnings[-1], warnings
        send_command(ros, 'traction', math.nan)
        invalid = ros.wait_for_log('invalid valve command nan for traction', name='can_bridge',
                                   severity='WARN')
        assert invalid and 'replaced by neutral' in invalid[-1]
        assert node.core.diagnostics()['values']['count.invalid_command'] == 1
        assert lc.change('shutdown')
    finally:
        rx.shutdown()


def test_a_command_is_as_old_as_the_sample_it_answers(ros, tmp_path):
    """A backlog of commands answering old samples is sent as neutral (issue 15 item 1)."""
    ch = channel('age')
    node, lc = start(ros, bridge_file(tmp_path, ch, command_timeout=0.5))
    rx = peer(ch)
    codec = new_codec()

    sends = []

    def sent(seconds, value, age_s):
        drain(rx)
        end = time.monotonic() + seconds
        sends.append(0)
        while time.monotonic() < end:
            send_command(ros, 'compression', value, time.time_ns() - int(age_s * 1e9))
            sends[-1] += 1
            ros.spin_for(PERIOD)
        return command_values(codec, drain(rx), 'compression')

    try:
        assert lc.change('configure') and lc.change('activate')
        command_inputs(ros)
        # Arriving now, but answering samples 1 s old (a stalled controller's queue): neutral.
        backlog = sent(0.4, 0.5, 1.0)
        assert len(backlog) >= 10 and set(backlog) == {0.0}, backlog
        # Received and forwarded (as neutral), not lost: most of what was sent. Counted
        # against the sends, not a fixed number: on a loaded CI machine 33 in the 0.4 s.
        assert sends[-1] >= 10 and node._counts['commands_forwarded'] >= sends[-1] // 2, (
            sends, node._counts)
        # Answering the newest samples: forwarded.
        fresh = sent(0.4, 0.5, 0.0)
        assert fresh[-1] == pytest.approx(0.5, abs=PWM_LSB), fresh
        # Back to a backlog: neutral again at the next tick, not after command_timeout.
        stale = sent(0.2, 0.5, 1.0)
        assert stale[-1] == 0.0 and stale.count(0.0) >= len(stale) - 3, stale
        # Stamped 2 s ahead of the bridge's clock: refused (neutral), counted.
        ahead = sent(0.3, 0.5, -2.0)
        assert set(ahead[3:]) == {0.0}, ahead
        assert node._command_clock.counts['commands_ahead'] > 10
        # Unstamped (hand-made): aged from its receipt, forwarded, warned once.
        for _ in range(5):
            send_command(ros, 'compression', 0.25, 0)
            ros.spin_for(PERIOD)
        ros.spin_for(5 * PERIOD)
        assert command_values(codec, drain(rx), 'compression')[-1] == pytest.approx(
            0.25, abs=PWM_LSB)
        assert node._command_clock.counts['commands_unstamped'] == 5
        assert len(ros.logs(name='can_bridge', severity='WARN',
                            contains='unstamped command (stamp 0)')) == 1
        assert lc.change('shutdown')
    finally:
        rx.shutdown()


@pytest.mark.parametrize('transition', ['deactivate', 'cleanup', 'shutdown'])
def test_deactivate_cleanup_and_shutdown_put_neutral_frames_on_the_bus(ros, tmp_path,
                                                                       transition):
    ch = channel(transition)
    # a long command timeout: no neutral from the watchdog while the transition is requested
    node, lc = start(ros, bridge_file(tmp_path, ch, command_timeout=1.0))
    rx = peer(ch)
    codec = new_codec()
    try:
        assert lc.change('configure') and lc.change('activate')
        command_inputs(ros)
        drive(ros, 0.1, compression=0.6, traction=0.6)
        assert ros.spin_until(lambda: node.core.last_sent('traction') == 0.6)
        drain(rx)
        if transition == 'cleanup':                      # cleanup starts from inactive
            assert lc.change('deactivate')
            drain(rx)
            send_command(ros, 'compression', 0.6)        # ignored while inactive
        assert lc.change(transition)
        frames = drain(rx)
        for axis in AXES:
            values = command_values(codec, frames, axis)
            # ticks until the request was served keep the command, then one neutral frame
            assert values[-1] == 0.0 and values.count(0.0) == 1, (axis, values)
            assert all(v == pytest.approx(0.6, abs=PWM_LSB) for v in values[:-1]), values
            if transition == 'cleanup':
                assert values == [0.0], values
        ros.spin_for(10 * PERIOD)
        assert command_values(codec, drain(rx), 'compression') == []   # nothing after it
    finally:
        rx.shutdown()


# -- sensors: rig emulator on the same channel ----------------------------------------------------

class RecordingPlant(BenchPlant):
    """The bench plant, keeping every sensor sample it hands out (what goes on the bus)."""

    def __init__(self):
        super().__init__(load_bench())
        self.samples = []

    def measure(self):
        out = super().measure()
        self.samples.append(out)
        return out


def _msg_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def sensor_inputs(ros):
    """Collect every sensor topic on the probe; wait until the node publishes them all."""
    received = {}
    for msg_type, topic, *_ in sensor_outputs():
        received[topic] = ros.collect(topic, msg_type)
        ros.wait_for_publishers(topic)
    return received


def test_emulator_frames_become_sensor_topics_with_values_and_units(ros, tmp_path):
    """Stepped rig, one sensor period at a time: every sample, its values and its stamp."""
    ch = channel('sensors')
    # the rig is stepped slower than real time (one ROS round trip per 2 ms step): no age
    # check on the frames' wall-clock gaps, no sensor loss on their wall-clock ages
    path = bridge_file(tmp_path, ch, sensor_timeout=5.0, **{'e2e.age_check': False})
    node, lc = start(ros, path, threaded_rx=False)     # frames received in the tick
    plant = RecordingPlant()
    emu = RigEmulator.from_params(plant, load_bridge_params(path), EmulatorParams(),
                                  bus=peer(ch))
    try:
        assert lc.change('configure') and lc.change('activate')
        command_inputs(ros)
        got = sensor_inputs(ros)
        pos = {a: got[topics.position(a)] for a in AXES}
        # samples per step: traction every step; compression (and the pump, sent with its
        # load force) from the second step on, as the first LoadsPump frame follows AxisCompr.
        late = {topic for _, topic, axis, *_ in sensor_outputs() if axis == 'compression'}
        n = 200                                          # 0.4 s of plant time at 2 ms
        sent_ns, received_ns = [], []
        for k in range(n):
            send_command(ros, 'compression', 0.3)
            send_command(ros, 'traction', -0.3)
            sent_ns.append(time.time_ns())
            emu.step(PERIOD)                             # rig: apply, advance, send sensors
            # the compression sample waits for the first LoadsPump frame (load force)
            assert ros.spin_until(lambda: all(len(got[t]) == (k if t in late else k + 1)
                                              for t in got), timeout=10.0), k
            received_ns.append(time.time_ns())
        ros.spin_for(0.05)                               # nothing more than one per frame
        assert emu.commands['compression'] == pytest.approx(0.3, abs=PWM_LSB)
        assert emu.counters['rejected'] == 0 and emu.state == 'OK'
        samples = plant.samples                          # one per sensor period
        assert len(samples) == n
        for axis in AXES:
            p1 = got[topics.pressure_bottom(axis)]
            p2 = got[topics.pressure_rod(axis)]
            force = got[topics.load_cell(axis)]
            first = 1 if axis == 'compression' else 0
            assert len(pos[axis]) == len(p1) == len(p2) == len(force) == n - first, axis
            for k, (m_pos, m_p1, m_p2, m_f) in enumerate(zip(pos[axis], p1, p2, force), first):
                truth = samples[k][axis]
                assert list(m_pos.name) == [axis]
                assert m_pos.position[0] == pytest.approx(truth.position, abs=5.1e-6)   # m
                assert m_p1.fluid_pressure == pytest.approx(truth.pressure_bottom, abs=251)  # Pa
                assert m_p2.fluid_pressure == pytest.approx(truth.pressure_rod, abs=251)
                # load force and pump come in the frame after the axis frame: one sample old
                # for compression (LoadsPump is sent after AxisCompression), fresh for traction
                lag = 1 if axis == 'compression' else 0
                assert m_f.wrench.force.z == pytest.approx(samples[k - lag][axis].load_force,
                                                           abs=0.26)   # N
                # stamped with the receive instant, on the node's (system) clock
                assert _msg_ns(m_pos) == _msg_ns(m_f) == _msg_ns(m_p1)
                assert sent_ns[k] - 100_000 <= _msg_ns(m_pos) <= received_ns[k]
                assert m_p1.header.frame_id and m_f.header.frame_id
        pump = got[topics.PUMP_PRESSURE]
        assert len(pump) == n - 1
        assert pump[-1].fluid_pressure == pytest.approx(samples[-2]['compression'].pressure_pump,
                                                        abs=251)
        assert pos['compression'][-1].position[0] > pos['compression'][0].position[0] + 1e-4
        assert pos['traction'][-1].position[0] < pos['traction'][0].position[0] - 1e-4
        assert lc.change('shutdown')
    finally:
        emu.close()


@pytest.mark.slow
def test_diagnostics_report_the_health_of_a_running_rig(ros, tmp_path):
    """Rig emulator in real time (its own thread), the default threaded receive."""
    ch = channel('diag-rt')
    # timeouts long enough that the health depends on the bus, not on the scheduling of a
    # loaded 2-core machine (the executor can lag commands by 0.2 s there)
    path = bridge_file(tmp_path, ch, command_timeout=1.0, sensor_timeout=1.0)
    node, lc = start(ros, path)
    emu = RigEmulator.from_params(BenchPlant(load_bench()), load_bridge_params(path),
                                  EmulatorParams(command_timeout=1.0), bus=peer(ch))
    diags = collect_diagnostics(ros)
    try:
        assert lc.change('configure') and lc.change('activate')
        command_inputs(ros)
        emu.step(PERIOD)                         # the first plant step may compile (numba)
        emu.start()
        # what the rig did, sampled as the run goes: (wall time, plant time, frames accepted)
        rig = [(time.monotonic(), emu.time, emu.counters['accepted'])]
        arrived = []                                   # (status, wall time it arrived)
        end = rig[0][0] + 20.0
        while time.monotonic() < end and (rig[-1][0] < rig[0][0] + 3.0 or not [
                s for s, t in arrived if s['level'] == 0 and t > rig[0][0] + 2.0]):
            drive(ros, 0.05, compression=0.0, traction=0.0)
            rig.append((time.monotonic(), emu.time, emu.counters['accepted']))
            arrived += [(s, rig[-1][0]) for s in bridge_statuses(diags)[len(arrived):]]
        healthy = [(s, t) for s, t in arrived if s['level'] == 0 and t > rig[0][0] + 2.0]
        assert healthy, [s for s, _ in arrived[-3:]]
        status, at = healthy[-1]
        values = status['values']
        assert values['rig.state'] == 'OK'
        assert values['bridge_state'] == 'CONNECTED' and values['lifecycle_state'] == 'active'
        assert values['bus_state'] in ('ACTIVE', 'UNKNOWN')
        # The bridge's rates cover its last full 1 s window, within the 2 s before the status.
        # The rig's own rates over those 2 s: 500 Hz nominal, less when its thread cannot keep
        # up on a loaded machine (its loop then skips time). Wide bounds: the load varies.
        w0, plant0, accepted0 = next(r for r in reversed(rig) if r[0] <= at - 2.0)
        w1, plant1, accepted1 = next(r for r in rig if r[0] >= at)
        sensor_rate = (plant1 - plant0) / PERIOD / (w1 - w0)     # one frame per 2 ms each
        command_rate = (accepted1 - accepted0) / len(AXES) / (w1 - w0)
        for key, rate in (('rx_rate_hz.0x200(AxisCompression)', sensor_rate),
                          ('rx_rate_hz.0x210(LoadsPump)', sensor_rate),
                          ('tx_rate_hz.0x100(ValveCmdCompression)', command_rate)):
            assert float(values[key]) == pytest.approx(rate, rel=0.5), (key, values[key], rate)
        assert float(values['age.compression.position']) <= node.params.sensor_timeout
        assert values['watchdog.compression'] == values['watchdog.traction'] == 'OK'
        for key in ('bad_checksum', 'bad_dlc', 'counter_stale', 'tx_error', 'rx_error'):
            assert values[f'count.{key}'] == '0', key
        assert int(values['samples_published']) > 0
        assert lc.change('shutdown')
    finally:
        emu.close()


def test_diagnostics_while_inactive_report_bus_and_stale_sensors(ros, tmp_path):
    node, lc = start(ros, bridge_file(tmp_path, channel('diag')))
    diags = collect_diagnostics(ros)
    assert lc.change('configure')
    assert ros.spin_until(lambda: len(bridge_statuses(diags)) >= 2, timeout=10.0)
    last = bridge_statuses(diags)[-1]
    assert last['level'] == 1                            # no rig on the bus: stale, no heartbeat
    assert 'inactive' in last['message'] and 'no rig heartbeat' in last['message']
    assert last['values']['age.compression.position'] == 'inf'
    assert last['values']['lifecycle_state'] == 'inactive'
    assert last['values']['bridge_state'] == 'CONNECTED'
    assert lc.change('shutdown')
    assert not own_topics(node.publishers)


def test_malformed_frames_are_counted_on_diagnostics_and_never_published(ros, tmp_path):
    ch = channel('bad-frames')
    node, lc = start(ros, bridge_file(tmp_path, ch))
    diags = collect_diagnostics(ros)
    codec = new_codec()
    tx = peer(ch)
    try:
        assert lc.change('configure') and lc.change('activate')
        got = sensor_inputs(ros)
        good = codec.encode('AxisTraction', {'TractionPosition': 0.1}).to_can()
        flipped = bytearray(good.data)
        flipped[2] ^= 0x01                                   # one bit: checksum mismatch
        for msg in (can.Message(arbitration_id=good.arbitration_id, is_extended_id=False,
                                data=bytes(flipped)),
                    can.Message(arbitration_id=good.arbitration_id, is_extended_id=False,
                                data=bytes(good.data[:7])),  # short: DLC 7, DBC says 8
                    can.Message(arbitration_id=0x7AB, is_extended_id=False, data=b'\x00')):
            tx.send(msg)

        def counted():
            statuses = bridge_statuses(diags)
            return statuses and all(statuses[-1]['values'][f'count.{k}'] == '1'
                                    for k in ('bad_checksum', 'bad_dlc', 'unknown_id'))
        assert ros.spin_until(counted, timeout=10.0), bridge_statuses(diags)[-1:]
        values = bridge_statuses(diags)[-1]['values']
        assert values['count.frames_rx'] == '3' and values['count.frames_ok'] == '0'
        assert values['samples_published'] == '0'
        assert not any(got.values())                          # no sensor message at all
        assert lc.change('shutdown')
    finally:
        tx.shutdown()


def test_threaded_receive_hands_samples_to_the_executor(ros, tmp_path):
    """The default Notifier thread decodes; only the tick timer (executor) publishes."""
    ch = channel('thread')
    # the rig is stepped by hand, its first step compiles the plant (a sender stall of more
    # than 14 periods): no age check, which would drop the frame after the stall
    path = bridge_file(tmp_path, ch, **{'e2e.age_check': False})
    node, lc = start(ros, path, threaded_rx=True)
    plant = RecordingPlant()
    emu = RigEmulator.from_params(plant, load_bridge_params(path), EmulatorParams(),
                                  bus=peer(ch))
    try:
        assert lc.change('configure') and lc.change('activate')
        got = sensor_inputs(ros)
        for _ in range(5):
            emu.step(PERIOD)
        deadline = time.monotonic() + 10.0
        while len(node._queue) < 9 and time.monotonic() < deadline:  # 5 traction + 4 compr.
            time.sleep(0.005)                                         # not spinning
        assert len(node._queue) == 9
        assert node._counts['samples_published'] == 0                 # nothing off-thread
        trac, comp = got[topics.position('traction')], got[topics.position('compression')]
        assert ros.spin_until(lambda: len(trac) == 5 and len(comp) == 4)
        assert [m.position[0] for m in trac] == pytest.approx(
            [s['traction'].position for s in plant.samples], abs=5.1e-6)
        assert lc.change('shutdown')
    finally:
        emu.close()


# -- the process: SIGINT and SIGTERM --------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize('signum, executor', SIGNAL_CASES)
def test_process_stops_on_signal_with_neutral_frames_and_exit_code_0(ros, processes, tmp_path,
                                                                     signum, executor):
    ch = channel('proc')
    raw = tmp_path / 'frames.asc'
    # long command timeout: the last neutral frames can only come from the shutdown path
    path = bridge_file(tmp_path, ch, command_timeout=1.0, raw_log_file=str(raw))
    proc = processes(['can_bridge', '--ros-args', '--params-file', str(path),
                      '-p', f'executor:={executor}'])
    lc = LifecycleClient(ros, NODE, timeout=60.0)            # the process may start slowly
    assert lc.change('configure') and lc.change('activate'), proc.output()
    for axis in AXES:
        ros.publisher(topics.valve_cmd(axis), JointState)
        ros.wait_for_subscribers(topics.valve_cmd(axis), timeout=30.0)
    drive(ros, 0.5, compression=0.3, traction=-0.3)
    proc.send_signal(signum)
    end = time.monotonic() + 30.0
    while proc.proc.poll() is None and time.monotonic() < end:   # commands keep coming
        drive(ros, 0.02, compression=0.3, traction=-0.3)
    rc = proc.proc.wait(timeout=15.0)
    out = proc.output()
    assert rc == 0, out                        # never 139 (SIGSEGV at exit)
    for bad in ('Traceback', 'RCLError', 'context is invalid'):
        assert bad not in out, out
    assert f'executor {executor}: spinning {SPUN[executor]}' in out, out
    assert 'finalized: neutral sent, bus closed' in out, out
    codec = new_codec()
    frames = list(can.ASCReader(str(raw)))
    for axis, value in (('compression', 0.3), ('traction', -0.3)):
        values = command_values(codec, frames, axis)
        assert any(v == pytest.approx(value, abs=PWM_LSB) for v in values), (axis, values[-5:])
        # exactly one neutral frame after the commands: the one of the shutdown transition
        assert values[-1] == 0.0 and values[-2] == pytest.approx(value, abs=PWM_LSB), \
            (axis, values[-5:])
