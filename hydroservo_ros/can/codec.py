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

"""Bench-bus frame codec: cantools encode/decode plus end-to-end (E2E) protection.

Frame layouts come only from the DBC file (``config/bench.dbc`` or the lab's real one); this
module knows message and signal *names*, taken from the ``can_bridge`` parameter file, never
bit positions. Encoding is strict (``Message.encode(..., scaling=True, strict=True)``); every
physical value is first clipped to what the signal can carry (the DBC ``[minimum|maximum]``
intersected with the raw range of its bits) so a value is saturated, never wrapped.

E2E protection (documented in the DBC network comment too):

* Counter: an unsigned rolling counter signal (4 bits on the bench bus, 0..15) that the
  sender increments by one per frame of that identifier, wrapping to 0. The receiver accepts
  a frame whose counter moved forward by 1..``max_counter_delta`` (default 2: one lost frame
  tolerated; a jump of n > 1 means n - 1 frames were lost); a repeated counter (delta 0) or a
  larger move (stale, replayed or out of sequence frame) is dropped. The reference stays, so
  one stray frame costs no good frame; a frame that follows the dropped one in sequence
  resynchronises. ``max_counter_delta`` must stay below half the counter range.
* Age check (frame period from the DBC ``GenMsgCycleTime``): a counter of m values cannot
  tell a fresh frame from one m frames older, so a frame that arrives more than
  ``(m - max_counter_delta)`` cycle periods after the last accepted frame of its identifier
  (28 ms for the 4-bit counter, window 2 and the 2 ms frames of the bench bus) is not
  trusted on its counter: it is dropped (``COUNTER_RESYNC``) and becomes the candidate
  reference; the next frame in sequence with it (+1, within the same age limit) is accepted.
  This rejects a stale frame whose counter wrapped into the acceptance window after a gap.
  Times are the frames' receive timestamps (``timestamp`` argument of
  :meth:`FrameCodec.decode`, else ``can.Message.timestamp``); without a cycle time or a
  timestamp there is no age check, nor with ``e2e.age_check`` off. The first frame after
  start or :meth:`FrameCodec.reset_counters` has no reference and is accepted.
* Residual risk: a frame delayed by 14 or 15 periods *while the stream goes on* aliases a
  fresh counter (+2 or +1) and cannot be told apart by a 4-bit counter; CAN itself does not
  store and forward frames, so this needs a gateway or a replay. Closing it needs a wider
  counter, which the full 8-byte sensor frames of the bench bus have no room for.
* Checksum: an 8-bit unsigned signal that must occupy one whole payload byte. With the
  default ``crc8_sae_j1850`` it is CRC-8/SAE-J1850 (polynomial 0x1D, init 0xFF, no
  reflection, final XOR 0xFF; check value of b'123456789' is 0x4B); ``sum_complement`` is
  ``0xFF - (sum of bytes mod 256)``. Either is computed over the identifier as two bytes,
  little endian (``id & 0xFF, id >> 8``; when ``checksum_includes_frame_id``), followed by
  every other payload byte of the cantools-encoded frame in ascending order. Which byte the
  checksum occupies is found with cantools as well (encode with the checksum at 0 and at 255
  and compare), so there is no hand-written bit packing anywhere.

Units are SI throughout: m, Pa absolute, N, s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
import math
from pathlib import Path
from typing import Callable, Mapping

import can
import cantools
from cantools.database.can import Database
from cantools.database.can import Message as DbcMessage
from cantools.database.can import Signal

from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.params import param, ParameterError

#: Sensor quantities of one axis carried on the bus (the pump pressure is shared).
AXIS_QUANTITIES: tuple[str, ...] = ('position', 'pressure_bottom', 'pressure_rod',
                                    'load_force')
#: Checksum algorithms implemented by :func:`checksum_function`.
CHECKSUM_ALGORITHMS: tuple[str, ...] = ('crc8_sae_j1850', 'sum_complement')


# --------------------------------------------------------------------------------------------
# Checksums
# --------------------------------------------------------------------------------------------

def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_J1850 = _crc8_table(0x1D)


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, not reflected, final XOR 0xFF.

    Args:
        data: Bytes to protect.

    Returns:
        The CRC in 0..255 (0x4B for b'123456789').
    """
    crc = 0xFF
    for byte in data:
        crc = _CRC8_J1850[crc ^ byte]
    return crc ^ 0xFF


def sum_complement(data: bytes) -> int:
    """One's complement of the byte sum: ``0xFF - (sum(data) mod 256)``."""
    return 0xFF - (sum(data) & 0xFF)


def checksum_function(name: str) -> Callable[[bytes], int]:
    """Return the checksum function called ``name`` (one of :data:`CHECKSUM_ALGORITHMS`)."""
    if name == 'crc8_sae_j1850':
        return crc8_sae_j1850
    if name == 'sum_complement':
        return sum_complement
    raise ParameterError(f'checksum algorithm {name!r} not allowed; allowed values: '
                         f'{", ".join(CHECKSUM_ALGORITHMS)}')


# --------------------------------------------------------------------------------------------
# Parameters: E2E settings and the signal mapping (groups of the can_bridge parameter file)
# --------------------------------------------------------------------------------------------

def _ref(message: str, signal: str) -> SignalRef:
    return SignalRef(message=message, signal=signal)


@dataclass(frozen=True)
class SignalRef:
    """One DBC signal, by message name and signal name."""

    message: str = param('', '-', 'DBC', 'DBC message name')
    signal: str = param('', '-', 'DBC', 'DBC signal name inside that message')


@dataclass(frozen=True)
class AxisMapping:
    """Signals of one axis: the valve command sent and the sensors received."""

    command: SignalRef = field(default_factory=SignalRef)
    position: SignalRef = field(default_factory=SignalRef)
    pressure_bottom: SignalRef = field(default_factory=SignalRef)
    pressure_rod: SignalRef = field(default_factory=SignalRef)
    load_force: SignalRef = field(default_factory=SignalRef)

    def sensors(self) -> dict[str, SignalRef]:
        """Return ``{quantity: SignalRef}`` for the quantities of :data:`AXIS_QUANTITIES`."""
        return {q: getattr(self, q) for q in AXIS_QUANTITIES}


def _compression_mapping() -> AxisMapping:
    return AxisMapping(command=_ref('ValveCmdCompression', 'ValvePwmCompression'),
                       position=_ref('AxisCompression', 'CompressionPosition'),
                       pressure_bottom=_ref('AxisCompression', 'CompressionBottomPressure'),
                       pressure_rod=_ref('AxisCompression', 'CompressionRodPressure'),
                       load_force=_ref('LoadsPump', 'CompressionLoadForce'))


def _traction_mapping() -> AxisMapping:
    return AxisMapping(command=_ref('ValveCmdTraction', 'ValvePwmTraction'),
                       position=_ref('AxisTraction', 'TractionPosition'),
                       pressure_bottom=_ref('AxisTraction', 'TractionBottomPressure'),
                       pressure_rod=_ref('AxisTraction', 'TractionRodPressure'),
                       load_force=_ref('LoadsPump', 'TractionLoadForce'))


@dataclass(frozen=True)
class StatusMapping:
    """The rig's status / heartbeat frame."""

    message: str = param('RigStatus', '-', 'DBC', 'DBC name of the rig status frame')
    state_signal: str = param('RigState', '-', 'DBC',
                              'state enum signal (VAL_ table, e.g. OK/FAULT/ESTOP)')
    error_code_signal: str = param('RigErrorCode', '-', 'DBC', 'error code signal')


@dataclass(frozen=True)
class BusMapping:
    """Signal-to-quantity mapping of the bench bus (only names; layouts are in the DBC)."""

    compression: AxisMapping = field(default_factory=_compression_mapping)
    traction: AxisMapping = field(default_factory=_traction_mapping)
    pump_pressure: SignalRef = field(
        default_factory=lambda: _ref('LoadsPump', 'PumpPressure'))
    status: StatusMapping = field(default_factory=StatusMapping)

    def axis(self, name: str) -> AxisMapping:
        """Return the mapping of axis ``name`` (one of :data:`AXES`)."""
        if name not in AXES:
            raise ParameterError(f'unknown axis {name!r}; allowed: {", ".join(AXES)}')
        return getattr(self, name)

    def command_messages(self) -> dict[str, SignalRef]:
        """Return ``{axis: command SignalRef}``."""
        return {a: self.axis(a).command for a in AXES}

    def sensor_signals(self) -> dict[str, list[tuple[str, str | None, str]]]:
        """Return ``{message: [(signal, axis or None for the pump, quantity), ...]}``."""
        out: dict[str, list[tuple[str, str | None, str]]] = {}
        for a in AXES:
            for q, ref in self.axis(a).sensors().items():
                out.setdefault(ref.message, []).append((ref.signal, a, q))
        out.setdefault(self.pump_pressure.message, []).append(
            (self.pump_pressure.signal, None, 'pressure_pump'))
        return out

    def used_messages(self) -> list[str]:
        """Names of every message the mapping uses (commands, sensors, status)."""
        names = [r.message for r in self.command_messages().values()]
        names += list(self.sensor_signals())
        names.append(self.status.message)
        return list(dict.fromkeys(names))

    def check_against(self, db: Database, e2e: E2EParams) -> None:
        """Check that every message and signal exists in ``db`` and suits its role.

        Raises:
            ParameterError: naming the parameter, its value and the allowed values.
        """
        def message(key: str, name: str) -> DbcMessage:
            try:
                return db.get_message_by_name(name)
            except KeyError:
                allowed = ', '.join(sorted(m.name for m in db.messages))
                raise ParameterError(f'parameter {key} = {name!r}: no such message in the DBC; '
                                     f'allowed values: {allowed}') from None

        def signal(key: str, ref: SignalRef) -> Signal:
            msg = message(key + '.message', ref.message)
            try:
                return msg.get_signal_by_name(ref.signal)
            except KeyError:
                allowed = ', '.join(s.name for s in msg.signals)
                raise ParameterError(f'parameter {key}.signal = {ref.signal!r}: no such signal '
                                     f'in message {ref.message!r}; allowed values: '
                                     f'{allowed}') from None

        reserved = {e2e.counter_signal, e2e.checksum_signal} - {''}
        seen: dict[tuple[str, str], str] = {}

        def check(key: str, ref: SignalRef) -> None:
            sig = signal(key, ref)
            if sig.name in reserved:
                raise ParameterError(f'parameter {key}.signal = {ref.signal!r} is an E2E signal '
                                     f'(counter/checksum), not a data signal')
            if sig.is_multiplexer or sig.multiplexer_ids:
                raise ParameterError(f'parameter {key}.signal = {ref.signal!r}: multiplexed '
                                     f'signals are not supported')
            if (ref.message, ref.signal) in seen:
                raise ParameterError(f'parameter {key} = {ref.message}.{ref.signal} is '
                                     f'already mapped by {seen[(ref.message, ref.signal)]}')
            seen[(ref.message, ref.signal)] = key

        command_msgs = set()
        for a in AXES:
            m = self.axis(a)
            check(f'mapping.{a}.command', m.command)
            command_msgs.add(m.command.message)
            for q, ref in m.sensors().items():
                check(f'mapping.{a}.{q}', ref)
        check('mapping.pump_pressure', self.pump_pressure)
        for name in self.sensor_signals():
            if name in command_msgs:
                raise ParameterError(f'message {name!r} is mapped both as a valve command and '
                                     f'as a sensor frame')
        status = message('mapping.status.message', self.status.message)
        for key in ('state_signal', 'error_code_signal'):
            value = getattr(self.status, key)
            if value not in {s.name for s in status.signals}:
                allowed = ', '.join(s.name for s in status.signals)
                raise ParameterError(f'parameter mapping.status.{key} = {value!r}: no such '
                                     f'signal in message {status.name!r}; allowed values: '
                                     f'{allowed}')
        if e2e.required:
            for name in self.used_messages():
                msg = db.get_message_by_name(name)
                names = {s.name for s in msg.signals}
                for key in ('counter_signal', 'checksum_signal'):
                    value = getattr(e2e, key)
                    if value == '' or value not in names:
                        raise ParameterError(
                            f'parameter e2e.{key} = {value!r}: message {name!r} has no such '
                            f'signal but e2e.required is true; signals of {name!r}: '
                            f'{", ".join(sorted(names))}')


@dataclass(frozen=True)
class E2EParams:
    """End-to-end protection settings (signal names come from the DBC)."""

    counter_signal: str = param('Counter', '-', 'DBC',
                                'name of the rolling counter signal in every frame; "" = none')
    checksum_signal: str = param('Checksum', '-', 'DBC',
                                 'name of the 8-bit checksum signal in every frame; "" = none')
    checksum_algorithm: str = param('crc8_sae_j1850', '-', 'DBC comment', 'checksum algorithm',
                                    choices=CHECKSUM_ALGORITHMS)
    checksum_includes_frame_id: bool = param(True, '-', 'DBC comment',
                                             'prefix the checksum data with the id (2 bytes LE)')
    max_counter_delta: int = param(2, '-', 'assumed (2 ms frames: one lost frame)',
                                   'largest accepted forward counter step (lost frames + 1); '
                                   'below half the counter range', low=1, high=127)
    required: bool = param(True, '-', 'assumed',
                           'every mapped message must carry the counter and checksum signals')
    age_check: bool = param(True, '-', 'assumed', 'distrust the counter after a gap of '
                            '(counter values - max_counter_delta) cycle periods; off only for '
                            'a rig stepped slower than real time (tests)')


# --------------------------------------------------------------------------------------------
# Typed results
# --------------------------------------------------------------------------------------------

class FrameStatus(enum.Enum):
    """Outcome of decoding one received CAN frame."""

    OK = 'ok'
    UNKNOWN_ID = 'unknown_id'
    BAD_DLC = 'bad_dlc'
    BAD_CHECKSUM = 'bad_checksum'
    COUNTER_REPEATED = 'counter_repeated'
    COUNTER_STALE = 'counter_stale'
    COUNTER_RESYNC = 'counter_resync'
    DECODE_ERROR = 'decode_error'
    ERROR_FRAME = 'error_frame'
    REMOTE_FRAME = 'remote_frame'


@dataclass(frozen=True)
class DecodedFrame:
    """Result of :meth:`FrameCodec.decode`.

    Attributes:
        status: OK or the reason the frame was dropped.
        frame_id: Arbitration id of the frame.
        message: DBC message name (None for unknown ids and error frames).
        signals: Physical values of every signal (numeric, SI as in the DBC), empty unless OK.
        choices: ``{signal: choice name}`` for signals with a VAL_ table, empty unless OK.
        counter: Received counter value (None without counter signal or if not decoded).
        lost: Frames missed before this one according to the counter (0 if in sequence).
        detail: Human-readable reason for a dropped frame.
    """

    status: FrameStatus
    frame_id: int
    message: str | None = None
    signals: Mapping[str, float] = field(default_factory=dict)
    choices: Mapping[str, str] = field(default_factory=dict)
    counter: int | None = None
    lost: int = 0
    detail: str = ''

    @property
    def ok(self) -> bool:
        """True if the frame passed every check and may be used."""
        return self.status is FrameStatus.OK


@dataclass(frozen=True)
class EncodedFrame:
    """Result of :meth:`FrameCodec.encode`.

    Attributes:
        message: DBC message name.
        frame_id: Arbitration id.
        is_extended_id: True for a 29-bit id.
        data: Payload, exactly the DBC length.
        counter: Counter value written (None without counter signal).
        clipped: Names of the signals whose value was saturated to the signal's range.
    """

    message: str
    frame_id: int
    is_extended_id: bool
    data: bytes
    counter: int | None = None
    clipped: tuple[str, ...] = ()

    def to_can(self) -> can.Message:
        """Return the frame as a python-can message (timestamp 0, set by the bus)."""
        return can.Message(arbitration_id=self.frame_id, is_extended_id=self.is_extended_id,
                           data=self.data, dlc=len(self.data), is_rx=False)


@dataclass(frozen=True)
class _E2ELayout:
    counter: Signal | None
    modulus: int
    checksum: Signal | None
    checksum_byte: int | None
    period: float | None = None     # s, GenMsgCycleTime; None: no age check


# --------------------------------------------------------------------------------------------
# Codec
# --------------------------------------------------------------------------------------------

def signal_range(sig: Signal) -> tuple[float, float]:
    """Physical range a signal can carry: DBC [minimum|maximum] within its raw range.

    Args:
        sig: cantools signal.

    Returns:
        ``(low, high)`` in the signal's unit.
    """
    if sig.is_float:
        low, high = -math.inf, math.inf
    else:
        if sig.is_signed:
            raw_lo, raw_hi = -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
        else:
            raw_lo, raw_hi = 0, (1 << sig.length) - 1
        a = float(sig.conversion.raw_to_scaled(raw_lo, decode_choices=False))
        b = float(sig.conversion.raw_to_scaled(raw_hi, decode_choices=False))
        low, high = min(a, b), max(a, b)
    if sig.minimum is not None:
        low = max(low, float(sig.minimum))
    if sig.maximum is not None:
        high = min(high, float(sig.maximum))
    return low, high


def load_database(path: str | Path) -> Database:
    """Load a DBC (or other cantools format) file strictly.

    Raises:
        ParameterError: if the file is missing or not a valid CAN database.
    """
    try:
        db = cantools.database.load_file(str(path), strict=True)
    except FileNotFoundError:
        raise ParameterError(f'parameter dbc_file = {str(path)!r}: file not found') from None
    except Exception as exc:  # noqa: BLE001 - cantools raises many parse error types
        raise ParameterError(f'parameter dbc_file = {str(path)!r}: cannot load: {exc}') from exc
    if not isinstance(db, Database):
        raise ParameterError(f'parameter dbc_file = {str(path)!r} is not a CAN database')
    return db


class FrameCodec:
    """Encode and decode frames of one CAN database with counter and checksum handling.

    The codec keeps a transmit counter and a receive counter reference per message; it is
    not thread-safe (callers serialise encode and decode calls respectively).

    Args:
        db: cantools CAN database.
        e2e: E2E settings (signal names, algorithm).
    """

    def __init__(self, db: Database, e2e: E2EParams | None = None) -> None:
        self.db = db
        self.e2e = e2e or E2EParams()
        self._checksum_fn = checksum_function(self.e2e.checksum_algorithm)
        self._layouts: dict[str, _E2ELayout] = {}
        self._tx_counter: dict[str, int] = {}
        self._rx_counter: dict[str, int] = {}
        self._rx_time: dict[str, float | None] = {}
        self._rx_pending: dict[str, tuple[int, float | None]] = {}
        self._ranges: dict[tuple[str, str], tuple[float, float]] = {}

    @classmethod
    def from_file(cls, path: str | Path, e2e: E2EParams | None = None) -> FrameCodec:
        """Load the database at ``path`` and build a codec for it."""
        return cls(load_database(path), e2e)

    # -- lookup -------------------------------------------------------------------------------

    def message(self, name: str) -> DbcMessage:
        """Return the DBC message called ``name``.

        Raises:
            KeyError: naming the message and the known ones.
        """
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            known = ', '.join(sorted(m.name for m in self.db.messages))
            raise KeyError(f'no message {name!r} in the DBC; known: {known}') from None

    def frame_id(self, name: str) -> int:
        """Arbitration id of message ``name``."""
        return self.message(name).frame_id

    def lookup(self, msg: can.Message) -> DbcMessage | None:
        """DBC message for a received frame, or None if its id is unknown."""
        try:
            dbc = self.db.get_message_by_frame_id(msg.arbitration_id,
                                                  force_extended_id=msg.is_extended_id)
        except KeyError:
            return None
        if dbc.is_extended_frame != msg.is_extended_id:
            return None
        return dbc

    def signal_range(self, message: str, signal: str) -> tuple[float, float]:
        """Physical range of ``signal`` in ``message`` (see :func:`signal_range`)."""
        key = (message, signal)
        if key not in self._ranges:
            self._ranges[key] = signal_range(self.message(message).get_signal_by_name(signal))
        return self._ranges[key]

    def layout(self, name: str) -> _E2ELayout:
        """E2E layout of message ``name`` (counter signal, modulus, checksum byte).

        Raises:
            ParameterError: if the counter or checksum signal has an unusable definition.
        """
        if name in self._layouts:
            return self._layouts[name]
        dbc = self.message(name)
        names = {s.name: s for s in dbc.signals}
        counter = names.get(self.e2e.counter_signal) if self.e2e.counter_signal else None
        checksum = names.get(self.e2e.checksum_signal) if self.e2e.checksum_signal else None
        modulus = 0
        for sig, what in ((counter, 'counter'), (checksum, 'checksum')):
            if sig is None:
                continue
            if (sig.is_float or sig.is_signed or sig.scale != 1 or sig.offset != 0
                    or sig.is_multiplexer or sig.multiplexer_ids):
                raise ParameterError(f'{what} signal {name}.{sig.name} must be an unsigned '
                                     f'integer with scale 1 and offset 0')
        if counter is not None:
            modulus = 1 << counter.length
            if counter.maximum is not None and counter.maximum + 1 < modulus:
                modulus = int(counter.maximum) + 1
            if modulus < 4:
                raise ParameterError(f'counter signal {name}.{counter.name} needs at least 4 '
                                     f'values')
            if self.e2e.max_counter_delta > modulus // 2 - 1:
                raise ParameterError(
                    f'parameter e2e.max_counter_delta = {self.e2e.max_counter_delta!r} is too '
                    f'large for the {modulus}-value counter of {name}: at most '
                    f'{modulus // 2 - 1} (below half the counter range)')
        checksum_byte = None
        if checksum is not None:
            if checksum.length != 8:
                raise ParameterError(f'checksum signal {name}.{checksum.name} must be 8 bits '
                                     f'long, not {checksum.length}')
            base = {s.name: 0 for s in dbc.signals}
            zero = dbc.encode(base, scaling=False, padding=False, strict=False)
            ones = dbc.encode({**base, checksum.name: 0xFF}, scaling=False, padding=False,
                              strict=False)
            diff = [i for i, (x, y) in enumerate(zip(zero, ones)) if x != y]
            if len(diff) != 1 or zero[diff[0]] ^ ones[diff[0]] != 0xFF:
                raise ParameterError(f'checksum signal {name}.{checksum.name} must occupy one '
                                     f'whole payload byte')
            checksum_byte = diff[0]
        period = dbc.cycle_time / 1000.0 if dbc.cycle_time else None
        layout = _E2ELayout(counter, modulus, checksum, checksum_byte, period)
        self._layouts[name] = layout
        return layout

    # -- checksum -----------------------------------------------------------------------------

    def compute_checksum(self, name: str, data: bytes) -> int | None:
        """Checksum of payload ``data`` of message ``name`` (None if it has no checksum)."""
        layout = self.layout(name)
        if layout.checksum_byte is None:
            return None
        dbc = self.message(name)
        prefix = b''
        if self.e2e.checksum_includes_frame_id:
            prefix = bytes((dbc.frame_id & 0xFF, (dbc.frame_id >> 8) & 0xFF))
        body = bytes(b for i, b in enumerate(data) if i != layout.checksum_byte)
        return self._checksum_fn(prefix + body)

    # -- encode -------------------------------------------------------------------------------

    def encode(self, name: str, values: Mapping[str, float | str],
               counter: int | None = None) -> EncodedFrame:
        """Encode message ``name`` with counter and checksum.

        Numeric values are clipped to :meth:`signal_range` first (saturated, never
        wrapped); strings are choice names of a VAL_ table. Signals not given take their
        DBC initial value (GenSigStartValue) or 0, clipped into range. The counter and
        checksum signals are filled in by the codec.

        Args:
            name: DBC message name.
            values: ``{signal name: physical value or choice name}``.
            counter: Counter value to send; None uses and advances the codec's own counter.

        Returns:
            The encoded frame.

        Raises:
            KeyError: for an unknown message.
            ValueError: for an unknown signal, a non-finite value or an unknown choice.
        """
        dbc = self.message(name)
        layout = self.layout(name)
        e2e_names = {s.name for s in (layout.counter, layout.checksum) if s is not None}
        known = {s.name for s in dbc.signals}
        extra = sorted(set(values) - known)
        if extra:
            raise ValueError(f'message {name!r} has no signal(s) {", ".join(extra)}; '
                             f'signals: {", ".join(sorted(known))}')
        bad = sorted(set(values) & e2e_names)
        if bad:
            raise ValueError(f'signal(s) {", ".join(bad)} of {name!r} are set by the codec')
        data: dict[str, float | str] = {}
        clipped = []
        for sig in dbc.signals:
            if sig.name in e2e_names:
                data[sig.name] = 0
                continue
            value = values.get(sig.name)
            if value is None:
                value = sig.initial if isinstance(sig.initial, (int, float)) else 0.0
            if isinstance(value, str):
                if not sig.choices or value not in {str(c) for c in sig.choices.values()}:
                    allowed = ', '.join(str(c) for c in (sig.choices or {}).values())
                    raise ValueError(f'signal {name}.{sig.name} = {value!r} is not a choice; '
                                     f'allowed values: {allowed or "none (numeric signal)"}')
                data[sig.name] = value
                continue
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'signal {name}.{sig.name} = {value!r} is not finite')
            low, high = self.signal_range(name, sig.name)
            if value < low or value > high:
                clipped.append(sig.name)
                value = min(max(value, low), high)
            data[sig.name] = value
        sent_counter = None
        if layout.counter is not None:
            if counter is None:
                counter = self._tx_counter.get(name, 0)
                self._tx_counter[name] = (counter + 1) % layout.modulus
            sent_counter = int(counter) % layout.modulus
            data[layout.counter.name] = sent_counter
        payload = dbc.encode(data, scaling=True, padding=False, strict=True)
        if layout.checksum is not None:
            # same values, already checked by the strict pass; only the checksum (0..255) is new
            data[layout.checksum.name] = self.compute_checksum(name, payload)
            payload = dbc.encode(data, scaling=True, padding=False, strict=False)
        return EncodedFrame(name, dbc.frame_id, dbc.is_extended_frame, bytes(payload),
                            sent_counter, tuple(clipped))

    # -- decode -------------------------------------------------------------------------------

    def max_gap(self, name: str) -> float | None:
        """Longest gap [s] after which a counter of ``name`` is still trusted (None: no check).

        ``(counter values - max_counter_delta)`` cycle periods: beyond it a stale frame's
        counter can have wrapped into the acceptance window.
        """
        layout = self.layout(name)
        if layout.counter is None or layout.period is None or not self.e2e.age_check:
            return None
        return (layout.modulus - self.e2e.max_counter_delta) * layout.period

    def decode(self, msg: can.Message, check_counter: bool = True,
               timestamp: float | None = None) -> DecodedFrame:
        """Decode and check one received frame; never raises for bad frames.

        Checks, in order: error/remote frame, known id, DLC equal to the DBC length,
        cantools decode, checksum, counter and age (only when ``check_counter``; updates the
        counter reference of that message).

        Args:
            msg: Received python-can message.
            check_counter: Verify and track the rolling counter.
            timestamp: Receive time [s] for the age check; None: ``msg.timestamp`` (no age
                check if that is 0).

        Returns:
            A :class:`DecodedFrame` whose ``status`` says whether it may be used.
        """
        fid = msg.arbitration_id
        if msg.is_error_frame:
            return DecodedFrame(FrameStatus.ERROR_FRAME, fid, detail='error frame')
        if msg.is_remote_frame:
            return DecodedFrame(FrameStatus.REMOTE_FRAME, fid, detail='remote frame')
        dbc = self.lookup(msg)
        if dbc is None:
            return DecodedFrame(FrameStatus.UNKNOWN_ID, fid,
                                detail=f'unknown id 0x{fid:X}'
                                       f'{" (extended)" if msg.is_extended_id else ""}')
        name = dbc.name
        data = bytes(msg.data)
        if msg.dlc != dbc.length or len(data) != dbc.length:
            return DecodedFrame(FrameStatus.BAD_DLC, fid, name,
                                detail=f'DLC {msg.dlc} ({len(data)} bytes), expected '
                                       f'{dbc.length}')
        try:
            layout = self.layout(name)
            raw = dbc.decode(data, decode_choices=False, scaling=True, allow_truncated=False,
                             allow_excess=False)
        except Exception as exc:  # noqa: BLE001 - a bad frame or DBC entry must not crash
            return DecodedFrame(FrameStatus.DECODE_ERROR, fid, name, detail=str(exc))
        counter = None
        if layout.counter is not None:
            counter = int(raw[layout.counter.name])
        if layout.checksum is not None:
            expected = self.compute_checksum(name, data)
            got = int(raw[layout.checksum.name])
            if got != expected:
                return DecodedFrame(FrameStatus.BAD_CHECKSUM, fid, name, counter=counter,
                                    detail=f'checksum 0x{got:02X}, expected 0x{expected:02X}')
        lost = 0
        if counter is not None and check_counter:
            t = timestamp if timestamp is not None else (msg.timestamp or None)
            res = self._check_counter(name, fid, counter, t, layout)
            if isinstance(res, DecodedFrame):
                return res
            lost = res
        signals: dict[str, float] = {}
        choices: dict[str, str] = {}
        for sig in dbc.signals:
            value = raw[sig.name]
            signals[sig.name] = float(value)
            if sig.choices:
                choice = sig.choices.get(int(value))
                choices[sig.name] = str(choice) if choice is not None else str(int(value))
        return DecodedFrame(FrameStatus.OK, fid, name, signals, choices, counter, lost)

    def _check_counter(self, name: str, fid: int, counter: int, t: float | None,
                       layout: _E2ELayout) -> int | DecodedFrame:
        """Counter and age check; returns the lost frames, or the DecodedFrame of a drop."""
        modulus = layout.modulus
        window = min(self.e2e.max_counter_delta, modulus - 1)
        limit = self.max_gap(name)

        def too_old(since: float | None) -> bool:
            return limit is not None and t is not None and since is not None \
                and t - since > limit

        last = self._rx_counter.get(name)     # None: no reference yet, accepted
        expired = last is not None and too_old(self._rx_time.get(name))
        lost = 0
        if last is not None and not expired:
            delta = (counter - last) % modulus
            if delta == 0:
                return DecodedFrame(FrameStatus.COUNTER_REPEATED, fid, name, counter=counter,
                                    detail=f'counter {counter} repeated')
            if delta <= window:
                lost = delta - 1
                last = None                   # accepted in sequence
        if last is not None:                  # stale, out of sequence, or reference too old
            pending = self._rx_pending.get(name)
            if (pending is None or (counter - pending[0]) % modulus != 1
                    or too_old(pending[1])):
                self._rx_pending[name] = (counter, t)
                if expired:
                    return DecodedFrame(FrameStatus.COUNTER_RESYNC, fid, name,
                                        counter=counter,
                                        detail=f'counter {counter}: last accepted frame too '
                                               f'old ({t - self._rx_time[name]:.4f} s > '
                                               f'{limit:g} s), resynchronising')
                return DecodedFrame(FrameStatus.COUNTER_STALE, fid, name, counter=counter,
                                    detail=f'counter {counter} after {last} (stale or out '
                                           f'of sequence)')
        self._rx_counter[name] = counter
        self._rx_time[name] = t
        self._rx_pending.pop(name, None)
        return lost

    def reset_counters(self) -> None:
        """Forget the receive counter references (after a reconnect); keep transmit ones."""
        self._rx_counter.clear()
        self._rx_time.clear()
        self._rx_pending.clear()
