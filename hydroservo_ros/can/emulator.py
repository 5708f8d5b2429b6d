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

"""Rig emulator: the bench's valve and sensor ECU behind the DBC protocol, driven by a plant.

:class:`RigEmulator` receives the valve command frames, checks DLC, checksum and rolling
counter (bad frames are rejected and counted, never applied), applies its own command
timeout (a valve whose last valid command is older than ``command_timeout`` is driven to
neutral, and the status frame says CMD_TIMEOUT), advances the plant with the commands held
(zero-order hold) and publishes the sensor frames and the status/heartbeat frame at their
rates. Frame layouts come from the DBC, message and signal names from the ``can_bridge``
mapping, exactly as for the bridge.

Two ways to run it:

* Lockstep (deterministic tests, closed loop with :class:`~hydroservo_ros.can.bridge.BridgeCore`
  on a shared simulated clock ``lambda: emulator.time``): call :meth:`RigEmulator.step` with
  the period; it processes received frames, advances the plant and emits the frames due.
* Real time: :meth:`RigEmulator.start` / :meth:`RigEmulator.stop` (a thread), or
  :meth:`RigEmulator.run` (blocking), stepping the plant every ``step_dt`` of wall time.

Command line (wired into ``python -m hydroservo_ros`` as the ``rig-emulator`` subcommand)::

    python -m hydroservo_ros rig-emulator --interface virtual --channel bench --duration 5

``virtual`` connects buses inside one process only, so the useful setup on a Linux PC is a
virtual SocketCAN interface, which other processes (the can_bridge node, candump) share::

    sudo modprobe vcan
    sudo ip link add dev vcan0 type vcan
    sudo ip link set up vcan0
    python -m hydroservo_ros rig-emulator --interface socketcan --channel vcan0
    # elsewhere: candump vcan0, or the can_bridge node with channel: vcan0

(vcan has no bitrate; ``--bitrate`` only matters for adapters that take one.)

The command stops after ``--duration`` or on SIGINT or SIGTERM, with handlers of its own: a
job started in the background by a non-interactive shell inherits SIGINT ignored, so
Python's KeyboardInterrupt cannot be relied on. Either way it prints its summary (counters),
shuts the bus down and exits with code 0.

Units: s, Hz; measurements SI (m, Pa absolute, N).
"""

from __future__ import annotations

import argparse
from collections import Counter
import dataclasses
from dataclasses import dataclass
import logging
import math
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Callable, Protocol, Sequence

import can
from hydroservo_ros.can.bridge import (BridgeParams, default_config_dir, load_bridge_params,
                                       open_bus, open_hint, resolve_config_file)
from hydroservo_ros.can.codec import BusMapping, FrameCodec, FrameStatus, load_database
from hydroservo_ros.model.measurement import AXES, AxisMeasurement
from hydroservo_ros.params import (from_mapping, load_params, load_ros_yaml, node_sections,
                                   param, ParameterError, section_matches)
from hydroservo_ros.scheduling import (cpu_list_parameter, guard_runaway, parse_cpu_list,
                                       reset_scheduling, set_cpu_affinity,
                                       set_realtime_priority)

NODE_NAME = 'rig_emulator'
#: Rig states of the status frame (VAL_ table of RigState in config/bench.dbc).
RIG_STATES: tuple[str, ...] = ('INIT', 'OK', 'CMD_TIMEOUT', 'FAULT', 'ESTOP')
#: Sensor frame rate used when neither the parameters nor the DBC give one [Hz].
DEFAULT_SENSOR_RATE = 500.0

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EmulatorParams:
    """Parameters of the emulated rig ECU (``rig_emulator`` section of can_bridge.yaml)."""

    command_timeout: float = param(0.1, 's', 'assumed', 'valves go neutral when no valid '
                                   'command frame arrived for this long', low=1.0e-3, high=10.0)
    step_dt: float = param(1.0e-3, 's', 'assumed', 'plant step of the real-time loop',
                           low=1.0e-5, high=0.1)
    sensor_rate_hz: float = param(0.0, 'Hz', 'DBC GenMsgCycleTime', 'rate of every sensor '
                                  'frame; 0 = the DBC cycle time of each message',
                                  low=0.0, high=10000.0)
    status_rate_hz: float = param(50.0, 'Hz', 'DBC GenMsgCycleTime (20 ms)',
                                  'rate of the status / heartbeat frame', low=0.1, high=1000.0)
    realtime_priority: int = param(
        0, '-', 'as can_bridge (hydroservo_ros.scheduling)',
        'SCHED_FIFO priority of the emulator process (1-99), standing in for the ECU that '
        'keeps its frame times on the rig; 0: the default scheduler', low=0, high=99)
    cpu_affinity: str = param(
        '', '-', 'the rig ECU has a processor of its own',
        "CPUs the emulator process runs on, in taskset -c form ('1', '0-1'); '': every CPU. "
        'A core of its own keeps its frame times when the graph shares the machine',
        check=cpu_list_parameter, allowed="CPUs of this machine in taskset -c form, or ''")


def load_emulator_params(path: str | Path | None = None) -> EmulatorParams:
    """Load the ``rig_emulator`` section of a parameter file (defaults if it has none).

    Raises:
        ParameterError: naming the file, the parameter, its value and the allowed range.
    """
    path = Path(path) if path is not None else default_config_dir() / 'can_bridge.yaml'
    if not any(section_matches(name, NODE_NAME)
               for name in node_sections(load_ros_yaml(path), path)):
        return EmulatorParams()
    return load_params(EmulatorParams, path, NODE_NAME)


class Plant(Protocol):
    """What the emulator needs of a plant (hydroservo_ros.model.plant.BenchPlant)."""

    time: float

    def step(self, dt: float, commands: dict[str, float]) -> None:
        """Advance ``dt`` seconds with the commands (PWM in [-1, 1]) held."""

    def measure(self) -> dict[str, AxisMeasurement]:
        """Sensor readings of every axis now."""


class _Schedule:
    """Emission times of one periodic frame (period [s])."""

    def __init__(self, period: float, start: float) -> None:
        self.period = period
        self.next = start

    def due(self, now: float) -> bool:
        if now + 1e-9 < self.next:
            return False
        self.next += self.period
        if self.next <= now:
            self.next = now + self.period
        return True


class RigEmulator:
    """Emulated valve and sensor ECU of the bench on a CAN bus.

    Args:
        plant: The simulated bench (see :class:`Plant`).
        bus: Open python-can bus (the emulator shuts it down in :meth:`close`).
        codec: Codec of the bench DBC (its counters are the ECU's).
        mapping: Message/signal names of the bench bus.
        params: Emulator parameters.
    """

    def __init__(self, plant: Plant, bus: can.BusABC, codec: FrameCodec, mapping: BusMapping,
                 params: EmulatorParams | None = None) -> None:
        self.plant = plant
        self.bus = bus
        self.codec = codec
        self.mapping = mapping
        self.params = params or EmulatorParams()
        self.counters: Counter[str] = Counter()
        self.commands: dict[str, float] = dict.fromkeys(AXES, 0.0)
        self._last_cmd: dict[str, float | None] = dict.fromkeys(AXES)
        self._command_ids = {codec.frame_id(r.message): (a, r.signal)
                             for a, r in mapping.command_messages().items()}
        self._sensors = mapping.sensor_signals()
        t0 = plant.time
        self._schedules: dict[str, _Schedule] = {}
        for name in self._sensors:
            self._schedules[name] = _Schedule(1.0 / self._sensor_rate(name), t0)
        self._status_schedule = _Schedule(1.0 / self.params.status_rate_hz, t0)
        self._fault: tuple[str, str] | None = None
        self._rejected_since_status = False
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._lock = threading.Lock()

    @classmethod
    def from_params(cls, plant: Plant, bridge: BridgeParams,
                    params: EmulatorParams | None = None, bus: can.BusABC | None = None,
                    base_dir: str | Path | None = None) -> RigEmulator:
        """Build an emulator from the bridge parameters (DBC, mapping, E2E, bus settings).

        Args:
            plant: The simulated bench.
            bridge: ``can_bridge`` parameters: interface, channel, bitrate, dbc_file, e2e
                and mapping are used.
            params: Emulator parameters (defaults if None).
            bus: An open bus to use instead of opening ``bridge.interface:bridge.channel``.
            base_dir: Directory to resolve a relative ``dbc_file`` against.
        """
        db = load_database(resolve_config_file(bridge.dbc_file, base_dir))
        bridge.mapping.check_against(db, bridge.e2e)
        codec = FrameCodec(db, bridge.e2e)
        for name in bridge.mapping.used_messages():
            codec.layout(name)
        if bus is None:
            bus = open_bus(bridge.interface, bridge.channel, bridge.bitrate)
        return cls(plant, bus, codec, bridge.mapping, params)

    # -- state --------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time of the plant [s]."""
        return self.plant.time

    @property
    def state(self) -> str:
        """Rig state reported in the status frame (one of :data:`RIG_STATES`)."""
        if self._fault is not None:
            return self._fault[0]
        if all(t is None for t in self._last_cmd.values()):
            return 'INIT'
        if any(self._timed_out(a) for a in AXES):
            return 'CMD_TIMEOUT'
        return 'OK'

    @property
    def error_code(self) -> str:
        """Error code reported in the status frame."""
        if self._fault is not None:
            return self._fault[1]
        if self._rejected_since_status:
            return 'CMD_FRAME_REJECTED'
        if self.state == 'CMD_TIMEOUT':
            return 'CMD_TIMEOUT'
        return 'NONE'

    def set_fault(self, state: str | None, error_code: str = 'NONE') -> None:
        """Inject a rig fault (valves held neutral) or clear it with ``state=None``.

        Args:
            state: 'FAULT' or 'ESTOP', or None to clear.
            error_code: Error code name of the DBC VAL_ table.
        """
        if state is not None and state not in ('FAULT', 'ESTOP'):
            raise ValueError(f'fault state {state!r} not allowed; allowed: FAULT, ESTOP, None')
        self._fault = None if state is None else (state, error_code)

    def _timed_out(self, axis: str) -> bool:
        last = self._last_cmd[axis]
        return last is None or self.plant.time - last >= self.params.command_timeout

    def applied_commands(self) -> dict[str, float]:
        """Valve commands applied to the plant now (neutral on timeout or fault)."""
        if self._fault is not None:
            return dict.fromkeys(AXES, 0.0)
        return {a: 0.0 if self._timed_out(a) else self.commands[a] for a in AXES}

    # -- lockstep -----------------------------------------------------------------------------

    def step(self, dt: float) -> None:
        """Process received frames, advance the plant by ``dt`` [s], emit the frames due."""
        with self._lock:
            self.process_rx()
            self.plant.step(dt, self.applied_commands())
            self.emit_due()

    def process_rx(self, max_frames: int = 10000) -> int:
        """Handle every frame waiting on the bus; returns the number handled."""
        handled = 0
        while handled < max_frames:
            try:
                msg = self.bus.recv(timeout=0.0)
            except can.CanError as exc:
                self.counters['rx_error'] += 1
                log.warning('emulator receive failed: %s', exc)
                break
            if msg is None:
                break
            handled += 1
            self._handle(msg)
        return handled

    def _handle(self, msg: can.Message) -> None:
        self.counters['frames_rx'] += 1
        target = None if msg.is_error_frame else self._command_ids.get(msg.arbitration_id)
        if target is None or msg.is_extended_id:
            self.counters['ignored'] += 1
            return
        res = self.codec.decode(msg, timestamp=self.plant.time)   # age check: plant time
        if not res.ok:
            self.counters['rejected'] += 1
            self.counters[f'rejected_{res.status.value}'] += 1
            self._rejected_since_status = True
            log.debug('rig rejected command frame 0x%X: %s', msg.arbitration_id, res.detail)
            return
        axis, signal = target
        value = res.signals[signal]
        if not math.isfinite(value):
            self.counters['rejected'] += 1
            return
        self.commands[axis] = min(max(value, -1.0), 1.0)
        self._last_cmd[axis] = self.plant.time
        self.counters['accepted'] += 1
        self.counters['frames_lost'] += res.lost

    def emit_due(self) -> None:
        """Send every sensor and status frame whose time has come (plant time)."""
        now = self.plant.time
        due = [name for name, s in self._schedules.items() if s.due(now)]
        if due:
            meas = self.plant.measure()
            for name in due:
                self._send(name, self._sensor_values(name, meas))
        if self._status_schedule.due(now):
            st = self.mapping.status
            self._send(st.message, {st.state_signal: self.state,
                                    st.error_code_signal: self.error_code})
            self._rejected_since_status = False

    def _sensor_values(self, name: str, meas: dict[str, AxisMeasurement]) -> dict[str, float]:
        values = {}
        for signal_name, axis, quantity in self._sensors[name]:
            m = meas[axis if axis is not None else AXES[0]]
            value = float(getattr(m, quantity))
            if math.isfinite(value):
                values[signal_name] = value
            else:
                self.counters['non_finite_sensor'] += 1
        return values

    def _send(self, name: str, values: dict[str, float | str]) -> None:
        try:
            msg = self.codec.encode(name, values).to_can()
            self.bus.send(msg, timeout=0.01)
        except (can.CanError, ValueError, OSError) as exc:
            self.counters['tx_error'] += 1
            log.warning('emulator could not send %s: %s', name, exc)
            return
        self.counters['frames_tx'] += 1

    def _sensor_rate(self, name: str) -> float:
        if self.params.sensor_rate_hz > 0.0:
            return self.params.sensor_rate_hz
        cycle = self.codec.message(name).cycle_time
        return 1000.0 / cycle if cycle else DEFAULT_SENSOR_RATE

    # -- real time ----------------------------------------------------------------------------

    def run(self, duration: float | None = None,
            ready: Callable[[], None] | None = None) -> None:
        """Step in real time (``step_dt`` of plant time per ``step_dt`` of wall time).

        Args:
            duration: Wall time to run [s]; None until :meth:`stop` is called.
            ready: Called after the first step (which may compile the plant: numba), just
                before the real-time loop: where to ask for SCHED_FIFO, whose runaway limit
                (:data:`hydroservo_ros.scheduling.RUNAWAY_LIMIT`) a compilation exceeds.
        """
        dt = self.params.step_dt
        self.step(dt)            # the first plant step may compile (numba): not real time yet
        if ready is not None:
            ready()
        start = time.monotonic()
        deadline = start
        while not self._stop_event.is_set():
            if duration is not None and time.monotonic() - start >= duration:
                break
            self.step(dt)
            deadline += dt
            delay = deadline - time.monotonic()
            if delay < -0.1:
                deadline = time.monotonic()
                self.counters['overrun'] += 1
            elif delay > 0.0:
                self._stop_event.wait(delay)

    def request_stop(self) -> None:
        """Ask :meth:`run` to return after the current step (safe in a signal handler)."""
        self._stop_event.set()

    def start(self) -> None:
        """Run :meth:`run` in a daemon thread."""
        if self._thread is None:
            self._stop_event.clear()
            self._thread = threading.Thread(target=self.run, name='rig_emulator', daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the real-time thread (the bus stays open)."""
        self._stop_event.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)

    def close(self) -> None:
        """Stop and shut the bus down."""
        self.stop()
        self.bus.shutdown()

    def __enter__(self) -> RigEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Fault injection
# --------------------------------------------------------------------------------------------

#: First of the 16 identifiers :func:`garbage_frames` uses for frames no DBC entry has.
GARBAGE_ID_BASE = 0x700


def garbage_frames(codec: FrameCodec, n: int, seed: int = 15) -> list[can.Message]:
    """Return ``n`` frames a bridge must reject, the same ones for the same seed.

    Half on identifiers the DBC does not know (:data:`GARBAGE_ID_BASE` + 0..15, 8 random
    bytes; ``unknown_id``), a quarter on AxisCompression with 5 bytes instead of 8
    (``bad_dlc``), a quarter on AxisTraction with 8 bytes whose checksum is wrong
    (``bad_checksum``), in that order, repeated.

    Args:
        codec: The bench bus codec (for the identifiers and to make sure each checksum is
            wrong); its counters are not touched.
        n: Number of frames.
        seed: Seed of the random payloads.
    """
    import random
    rng = random.Random(seed)
    short, bad_crc = codec.frame_id('AxisCompression'), codec.frame_id('AxisTraction')
    frames = []
    for k in range(n):
        data = bytearray(rng.randrange(256) for _ in range(8))
        kind = k % 4
        if kind in (0, 1):
            fid = GARBAGE_ID_BASE + k % 16
        elif kind == 2:
            fid, data = short, data[:5]
        else:
            fid = bad_crc
            while codec.decode(can.Message(arbitration_id=fid, data=data, is_extended_id=False),
                               check_counter=False).status is not FrameStatus.BAD_CHECKSUM:
                data[0] ^= 0x01
        frames.append(can.Message(arbitration_id=fid, data=bytes(data), is_extended_id=False))
    return frames


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

class _StopOnSignal:
    """SIGINT/SIGTERM handlers of the command: ask the emulator loop to stop.

    Installed before the (slow) set-up, so a signal that arrives during it is not lost.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._emulator: RigEmulator | None = None
        self._previous: dict[int, object] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return                       # signal.signal works in the main thread only
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handle)

    def attach(self, emulator: RigEmulator) -> None:
        self._emulator = emulator
        if self.signum is not None:
            emulator.request_stop()

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: object) -> None:
        # The first signal only: a second one inside the first handler's Event.set would
        # wait forever for the lock this thread holds (hydroservo_ros.nodes.common._StopFlag).
        if self.signum is not None:
            return
        self.signum = signum
        if self._emulator is not None:
            self._emulator.request_stop()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``rig-emulator`` options to ``parser``."""
    parser.add_argument('--interface', help='python-can interface (default: from --config); '
                        'virtual works inside one process only')
    parser.add_argument('--channel', help='channel, e.g. vcan0 (default: from --config)')
    parser.add_argument('--bitrate', type=int, help='bit/s (default: from --config)')
    parser.add_argument('--dbc', help='CAN database (default: dbc_file of --config)')
    parser.add_argument('--config', help='parameter file with can_bridge (mapping) and '
                        'rig_emulator sections (default: config/can_bridge.yaml)')
    parser.add_argument('--bench', help='bench parameter file (default: config/bench.yaml)')
    parser.add_argument('--realtime-priority', type=int, metavar='N',
                        help='SCHED_FIFO priority of this process, 1-99, 0: the default '
                             'scheduler (default: realtime_priority of --config)')
    parser.add_argument('--cpu-affinity', metavar='CPUS',
                        help="CPUs of this process in taskset -c form, '': every CPU "
                             '(default: cpu_affinity of --config)')
    parser.add_argument('--duration', type=float, help='seconds to run (default: until '
                        'SIGINT (Ctrl-C) or SIGTERM)')


def run(args: argparse.Namespace) -> int:
    """Run the emulator as configured by ``args``; returns the process exit code.

    Returns:
        0 after ``--duration`` or SIGINT/SIGTERM (summary printed, bus shut down), 1 if the
        bus cannot be opened, 2 for invalid parameters.
    """
    stop = _StopOnSignal()
    stop.install()
    try:
        return _run(args, stop)
    finally:
        stop.restore()


def _run(args: argparse.Namespace, stop: _StopOnSignal) -> int:
    from hydroservo_ros.model.parameters import load_bench
    from hydroservo_ros.model.plant import BenchPlant

    config = Path(args.config) if args.config else default_config_dir() / 'can_bridge.yaml'
    try:
        bridge = load_bridge_params(config)
        changes = {k: v for k, v in (('interface', args.interface), ('channel', args.channel),
                                     ('bitrate', args.bitrate), ('dbc_file', args.dbc))
                   if v is not None}
        if 'dbc_file' in changes:
            changes['dbc_file'] = str(Path(changes['dbc_file']).expanduser().resolve())
        bridge = dataclasses.replace(bridge, **changes)
        params = load_emulator_params(config)
        changed = {k: v for k, v in (('realtime_priority', args.realtime_priority),
                                     ('cpu_affinity', args.cpu_affinity)) if v is not None}
        if changed:
            params = from_mapping(EmulatorParams, {**dataclasses.asdict(params), **changed})
        plant = BenchPlant(load_bench(args.bench))
        if bridge.interface == 'udp_multicast':
            print('warning: udp_multicast sends IP datagrams; use it only inside a private '
                  'network namespace', file=sys.stderr)
        bus = open_bus(bridge.interface, bridge.channel, bridge.bitrate)
    except (ParameterError, ValueError) as exc:
        print(f'rig-emulator: {exc}', file=sys.stderr)
        return 2
    except (can.CanError, OSError, NotImplementedError) as exc:
        interface, channel = args.interface or bridge.interface, args.channel or bridge.channel
        hint = open_hint(interface, channel, exc)
        print(f'rig-emulator: cannot open {interface}:{channel}: {exc}'
              + (f': {hint}' if hint else ''), file=sys.stderr)
        return 1
    try:
        emulator = RigEmulator.from_params(plant, bridge, params, bus=bus,
                                           base_dir=config.parent)
    except (ParameterError, ValueError, KeyError) as exc:
        bus.shutdown()
        print(f'rig-emulator: {exc}', file=sys.stderr)
        return 2
    stop.attach(emulator)

    def schedule() -> None:
        guard_runaway(lambda line: print(f'rig-emulator {line}', file=sys.stderr, flush=True))
        for what, result in (
                ('scheduling', set_realtime_priority(params.realtime_priority)),
                ('CPUs', set_cpu_affinity(parse_cpu_list(params.cpu_affinity)))):
            if result.applied or result.error:
                print(f'rig-emulator {what}: {result.describe()}', flush=True,
                      file=sys.stdout if result.applied else sys.stderr)
        print(f'rig-emulator on {bridge.interface}:{bridge.channel} '
              f'(command timeout {params.command_timeout:g} s)', flush=True)
    try:
        emulator.run(args.duration, ready=schedule)
    except KeyboardInterrupt:        # SIGINT before the handlers were installed
        pass
    finally:
        reset_scheduling()       # the shutdown and the interpreter's exit need no deadline
        emulator.close()
    how = f' by {signal.Signals(stop.signum).name}' if stop.signum is not None else ''
    counts = ', '.join(f'{k}={v}' for k, v in sorted(emulator.counters.items()))
    print(f'rig-emulator stopped{how} at t = {emulator.time:.3f} s, bus shut down; '
          f'{counts or "no frames"}', flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: ``python -m hydroservo_ros.can.emulator [options]``."""
    parser = argparse.ArgumentParser(prog='rig-emulator', description=__doc__.split('\n')[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
