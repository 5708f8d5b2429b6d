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

"""CAN bridge core: valve commands out, sensor frames in, no rclpy.

:class:`BridgeCore` is what the ``can_bridge`` lifecycle node wraps, one call per transition:

========================  ==================================================================
node transition           BridgeCore call
========================  ==================================================================
on_configure              :meth:`~BridgeCore.configure` (load the DBC, check the mapping,
                          open the bus, start receiving)
on_activate               :meth:`~BridgeCore.activate` (start forwarding valve commands)
on_deactivate             :meth:`~BridgeCore.deactivate` (send neutral, stop forwarding)
on_cleanup                :meth:`~BridgeCore.cleanup` (send neutral, close the bus)
on_shutdown               :meth:`~BridgeCore.stop` (send neutral, close the bus, final)
timer at command_rate_hz  :meth:`~BridgeCore.tick` (watchdog, the command frames no command
                          sent this period, bus supervision and reconnects); call it from
                          configure on
valve_cmd subscription    :meth:`~BridgeCore.set_command` (sends the axis' frame at once
                          with ``send_on_command``, see below)
========================  ==================================================================

Command frames with ``send_on_command`` (off by default): a command goes on the bus when it
arrives, unless the axis' last frame is younger than :data:`ON_COMMAND_MIN_GAP` periods
(faster commands are coalesced) or, sent by the tick, younger than
:data:`ON_COMMAND_AFTER_TICK`; the tick sends for every axis whose last command frame is
older than :data:`TICK_SKIP_AFTER_COMMAND` periods or does not carry the latest command, so
commands at the rate give one frame per period each, and an axis without commands gets one
per tick. Receive: the bus socket gets a ``receive_buffer`` byte kernel buffer
(:mod:`hydroservo_ros.can.sockets`) so that a burst of 10,000 frames waits in the kernel
instead of being dropped there; the kernel's drops are counted as ``kernel_drops``.

Measurements reach the node through the ``on_measurement(axis, AxisMeasurement)`` hook,
called when the frame carrying the axis position arrives (the other quantities are the latest
received; their ages are in :meth:`~BridgeCore.diagnostics`). Without a node,
:meth:`~BridgeCore.start` runs the same ``tick`` in a thread at ``command_rate_hz``.

Lockstep (deterministic tests, closed loop against the emulator with a shared simulated
clock): build the core with ``threaded_rx=False`` and a ``clock`` returning simulated time;
:meth:`~BridgeCore.tick` (or :meth:`~BridgeCore.poll`) then drains the receive queue in the
caller's thread, and every timestamp, age, rate and backoff is in simulated time.

The bus is opened as ``can.Bus(interface=..., channel=..., bitrate=...,
receive_own_messages=False, ignore_config=True)``: python-can's ``util.load_config`` would
otherwise merge ``can.rc``, the ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``/``CAN_CONFIG``
environment variables and ``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc`` into
the bus arguments (``config_context`` only picks the section of those files, it does not
disable them), so a stray user config could e.g. switch on ``receive_own_messages``. With
socketcan the bitrate is a property of the link (``ip link set can0 type can bitrate
500000``); python-can ignores the argument there.

Safety behaviour (besides the command watchdog):

* Sensor loss: once sensor frames have been received, a mapped sensor value older than
  ``sensor_timeout`` puts the bridge in *sensor loss*: every command frame is neutral,
  whatever the controller sends, and the diagnostics are ERROR. A bus failure does the same.
  Commands are forwarded again once every sensor has been received after the loss began and
  has stayed fresh (age <= ``sensor_timeout``) for ``sensor_recovery_window`` (default 0.2 s,
  twice the sensor timeout, so a flickering stream cannot release the valves). Before the
  first sensor frame after ``configure`` nothing was lost: commands are forwarded.
* Own frames and other senders: frames on a valve command identifier are this bridge's own
  echo (``is_rx`` False where the interface flags it; otherwise the same identifier and
  bytes, counter and checksum included, as one of the last :data:`ECHO_MEMORY` frames sent:
  udp_multicast loops every datagram back unflagged) or come from another node: counted as
  ``foreign_command_frame``, logged at ERROR, and the diagnostics are ERROR for
  :data:`FOREIGN_ALARM_HOLD` after the last one (the rig may apply such frames).
* Reconnect: after a bus failure the first attempt is made at the next tick, then after
  ``reconnect.initial_backoff`` (0.05 s) doubling up to ``reconnect.max_backoff`` (0.5 s).

Reports (watchdog timeouts, invalid commands, bus failures, reconnects, state changes) go to
the ``logger`` the core is given: the can_bridge node passes a ``logging.Logger`` whose handler
forwards to the node's ROS logger, so they reach /rosout; without one, to this module's
``logging`` logger. The core itself never imports rclpy.

Units: s for every time and age, Hz for rates, SI for measurements.
"""

from __future__ import annotations

import collections
from collections import Counter
import copy
from dataclasses import dataclass, field
import enum
import logging
import math
from pathlib import Path
import threading
import time
from typing import Any, Callable

import can

from hydroservo_ros.can.codec import (AXIS_QUANTITIES, BusMapping, DecodedFrame, E2EParams,
                                      FrameCodec, FrameStatus, load_database)
from hydroservo_ros.can.sockets import set_receive_buffer, socket_drops
from hydroservo_ros.model.measurement import AXES, AxisMeasurement
from hydroservo_ros.params import load_split, param, ParameterError

NODE_NAME = 'can_bridge'
#: SocketCAN error class bit of a bus-off error frame (linux/can/error.h CAN_ERR_BUSOFF).
CAN_ERR_BUSOFF = 0x40
#: Raw log formats accepted for ``raw_log_file`` (python-can ``can.Logger`` writers).
RAW_LOG_SUFFIXES: tuple[str, ...] = ('.asc', '.blf', '.log', '.trc', '.csv')
#: Names of every counter reported by :meth:`BridgeCore.diagnostics`.
COUNTER_NAMES: tuple[str, ...] = (
    'frames_rx', 'frames_ok', 'frames_tx', 'unknown_id', 'bad_dlc', 'bad_checksum',
    'counter_repeated', 'counter_stale', 'counter_resync', 'frames_lost', 'decode_error',
    'remote_frame',
    'error_frame', 'bus_off', 'unmapped_frame', 'foreign_command_frame', 'rx_error',
    'tx_error', 'bus_error', 'bus_state_change', 'reconnect', 'reconnect_failure',
    'invalid_command', 'command_after_stop', 'clock_mismatch', 'watchdog_timeout',
    'clipped_command', 'callback_error', 'internal_error', 'log_error', 'own_echo',
    'sensor_loss', 'kernel_drops')
#: How long [s] the diagnostics stay at ERROR after the last foreign valve command frame.
FOREIGN_ALARM_HOLD = 5.0
#: Sent frames remembered to recognise their echo (udp_multicast loops them back): 4 s of
#: both command frames at 500 Hz, so that the echoes still count as such when the receive
#: thread is seconds behind (a 10,000-frame burst took 0.6 s to work off; with 256 frames,
#: 0.25 s, 72 echoes of one burst were taken for another sender's frames).
ECHO_MEMORY = 4096
#: A command (``send_on_command``) goes out on arrival unless the axis' last frame, sent for a
#: command, is younger than this many command periods: faster commands are coalesced, the
#: latest value goes out with the next frame (tick or command).
ON_COMMAND_MIN_GAP = 0.9
#: ... or unless the axis' last frame, sent by the tick, is younger than this many periods:
#: a command right behind the tick waits for the next tick instead of doubling its frame.
#: (After a tick that filled in for a late command, :data:`ON_COMMAND_MIN_GAP` applies: the
#: late command's value goes out with the next frame, not in one of its own.)
ON_COMMAND_AFTER_TICK = 0.1
#: The tick sends no frame for an axis whose last frame, sent for a command, is younger than
#: this many periods and carries the latest command: commands at the rate give one frame per
#: period (sent on arrival); a late or missing one is filled in by the tick.
TICK_SKIP_AFTER_COMMAND = 0.95

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ReconnectParams:
    """Backoff between reconnect attempts after a bus failure, capped short (safety bus).

    The first attempt is made at once (the next tick, one command period after the
    failure); after it fails, ``initial_backoff``, doubled after each further failure up to
    ``max_backoff``: 0, 0.05, 0.1, 0.2, 0.4, 0.5, 0.5 ... s with the defaults. The valves are
    neutral meanwhile (the rig's own command timeout), and after the reconnect the bridge
    holds neutral until the sensors are fresh again (``sensor_recovery_window``).
    """

    initial_backoff: float = param(0.05, 's', 'assumed', 'delay after the immediate first '
                                   'reconnect attempt failed; doubled after each failed '
                                   'attempt', low=1.0e-3, high=1.0)
    max_backoff: float = param(0.5, 's', 'assumed (short: a safety bus)',
                               'largest delay between attempts', low=1.0e-3, high=5.0)

    def validate(self, prefix: str) -> None:
        """Check max_backoff >= initial_backoff."""
        if self.max_backoff < self.initial_backoff:
            raise ParameterError(f'parameter {prefix}max_backoff = {self.max_backoff!r} must be '
                                 f'at least {prefix}initial_backoff = {self.initial_backoff!r}')


@dataclass(frozen=True)
class BridgeParams:
    """Parameters of the ``can_bridge`` node (config/can_bridge.yaml)."""

    interface: str = param('socketcan', '-', 'lab setup', 'python-can interface',
                           choices=tuple(sorted(can.VALID_INTERFACES)))
    channel: str = param('can0', '-', 'lab setup', 'python-can channel (e.g. can0, vcan0)')
    bitrate: int = param(500000, 'bit/s', 'DBC Baudrate attribute',
                         'nominal bitrate (socketcan: set on the link with ip)',
                         low=10000, high=1000000)
    dbc_file: str = param('bench.dbc', '-', 'lab setup', 'CAN database; relative paths are '
                          'resolved against the parameter file directory, then config/')
    command_rate_hz: float = param(500.0, 'Hz', 'DBC GenMsgCycleTime (2 ms)',
                                   'valve command frame rate per axis', low=1.0, high=5000.0)
    command_timeout: float = param(0.05, 's', 'assumed', 'a valve command older than this is '
                                   'replaced by neutral (0.0)', low=1.0e-3, high=1.0)
    sensor_timeout: float = param(0.1, 's', 'assumed', 'a sensor value older than this is '
                                  'stale: the bridge sends neutral (sensor loss, ERROR on '
                                  'the diagnostics)', low=1.0e-3, high=10.0)
    sensor_recovery_window: float = param(0.2, 's', 'assumed (2 x sensor_timeout)',
                                          'after a sensor loss, valve commands are forwarded '
                                          'again once every sensor has been fresh this long',
                                          low=0.0, high=10.0)
    bus_state_poll_interval: float = param(0.1, 's', 'assumed', 'period of bus.state checks '
                                           '(bus-off detection)', low=1.0e-3, high=10.0)
    send_timeout: float = param(0.01, 's', 'assumed', 'timeout of one bus.send call',
                                low=0.0, high=1.0)
    raw_log_file: str = param('', '-', 'assumed', 'raw frame log (.asc or .blf, can.Logger); '
                              'empty = off')
    send_on_command: bool = param(False, '-', 'measured (issue 15, docs/can.md): the timer '
                                  'alone kept the rate better', 'also send the command frame '
                                  'of an axis when its command arrives (at most one per 0.9 '
                                  'period; lower latency, the rate follows the commands); the '
                                  'timer sends the frames no command did, watchdog and neutral '
                                  'as before; false: the timer only')
    receive_buffer: int = param(33554432, 'byte', 'measured (issue 15: a 10,000-frame burst '
                                'needs about 13 MB on udp_multicast)',
                                'kernel receive buffer of the bus socket (SO_RCVBUF; beyond '
                                'net.core.rmem_max only with CAP_NET_ADMIN); 0 = the kernel '
                                'default', low=0, high=1073741824)
    reconnect: ReconnectParams = field(default_factory=ReconnectParams)
    e2e: E2EParams = field(default_factory=E2EParams)
    mapping: BusMapping = field(default_factory=BusMapping)

    def validate(self, prefix: str) -> None:
        """Cross-field checks: timeout at least one period, known raw log suffix."""
        period = 1.0 / self.command_rate_hz
        if self.command_timeout < period:
            raise ParameterError(f'parameter {prefix}command_timeout = {self.command_timeout!r}'
                                 f' must be at least one command period (1/command_rate_hz = '
                                 f'{period:g} s)')
        if self.raw_log_file:
            suffix = Path(self.raw_log_file).suffix.lower()
            if suffix not in RAW_LOG_SUFFIXES:
                raise ParameterError(f'parameter {prefix}raw_log_file = {self.raw_log_file!r}:'
                                     f' unknown format {suffix!r}; allowed suffixes: '
                                     f'{", ".join(RAW_LOG_SUFFIXES)}')

    @property
    def command_period(self) -> float:
        """Period of the command frames [s]."""
        return 1.0 / self.command_rate_hz


def default_config_dir() -> Path:
    """Directory of the shipped config files (source tree or installed share)."""
    from hydroservo_ros.model.parameters import default_config_path
    return default_config_path('can_bridge.yaml').parent


def resolve_config_file(name: str, base_dir: str | Path | None = None) -> Path:
    """Resolve a config file name: absolute, else ``base_dir``, cwd, then config/.

    Args:
        name: File name or path from a parameter.
        base_dir: Directory of the parameter file it came from (None if unknown).

    Returns:
        The first existing candidate, or the path under config/ if none exists.
    """
    path = Path(name).expanduser()
    if path.is_absolute():
        return path
    candidates = [Path(base_dir) / path] if base_dir is not None else []
    candidates += [Path.cwd() / path, default_config_dir() / path]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    return candidates[-1]


def load_bridge_params(path: str | Path | None = None) -> BridgeParams:
    """Load and validate the ``can_bridge`` section of a ROS parameter file.

    The node's own ``executor`` key (:class:`hydroservo_ros.nodes.options.SpinOptions`) is
    validated too, then left to the node.

    Args:
        path: Parameter file; None for the shipped config/can_bridge.yaml.

    Raises:
        ParameterError: naming the file, the parameter, its value and the allowed values.
    """
    from hydroservo_ros.nodes.options import SpinOptions     # rclpy-free, like this module
    return load_split(path or default_config_dir() / 'can_bridge.yaml', NODE_NAME,
                      BridgeParams, SpinOptions)[0]


def open_bus(interface: str, channel: str, bitrate: int) -> can.BusABC:
    """Open a python-can bus from explicit arguments only (no config files, no env vars)."""
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate,
                   receive_own_messages=False, ignore_config=True)


def open_hint(interface: str, channel: str, exc: BaseException) -> str:
    """Return what to do when ``interface:channel`` did not open with ``exc`` ('' if unknown).

    SocketCAN raises EAFNOSUPPORT (errno 97) where the kernel has no CAN support (no ``can``
    module, a container) and ENODEV (errno 19) for an interface that does not exist.
    """
    errno = getattr(exc, 'errno', None)
    if interface != 'socketcan' or errno not in (19, 97):
        return ''
    setup = (f'sudo modprobe vcan && sudo ip link add dev {channel} type vcan && sudo ip link '
             f'set up {channel}')
    why = ('this kernel has no SocketCAN (load it: sudo modprobe can; in a container, on the '
           'host)' if errno == 97 else f'there is no CAN interface {channel}')
    return (f'{why}; for a virtual bus: {setup}; or another python-can interface, e.g. '
            'udp_multicast inside a network namespace (docs/can.md)')


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------

class BridgeState(enum.Enum):
    """Connection state of the bridge."""

    DISCONNECTED = 'DISCONNECTED'
    CONNECTED = 'CONNECTED'
    ERROR = 'ERROR'
    RECONNECTING = 'RECONNECTING'
    STOPPED = 'STOPPED'


class BridgeError(RuntimeError):
    """The bridge cannot do what was asked (bad configuration, bus cannot be opened)."""


@dataclass(frozen=True)
class RigStatus:
    """Last status frame of the rig.

    Attributes:
        state: Name of the state (VAL_ table entry, e.g. 'OK', 'FAULT', 'ESTOP').
        error_code: Error code name (or number as text without VAL_ entry).
        stamp: Receive time [s] (bridge clock).
    """

    state: str
    error_code: str
    stamp: float


class RateMeter:
    """Frame rate over windows of ``window`` seconds.

    Args:
        window: Averaging window [s].
    """

    def __init__(self, window: float = 1.0) -> None:
        self.window = window
        self.total = 0
        self.last: float | None = None
        self._start: float | None = None
        self._count = 0
        self._rate: float | None = None

    def add(self, now: float) -> None:
        """Count one frame at time ``now`` [s]."""
        self.total += 1
        self.last = now
        if self._start is None:
            self._start = now
            return
        self._count += 1
        elapsed = now - self._start
        if elapsed >= self.window:
            self._rate = self._count / elapsed
            self._start, self._count = now, 0

    def rate(self, now: float) -> float:
        """Frames per second: the last full window, or the running one once it is overdue."""
        if self._start is None:
            return 0.0
        elapsed = now - self._start
        if self._rate is not None and elapsed <= 2.0 * self.window:
            return self._rate
        return self._count / elapsed if elapsed > 0.0 else 0.0


class _Listener(can.Listener):
    """Notifier listener: forwards frames and errors to the core, never raises."""

    def __init__(self, core: BridgeCore, generation: int) -> None:
        self._core = core
        self.generation = generation

    def on_message_received(self, msg: can.Message) -> None:
        self._core._on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        try:
            self._core._on_rx_error(exc, self.generation)
        except Exception:  # noqa: BLE001 - the receive thread must survive
            self._core.log.exception('error in the receive error handler')
        time.sleep(0.01)  # a closed bus raises at once: do not spin


# --------------------------------------------------------------------------------------------
# The core
# --------------------------------------------------------------------------------------------

MeasurementHook = Callable[[str, AxisMeasurement], None]
StateHook = Callable[[BridgeState, BridgeState, str], None]
StatusHook = Callable[[RigStatus], None]
BusFactory = Callable[[], can.BusABC]


class BridgeCore:
    """Valve commands to the bus and sensor frames from it, with watchdog and reconnects.

    Args:
        params: Bridge parameters.
        base_dir: Directory against which a relative ``dbc_file``/``raw_log_file`` is
            resolved (the parameter file's directory); None: cwd, then config/.
        clock: Time source [s] for stamps, ages, the watchdog and the backoff (default
            ``time.monotonic``; a simulated clock for lockstep tests).
        threaded_rx: Receive with a ``can.Notifier`` thread (True) or in :meth:`poll`, called
            by :meth:`tick` (False, lockstep).
        on_measurement: ``hook(axis, AxisMeasurement)`` called for every new position sample.
        on_state_change: ``hook(old, new, reason)`` called on every :class:`BridgeState`
            change.
        on_status: ``hook(RigStatus)`` called for every valid rig status frame.
        bus_factory: Returns an open bus; default :func:`open_bus` with the parameters.
        logger: Where the core reports (timeouts, invalid commands, bus failures, state
            changes): a ``logging.Logger`` or ``LoggerAdapter``. The can_bridge node passes
            one that forwards to its ROS logger (/rosout); default: this module's logger.
            Called from the thread that calls the core, and from the receive thread.
    """

    def __init__(self, params: BridgeParams, *, base_dir: str | Path | None = None,
                 clock: Callable[[], float] = time.monotonic, threaded_rx: bool = True,
                 on_measurement: MeasurementHook | None = None,
                 on_state_change: StateHook | None = None,
                 on_status: StatusHook | None = None,
                 bus_factory: BusFactory | None = None,
                 logger: logging.Logger | logging.LoggerAdapter | None = None) -> None:
        self.params = params
        self.log = logger if logger is not None else log
        self.base_dir = base_dir
        self.clock = clock
        self.threaded_rx = threaded_rx
        self.on_measurement = on_measurement
        self.on_state_change = on_state_change
        self.on_status = on_status
        self._bus_factory = bus_factory or (
            lambda: open_bus(params.interface, params.channel, params.bitrate))
        self.codec: FrameCodec | None = None
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._writer: Any = None
        self._generation = 0
        self._state = BridgeState.DISCONNECTED
        self._active = False
        self._stopping = False
        self._tx_lock = threading.RLock()
        self._rx_lock = threading.Lock()
        self._log_lock = threading.Lock()
        self._log_channel = 0
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self.counters: Counter[str] = Counter(dict.fromkeys(COUNTER_NAMES, 0))
        self._commands: dict[str, tuple[float, float | None]] = dict.fromkeys(AXES, (0.0, None))
        self._timed_out = dict.fromkeys(AXES, True)
        self._sent = dict.fromkeys(AXES, 0.0)
        # time of the last command frame of each axis [s], whether a command sent it, and
        # whether a command arrived since (its value not on the bus yet)
        self._last_frame = dict.fromkeys(AXES, -math.inf)
        self._by_command = dict.fromkeys(AXES, False)
        self._filled = dict.fromkeys(AXES, False)     # the last frame: a tick's for a command
        self._pending = dict.fromkeys(AXES, False)
        self._values: dict[str, dict[str, tuple[float, float]]] = {a: {} for a in AXES}
        self._pump: tuple[float, float] | None = None
        self._latest: dict[str, AxisMeasurement | None] = dict.fromkeys(AXES)
        self._rig: RigStatus | None = None
        self._rx_rates: dict[int, RateMeter] = {}
        self._tx_rates: dict[int, RateMeter] = {}
        self._bus_error: str | None = None
        self._bus_state: can.BusState | None = None
        self._next_state_poll = -math.inf
        self._backoff = 0.0
        self._next_attempt = -math.inf
        # sensor loss: neutral until every sensor is fresh for sensor_recovery_window
        self._sensors_seen = False
        self._sensor_loss = False
        self._loss_since = -math.inf
        self._fresh_since: float | None = None
        # own frames sent, to recognise their echo; last foreign command frame
        self._echo_lock = threading.Lock()
        self._own: collections.deque[tuple[int, bytes]] = collections.deque()
        self._foreign_last: float | None = None
        self._attempts = 0
        self.last_error = ''
        # the bus socket's kernel receive buffer [bytes] and drop counter (None: no socket)
        self._rx_buffer: int | None = None
        self._drops_base: int | None = None
        self._drops_closed = 0
        # message maps, filled by configure()
        self._sensor_map: dict[str, list[tuple[str, str | None, str]]] = {}
        self._triggers: dict[str, list[str]] = {}
        self._command_refs = params.mapping.command_messages()
        self._command_names: set[str] = set()
        self._command_ids: set[int] = set()
        self._names: dict[int, str] = {}

    # -- properties ---------------------------------------------------------------------------

    @property
    def state(self) -> BridgeState:
        """Current connection state."""
        return self._state

    @property
    def active(self) -> bool:
        """True while valve commands are forwarded."""
        return self._active

    @property
    def sensor_loss(self) -> bool:
        """True while the bridge holds the valves neutral because the sensors were lost."""
        return self._sensor_loss

    @property
    def bus(self) -> can.BusABC | None:
        """Open python-can bus, None when closed (for diagnostics and fault-injection tests)."""
        return self._bus

    @property
    def rig_status(self) -> RigStatus | None:
        """Last valid rig status frame, if any."""
        return self._rig

    def measurement(self, axis: str) -> AxisMeasurement | None:
        """Latest complete measurement of ``axis`` (None until every quantity arrived)."""
        self._check_axis(axis)
        return self._latest[axis]

    def last_sent(self, axis: str) -> float:
        """Last valve command value put on the bus for ``axis``."""
        self._check_axis(axis)
        return self._sent[axis]

    # -- lifecycle ----------------------------------------------------------------------------

    def configure(self) -> None:
        """Load the DBC, check the mapping against it, open the bus and start receiving.

        Raises:
            ParameterError: for a missing DBC or a mapping that does not fit it.
            BridgeError: if the bus cannot be opened or the raw log cannot be created.
        """
        with self._tx_lock:
            if self._state not in (BridgeState.DISCONNECTED, BridgeState.STOPPED):
                return
            p = self.params
            db = load_database(resolve_config_file(p.dbc_file, self.base_dir))
            p.mapping.check_against(db, p.e2e)
            codec = FrameCodec(db, p.e2e)
            for name in p.mapping.used_messages():
                codec.layout(name)
            self.codec = codec
            self._sensor_map = p.mapping.sensor_signals()
            self._triggers = {}
            for a in AXES:
                self._triggers.setdefault(p.mapping.axis(a).position.message, []).append(a)
            self._command_names = {r.message for r in self._command_refs.values()}
            self._command_ids = {db.get_message_by_name(n).frame_id
                                 for n in self._command_names}
            self._names = {m.frame_id: m.name for m in db.messages}
            self._open_writer()
            try:
                bus = self._bus_factory()
            except Exception as exc:  # noqa: BLE001 - any backend error
                self._close_writer()
                hint = open_hint(p.interface, p.channel, exc)
                raise BridgeError(f'cannot open CAN bus {p.interface}:{p.channel}: {exc}'
                                  + (f': {hint}' if hint else '')) from exc
            self._stopping = False
            self._stop_event.clear()
            self._sensors_seen = self._sensor_loss = False
            self._fresh_since = self._foreign_last = None
            self._attach(bus)
            self._set_state(BridgeState.CONNECTED, f'opened {p.interface}:{p.channel}')

    def activate(self) -> None:
        """Start forwarding valve commands (configure first)."""
        with self._tx_lock:
            if self.codec is None or self._state is BridgeState.DISCONNECTED:
                raise BridgeError('activate() before configure()')
            if self._state is BridgeState.STOPPED:
                raise BridgeError('activate() after stop()')
            self._active = True

    def deactivate(self) -> None:
        """Send neutral for every axis and stop forwarding commands (bus stays open)."""
        with self._tx_lock:
            self._send_neutral()
            self._active = False
            self._commands = dict.fromkeys(AXES, (0.0, None))

    def cleanup(self) -> None:
        """Send neutral, close the bus and return to DISCONNECTED (configure() again)."""
        self._stop_thread()
        with self._tx_lock:
            self._send_neutral()
            self._active = False
            self._close_bus()
            self._close_writer()
            self._set_state(BridgeState.DISCONNECTED, 'cleanup')

    def stop(self) -> None:
        """Send neutral for every axis, then close the bus; final (state STOPPED).

        No command other than neutral leaves after this is called, even if
        :meth:`set_command` or :meth:`tick` run concurrently.
        """
        with self._tx_lock:
            self._stopping = True
        self._stop_thread()
        with self._tx_lock:
            self._send_neutral()
            self._active = False
            self._close_bus()
            self._close_writer()
            self._set_state(BridgeState.STOPPED, 'stopped')

    def start(self) -> None:
        """Standalone mode: configure (if needed), activate and run :meth:`tick` in a thread.

        The thread ticks at ``command_rate_hz`` against ``time.monotonic``; use it with the
        default real-time clock only.
        """
        if self._state in (BridgeState.DISCONNECTED, BridgeState.STOPPED):
            self.configure()
        self.activate()
        if self._thread is None:
            self._stop_event.clear()
            self._thread = threading.Thread(target=self._run, name='can_bridge_tx',
                                            daemon=True)
            self._thread.start()

    def __enter__(self) -> BridgeCore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- commands -----------------------------------------------------------------------------

    def set_command(self, axis: str, value: float, now: float | None = None,
                    stamp: float | None = None) -> None:
        """Set the valve command of ``axis`` (PWM in [-1, 1]) received at time ``now``.

        NaN, infinite or out-of-range values are replaced by neutral (0.0) and counted. The
        command's age, which the watchdog judges (``command_timeout``), runs from ``stamp``:
        the instant of the sensor sample it answers, so a command that waited in a queue is
        as old as its sample (issue: a backlog of queued commands must never look fresh).

        Args:
            axis: One of :data:`AXES`.
            value: Valve PWM duty in [-1, 1].
            now: Receipt time of the command [s] (bridge clock); None: ``clock()``.
            stamp: The instant its age runs from [s] (bridge clock); None: ``now``.

        Raises:
            ValueError: for an unknown axis.
        """
        self._check_axis(axis)
        if self._stopping or self._state is BridgeState.STOPPED:
            self.counters['command_after_stop'] += 1
            return
        now = self.clock() if now is None else now
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not math.isfinite(v) or abs(v) > 1.0:
            self.counters['invalid_command'] += 1
            self.log.warning('invalid valve command %r for %s replaced by neutral', value, axis)
            v = 0.0
        self._commands[axis] = (v, now if stamp is None else stamp)
        self._pending[axis] = True
        if self.params.send_on_command:
            self._send_on_command(axis, now)

    def _send_on_command(self, axis: str, now: float) -> None:
        """Send the frame of ``axis`` now (event-driven), unless the tick must decide.

        Only while active and connected with no pending bus error, after the same sensor
        supervision the tick does (so a stale sensor gives neutral here too), and not within
        :data:`ON_COMMAND_MIN_GAP` periods of the axis' last command-driven frame nor
        :data:`ON_COMMAND_AFTER_TICK` of its last tick-driven one (the tick sends it then).
        """
        with self._tx_lock:
            if (not self._active or self._stopping or self._bus_error is not None
                    or self._state is not BridgeState.CONNECTED):
                return
            gap = (ON_COMMAND_MIN_GAP if self._by_command[axis] or self._filled[axis]
                   else ON_COMMAND_AFTER_TICK)
            if now - self._last_frame[axis] < gap * self.params.command_period:
                return
            self._supervise_sensors(now)
            # a send failure is left to the next tick (failure handling, reconnect timing)
            if self._send_command(axis, self._command_value(axis, now), now, defer=True):
                self._by_command[axis] = True
                self._filled[axis] = False

    def tick(self, now: float | None = None) -> None:
        """One command period: receive (lockstep), supervise the bus, send one frame per axis.

        Sends only while active and connected. A command older than ``command_timeout``
        (or none at all) is sent as neutral.

        Args:
            now: Current time [s] (bridge clock); None: ``clock()``.
        """
        now = self.clock() if now is None else now
        if not self.threaded_rx:
            self.poll(now)
        with self._tx_lock:
            if self._state in (BridgeState.DISCONNECTED, BridgeState.STOPPED):
                return
            self._supervise(now)
            if self._state is not BridgeState.CONNECTED:
                return
            self._supervise_sensors(now)
            if not self._active:
                return
            skip = TICK_SKIP_AFTER_COMMAND * self.params.command_period
            for axis in AXES:
                if (self._by_command[axis] and not self._pending[axis]
                        and now - self._last_frame[axis] < skip):
                    continue               # a command sent this period's frame already
                filled = self._by_command[axis]
                if not self._send_command(axis, self._command_value(axis, now), now):
                    return
                self._by_command[axis] = False
                self._filled[axis] = filled

    def poll(self, now: float | None = None, max_frames: int = 10000) -> int:
        """Process every frame waiting in the receive queue (lockstep mode).

        Args:
            now: Receive time to stamp the frames with [s]; None: ``clock()``.
            max_frames: Upper bound of frames handled in one call.

        Returns:
            Number of frames handled.
        """
        bus = self._bus
        if bus is None or self.threaded_rx:
            return 0
        handled = 0
        while handled < max_frames:
            try:
                msg = bus.recv(timeout=0.0)
            except Exception as exc:  # noqa: BLE001 - any backend error is a bus error
                self._on_rx_error(exc, self._generation)
                break
            if msg is None:
                break
            self._on_frame(msg, now)
            handled += 1
        return handled

    def _command_value(self, axis: str, now: float) -> float:
        if self._stopping:
            return 0.0
        value, stamp = self._commands[axis]
        age = math.inf if stamp is None else now - stamp
        if age < -self.params.command_timeout:
            self.counters['clock_mismatch'] += 1
            age = math.inf
        if age >= self.params.command_timeout:
            if not self._timed_out[axis]:
                self._timed_out[axis] = True
                self.counters['watchdog_timeout'] += 1
                self.log.warning('valve command of %s timed out (%.3f s): sending neutral',
                                 axis, age)
            return 0.0
        self._timed_out[axis] = False
        return 0.0 if self._sensor_loss else value

    def _send_command(self, axis: str, value: float, now: float, defer: bool = False) -> bool:
        ref = self._command_refs[axis]
        assert self.codec is not None
        frame = self.codec.encode(ref.message, {ref.signal: value})
        if frame.clipped:
            self.counters['clipped_command'] += 1
        if not self._send(frame.to_can(), now, defer):
            return False
        self._sent[axis] = value
        self._last_frame[axis] = now
        self._pending[axis] = False
        return True

    def _send_neutral(self) -> None:
        """Best effort: one neutral frame per axis, errors counted, never raised."""
        if self._bus is None or self.codec is None:
            return
        for axis in AXES:
            ref = self._command_refs[axis]
            try:
                msg = self.codec.encode(ref.message, {ref.signal: 0.0}).to_can()
                self._remember(msg)
                self._bus.send(msg, timeout=self.params.send_timeout)
            except Exception as exc:  # noqa: BLE001 - best effort on a failing bus
                self.counters['tx_error'] += 1
                self.log.warning('could not send neutral for %s: %s', axis, exc)
                continue
            self._sent[axis] = 0.0
            self.counters['frames_tx'] += 1
            self._log_frame(msg, rx=False)

    def _send(self, msg: can.Message, now: float, defer: bool = False) -> bool:
        """Send ``msg``; on failure report a bus failure now, or with ``defer`` at the tick."""
        assert self._bus is not None
        self._remember(msg)
        try:
            self._bus.send(msg, timeout=self.params.send_timeout)
        except Exception as exc:  # noqa: BLE001 - CanOperationError, CanTimeoutError, OSError
            self.counters['tx_error'] += 1
            if not defer:
                self._bus_failure(now, f'send failed: {exc}')
            elif self._bus_error is None:
                self._bus_error = f'send failed: {exc}'
            return False
        self.counters['frames_tx'] += 1
        self._tx_rates.setdefault(msg.arbitration_id, RateMeter()).add(now)
        self._log_frame(msg, rx=False)
        return True

    def _remember(self, msg: can.Message) -> None:
        """Remember a frame about to be sent, so that its echo is not taken as foreign."""
        key = (msg.arbitration_id, bytes(msg.data))
        with self._echo_lock:
            self._own.append(key)
            if len(self._own) > ECHO_MEMORY:
                self._own.popleft()          # its echo never came (lost datagram)

    def _is_own_echo(self, msg: can.Message) -> bool:
        """Tell whether ``msg`` echoes a frame this bridge sent (flag, or same id and bytes).

        ``is_rx`` is False on an own frame where the interface marks it (virtual, socketcan
        with receive_own_messages); udp_multicast does not, so the frame is matched by
        content: identifier and payload, which includes the rolling counter and the checksum.
        Each frame sent absorbs one echo, the oldest one first (echoes come back in order;
        the same bytes recur every counter cycle).
        """
        if not msg.is_rx:
            return True
        key = (msg.arbitration_id, bytes(msg.data))
        with self._echo_lock:
            try:
                index = self._own.index(key)
            except ValueError:
                return False
            del self._own[index]
            return True

    # -- sensor supervision -------------------------------------------------------------------

    def _sensor_stamps(self) -> list[float | None]:
        with self._rx_lock:
            stamps: list[float | None] = [None if self._values[a].get(q) is None
                                          else self._values[a][q][1]
                                          for a in AXES for q in AXIS_QUANTITIES]
            stamps.append(None if self._pump is None else self._pump[1])
        return stamps

    def _enter_sensor_loss(self, now: float, reason: str) -> None:
        self._fresh_since = None
        self._loss_since = now
        if self._sensor_loss:
            return
        self._sensor_loss = True
        self.counters['sensor_loss'] += 1
        self.log.error('sensor loss (%s): valves held neutral until every sensor is fresh '
                       'for %g s', reason, self.params.sensor_recovery_window)

    def _supervise_sensors(self, now: float) -> None:
        """Enter sensor loss when a received sensor goes stale; leave it after the window."""
        if not self._sensors_seen:
            return                  # nothing received yet (start-up): nothing was lost
        timeout = self.params.sensor_timeout
        stamps = self._sensor_stamps()
        if not self._sensor_loss:
            stale = [s for s in stamps if s is not None and now - s > timeout]
            if stale:
                self._enter_sensor_loss(now, f'sensor frames stopped {now - min(stale):.3f} s '
                                        f'ago > sensor_timeout {timeout:g} s')
            return
        fresh = all(s is not None and s >= self._loss_since and now - s <= timeout
                    for s in stamps)
        if not fresh:
            self._fresh_since = None
            return
        if self._fresh_since is None:
            self._fresh_since = now
        if now - self._fresh_since >= self.params.sensor_recovery_window:
            self._sensor_loss = False
            self._fresh_since = None
            self.log.info('sensors fresh for %g s: forwarding valve commands again',
                          self.params.sensor_recovery_window)

    # -- bus supervision ----------------------------------------------------------------------

    def _supervise(self, now: float) -> None:
        if self._state is BridgeState.RECONNECTING:
            if now >= self._next_attempt:
                self._try_reconnect(now)
            return
        if self._state is not BridgeState.CONNECTED:
            return
        if self._bus_error is not None:
            reason, self._bus_error = self._bus_error, None
            self._bus_failure(now, reason)
            return
        if now >= self._next_state_poll:
            self._next_state_poll = now + self.params.bus_state_poll_interval
            try:
                state = self._bus.state if self._bus is not None else None
            except Exception:  # noqa: BLE001 - not every backend reports a state
                state = None
            if state is not None and state != self._bus_state:
                if self._bus_state is not None:
                    self.counters['bus_state_change'] += 1
                    self.log.warning('CAN controller state %s -> %s', self._bus_state.name,
                                     state.name)
                self._bus_state = state
            if state is can.BusState.ERROR:
                self._bus_failure(now, 'bus state ERROR (bus-off)')

    def _bus_failure(self, now: float, reason: str) -> None:
        """Report, try to send neutral, close the bus and schedule a reconnect."""
        self.counters['bus_error'] += 1
        self.last_error = reason
        self.log.error('CAN bus failure: %s', reason)
        self._set_state(BridgeState.ERROR, reason)
        if self._sensors_seen:
            self._enter_sensor_loss(now, f'bus failure: {reason}')
        self._send_neutral()
        self._close_bus()
        self._backoff = 0.0                  # first attempt at once (next tick)
        self._next_attempt = now
        self._attempts = 0
        self._set_state(BridgeState.RECONNECTING, 'reconnecting at the next tick')

    def _try_reconnect(self, now: float) -> None:
        self._attempts += 1
        try:
            bus = self._bus_factory()
        except Exception as exc:  # noqa: BLE001 - any backend error
            self.counters['reconnect_failure'] += 1
            r = self.params.reconnect
            self._backoff = (r.initial_backoff if self._backoff <= 0.0
                             else min(2.0 * self._backoff, r.max_backoff))
            self._next_attempt = now + self._backoff
            self.last_error = f'reconnect attempt {self._attempts} failed: {exc}'
            self.log.warning('%s; next in %g s', self.last_error, self._backoff)
            return
        self._attach(bus)
        self.counters['reconnect'] += 1
        self._set_state(BridgeState.CONNECTED,
                        f'reconnected after {self._attempts} attempt(s)')
        self._backoff = 0.0

    def _attach(self, bus: can.BusABC) -> None:
        self._generation += 1
        self._rx_buffer = set_receive_buffer(bus, self.params.receive_buffer)
        if self._rx_buffer is not None and self._rx_buffer < self.params.receive_buffer:
            self.log.warning('receive buffer of the bus socket is %d bytes, asked for %d: '
                             'raise net.core.rmem_max (or grant CAP_NET_ADMIN), a burst of '
                             'frames may be dropped by the kernel', self._rx_buffer,
                             self.params.receive_buffer)
        self._drops_base = socket_drops(bus)
        self._bus = bus
        self._bus_error = None
        self._bus_state = None
        self._next_state_poll = -math.inf
        if self.codec is not None:
            with self._rx_lock:
                self.codec.reset_counters()
        if self.threaded_rx:
            self._notifier = can.Notifier(bus, [_Listener(self, self._generation)],
                                          timeout=0.05)

    def _close_bus(self) -> None:
        self._generation += 1
        notifier, self._notifier = self._notifier, None
        bus, self._bus = self._bus, None
        if bus is not None:
            self._drops_closed = self.kernel_drops(bus)
            self._drops_base = None
        if notifier is not None:
            try:
                notifier.stop(timeout=1.0)
            except Exception:  # noqa: BLE001 - closing must go on
                self.log.exception('error stopping the CAN notifier')
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:  # noqa: BLE001 - closing must go on
                self.log.exception('error shutting the CAN bus down')

    def _set_state(self, new: BridgeState, reason: str) -> None:
        old = self._state
        if new is old:
            return
        self._state = new
        level = (logging.ERROR if new in (BridgeState.ERROR, BridgeState.RECONNECTING)
                 else logging.INFO)
        self.log.log(level, 'CAN bridge %s -> %s: %s', old.value, new.value, reason)
        if self.on_state_change is not None:
            try:
                self.on_state_change(old, new, reason)
            except Exception:  # noqa: BLE001 - a hook must not break the bridge
                self.counters['callback_error'] += 1
                self.log.exception('on_state_change hook failed')

    def _on_rx_error(self, exc: Exception, generation: int) -> None:
        if generation != self._generation or self._stopping:
            return
        self.counters['rx_error'] += 1
        if self._bus_error is None:
            self._bus_error = f'receive failed: {exc}'

    # -- thread mode --------------------------------------------------------------------------

    def _run(self) -> None:
        period = self.params.command_period
        deadline = time.monotonic()
        while not self._stop_event.is_set():
            try:
                self.tick()
            except Exception:  # noqa: BLE001 - keep commanding neutral rather than die
                self.counters['internal_error'] += 1
                self.log.exception('error in the bridge tick')
            deadline += period
            delay = deadline - time.monotonic()
            if delay < -period:
                deadline = time.monotonic()
                delay = 0.0
            if delay > 0.0:
                self._stop_event.wait(delay)

    def _stop_thread(self) -> None:
        self._stop_event.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)

    # -- receive ------------------------------------------------------------------------------

    def _on_frame(self, msg: can.Message, now: float | None = None) -> None:
        try:
            self._handle_frame(msg, self.clock() if now is None else now)
        except Exception:  # noqa: BLE001 - a bad frame must never crash the receiver
            self.counters['internal_error'] += 1
            self.log.exception('error handling frame %s', msg)

    def _handle_frame(self, msg: can.Message, now: float) -> None:
        self._log_frame(msg, rx=True)
        emit: list[tuple[str, AxisMeasurement]] = []
        status: RigStatus | None = None
        with self._rx_lock:
            self.counters['frames_rx'] += 1
            if msg.is_error_frame:
                self.counters['error_frame'] += 1
                if msg.arbitration_id & CAN_ERR_BUSOFF:
                    self.counters['bus_off'] += 1
                    if self._bus_error is None:
                        self._bus_error = 'bus-off error frame'
                return
            codec = self.codec
            if codec is None:
                return
            if msg.arbitration_id in self._command_ids and not msg.is_extended_id:
                self._command_frame(msg, now)
                return
            # lockstep: the caller's clock; threaded: the interface's receive stamp, which a
            # stall of this thread does not shift
            res = codec.decode(msg, timestamp=None if self.threaded_rx else now)
            if not res.ok:
                self.counters[res.status.value] += 1
                if res.status is not FrameStatus.UNKNOWN_ID:
                    self.log.debug('dropped frame 0x%X: %s', msg.arbitration_id, res.detail)
                return
            self.counters['frames_ok'] += 1
            self.counters['frames_lost'] += res.lost
            self._rx_rates.setdefault(res.frame_id, RateMeter()).add(now)
            name = res.message
            if name in self._sensor_map:
                emit = self._update_sensors(name, res, now)
            elif name == self.params.mapping.status.message:
                st = self.params.mapping.status
                status = RigStatus(res.choices.get(st.state_signal,
                                                   str(int(res.signals[st.state_signal]))),
                                   res.choices.get(st.error_code_signal,
                                                   str(int(res.signals[st.error_code_signal]))),
                                   now)
                self._rig = status
            else:
                self.counters['unmapped_frame'] += 1
        for axis, m in emit:
            self._call(self.on_measurement, axis, m)
        if status is not None:
            self._call(self.on_status, status)

    def _command_frame(self, msg: can.Message, now: float) -> None:
        """Handle a frame on a valve command id: our own echo, or another sender (ERROR)."""
        if self._is_own_echo(msg):
            self.counters['own_echo'] += 1
            return
        self.counters['foreign_command_frame'] += 1
        last, self._foreign_last = self._foreign_last, now
        if last is None or now - last > FOREIGN_ALARM_HOLD:
            self.log.error('another node sends valve command frames (id 0x%X, %s): the rig '
                           'may apply them', msg.arbitration_id, bytes(msg.data).hex())

    def _update_sensors(self, name: str, res: DecodedFrame,
                        now: float) -> list[tuple[str, AxisMeasurement]]:
        self._sensors_seen = True
        for signal, axis, quantity in self._sensor_map[name]:
            value = (res.signals[signal], now)
            if axis is None:
                self._pump = value
            else:
                self._values[axis][quantity] = value
        out = []
        for axis in self._triggers.get(name, ()):
            vals = self._values[axis]
            if self._pump is None or any(q not in vals for q in AXIS_QUANTITIES):
                continue
            m = AxisMeasurement(stamp=now, position=vals['position'][0],
                                pressure_bottom=vals['pressure_bottom'][0],
                                pressure_rod=vals['pressure_rod'][0],
                                pressure_pump=self._pump[0],
                                load_force=vals['load_force'][0])
            self._latest[axis] = m
            out.append((axis, m))
        return out

    def _call(self, hook: Callable[..., None] | None, *args: Any) -> None:
        if hook is None:
            return
        try:
            hook(*args)
        except Exception:  # noqa: BLE001 - a hook must not break the receiver
            self.counters['callback_error'] += 1
            self.log.exception('bridge hook failed')

    # -- raw log ------------------------------------------------------------------------------

    def _open_writer(self) -> None:
        if not self.params.raw_log_file:
            return
        path = Path(self.params.raw_log_file).expanduser()
        if not path.is_absolute() and self.base_dir is not None:
            path = Path(self.base_dir) / path
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = can.Logger(str(path))
        except Exception as exc:  # noqa: BLE001 - report as a configuration failure
            raise BridgeError(f'cannot create raw log {path}: {exc}') from exc
        number = can.util.channel2int(self.params.channel)
        self._log_channel = number if number is not None and 0 <= number < 0xFFFF else 0

    def _log_frame(self, msg: can.Message, rx: bool) -> None:
        writer = self._writer
        if writer is None:
            return
        # Log a copy on one numbered channel: BLF and ASC store the channel as a small integer
        # taken from the trailing digits of its name, which fail for a name such as 'test-1234567'.
        entry = copy.copy(msg)
        entry.channel = self._log_channel
        if not rx:
            entry.timestamp = time.time()
        try:
            with self._log_lock:
                writer.on_message_received(entry)
        except Exception as exc:  # noqa: BLE001 - logging must not stop the bridge
            self.counters['log_error'] += 1
            if self.counters['log_error'] == 1:
                self.log.warning('raw log: cannot write frame %s: %s', msg, exc)

    def _close_writer(self) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                with self._log_lock:
                    writer.stop()
            except Exception:  # noqa: BLE001 - closing must go on
                self.log.exception('error closing the raw log')

    # -- diagnostics --------------------------------------------------------------------------

    def kernel_drops(self, bus: can.BusABC | None = None) -> int:
        """Frames the kernel dropped at the bus socket, since this core was made (full buffer).

        Summed over reconnects; only where the socket reports it (udp_multicast on Linux),
        else 0. A drop here never reached the bridge: compare ``frames_rx`` for drops in it.
        """
        bus = self._bus if bus is None else bus
        base = self._drops_base
        now = socket_drops(bus) if bus is not None and base is not None else None
        return self._drops_closed + (0 if now is None or base is None else now - base)

    def signal_ages(self, now: float | None = None) -> dict[str, float]:
        """Age [s] of the last value of every mapped quantity (inf if never received).

        Keys are ``'<axis>.<quantity>'`` and ``'pump.pressure'``.
        """
        now = self.clock() if now is None else now
        out = {}
        with self._rx_lock:
            for a in AXES:
                for q in AXIS_QUANTITIES:
                    v = self._values[a].get(q)
                    out[f'{a}.{q}'] = math.inf if v is None else now - v[1]
            out['pump.pressure'] = math.inf if self._pump is None else now - self._pump[1]
        return out

    def diagnostics(self, now: float | None = None) -> dict[str, Any]:
        """Health summary for diagnostic_msgs.

        Returns:
            ``{'level': 'OK'|'WARN'|'ERROR', 'message': str, 'values': {key: value}}`` with
            plain ``str``/``int``/``float``/``bool`` values: bridge and bus state, watchdog
            state and last command per axis, receive/transmit rate per id [Hz], age of the
            last value of every sensor [s], rig status and every counter.
        """
        now = self.clock() if now is None else now
        values: dict[str, Any] = {
            'bridge_state': self._state.value,
            'bus_state': self._bus_state.name if self._bus_state is not None else 'UNKNOWN',
            'active': self._active,
            'interface': self.params.interface,
            'channel': self.params.channel,
            'last_error': self.last_error,
        }
        warn: list[str] = []
        error: list[str] = []
        if self._state in (BridgeState.ERROR, BridgeState.RECONNECTING,
                           BridgeState.DISCONNECTED):
            error.append(f'bus {self._state.value}')
        values['sensor_loss'] = self._sensor_loss
        if self._sensor_loss:
            error.append('sensor loss: valves held neutral')
            values['sensor_fresh_for'] = (0.0 if self._fresh_since is None
                                          else now - self._fresh_since)
        if self._state is BridgeState.RECONNECTING:
            values['reconnect_backoff'] = self._backoff
            values['reconnect_attempts'] = self._attempts
        if self._bus_state is can.BusState.PASSIVE:
            warn.append('bus error passive')
        for a in AXES:
            value, stamp = self._commands[a]
            values[f'watchdog.{a}'] = 'TIMEOUT' if self._timed_out[a] else 'OK'
            values[f'command.{a}'] = self._sent[a]
            values[f'command_age.{a}'] = math.inf if stamp is None else now - stamp
            if self._active and self._timed_out[a]:
                warn.append(f'{a} command timed out')
        for fid, meter in sorted(self._rx_rates.items()):
            values[f'rx_rate_hz.0x{fid:03X}({self._names.get(fid, "?")})'] = meter.rate(now)
        for fid, meter in sorted(self._tx_rates.items()):
            values[f'tx_rate_hz.0x{fid:03X}({self._names.get(fid, "?")})'] = meter.rate(now)
        for key, age in self.signal_ages(now).items():
            values[f'age.{key}'] = age
            if age > self.params.sensor_timeout and self._state is BridgeState.CONNECTED:
                warn.append(f'{key} stale')
        rig = self._rig
        if rig is None:
            values['rig.state'] = 'UNKNOWN'
            values['rig.error_code'] = ''
            values['age.rig_status'] = math.inf
            if self._state is BridgeState.CONNECTED:
                warn.append('no rig heartbeat')
        else:
            values['rig.state'] = rig.state
            values['rig.error_code'] = rig.error_code
            values['age.rig_status'] = now - rig.stamp
            if now - rig.stamp > self.params.sensor_timeout:
                warn.append('rig heartbeat stale')
            if rig.state in ('FAULT', 'ESTOP'):
                error.append(f'rig {rig.state}')
            elif rig.state != 'OK':
                warn.append(f'rig {rig.state}')
        self.counters['kernel_drops'] = self.kernel_drops()
        values['rx_buffer_bytes'] = -1 if self._rx_buffer is None else self._rx_buffer
        for key in sorted(self.counters):
            values[f'count.{key}'] = int(self.counters[key])
        foreign = self._foreign_last
        if foreign is not None and now - foreign <= FOREIGN_ALARM_HOLD:
            error.append('another node sends valve commands')
        values['age.foreign_command'] = math.inf if foreign is None else now - foreign
        if error:
            level, message = 'ERROR', '; '.join(error + warn)
        elif warn:
            level, message = 'WARN', '; '.join(warn)
        else:
            level, message = 'OK', 'ok'
        return {'level': level, 'message': message, 'values': values}

    # -- misc ---------------------------------------------------------------------------------

    @staticmethod
    def _check_axis(axis: str) -> None:
        if axis not in AXES:
            raise ValueError(f'unknown axis {axis!r}; allowed: {", ".join(AXES)}')
