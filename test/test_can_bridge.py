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

"""Tests of BridgeCore and RigEmulator on python-can's in-process ``virtual`` interface.

Every test uses its own channel name, bounds its loops in time and sends nothing off the
machine (virtual buses are queues inside this process).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import can
from can.interfaces.virtual import VirtualBus
from can_checks import bridge_params, channel, CMD, drain, new_codec, peer
from hydroservo_ros.can import emulator as emulator_cli
from hydroservo_ros.can.bridge import (BridgeCore, BridgeError, BridgeParams, BridgeState,
                                       open_bus, open_hint)
from hydroservo_ros.can.codec import FrameCodec
from hydroservo_ros.can.emulator import EmulatorParams, RigEmulator
from hydroservo_ros.model.measurement import AXES, AxisMeasurement
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.params import ParameterError
import pytest


def commands(codec: FrameCodec, frames: list[can.Message], axis: str) -> list[tuple[float, float]]:
    """(timestamp, PWM) of the valid command frames of ``axis``."""
    name, signal = CMD[axis]
    fid = codec.frame_id(name)
    out = []
    for msg in frames:
        if msg.arbitration_id == fid:
            res = codec.decode(msg, check_counter=False)
            assert res.ok, res.detail
            out.append((msg.timestamp, res.signals[signal]))
    return out


class SimClock:

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class RecordingPlant(BenchPlant):
    """The real bench plant, recording the commands it is stepped with."""

    def __init__(self) -> None:
        super().__init__(BenchParams())
        self.log: list[tuple[float, dict[str, float]]] = []

    def step(self, dt: float, commands: dict[str, float]) -> None:
        self.log.append((self.time, dict(commands)))
        super().step(dt, commands)


def wait_for(predicate, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


# -- bus opening -------------------------------------------------------------------------------

def test_bus_ignores_user_config(monkeypatch):
    monkeypatch.setenv('CAN_CONFIG', '{"receive_own_messages": true, "rx_queue_size": 1}')
    monkeypatch.setenv('CAN_INTERFACE', 'socketcan')
    monkeypatch.setitem(can.rc, 'receive_own_messages', True)
    bus = open_bus('virtual', channel('cfg'), 500000)
    try:
        assert bus.receive_own_messages is False
        assert bus.queue.maxsize == 0
    finally:
        bus.shutdown()


# -- command watchdog --------------------------------------------------------------------------

def test_watchdog_lockstep_neutral_within_timeout_plus_one_period():
    ch = channel('wd')
    params = bridge_params(ch)
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    bridge = BridgeCore(params, clock=clock, threaded_rx=False)
    try:
        bridge.configure()
        bridge.activate()
        T = params.command_period
        sent: list[tuple[float, can.Message]] = []
        last_cmd = None
        for k in range(200):
            if k < 50:
                for axis in AXES:
                    bridge.set_command(axis, 0.6 if axis == 'compression' else -0.4)
                last_cmd = clock.t
            bridge.tick()
            sent += [(clock.t, m) for m in drain(rig)]
            clock.t += T
        for axis in AXES:
            fid = codec.frame_id(CMD[axis][0])
            values = [(t, codec.decode(m, check_counter=False).signals[CMD[axis][1]])
                      for t, m in sent if m.arbitration_id == fid]
            assert len(values) == 200
            first_neutral = next(t for t, v in values if v == 0.0)
            assert params.command_timeout <= first_neutral - last_cmd
            assert first_neutral - last_cmd <= params.command_timeout + T + 1e-9
            assert all(v != 0.0 for t, v in values if t < first_neutral)
            assert all(v == 0.0 for t, v in values if t >= first_neutral)
        assert bridge.counters['watchdog_timeout'] == 2
        assert bridge.diagnostics()['values']['watchdog.traction'] == 'TIMEOUT'
    finally:
        bridge.stop()
        rig.shutdown()


def _threaded_watchdog_attempt(params: BridgeParams, codec: FrameCodec):
    """One real-time run; returns ``(delays per axis, clean)``.

    ``clean`` is False when this VM did not schedule the process in time during the
    measured window (a gap of more than 1.5 periods between frames, or a slow
    ``set_command`` call): such a run says nothing about the bridge.
    """
    rig = peer(params.channel)
    bridge = BridgeCore(params)
    clean = True
    try:
        bridge.start()
        t_end = time.monotonic() + 0.2
        t_ref = 0.0
        while time.monotonic() < t_end:
            t_ref = time.time()          # taken before the call: never later than its stamp
            for axis in AXES:
                bridge.set_command(axis, 0.5)
            clean = time.time() - t_ref < 0.001
            time.sleep(0.002)
        time.sleep(0.25)
        frames = drain(rig)
    finally:
        bridge.stop()
        rig.shutdown()
    period = params.command_period
    delays = {}
    for axis in AXES:
        values = commands(codec, frames, axis)
        first_neutral = next(t for t, v in values if t > t_ref and v == 0.0)
        delays[axis] = first_neutral - t_ref
        window = [t for t, _ in values if t_ref - 2 * period <= t <= first_neutral]
        gaps = [b - a for a, b in zip(window, window[1:])]
        clean = clean and bool(gaps) and max(gaps) <= 1.5 * period
        tail = [v for t, v in values if t >= first_neutral]
        assert all(v == 0.0 for v in tail)          # keeps sending neutral (the count is
        assert len(tail) >= 10                      # loose: this VM stalls for up to 0.1 s)
        assert any(v == pytest.approx(0.5, abs=1e-4) for t, v in values if t < t_ref)
    return delays, clean


def test_watchdog_threaded_first_neutral_frame_timing():
    """Real-time bridge thread; timing from the frames' timestamps on a second bus.

    The bound is command_timeout + one command period, plus 1 ms for the wake-up of the
    send thread. A late run is repeated (up to 6 times) only if the VM visibly stalled the
    process during it; a late run without a stall fails.
    """
    params = bridge_params(channel('wdrt'))
    codec = new_codec()
    bound = params.command_timeout + params.command_period + 0.001
    measured = []
    for attempt in range(6):
        params = dataclasses.replace(params, channel=channel(f'wdrt{attempt}'))
        delays, clean = _threaded_watchdog_attempt(params, codec)
        for axis, delay in delays.items():
            assert delay >= params.command_timeout - 0.001, (axis, delay)
        measured.append((clean, delays))
        if all(delay <= bound for delay in delays.values()):
            return
        # late: only excusable if the process was visibly not scheduled meanwhile
        assert not clean, (delays, bound)
    pytest.skip(f'every run was stalled by the scheduler on this machine: {measured}')


def test_invalid_commands_become_neutral_and_are_counted():
    ch = channel('inv')
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    bridge = BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False)
    try:
        bridge.configure()
        bridge.activate()
        for bad in (math.nan, math.inf, -math.inf, 1.5, -1.0001, 'x'):
            bridge.set_command('compression', 0.3)
            bridge.tick()
            bridge.set_command('compression', bad)
            bridge.tick()
            clock.t += 0.002
        values = [v for _, v in commands(codec, drain(rig), 'compression')]
        assert values == [pytest.approx(0.3, abs=1e-4), 0.0] * 6
        assert bridge.counters['invalid_command'] == 6
        with pytest.raises(ValueError, match='allowed: compression, traction'):
            bridge.set_command('lift', 0.1)
        bridge.set_command('traction', 1.0)      # the limits themselves are valid
        bridge.tick()
        assert commands(codec, drain(rig), 'traction')[-1][1] == pytest.approx(1.0)
    finally:
        bridge.stop()
        rig.shutdown()


def test_no_command_before_activate_or_after_deactivate():
    ch = channel('act')
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    bridge = BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False)
    try:
        bridge.configure()
        bridge.set_command('compression', 0.4)
        bridge.tick()
        assert drain(rig) == []
        bridge.activate()
        bridge.tick()
        assert commands(codec, drain(rig), 'compression')[0][1] == pytest.approx(0.4, abs=1e-4)
        bridge.deactivate()
        values = [v for _, v in commands(codec, drain(rig), 'compression')]
        assert values == [0.0]
        bridge.set_command('compression', 0.4)
        bridge.tick()
        assert drain(rig) == []
    finally:
        bridge.stop()
        rig.shutdown()


def test_after_stop_no_non_neutral_command_reaches_the_bus():
    ch = channel('stop')
    rig = peer(ch)
    codec = new_codec()
    bridge = BridgeCore(bridge_params(ch))
    stop_hammer = threading.Event()

    def hammer() -> None:
        while not stop_hammer.is_set():
            for axis in AXES:
                bridge.set_command(axis, 0.7)
            time.sleep(0.0005)

    worker = threading.Thread(target=hammer, daemon=True)
    try:
        bridge.start()
        worker.start()
        time.sleep(0.15)
        bridge.stop()
        t_stopped = time.time()
        time.sleep(0.1)                      # commands keep coming after stop()
        stop_hammer.set()
        worker.join(timeout=2.0)
        bridge.tick()                        # a stray timer tick after stop sends nothing
        frames = drain(rig)
    finally:
        stop_hammer.set()
        bridge.stop()
        rig.shutdown()
    assert bridge.state is BridgeState.STOPPED
    assert bridge.counters['command_after_stop'] > 0
    assert all(m.timestamp <= t_stopped for m in frames)
    for axis in AXES:
        values = [v for _, v in commands(codec, frames, axis)]
        assert len(values) > 5 and pytest.approx(0.7, abs=1e-4) in values
        assert values[-1] == 0.0                 # stop() sent neutral last, then closed


# -- receive path ------------------------------------------------------------------------------

def sensor_frames(codec: FrameCodec, position: float) -> list[can.Message]:
    return [codec.encode('AxisCompression', {'CompressionPosition': position,
                                             'CompressionBottomPressure': 3.0e+6,
                                             'CompressionRodPressure': 2.5e+6}).to_can(),
            codec.encode('AxisTraction', {'TractionPosition': 0.1,
                                          'TractionBottomPressure': 4.0e+6,
                                          'TractionRodPressure': 1.0e+6}).to_can(),
            codec.encode('LoadsPump', {'CompressionLoadForce': 2500.0,
                                       'TractionLoadForce': -1500.0,
                                       'PumpPressure': 1.01e+7}).to_can()]


def test_malformed_frames_are_counted_and_not_acted_on():
    ch = channel('rx')
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    got: list[tuple[str, AxisMeasurement]] = []
    bridge = BridgeCore(bridge_params(ch), clock=clock, threaded_rx=False,
                        on_measurement=lambda a, m: got.append((a, m)))

    def send(msg: can.Message) -> None:
        rig.send(msg)
        clock.t += 0.001
        bridge.poll()

    try:
        bridge.configure()
        # the position frame arrives first: no measurement until every quantity was seen
        for msg in sensor_frames(codec, 0.2):
            send(msg)
        assert got == []
        for msg in sensor_frames(codec, 0.2):
            send(msg)
        m = bridge.measurement('compression')
        assert m == AxisMeasurement(stamp=pytest.approx(clock.t - 0.002),
                                    position=pytest.approx(0.2),
                                    pressure_bottom=3.0e+6, pressure_rod=2.5e+6,
                                    pressure_pump=1.01e+7, load_force=2500.0)
        assert [a for a, _ in got] == ['compression', 'traction']
        got.clear()
        base = dict(bridge.counters)

        good = codec.encode('AxisCompression', {'CompressionPosition': 0.9})
        bad = {
            'bad_dlc': can.Message(arbitration_id=good.frame_id, is_extended_id=False,
                                   data=good.data[:6]),
            'unknown_id': can.Message(arbitration_id=0x7F0, is_extended_id=False,
                                      data=good.data),
            'bad_checksum': can.Message(arbitration_id=good.frame_id, is_extended_id=False,
                                        data=good.data[:2] + bytes([good.data[2] ^ 0x10])
                                        + good.data[3:]),
            'counter_repeated': codec.encode('AxisCompression', {'CompressionPosition': 0.9},
                                             counter=(good.counter - 1) % 16).to_can(),
            'counter_stale': codec.encode('AxisCompression', {'CompressionPosition': 0.9},
                                          counter=(good.counter - 4) % 16).to_can(),
            'remote_frame': can.Message(arbitration_id=good.frame_id, is_extended_id=False,
                                        is_remote_frame=True, dlc=8),
            'error_frame': can.Message(arbitration_id=0x04, is_error_frame=True,
                                       is_extended_id=False, data=bytes(8)),
        }
        ext = can.Message(arbitration_id=good.frame_id, is_extended_id=True, data=good.data)
        for key, msg in bad.items():
            send(msg)
            assert bridge.counters[key] == base[key] + 1, key
        send(ext)
        assert bridge.counters['unknown_id'] == base['unknown_id'] + 2
        assert got == []
        assert bridge.measurement('compression').position == pytest.approx(0.2)
        assert bridge.state is BridgeState.CONNECTED          # a plain error frame only counts
        # the next in-sequence frame is used again
        send(codec.encode('AxisCompression', {'CompressionPosition': 0.3}).to_can())
        assert bridge.measurement('compression').position == pytest.approx(0.3)
        assert [a for a, _ in got] == ['compression']
        values = bridge.diagnostics()['values']
        assert values['count.bad_checksum'] == 1 and values['count.counter_stale'] == 1
    finally:
        bridge.stop()
        rig.shutdown()


def test_threaded_receive_stamps_with_injected_clock_and_reports_status():
    ch = channel('rxt')
    rig = peer(ch)
    codec = new_codec()
    got = []
    statuses = []
    bridge = BridgeCore(bridge_params(ch), clock=lambda: 42.0,
                        on_measurement=lambda a, m: got.append((a, m)),
                        on_status=statuses.append)
    try:
        bridge.configure()
        for _ in range(2):
            for msg in sensor_frames(codec, 0.25):
                rig.send(msg)
        rig.send(codec.encode('RigStatus', {'RigState': 'ESTOP',
                                            'RigErrorCode': 'ESTOP_PRESSED'}).to_can())
        assert wait_for(lambda: len(got) == 2 and statuses)
        assert {a for a, _ in got} == set(AXES)
        assert all(m.stamp == 42.0 for _, m in got)
        assert statuses[0].state == 'ESTOP' and statuses[0].error_code == 'ESTOP_PRESSED'
        diag = bridge.diagnostics()
        assert diag['level'] == 'ERROR' and 'rig ESTOP' in diag['message']
        assert diag['values']['age.compression.position'] == 0.0
        assert math.isinf(diag['values']['command_age.compression'])
    finally:
        bridge.stop()
        rig.shutdown()


# -- bus failures ------------------------------------------------------------------------------

def test_bus_failure_is_reported_and_recovered_lockstep():
    ch = channel('fail')
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    states = []
    attempts = []
    fail_next = [0]

    def factory() -> can.BusABC:
        attempts.append(clock.t)
        if fail_next[0] > 0:
            fail_next[0] -= 1
            raise can.CanInitializationError('adapter unplugged')
        return open_bus('virtual', ch, 500000)

    params = bridge_params(ch)
    bridge = BridgeCore(params, clock=clock, threaded_rx=False, bus_factory=factory,
                        on_state_change=lambda old, new, why: states.append(new))
    T = params.command_period
    try:
        bridge.configure()
        bridge.activate()
        for _ in range(5):
            bridge.set_command('compression', 0.5)
            bridge.tick()
            clock.t += T
        assert len(commands(codec, drain(rig), 'compression')) == 5
        bridge.bus.shutdown()                # the adapter goes away under the bridge
        fail_next[0] = 2
        t_fail = clock.t
        bridge.set_command('compression', 0.5)
        bridge.tick()
        assert states == [BridgeState.CONNECTED, BridgeState.ERROR, BridgeState.RECONNECTING]
        assert bridge.counters['bus_error'] == 1 and bridge.counters['tx_error'] >= 1
        diag = bridge.diagnostics()
        assert diag['level'] == 'ERROR' and diag['values']['bridge_state'] == 'RECONNECTING'
        while clock.t < t_fail + 1.0:
            clock.t += T
            bridge.set_command('compression', 0.5)
            bridge.tick()
        # first attempt at the next tick, then 0.05 s, doubled after each failed attempt:
        # attempts at +T, +T + 0.05, +T + 0.15 s (each attempt waits for the next tick: up to
        # one period late per attempt)
        retries = [t - t_fail for t in attempts[1:]]
        assert retries == [pytest.approx(T, abs=1e-6), pytest.approx(T + 0.05, abs=T + 1e-6),
                           pytest.approx(T + 0.15, abs=2 * T + 1e-6)]
        assert bridge.counters['reconnect_failure'] == 2 and bridge.counters['reconnect'] == 1
        assert states[-1] is BridgeState.CONNECTED and bridge.state is BridgeState.CONNECTED
        resumed = commands(codec, drain(rig), 'compression')
        assert len(resumed) > 100 and resumed[-1][1] == pytest.approx(0.5, abs=1e-4)
    finally:
        bridge.stop()
        rig.shutdown()
    assert states[-1] is BridgeState.STOPPED


def test_bus_failure_threaded_receiver_survives_and_reconnects():
    ch = channel('failrt')
    params = bridge_params(ch)
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params, bus=peer(ch))
    states = []
    bridge = BridgeCore(params, on_state_change=lambda old, new, why: states.append(new))
    try:
        emu.start()
        bridge.start()
        assert wait_for(lambda: bridge.measurement('traction') is not None)
        bridge.bus.shutdown()
        assert wait_for(lambda: bridge.counters['reconnect'] == 1)
        t_back = time.monotonic()
        # frames flow again through a new notifier: measurements are fresh
        assert wait_for(lambda: bridge.measurement('traction').stamp > t_back)
        assert bridge.counters['bus_error'] == 1
        assert bridge.counters['rx_error'] + bridge.counters['tx_error'] >= 1
        assert states[:4] == [BridgeState.CONNECTED, BridgeState.ERROR,
                              BridgeState.RECONNECTING, BridgeState.CONNECTED]
    finally:
        bridge.stop()
        emu.close()


class StateBus(VirtualBus):
    """Virtual bus whose controller state a test can set (bus-off injection)."""

    forced_state = can.BusState.ACTIVE

    @property
    def state(self) -> can.BusState:
        return self.forced_state


def test_bus_off_from_state_or_error_frame_triggers_reconnect():
    ch = channel('busoff')
    clock = SimClock()
    rig = peer(ch)
    buses: list[StateBus] = []

    def factory() -> can.BusABC:
        buses.append(StateBus(channel=ch))
        return buses[-1]

    params = bridge_params(ch)
    bridge = BridgeCore(params, clock=clock, threaded_rx=False, bus_factory=factory)
    try:
        bridge.configure()
        bridge.activate()
        bridge.tick()
        buses[0].forced_state = can.BusState.PASSIVE
        clock.t += 0.2
        bridge.tick()
        assert bridge.state is BridgeState.CONNECTED
        assert 'error passive' in bridge.diagnostics()['message']
        buses[0].forced_state = can.BusState.ERROR
        clock.t += 0.2
        bridge.tick()
        assert bridge.state is BridgeState.RECONNECTING
        assert 'bus-off' in bridge.last_error
        clock.t += 0.2
        bridge.tick()
        assert bridge.state is BridgeState.CONNECTED and len(buses) == 2
        # a SocketCAN bus-off error frame (CAN_ERR_BUSOFF) does the same
        rig.send(can.Message(arbitration_id=0x40, is_error_frame=True, is_extended_id=False,
                             data=bytes(8)))
        clock.t += 0.01
        bridge.tick()
        assert bridge.counters['bus_off'] == 1 and bridge.state is BridgeState.RECONNECTING
        clock.t += 0.2
        bridge.tick()
        assert bridge.state is BridgeState.CONNECTED and len(buses) == 3
        assert bridge.counters['reconnect'] == 2
    finally:
        bridge.stop()
        rig.shutdown()


# -- raw log -----------------------------------------------------------------------------------

@pytest.mark.parametrize('suffix', ['.asc', '.blf'])
def test_raw_frame_log(tmp_path, suffix):
    ch = channel('log') + '-12345678'   # trailing digits too large for a BLF/ASC channel number
    clock = SimClock()
    rig = peer(ch)
    codec = new_codec()
    path = tmp_path / f'raw{suffix}'
    bridge = BridgeCore(bridge_params(ch, raw_log_file=str(path)), clock=clock,
                        threaded_rx=False)
    try:
        bridge.configure()
        bridge.activate()
        for msg in sensor_frames(codec, 0.2):
            rig.send(msg)
        for _ in range(10):
            bridge.set_command('traction', -0.2)
            bridge.tick()
            clock.t += 0.002
    finally:
        bridge.stop()
        rig.shutdown()
    logged = list(can.LogReader(str(path)))
    ids = [m.arbitration_id for m in logged]
    assert ids.count(0x101) == 11 and ids.count(0x100) == 11     # 10 ticks + neutral on stop
    assert {0x200, 0x201, 0x210} <= set(ids)
    assert bridge.counters['log_error'] == 0


# -- emulator ----------------------------------------------------------------------------------

def test_emulator_rejects_bad_command_frames():
    ch = channel('emurej')
    plant = RecordingPlant()
    tx = peer(ch)
    codec = new_codec()
    emu = RigEmulator.from_params(plant, bridge_params(ch), bus=peer(ch))
    name, signal = CMD['compression']
    try:
        tx.send(codec.encode(name, {signal: 0.5}).to_can())
        tx.send(codec.encode(CMD['traction'][0], {CMD['traction'][1]: 0.1}).to_can())
        emu.step(0.002)
        assert emu.commands['compression'] == pytest.approx(0.5, abs=1e-4)
        assert emu.state == 'OK'
        good = codec.encode(name, {signal: -0.9})
        bad = [
            can.Message(arbitration_id=good.frame_id, is_extended_id=False,
                        data=bytes([good.data[0] ^ 1]) + good.data[1:]),          # checksum
            codec.encode(name, {signal: -0.9}, counter=good.counter - 1).to_can(),  # repeat
            codec.encode(name, {signal: -0.9}, counter=good.counter + 8).to_can(),  # stale
            can.Message(arbitration_id=good.frame_id, is_extended_id=False,
                        data=good.data + b'\x00'),                                # DLC
        ]
        for msg in bad:
            tx.send(msg)
            emu.step(0.002)
            assert emu.commands['compression'] == pytest.approx(0.5, abs=1e-4)
        assert emu.counters['rejected'] == 4
        for key in ('bad_checksum', 'counter_repeated', 'counter_stale', 'bad_dlc'):
            assert emu.counters[f'rejected_{key}'] == 1, key
        assert all(c['compression'] == pytest.approx(0.5, abs=1e-4) for _, c in plant.log)
        # the status frame reports the rejection
        for _ in range(15):
            emu.step(0.002)
        status = [codec.decode(m, check_counter=False) for m in drain(tx)
                  if m.arbitration_id == codec.frame_id('RigStatus')]
        codes = [s.choices['RigErrorCode'] for s in status]
        assert codes == ['NONE', 'CMD_FRAME_REJECTED', 'NONE']
        # after 19 periods without a valid frame the counter may have wrapped (age check):
        # the next frame only resynchronises, the one in sequence with it is applied again
        tx.send(codec.encode(name, {signal: -0.3}).to_can())
        emu.step(0.002)
        assert emu.counters['rejected_counter_resync'] == 1
        assert emu.commands['compression'] == pytest.approx(0.5, abs=1e-4)
        tx.send(codec.encode(name, {signal: -0.3}).to_can())
        emu.step(0.002)
        assert emu.commands['compression'] == pytest.approx(-0.3, abs=1e-4)
    finally:
        emu.close()
        tx.shutdown()


def test_emulator_goes_neutral_on_its_own_timeout():
    ch = channel('emuto')
    plant = RecordingPlant()
    tx = peer(ch)
    codec = new_codec()
    params = EmulatorParams(command_timeout=0.1)
    emu = RigEmulator.from_params(plant, bridge_params(ch), params, bus=peer(ch))
    dt = 0.002
    try:
        last = None
        for k in range(200):
            if k < 50:
                for axis in AXES:
                    tx.send(codec.encode(CMD[axis][0], {CMD[axis][1]: 0.4}).to_can())
            emu.step(dt)
            if k < 50:
                last = plant.log[-1][0]
        states = [codec.decode(m, check_counter=False).choices['RigState'] for m in drain(tx)
                  if m.arbitration_id == codec.frame_id('RigStatus')]
    finally:
        emu.close()
        tx.shutdown()
    for axis in AXES:
        applied = [(t, c[axis]) for t, c in plant.log]
        first_neutral = next(t for t, u in applied if t > last and u == 0.0)
        assert params.command_timeout - 1e-9 <= first_neutral - last
        assert first_neutral - last <= params.command_timeout + dt + 1e-9
        assert all(u == pytest.approx(0.4, abs=1e-4) for t, u in applied
                   if t < first_neutral)
        assert all(u == 0.0 for t, u in applied if t >= first_neutral)
    assert states[0] == 'OK' and states[-1] == 'CMD_TIMEOUT'
    assert emu.state == 'CMD_TIMEOUT' and emu.error_code == 'CMD_TIMEOUT'


def test_emulator_fault_holds_valves_neutral():
    ch = channel('emuf')
    plant = RecordingPlant()
    tx = peer(ch)
    codec = new_codec()
    emu = RigEmulator.from_params(plant, bridge_params(ch), bus=peer(ch))
    try:
        emu.set_fault('ESTOP', 'ESTOP_PRESSED')
        tx.send(codec.encode(CMD['traction'][0], {CMD['traction'][1]: 0.8}).to_can())
        emu.step(0.002)
        assert plant.log[-1][1] == {'compression': 0.0, 'traction': 0.0}
        assert emu.state == 'ESTOP'
        with pytest.raises(ValueError, match='allowed: FAULT, ESTOP'):
            emu.set_fault('BROKEN')
    finally:
        emu.close()
        tx.shutdown()


# -- bridge and emulator together (basis of the closed-loop test) ------------------------------

def test_bridge_and_emulator_in_lockstep_on_a_shared_clock():
    ch = channel('loop')
    params = bridge_params(ch)
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params)
    bridge = BridgeCore(params, clock=lambda: emu.time, threaded_rx=False)
    start = {a: m.position for a, m in plant.measure().items()}
    T = params.command_period
    try:
        bridge.configure()
        bridge.activate()
        for _ in range(500):
            bridge.set_command('compression', 0.5)
            bridge.set_command('traction', -0.5)
            bridge.tick()
            emu.step(T)
        bridge.poll()
        truth = plant.measure()
        for axis in AXES:
            m = bridge.measurement(axis)
            assert m.stamp == pytest.approx(emu.time)
            assert m.position == pytest.approx(truth[axis].position, abs=1e-4)
            assert m.pressure_bottom == pytest.approx(truth[axis].pressure_bottom, rel=0.02)
            assert m.pressure_pump == pytest.approx(truth[axis].pressure_pump, abs=500.0)
            assert m.load_force == pytest.approx(truth[axis].load_force, abs=1.0)
        assert bridge.measurement('compression').position > start['compression'] + 1e-3
        assert bridge.measurement('traction').position < start['traction'] - 1e-3
        diag = bridge.diagnostics()
        v = diag['values']
        assert diag['level'] == 'OK', diag['message']
        assert v['rx_rate_hz.0x200(AxisCompression)'] == pytest.approx(500.0, rel=0.01)
        assert v['tx_rate_hz.0x101(ValveCmdTraction)'] == pytest.approx(500.0, rel=0.01)
        assert v['rig.state'] == 'OK'
        assert v['age.pump.pressure'] == pytest.approx(0.0, abs=1e-9)
        for key in ('bad_checksum', 'counter_stale', 'counter_repeated', 'bad_dlc',
                    'unknown_id', 'frames_lost'):
            assert v[f'count.{key}'] == 0, key
        assert emu.counters['accepted'] == 1000 and emu.counters['rejected'] == 0
    finally:
        bridge.stop()
        emu.close()


def test_emulator_cli_runs_on_virtual(capsys):
    # In this process: --realtime-priority 0 keeps the test process at the default scheduler
    # (the shipped file asks for SCHED_FIFO 50).
    assert emulator_cli.main(['--interface', 'virtual', '--channel', channel('cli'),
                              '--duration', '0.2', '--realtime-priority', '0']) == 0
    out = capsys.readouterr().out
    assert 'rig-emulator stopped' in out and 'frames_tx=' in out
    assert 'scheduling' not in out
    assert emulator_cli.main(['--interface', 'virtual', '--channel', channel('cli'),
                              '--dbc', '/nonexistent/bench.dbc', '--duration', '0.1',
                              '--realtime-priority', '0']) == 2
    assert 'file not found' in capsys.readouterr().err
    assert emulator_cli.main(['--interface', 'virtual', '--channel', channel('cli'),
                              '--duration', '0.1', '--realtime-priority', '100']) == 2
    assert 'realtime_priority' in capsys.readouterr().err


def test_configure_failures_are_explicit(tmp_path):
    ch = channel('cfgfail')

    def broken() -> can.BusABC:
        raise can.CanInitializationError('no such device')

    bridge = BridgeCore(bridge_params(ch), bus_factory=broken)
    with pytest.raises(BridgeError, match=f'virtual:{ch}: no such device'):
        bridge.configure()
    assert bridge.state is BridgeState.DISCONNECTED
    with pytest.raises(BridgeError, match='before configure'):
        bridge.activate()
    bad = bridge_params(ch, dbc_file=str(tmp_path / 'missing.dbc'))
    with pytest.raises(ParameterError, match='file not found'):
        BridgeCore(bad).configure()
    params = bridge_params(ch)
    wrong = dataclasses.replace(params, mapping=dataclasses.replace(
        params.mapping, status=dataclasses.replace(params.mapping.status, message='Status')))
    with pytest.raises(ParameterError, match="mapping.status.message = 'Status'"):
        BridgeCore(wrong).configure()


def test_a_socketcan_that_does_not_open_says_what_to_do():
    no_can = OSError(97, 'Address family not supported by protocol')
    assert 'no SocketCAN' in open_hint('socketcan', 'can0', no_can)
    assert 'ip link add dev vcan3 type vcan' in open_hint('socketcan', 'vcan3', no_can)
    assert 'no CAN interface can7' in open_hint('socketcan', 'can7', OSError(19, 'No device'))
    assert open_hint('socketcan', 'can0', OSError(13, 'Permission denied')) == ''
    assert open_hint('virtual', 'x', no_can) == ''


def test_rig_emulator_without_the_interface_hints_at_the_fix(capsys):
    # This machine has either no SocketCAN (errno 97) or no such interface (errno 19).
    assert emulator_cli.main(['--duration', '0.1', '--channel', 'hs_no_such_can9']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('rig-emulator: cannot open socketcan:'), err
    assert 'sudo ip link add dev hs_no_such_can9 type vcan' in err[0], err
