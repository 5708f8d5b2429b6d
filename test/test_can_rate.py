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

"""The bridge holds its rate (issue 15 item 3): bursts, event-driven commands, the socket.

Counts and correctness only, never timing: a 10,000-frame burst of garbage on python-can's
in-process ``virtual`` bus is counted completely by the core (every rejected frame counted,
no valid frame lost), in lockstep (simulated clock: the loop is back within a bound of ticks)
and with the real receive thread; with ``send_on_command`` (off by default) command frames
are sent when a command arrives without doubling the timer's frames, and every safety rule
still holds;
the receive buffer of a bus socket is set and the kernel's drop counter read (a plain UDP
socket on 127.0.0.1: no datagram leaves the machine). The rates and CPU are measured by
``bench --ros --rig`` (hydroservo_ros.experiment.rig_benchmark), which prints numbers.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time

import can
from can_checks import bridge_params, channel, CMD, drain, new_codec, peer
from hydroservo_ros.can.bridge import BridgeCore, BridgeParams, load_bridge_params
from hydroservo_ros.can.codec import FrameCodec
from hydroservo_ros.can.emulator import garbage_frames, RigEmulator
from hydroservo_ros.can.sockets import set_receive_buffer, socket_drops
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import BenchPlant
import pytest


BURST = 10000
REJECTED = ('unknown_id', 'bad_dlc', 'bad_checksum')


def values(codec: FrameCodec, frames: list[can.Message], axis: str) -> list[float]:
    name, signal = CMD[axis]
    fid = codec.frame_id(name)
    return [codec.decode(m, check_counter=False).signals[signal] for m in frames
            if m.arbitration_id == fid]


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


class SimClock:

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


# -- the burst ----------------------------------------------------------------------------------

def test_garbage_frames_are_rejected_for_the_reason_they_were_made_for():
    codec = new_codec()
    frames = garbage_frames(codec, 400)
    again = garbage_frames(codec, 400)
    assert [(m.arbitration_id, bytes(m.data)) for m in frames] == \
        [(m.arbitration_id, bytes(m.data)) for m in again]                  # seeded
    statuses = [codec.decode(m, check_counter=False).status.value for m in frames]
    assert {s: statuses.count(s) for s in set(statuses)} == {
        'unknown_id': 200, 'bad_dlc': 100, 'bad_checksum': 100}


def test_burst_of_10000_garbage_frames_lockstep_every_frame_counted_loop_back_in_2_ticks():
    """A burst between two ticks: all counted, no valid frame lost, every tick sends.

    ``poll`` handles at most 10,000 frames a tick, so the valid frames queued behind the
    burst are read one tick late: the measurement is current again two ticks after it.
    """
    ch = channel('burst')
    params = bridge_params(ch)
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params)
    bridge = BridgeCore(params, clock=lambda: emu.time, threaded_rx=False)
    rig_side = peer(ch)
    injector = peer(ch)
    codec = new_codec()
    T = params.command_period
    frames_tx = []
    ids = {codec.frame_id(name) for name, _ in CMD.values()}
    try:
        bridge.configure()
        bridge.activate()
        for k in range(300):
            if k == 150:
                for msg in garbage_frames(codec, BURST):
                    injector.send(msg)
                burst_at = emu.time
            bridge.set_command('compression', 0.2)
            bridge.set_command('traction', -0.2)
            bridge.tick()
            frames_tx.append(len([m for m in drain(rig_side) if m.arbitration_id in ids]))
            emu.step(T)
            if k == 151:
                stale = emu.time - bridge.measurement('compression').stamp
            if k == 152:
                fresh = emu.time - bridge.measurement('compression').stamp
        bridge.poll()
        c = bridge.counters
        assert sum(c[key] for key in REJECTED) == BURST
        assert (c['unknown_id'], c['bad_dlc'], c['bad_checksum']) == (5000, 2500, 2500)
        # every valid frame the emulator sent was decoded and accepted, none lost
        assert c['frames_ok'] == emu.counters['frames_tx']
        for key in ('frames_lost', 'counter_stale', 'counter_repeated', 'counter_resync',
                    'sensor_loss', 'watchdog_timeout', 'internal_error'):
            assert c[key] == 0, key
        assert frames_tx == [2] * 300           # one frame per axis and tick, burst or not
        assert burst_at > 0.0 and 0.0 < stale <= 2 * T + 1e-9 and fresh <= T + 1e-9
        assert bridge.diagnostics()['level'] == 'OK', bridge.diagnostics()['message']
    finally:
        bridge.stop()
        emu.close()
        rig_side.shutdown()
        injector.shutdown()


def test_burst_of_10000_garbage_frames_threaded_every_frame_counted():
    """The real receive thread and tick thread, the emulator in real time beside them.

    The age check is off (``e2e.age_check``, for rigs slower than real time): on this
    shared 2-core machine the emulator thread may fall 28 ms behind while the burst is
    injected, and the age check would then rightly drop a frame. Everything is counted,
    nothing is timed; every wait is bounded.
    """
    ch = channel('burstrt')
    params = bridge_params(ch)
    params = dataclasses.replace(params, e2e=dataclasses.replace(params.e2e, age_check=False))
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params, bus=peer(ch))
    samples = []
    bridge = BridgeCore(params, on_measurement=lambda axis, m: samples.append((axis, m)))
    injector = peer(ch)
    listener = peer(ch)
    codec = new_codec()
    try:
        bridge.start()                           # first: it receives every frame of the rig
        emu.start()
        assert wait_for(lambda: bridge.measurement('traction') is not None, 30.0)
        for msg in garbage_frames(codec, BURST):
            injector.send(msg)
        t_burst = time.monotonic()
        assert wait_for(lambda: sum(bridge.counters[k] for k in REJECTED) >= BURST, 60.0), \
            dict(bridge.counters)
        # the loop is back: new measurements, and command frames go on
        assert wait_for(lambda: bridge.measurement('compression').stamp > t_burst + 0.05, 30.0)
        sent_before = bridge.counters['frames_tx']
        assert wait_for(lambda: bridge.counters['frames_tx'] >= sent_before + 20, 30.0)
        emu.stop()
        time.sleep(0.1)
        assert wait_for(lambda: bridge.counters['frames_ok'] == emu.counters['frames_tx'],
                        30.0), (dict(bridge.counters), dict(emu.counters))
        c = bridge.counters
        assert (c['unknown_id'], c['bad_dlc'], c['bad_checksum']) == (5000, 2500, 2500)
        for key in ('frames_lost', 'counter_stale', 'counter_repeated', 'internal_error',
                    'callback_error', 'rx_error', 'foreign_command_frame'):
            assert c[key] == 0, key
        positions = (codec.frame_id('AxisCompression'), codec.frame_id('AxisTraction'))
        on_bus = [m for m in drain(listener) if m.arbitration_id in positions
                  and codec.decode(m, check_counter=False).ok]      # not the burst's
        # one sample per position frame, once every quantity has been received
        assert len(on_bus) - 4 <= len(samples) <= len(on_bus)
    finally:
        bridge.stop()
        emu.close()
        injector.shutdown()
        listener.shutdown()


# -- command frames on the command's arrival ------------------------------------------------------

def _lockstep(ch: str, **changes):
    changes.setdefault('send_on_command', True)
    clock = SimClock()
    bridge = BridgeCore(bridge_params(ch, **changes), clock=clock, threaded_rx=False)
    bridge.configure()
    bridge.activate()
    return bridge, clock


def test_a_command_is_on_the_bus_before_the_next_tick():
    ch = channel('evt')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch)
    try:
        bridge.tick()
        drain(rig)
        clock.t += 0.0021                        # a little over one period after the tick
        bridge.set_command('compression', 0.4)
        assert values(codec, drain(rig), 'compression') == [pytest.approx(0.4, abs=1e-4)]
        assert bridge.last_sent('compression') == pytest.approx(0.4)
        clock.t += 0.0005
        bridge.tick()                            # traction due; compression sent 0.5 ms ago
        frames = drain(rig)
        assert values(codec, frames, 'compression') == []
        assert values(codec, frames, 'traction') == [0.0]
    finally:
        bridge.stop()
        rig.shutdown()


@pytest.mark.parametrize('phase', [0.0, 0.03, 0.2, 0.5, 0.8, 0.97])
def test_commands_at_the_rate_give_one_frame_per_period_whatever_their_phase(phase):
    """Ticks at k T, commands at (k + phase) T: 200 of each give 200 frames (+1 at start).

    Right behind the tick (phase < 0.1) a command waits for the next tick; otherwise it goes
    out on arrival and the tick sends nothing for that axis.
    """
    ch = channel('phase')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch)
    T = bridge.params.command_period
    try:
        start = clock.t
        for k in range(200):
            clock.t = start + k * T
            bridge.tick()
            clock.t = start + (k + phase) * T
            bridge.set_command('compression', 0.1 + 0.001 * k)
        clock.t = start + 200 * T
        bridge.tick()
        frames = drain(rig)
        sent = values(codec, frames, 'compression')
        assert 200 <= len(sent) <= 202, len(sent)
        assert len(values(codec, frames, 'traction')) == 201
        assert sent[-1] == pytest.approx(0.1 + 0.199, abs=1e-4)     # the latest command
        on_arrival = [v for v in sent if v != 0.0]
        assert on_arrival == sorted(on_arrival)                   # none repeated, in order
    finally:
        bridge.stop()
        rig.shutdown()


def test_a_late_command_is_filled_in_by_the_tick_with_at_most_one_extra_frame():
    """Commands at 0.3 T after each tick; one comes 0.8 T late: the tick fills the gap."""
    ch = channel('late')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch)
    T = bridge.params.command_period
    start = clock.t
    stamps = []

    def at(t: float, event) -> None:
        clock.t = start + t * T
        event()
        stamps.extend(clock.t for _ in values(codec, drain(rig), 'compression'))
    try:
        events = [(k, bridge.tick) for k in range(101)]
        events += [(k + 0.3 + (0.8 if k == 50 else 0.0),
                    lambda k=k: bridge.set_command('compression', 0.2 + 0.001 * k))
                   for k in range(100)]
        for t, event in sorted(events, key=lambda e: e[0]):
            at(t, event)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        assert max(gaps) <= 2 * T + 1e-9
        assert len(stamps) <= 101 + 1                 # one frame a period, one extra at most
        assert bridge.last_sent('compression') == pytest.approx(0.299, abs=1e-4)
    finally:
        bridge.stop()
        rig.shutdown()


def test_commands_faster_than_the_rate_are_coalesced_the_latest_one_sent():
    ch = channel('fast')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch)
    T = bridge.params.command_period
    try:
        start = clock.t
        for k in range(400):                     # 4 commands per period, 100 periods
            clock.t = start + k * T / 4
            bridge.set_command('compression', 0.5 if k < 399 else -0.5)
            if k % 4 == 3:
                bridge.tick()
        sent = values(codec, drain(rig), 'compression')
        assert 100 <= len(sent) <= 200, len(sent)   # at most one per 0.9 T, plus the ticks'
        assert sent[-1] == pytest.approx(-0.5, abs=1e-4)
    finally:
        bridge.stop()
        rig.shutdown()


def test_send_on_command_false_leaves_sending_to_the_timer():
    ch = channel('off')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch, send_on_command=False)
    try:
        clock.t += 1.0
        bridge.set_command('compression', 0.4)
        assert drain(rig) == []
        bridge.tick()
        assert values(codec, drain(rig), 'compression') == [pytest.approx(0.4, abs=1e-4)]
    finally:
        bridge.stop()
        rig.shutdown()


def test_a_command_sends_nothing_while_inactive_and_neutral_during_sensor_loss():
    ch = channel('safe')
    params = bridge_params(ch, send_on_command=True)
    plant = BenchPlant(BenchParams())
    emu = RigEmulator.from_params(plant, params)
    bridge = BridgeCore(params, clock=lambda: emu.time, threaded_rx=False)
    rig_side = peer(ch)
    codec = new_codec()
    T = params.command_period
    try:
        bridge.configure()
        emu.step(T)
        bridge.poll()
        bridge.set_command('compression', 0.5)   # configured, not active: nothing sent
        assert values(codec, drain(rig_side), 'compression') == []
        bridge.activate()
        for _ in range(20):
            emu.step(T)
            bridge.set_command('compression', 0.5)
            bridge.tick()
        sent = values(codec, drain(rig_side), 'compression')
        assert sent[-1] == pytest.approx(0.5, abs=1e-4)
        # the rig stops sending: the command path itself sees the stale sensors
        t_loss = emu.time + params.sensor_timeout + 1e-6
        emu.plant.time = t_loss                  # time passes, no sensor frame
        bridge.set_command('compression', 0.5)
        assert values(codec, drain(rig_side), 'compression') == [0.0]
        assert bridge.sensor_loss
        bridge.deactivate()
        drain(rig_side)
        bridge.set_command('compression', 0.5)
        assert values(codec, drain(rig_side), 'compression') == []
    finally:
        bridge.stop()
        emu.close()
        rig_side.shutdown()


def test_stop_sends_neutral_and_no_command_after_it():
    ch = channel('stopevt')
    rig = peer(ch)
    codec = new_codec()
    bridge, clock = _lockstep(ch)
    try:
        clock.t += 1.0
        bridge.set_command('traction', -0.3)
        bridge.stop()
        clock.t += 1.0
        bridge.set_command('traction', -0.3)
        assert values(codec, drain(rig), 'traction') == [pytest.approx(-0.3, abs=1e-4), 0.0]
        assert bridge.counters['command_after_stop'] == 1
    finally:
        bridge.stop()
        rig.shutdown()


# -- the receive socket ---------------------------------------------------------------------------

class _SocketBus:
    """The one thing the helpers use of a python-can bus: ``fileno()``."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def fileno(self) -> int:
        return self.sock.fileno()


def test_receive_buffer_is_set_on_the_socket_and_none_without_one():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        size = set_receive_buffer(_SocketBus(sock), 4 * 1024 * 1024)
        assert size == sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        if os.geteuid() == 0:                    # SO_RCVBUFFORCE: past rmem_max
            assert size >= 4 * 1024 * 1024
        assert set_receive_buffer(_SocketBus(sock), 0) == size     # 0: left as it is
    bus = peer(channel('nosock'))
    try:
        assert set_receive_buffer(bus, 1024) is None and socket_drops(bus) is None
    finally:
        bus.shutdown()


def test_socket_drops_counts_what_a_full_buffer_dropped():
    """Datagrams to a socket with a small buffer on 127.0.0.1 (loopback only)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        rx.bind(('127.0.0.1', 0))
        bus = _SocketBus(rx)
        if socket_drops(bus) is None:
            pytest.skip('no /proc/self/net/udp here')
        assert socket_drops(bus) == 0
        for _ in range(500):
            tx.sendto(b'x' * 64, rx.getsockname())
        rx.setblocking(False)
        received = 0
        while True:
            try:
                rx.recv(128)
            except BlockingIOError:
                break
            received += 1
        assert received < 500
        assert socket_drops(bus) == 500 - received


def test_bridge_reports_its_socket_and_kernel_drops_in_the_diagnostics():
    ch = channel('diag')
    bridge = BridgeCore(bridge_params(ch), threaded_rx=False)
    try:
        bridge.configure()
        values = bridge.diagnostics()['values']
        assert values['rx_buffer_bytes'] == -1           # virtual: no socket
        assert values['count.kernel_drops'] == 0
    finally:
        bridge.stop()


def test_defaults_ask_for_a_burst_sized_buffer_and_the_timer_sends():
    params = BridgeParams()
    assert params.receive_buffer >= 16 * 1024 * 1024
    assert not params.send_on_command           # measured: the timer kept the rate better
    assert load_bridge_params() == params
    assert set(AXES) == set(CMD)
