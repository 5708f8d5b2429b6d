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

"""The rig path under faults (issue 15), on python-can's in-process ``virtual`` interface.

Sensor loss -> neutral and its recovery window, the E2E counter window and age check
(a wrapped stale frame), own echoes versus a second sender of valve commands, and the
reconnect backoff with neutral held until the sensors are fresh again. Lockstep (simulated
clock, ``threaded_rx=False``) wherever timing is asserted, so the results do not depend on
the load of the machine.
"""

from __future__ import annotations

import dataclasses
import logging
import uuid

import can
from can.interfaces.virtual import VirtualBus
from can_checks import bridge_params, channel, CMD, drain, new_codec, peer
from hydroservo_ros.can.bridge import BridgeCore, BridgeState, load_bridge_params, open_bus
from hydroservo_ros.can.codec import E2EParams, FrameCodec, FrameStatus
from hydroservo_ros.can.emulator import RigEmulator
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.params import ParameterError
import pytest


def command_values(codec: FrameCodec, frames: list[can.Message], axis: str) -> list[float]:
    name, signal = CMD[axis]
    fid = codec.frame_id(name)
    out = []
    for msg in frames:
        if msg.arbitration_id == fid:
            res = codec.decode(msg, check_counter=False)
            assert res.ok, res.detail
            out.append(res.signals[signal])
    return out


def send_sensors(bus: can.BusABC, codec: FrameCodec, position: float = 0.2) -> None:
    """One frame of every sensor message and the rig status, as the rig sends them."""
    for msg in (codec.encode('AxisCompression', {'CompressionPosition': position,
                                                 'CompressionBottomPressure': 3.0e+6,
                                                 'CompressionRodPressure': 2.5e+6}),
                codec.encode('AxisTraction', {'TractionPosition': 0.1,
                                              'TractionBottomPressure': 4.0e+6,
                                              'TractionRodPressure': 1.0e+6}),
                codec.encode('LoadsPump', {'CompressionLoadForce': 2500.0,
                                           'TractionLoadForce': -1500.0,
                                           'PumpPressure': 1.01e+7}),
                codec.encode('RigStatus', {'RigState': 'OK', 'RigErrorCode': 'NONE'})):
        bus.send(msg.to_can())


class SimClock:

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Loop:
    """Lockstep bridge with a hand-driven rig: one call of :meth:`period` per command period.

    Records ``(time, compression command sent)`` for every tick.
    """

    def __init__(self, ch: str, bridge: BridgeCore, clock: SimClock) -> None:
        self.rig = peer(ch)
        self.rig_codec = new_codec()
        self.codec = new_codec()
        self.bridge = bridge
        self.clock = clock
        self.T = bridge.params.command_period
        self.sent: list[tuple[float, float]] = []

    def period(self, sensors: bool, command: float = 0.5) -> None:
        if sensors:
            send_sensors(self.rig, self.rig_codec)
        for axis in AXES:
            self.bridge.set_command(axis, command)
        self.bridge.tick()
        for value in command_values(self.codec, drain(self.rig), 'compression'):
            self.sent.append((self.clock.t, value))
        self.clock.t += self.T

    def run(self, duration: float, sensors: bool) -> None:
        end = self.clock.t + duration - 1e-9
        while self.clock.t < end:
            self.period(sensors)

    def close(self) -> None:
        self.bridge.stop()
        self.rig.shutdown()


# -- item 2: neutral on sensor loss ------------------------------------------------------------

def test_sensor_loss_commands_neutral_until_sensors_are_fresh_for_the_window():
    ch = channel('loss')
    clock = SimClock()
    params = bridge_params(ch)
    T = params.command_period
    timeout, window = params.sensor_timeout, params.sensor_recovery_window
    assert (timeout, window) == (0.1, 0.2)
    loop = Loop(ch, BridgeCore(params, clock=clock, threaded_rx=False), clock)
    bridge = loop.bridge
    try:
        bridge.configure()
        bridge.activate()
        loop.run(0.1, sensors=True)
        assert bridge.diagnostics()['level'] == 'OK', bridge.diagnostics()['message']
        assert loop.sent[-1][1] == pytest.approx(0.5, abs=1e-4)
        t_last = loop.sent[-1][0]                     # last sensor frames went with this tick
        loop.run(0.3, sensors=False)                  # the rig stops; the controller does not
        diag = bridge.diagnostics()
        assert diag['level'] == 'ERROR' and 'sensor loss' in diag['message']
        assert diag['values']['sensor_loss'] is True and bridge.sensor_loss
        # a burst of fresh sensors shorter than the window releases nothing
        loop.run(0.1, sensors=True)
        loop.run(0.15, sensors=False)                 # longer than sensor_timeout
        t_resume = clock.t
        loop.run(0.4, sensors=True)
        assert bridge.diagnostics()['level'] == 'OK', bridge.diagnostics()['message']
    finally:
        loop.close()
    after = [(t, v) for t, v in loop.sent if t > t_last]
    first_neutral = next(t for t, v in after if v == 0.0)
    assert timeout < first_neutral - t_last <= timeout + T + 1e-9
    assert all(v != 0.0 for t, v in after if t < first_neutral)
    first_again = next(t for t, v in after if t > first_neutral and v != 0.0)
    assert all(v == 0.0 for t, v in after if first_neutral <= t < first_again)
    # the first frame after the 0.15 s gap only resynchronises the counter (age check): the
    # window starts with the second one
    assert window <= first_again - t_resume <= window + 2 * T + 1e-9
    assert all(v == pytest.approx(0.5, abs=1e-4) for t, v in after if t >= first_again)
    assert bridge.counters['sensor_loss'] == 1
    assert bridge.counters['watchdog_timeout'] == 0        # the controller never stopped


class Records(logging.Handler):
    """Collects the messages of a logger the core is given."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.messages: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append((record.levelno, record.getMessage()))


def core_logger() -> tuple[logging.Logger, Records]:
    logger = logging.getLogger(f'test_can_faults.{uuid.uuid4().hex[:8]}')
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    records = Records()
    logger.addHandler(records)
    return logger, records


def test_sensor_loss_with_the_rig_emulator_stopping():
    """The emulated rig stops sending (killed); the bridge, not the rig, goes neutral."""
    ch = channel('losemu')
    clock = SimClock()
    params = bridge_params(ch)
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params, bus=peer(ch))
    rx = peer(ch)
    codec = new_codec()
    logger, records = core_logger()
    bridge = BridgeCore(params, clock=clock, threaded_rx=False, logger=logger)
    T = params.command_period
    sent: list[tuple[float, float]] = []
    try:
        bridge.configure()
        bridge.activate()
        for k in range(250):
            if k < 100:
                emu.step(T)                           # the rig runs for 0.2 s, then dies
            for axis in AXES:
                bridge.set_command(axis, 0.4)
            bridge.tick()
            sent += [(clock.t, v) for v in command_values(codec, drain(rx), 'compression')]
            clock.t += T
        t_dead = 100.0 + 99 * T                        # tick that received the last frames
    finally:
        bridge.stop()
        emu.close()
        rx.shutdown()
    late = [(t, v) for t, v in sent if t > t_dead + params.sensor_timeout + T + 1e-9]
    early = [v for t, v in sent if 100.0 + 10 * T < t <= t_dead + params.sensor_timeout]
    assert early and all(v == pytest.approx(0.4, abs=1e-4) for v in early)
    assert late and all(v == 0.0 for _, v in late)
    assert bridge.counters['sensor_loss'] == 1
    assert [m for lvl, m in records.messages if lvl == logging.ERROR
            and m.startswith('sensor loss (sensor frames stopped')]


def test_no_sensor_loss_before_the_first_sensor_frame():
    """Before any sensor frame nothing was lost: commands pass (bench checks without rig)."""
    ch = channel('nosens')
    clock = SimClock()
    loop = Loop(ch, BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False), clock)
    try:
        loop.bridge.configure()
        loop.bridge.activate()
        loop.run(0.3, sensors=False)
    finally:
        loop.close()
    assert all(v == pytest.approx(0.5, abs=1e-4) for _, v in loop.sent)
    assert loop.bridge.counters['sensor_loss'] == 0


# -- item 6: counter window and age check ------------------------------------------------------

def stream(codec: FrameCodec, name: str, n: int, values: dict) -> list:
    return [codec.encode(name, values) for _ in range(n)]


def at(encoded, t: float) -> can.Message:
    return can.Message(arbitration_id=encoded.frame_id, is_extended_id=False,
                       data=encoded.data, timestamp=t)


def test_wrapped_stale_frame_after_a_gap_is_rejected():
    tx, rx = new_codec(), new_codec()
    assert rx.max_gap('AxisCompression') == pytest.approx(14 * 0.002)
    frames = stream(tx, 'AxisCompression', 40, {'CompressionPosition': 0.2})
    T = 0.002
    for k in range(10):
        assert rx.decode(at(frames[k], 1.0 + k * T)).ok
    # 0.2 s later a frame whose counter is the next one arrives (a stale frame that wrapped
    # into the window, or a restarted sender): its counter proves nothing after such a gap
    stale = tx.encode('AxisCompression', {'CompressionPosition': 1.5},
                      counter=(frames[9].counter + 1) % 16)
    res = rx.decode(at(stale, 1.0 + 9 * T + 0.2))
    assert res.status is FrameStatus.COUNTER_RESYNC and res.signals == {}
    # a second frame out of sequence with it is not accepted either
    res = rx.decode(at(frames[20], 1.0 + 9 * T + 0.2 + T))
    assert res.status is FrameStatus.COUNTER_RESYNC
    # the next one in sequence with the candidate resynchronises
    res = rx.decode(at(frames[21], 1.0 + 9 * T + 0.2 + 2 * T))
    assert res.ok and res.signals['CompressionPosition'] == pytest.approx(0.2)


def test_gap_just_inside_the_age_limit_is_accepted_and_msg_timestamp_is_used():
    tx, rx = new_codec(), new_codec()
    frames = stream(tx, 'AxisTraction', 20, {'TractionPosition': 0.3})
    limit = rx.max_gap('AxisTraction')
    assert rx.decode(at(frames[0], 5.0)).ok
    assert rx.decode(at(frames[1], 5.0 + limit - 1e-4)).ok       # a late frame, in sequence
    res = rx.decode(at(frames[2], 5.0 + 2 * limit))              # msg.timestamp: too old
    assert res.status is FrameStatus.COUNTER_RESYNC
    # an explicit receive time overrides the frame's timestamp
    assert rx.decode(at(frames[3], 0.0), timestamp=5.0 + 2 * limit + 0.002).ok


def test_repeated_and_stale_counters_rejected_one_or_two_lost_frames_recover():
    tx, rx = new_codec(), new_codec()
    assert rx.e2e.max_counter_delta == 2
    frames = stream(tx, 'LoadsPump', 40, {'PumpPressure': 1.0e+7})
    T = 0.002
    t = 0.0
    for k in range(5):
        assert rx.decode(at(frames[k], t)).ok
        t += T
    assert rx.decode(at(frames[4], t)).status is FrameStatus.COUNTER_REPEATED
    # older frames, also one that wrapped (13 back = 3 ahead, beyond the window); 14 and 15
    # back alias 2 and 1 ahead: a 4-bit counter cannot tell (see docs/can.md)
    for back in (1, 2, 3, 13):
        res = rx.decode(at(frames[4 - back] if back <= 4 else frames[4 + 16 - back], t))
        assert res.status in (FrameStatus.COUNTER_STALE, FrameStatus.COUNTER_REPEATED), back
        assert not res.ok
    # frames[5] lost: frames[6] is accepted and reports it
    t += T
    res = rx.decode(at(frames[6], t))
    assert res.ok and res.lost == 1
    # frames[7] and [8] lost: [9] is beyond the window (dropped), [10] resynchronises
    t += 3 * T
    assert rx.decode(at(frames[9], t)).status is FrameStatus.COUNTER_STALE
    t += T
    res = rx.decode(at(frames[10], t))
    assert res.ok and res.lost == 0


@pytest.mark.parametrize('delta', [0, 8, 20])
def test_counter_window_is_validated(delta):
    codec = new_codec(E2EParams(max_counter_delta=delta) if delta else None)
    if delta == 0:
        codec.layout('AxisCompression')
        return
    with pytest.raises(ParameterError, match='e2e.max_counter_delta = .* at most 7'):
        codec.layout('AxisCompression')
    params = dataclasses.replace(bridge_params(channel('e2ev')),
                                 e2e=E2EParams(max_counter_delta=delta))
    with pytest.raises(ParameterError, match='max_counter_delta'):
        BridgeCore(params).configure()


def test_stale_wrapped_position_frame_is_not_published():
    """The reported case: a stale 1.5 m frame after the rig went silent must not reach ROS."""
    ch = channel('stale15')
    clock = SimClock()
    got = []
    bridge = BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False,
                        on_measurement=lambda a, m: got.append((a, m.position)))
    rig = peer(ch)
    codec = new_codec()
    try:
        bridge.configure()
        for _ in range(5):
            send_sensors(rig, codec, 0.2)
            bridge.poll()
            clock.t += 0.002
        clock.t += 0.15                                # the rig is silent for 0.15 s
        last = codec.layout('AxisCompression')
        nxt = codec._tx_counter['AxisCompression']     # the counter the rig would send next
        assert last.modulus == 16
        rig.send(codec.encode('AxisCompression', {'CompressionPosition': 1.5},
                              counter=nxt + 7).to_can())      # wrapped into the old window
        bridge.poll()
        assert bridge.measurement('compression').position == pytest.approx(0.2)
        assert all(p == pytest.approx(0.2) for a, p in got if a == 'compression')
        assert bridge.counters['counter_resync'] == 1
    finally:
        bridge.stop()
        rig.shutdown()


# -- item 5: own echoes and a second sender ----------------------------------------------------

class UnflaggedEchoBus(VirtualBus):
    """Echoes own frames like udp_multicast: delivered back with ``is_rx`` True."""

    def __init__(self, channel: str) -> None:
        super().__init__(channel=channel, receive_own_messages=True)

    def _recv_internal(self, timeout):
        msg, filtered = super()._recv_internal(timeout)
        if msg is not None:
            msg.is_rx = True
        return msg, filtered


@pytest.mark.parametrize('echo', ['flagged', 'unflagged'])
def test_own_echoed_frames_are_not_foreign(echo):
    ch = channel('echo')
    clock = SimClock()

    def factory() -> can.BusABC:
        if echo == 'flagged':                # virtual/socketcan: is_rx False on own frames
            return can.Bus(interface='virtual', channel=ch, receive_own_messages=True,
                           ignore_config=True)
        return UnflaggedEchoBus(ch)

    loop = Loop(ch, BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False,
                               bus_factory=factory), clock)
    bridge = loop.bridge
    try:
        bridge.configure()
        bridge.activate()
        loop.run(0.2, sensors=True)
        bridge.deactivate()                  # neutral frames are echoed too
        bridge.tick()
        bridge.poll()
        diag = bridge.diagnostics()
    finally:
        loop.close()
    values = diag['values']
    assert values['count.foreign_command_frame'] == 0
    assert values['count.own_echo'] == values['count.frames_tx'] > 200
    assert diag['level'] == 'OK', diag['message']


def test_second_sender_of_valve_commands_raises_error():
    ch = channel('foreign')
    clock = SimClock()
    logger, records = core_logger()
    loop = Loop(ch, BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False,
                               bus_factory=lambda: UnflaggedEchoBus(ch), logger=logger), clock)
    bridge = loop.bridge
    intruder = peer(ch)
    forger = new_codec()                     # valid CRC, its own (plausible) counter
    try:
        bridge.configure()
        bridge.activate()
        loop.run(0.1, sensors=True)
        assert bridge.diagnostics()['level'] == 'OK'
        name, signal = CMD['compression']
        for _ in range(3):
            intruder.send(forger.encode(name, {signal: 0.9}).to_can())
            loop.period(sensors=True)
        diag = bridge.diagnostics()
        assert bridge.counters['foreign_command_frame'] == 3
        assert diag['level'] == 'ERROR' and 'another node sends valve commands' in diag['message']
        errors = [m for lvl, m in records.messages
                  if lvl == logging.ERROR and 'another node sends valve command' in m]
        assert len(errors) == 1              # once per episode, not per frame
        # the alarm holds for FOREIGN_ALARM_HOLD after the last foreign frame, then clears
        loop.run(5.1, sensors=True)
        assert bridge.diagnostics()['level'] == 'OK', bridge.diagnostics()['message']
        assert bridge.counters['foreign_command_frame'] == 3
    finally:
        loop.close()
        intruder.shutdown()


# -- item 7: reconnect -------------------------------------------------------------------------

def test_reconnect_is_immediate_and_neutral_holds_until_sensors_are_fresh():
    ch = channel('recon')
    clock = SimClock()
    attempts = []
    fail = [0]

    def factory() -> can.BusABC:
        attempts.append(clock.t)
        if fail[0] > 0:
            fail[0] -= 1
            raise can.CanInitializationError('adapter unplugged')
        return open_bus('virtual', ch, 500000)

    params = bridge_params(ch)
    T = params.command_period
    loop = Loop(ch, BridgeCore(params, clock=clock, threaded_rx=False, bus_factory=factory),
                clock)
    bridge = loop.bridge
    try:
        bridge.configure()
        bridge.activate()
        loop.run(0.1, sensors=True)
        assert loop.sent[-1][1] == pytest.approx(0.5, abs=1e-4)
        bridge.bus.shutdown()
        fail[0] = 1
        t_fail = clock.t
        loop.period(sensors=True)
        assert bridge.state is BridgeState.RECONNECTING and bridge.sensor_loss
        assert 'sensor loss' in bridge.diagnostics()['message']
        loop.run(0.6, sensors=True)
        assert bridge.state is BridgeState.CONNECTED and not bridge.sensor_loss
    finally:
        loop.close()
    retries = [t - t_fail for t in attempts[1:]]
    assert retries == [pytest.approx(T, abs=1e-6),
                       pytest.approx(T + params.reconnect.initial_backoff, abs=T + 1e-6)]
    t_back = attempts[-1]
    after = [(t, v) for t, v in loop.sent if t >= t_back]
    first = next(t for t, v in after if v != 0.0)
    assert after[0][1] == 0.0
    assert all(v == 0.0 for t, v in after if t < first)
    # the sensors are fresh from the tick after the reconnect on (the first frame of each
    # id is accepted: the reference was reset), neutral holds for the recovery window
    window = params.sensor_recovery_window
    assert window <= first - t_back <= window + 2 * T + 1e-9
    assert bridge.counters['reconnect'] == 1 and bridge.counters['reconnect_failure'] == 1


def test_backoff_is_capped_short():
    r = load_bridge_params().reconnect
    assert (r.initial_backoff, r.max_backoff) == (0.05, 0.5)
    ch = channel('cap')
    clock = SimClock()
    attempts = []

    def factory() -> can.BusABC:
        attempts.append(clock.t)
        if len(attempts) > 1:
            raise can.CanInitializationError('still unplugged')
        return open_bus('virtual', ch, 500000)

    bridge = BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False, bus_factory=factory)
    try:
        bridge.configure()
        bridge.activate()
        bridge.bus.shutdown()
        t_fail = clock.t
        while clock.t < t_fail + 3.0:
            bridge.tick()
            clock.t += 0.001
    finally:
        bridge.stop()
    gaps = [b - a for a, b in zip(attempts[1:], attempts[2:])]
    assert attempts[1] - t_fail <= 0.0011
    assert gaps[:4] == [pytest.approx(g, abs=0.0011) for g in (0.05, 0.1, 0.2, 0.4)]
    assert all(g == pytest.approx(0.5, abs=0.0011) for g in gaps[4:]) and len(gaps) >= 6
