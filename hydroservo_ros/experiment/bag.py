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

"""Write a :class:`RunRecord` as a rosbag2 bag and read any bench bag back into one.

The bag holds the topics of :mod:`hydroservo_ros.topics`, stamped with the simulated time
(header stamps and bag timestamps alike, starting at the record's first sample, no epoch
offset), so ``ros2 bag play`` replays a simulated run exactly as the rig would have published
it:

* per axis and per tick: position, both chamber pressures, load cell (sensor-data QoS: best
  effort, keep last 5), reference and valve command (the same QoS, as the nodes publish
  them);
* /pump/pressure once per tick, from the first axis' measurement;
* /diagnostics at 1 Hz: one status per axis, ERROR 'controller fault' when the fault flag was
  set during the second just ended, else OK;
* /hydroservo/config once at the start, transient-local ("latched") so that ``ros2 bag play``
  re-latches it: YAML of the run configuration and the package version (:func:`config_yaml`).

Writing serialises each topic's messages at once with numpy from a CDR template that rosbags
itself serialised (and that is checked against rosbags for the first message), which is what
makes a 20 s, 1 kHz, two-axis run (~260 000 messages) take about a second instead of ten.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import re
from typing import Any, Callable, Mapping

import hydroservo_ros
from hydroservo_ros import messages, topics
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
from hydroservo_ros.model.measurement import AXES
import numpy as np
import yaml

#: Storage plugins accepted by :func:`write_bag`.
STORAGES = ('mcap', 'sqlite3')

#: Header frame ids written by :func:`write_bag`.
FRAME_PUMP = 'pump'


def frame_pressure_bottom(axis: str) -> str:
    """Frame id of the bottom chamber pressure of ``axis``."""
    return f'{axis}/bottom_chamber'


def frame_pressure_rod(axis: str) -> str:
    """Frame id of the rod chamber pressure of ``axis``."""
    return f'{axis}/rod_chamber'


def frame_load_cell(axis: str) -> str:
    """Frame id of the load cell of ``axis``."""
    return f'{axis}/load_cell'


#: Period of the /diagnostics messages [s].
DIAGNOSTICS_PERIOD = 1.0
#: Key of the package version in the config YAML.
VERSION_KEY = 'hydroservo_ros_version'
#: Key, in a recorder bag's metadata custom_data, of the per-topic counts of the messages DDS
#: reported lost before they reached the recorder (YAML mapping topic -> count).
LOST_KEY = 'hydroservo_lost_in_transport'

_NS = 1_000_000_000
_POSITION_RE = re.compile(r'^/([^/]+)/position$')


class BagError(ValueError):
    """A bag cannot be read or written; the message names the path and what is wrong."""


# -- QoS -----------------------------------------------------------------------------------
def _qos(reliable: bool, depth: int, transient_local: bool = False) -> Any:
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    infinite = QosTime(9223372036, 854775807)  # RMW_DURATION_INFINITE, as rosbag2 records it
    return Qos(
        history=QosHistory.KEEP_LAST, depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                    else QosDurability.VOLATILE),
        deadline=infinite, lifespan=infinite, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)


def sensor_qos() -> Any:
    """Return the rosbags Qos of the sensors, references and valve commands (best effort, 5)."""
    return _qos(reliable=False, depth=5)


def diagnostics_qos() -> Any:
    """Return the rosbags Qos of /diagnostics: reliable, depth 10."""
    return _qos(reliable=True, depth=10)


def latched_qos() -> Any:
    """Return the rosbags Qos of /hydroservo/config: reliable, transient local, depth 1."""
    return _qos(reliable=True, depth=1, transient_local=True)


# -- config topic ----------------------------------------------------------------------------
def _plain(value: Any) -> Any:
    """``value`` as plain YAML data (numpy scalars and arrays, tuples, paths converted)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def config_yaml(record: RunRecord) -> str:
    """Text of the /hydroservo/config message of ``record``.

    A YAML mapping with the package version, the control period [s], the controller of each
    axis and the run configuration (``record.config``) under ``config``.
    """
    doc = {
        VERSION_KEY: hydroservo_ros.__version__,
        'control_period': float(record.control_period),
        'controllers': {name: str(axis.controller) for name, axis in record.axes.items()},
        'config': _plain(record.config),
    }
    return yaml.safe_dump(doc, sort_keys=False)


@dataclass
class BagConfig:
    """Content of a /hydroservo/config message.

    Attributes:
        config: The run configuration.
        version: Package version that wrote it, '' if unknown.
        control_period: Control period [s], None if unknown.
        controllers: Controller name per axis.
    """

    config: dict[str, Any]
    version: str = ''
    control_period: float | None = None
    controllers: dict[str, str] | None = None


def parse_config_yaml(text: str) -> BagConfig:
    """Parse a /hydroservo/config text written by :func:`config_yaml`.

    A plain YAML mapping without the ``config`` key (e.g. published by another tool) is taken
    as the configuration itself.

    Raises:
        ValueError: the text is not YAML or not a mapping.
    """
    doc = yaml.safe_load(text)
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise ValueError(f'expected a YAML mapping, got {type(doc).__name__}')
    version = str(doc.get(VERSION_KEY, ''))
    if isinstance(doc.get('config'), dict):
        period = doc.get('control_period')
        controllers = doc.get('controllers')
        return BagConfig(
            config=doc['config'], version=version,
            control_period=float(period) if isinstance(period, (int, float)) else None,
            controllers=({str(k): str(v) for k, v in controllers.items()}
                         if isinstance(controllers, dict) else None))
    config = {k: v for k, v in doc.items() if k != VERSION_KEY}
    return BagConfig(config=config, version=version)


def merge_configs(configs: list[BagConfig]) -> BagConfig:
    """Merge the /hydroservo/config messages of a bag, later ones winning per key.

    A lockstep bag holds one message; a ``ros2 bag record`` bag holds one per node (each with
    its own section under ``config``), so the sections are merged.
    """
    merged = BagConfig(config={})
    for cfg in configs:
        merged.config.update(cfg.config)
        merged.version = cfg.version or merged.version
        if cfg.control_period is not None:
            merged.control_period = cfg.control_period
        if cfg.controllers:
            merged.controllers = {**(merged.controllers or {}), **cfg.controllers}
    return merged


# -- vectorised CDR ----------------------------------------------------------------------------
_SENTINEL = {'<i4': 0x01010101, '<u4': 0x01010101,
             '<f8': float(np.frombuffer(b'\x01' * 8, dtype='<f8')[0])}


class _CdrTemplate:
    """Fixed byte layout of one message shape, to (de)serialise many messages with numpy.

    The template is rosbags' own serialisation of a message whose varying fields are zero;
    each varying field's byte offset is found by serialising the message again with that
    field set to a value whose bytes are all non-zero, and diffing. Strings and array lengths
    are part of the shape and must not vary.
    """

    def __init__(self, typestore: Any, msgtype: str, make: Callable[[dict[str, Any]], Any],
                 fields: Mapping[str, str]) -> None:
        """Probe the layout.

        Args:
            typestore: rosbags typestore.
            msgtype: Message type name.
            make: Builds a message from a dict of field values (keys of ``fields``).
            fields: Varying fields and their numpy dtype ('<i4', '<u4' or '<f8').

        Raises:
            RuntimeError: the layout is not fixed (a field's bytes could not be located).
        """
        self.msgtype = msgtype
        self.make = make
        self.typestore = typestore
        zero = {name: (0.0 if dtype == '<f8' else 0) for name, dtype in fields.items()}
        self.template = np.frombuffer(typestore.serialize_cdr(make(zero), msgtype), np.uint8)
        self.size = self.template.size
        self.fields: dict[str, tuple[int, np.dtype]] = {}
        self.mask = np.ones(self.size, dtype=bool)
        for name, dtype in fields.items():
            probe = dict(zero)
            probe[name] = _SENTINEL[dtype]
            other = np.frombuffer(typestore.serialize_cdr(make(probe), msgtype), np.uint8)
            diff = (np.flatnonzero(other != self.template) if other.size == self.size
                    else np.zeros(0, dtype=np.intp))
            width = np.dtype(dtype).itemsize
            if diff.size != width or diff[-1] - diff[0] + 1 != width:
                raise RuntimeError(f'cannot locate field {name!r} of {msgtype} in its CDR')
            self.fields[name] = (int(diff[0]), np.dtype(dtype))
            self.mask[diff[0]:diff[0] + width] = False

    def serialize(self, columns: Mapping[str, np.ndarray]) -> list[bytes]:
        """CDR bytes of n messages whose varying fields are ``columns`` (arrays of length n).

        Raises:
            RuntimeError: the first message differs from rosbags' serialisation of it.
        """
        columns = {k: np.asarray(v) for k, v in columns.items()}
        n = len(next(iter(columns.values())))
        buf = np.tile(self.template, (n, 1))
        for name, (offset, dtype) in self.fields.items():
            col = np.ascontiguousarray(columns[name], dtype=dtype)
            buf[:, offset:offset + dtype.itemsize] = col.view(np.uint8).reshape(n, -1)
        raw = buf.tobytes()
        size = self.size
        out = [raw[i:i + size] for i in range(0, n * size, size)]
        if n:
            first = {name: columns[name][0].item() for name in self.fields}
            if self.typestore.serialize_cdr(self.make(first), self.msgtype) != out[0]:
                raise RuntimeError(f'vectorised CDR of {self.msgtype} differs from rosbags')
        return out

    def deserialize(self, raws: list[bytes]) -> dict[str, np.ndarray] | None:
        """Varying fields of messages of this exact shape, or None if any differs in shape."""
        if not raws or any(len(r) != self.size for r in raws):
            return None
        buf = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), self.size)
        if not np.array_equal(buf[:, self.mask],
                              np.broadcast_to(self.template[self.mask],
                                              (len(raws), int(self.mask.sum())))):
            return None
        return {name: np.ascontiguousarray(buf[:, off:off + dt.itemsize]).view(dt).ravel()
                for name, (off, dt) in self.fields.items()}


def _split_ns(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sec, nanosec = np.divmod(t_ns, _NS)
    return sec.astype(np.int32), nanosec.astype(np.uint32)


def _stamp(values: Mapping[str, Any]) -> tuple[int, int]:
    return int(values['sec']), int(values['nanosec'])


# -- the templates of the topic table ------------------------------------------------------
def _joint_state_template(ts: Any, types: messages.MessageTypes, name: list[str],
                          frame_id: str, with_velocity: bool) -> _CdrTemplate:
    fields = {'sec': '<i4', 'nanosec': '<u4', 'position': '<f8'}
    if with_velocity:
        fields['velocity'] = '<f8'

    def make(v: Mapping[str, Any]) -> Any:
        return types.joint_state(_stamp(v), name, [v['position']],
                                 [v['velocity']] if with_velocity else None, frame_id)
    return _CdrTemplate(ts, topics.JOINT_STATE, make, fields)


def _fluid_pressure_template(ts: Any, types: messages.MessageTypes,
                             frame_id: str) -> _CdrTemplate:
    def make(v: Mapping[str, Any]) -> Any:
        return types.fluid_pressure(_stamp(v), v['pressure'], frame_id, v['variance'])
    return _CdrTemplate(ts, topics.FLUID_PRESSURE, make,
                        {'sec': '<i4', 'nanosec': '<u4', 'pressure': '<f8', 'variance': '<f8'})


def _wrench_template(ts: Any, types: messages.MessageTypes, frame_id: str) -> _CdrTemplate:
    vector3 = types.get(messages.VECTOR3)
    wrench = types.get(messages.WRENCH)
    stamped = types.get(topics.WRENCH_STAMPED)

    def make(v: Mapping[str, Any]) -> Any:
        return stamped(header=types.header(_stamp(v), frame_id), wrench=wrench(
            force=vector3(x=float(v['fx']), y=float(v['fy']), z=float(v['fz'])),
            torque=vector3(x=float(v['tx']), y=float(v['ty']), z=float(v['tz']))))
    fields = {'sec': '<i4', 'nanosec': '<u4'}
    fields.update(dict.fromkeys(('fx', 'fy', 'fz', 'tx', 'ty', 'tz'), '<f8'))
    return _CdrTemplate(ts, topics.WRENCH_STAMPED, make, fields)


def _command_template(ts: Any, types: messages.MessageTypes, name: list[str],
                      frame_id: str) -> _CdrTemplate:
    """/<axis>/valve_cmd: JointState with one effort (the PWM), stamped."""
    def make(v: Mapping[str, Any]) -> Any:
        return types.joint_state(_stamp(v), name, None, None, frame_id, [v['effort']])
    return _CdrTemplate(ts, topics.VALVE_COMMAND, make,
                        {'sec': '<i4', 'nanosec': '<u4', 'effort': '<f8'})


def _float64_template(ts: Any, types: messages.MessageTypes) -> _CdrTemplate:
    return _CdrTemplate(ts, topics.FLOAT64, lambda v: types.float64(v['data']),
                        {'data': '<f8'})


#: Message kinds of :func:`message_layout` besides the sensors: the valve command and the
#: reference.
COMMAND, REFERENCE = 'command', 'reference'


def message_layout(kind: str, axis: str) -> tuple[bytes, dict[str, int]]:
    """Return one bench topic's CDR message with zero fields, and its fields' byte offsets.

    The layout the bags are written with (rosbags' serialization, :class:`_CdrTemplate`), for
    the nodes' publishing of serialized messages
    (:class:`hydroservo_ros.nodes.common.SerializedMessage`).

    Args:
        kind: A sensor: 'position' (/<axis>/position), 'p1', 'p2' (the chamber pressures),
            'pump' (/pump/pressure) or 'force' (/<axis>/load_cell); or :data:`COMMAND`
            (/<axis>/valve_cmd) or :data:`REFERENCE` (/<axis>/reference).
        axis: The axis of the topic ('pump': ignored).

    Returns:
        The bytes, and the offsets of 'sec', 'nanosec' (the header stamp, int32 and uint32)
        and of the float64 fields, little-endian: 'value' (a sensor's measurement, the
        command's effort, the reference's position) and, of the reference, 'velocity'.
    """
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = messages.MessageTypes.from_typestore(ts)
    frames = {'p1': frame_pressure_bottom(axis), 'p2': frame_pressure_rod(axis),
              'pump': FRAME_PUMP}
    keys = {'sec': 'sec', 'nanosec': 'nanosec'}
    if kind in ('position', REFERENCE):
        template = _joint_state_template(ts, types, [axis], '', kind == REFERENCE)
        keys['value'] = 'position'
        if kind == REFERENCE:
            keys['velocity'] = 'velocity'
    elif kind == COMMAND:
        template, keys['value'] = _command_template(ts, types, [axis], ''), 'effort'
    elif kind == 'force':
        template, keys['value'] = _wrench_template(ts, types, frame_load_cell(axis)), 'fz'
    else:
        template = _fluid_pressure_template(ts, types, frames[kind])
        keys['value'] = 'pressure'
    offsets = {name: template.fields[key][0] for name, key in keys.items()}
    return template.template.tobytes(), offsets


# -- writing ----------------------------------------------------------------------------------
@dataclass
class _Stream:
    topic: str
    msgtype: str
    qos: Any
    stamps_ns: np.ndarray
    data: list[bytes]


def _axis_streams(ts: Any, types: messages.MessageTypes, rec: AxisRecord) -> list[_Stream]:
    axis = rec.name
    t_ns = np.rint(np.asarray(rec.t, dtype=np.float64) * 1e9).astype(np.int64)
    sec, nanosec = _split_ns(t_ns)
    n = t_ns.size
    meas = np.asarray(rec.measurement, dtype=np.float64)
    zeros = np.zeros(n)
    stamp = {'sec': sec, 'nanosec': nanosec}

    def pressure(frame: str, col: int) -> list[bytes]:
        return _fluid_pressure_template(ts, types, frame).serialize(
            {**stamp, 'pressure': meas[:, col], 'variance': zeros})

    out = [
        _Stream(topics.position(axis), topics.JOINT_STATE, sensor_qos(), t_ns,
                _joint_state_template(ts, types, [axis], '', False).serialize(
                    {**stamp, 'position': meas[:, 0]})),
        _Stream(topics.pressure_bottom(axis), topics.FLUID_PRESSURE, sensor_qos(), t_ns,
                pressure(frame_pressure_bottom(axis), 1)),
        _Stream(topics.pressure_rod(axis), topics.FLUID_PRESSURE, sensor_qos(), t_ns,
                pressure(frame_pressure_rod(axis), 2)),
        _Stream(topics.load_cell(axis), topics.WRENCH_STAMPED, sensor_qos(), t_ns,
                _wrench_template(ts, types, frame_load_cell(axis)).serialize(
                    {**stamp, 'fx': zeros, 'fy': zeros, 'fz': meas[:, 4], 'tx': zeros,
                     'ty': zeros, 'tz': zeros})),
        _Stream(topics.reference(axis), topics.JOINT_STATE, sensor_qos(), t_ns,
                _joint_state_template(ts, types, [axis], '', True).serialize(
                    {**stamp, 'position': rec.reference_position,
                     'velocity': rec.reference_velocity})),
        # The command answering sample k carries that sample's stamp (topics.VALVE_COMMAND).
        _Stream(topics.valve_cmd(axis), topics.VALVE_COMMAND, sensor_qos(), t_ns,
                _command_template(ts, types, [axis], '').serialize(
                    {**stamp, 'effort': rec.command})),
    ]
    return out


def _diagnostics_stream(ts: Any, types: messages.MessageTypes, record: RunRecord) -> _Stream:
    """One DiagnosticArray per second just ended, stamped at that second's last sample."""
    t0 = min(float(a.t[0]) for a in record.axes.values())
    t_end = max(float(a.t[-1]) for a in record.axes.values())
    n_windows = int(math.floor((t_end - t0) / DIAGNOSTICS_PERIOD + 1e-9)) + 1
    stamps: list[int] = []
    data: list[bytes] = []
    for j in range(n_windows):
        lo = t0 + j * DIAGNOSTICS_PERIOD
        hi = lo + DIAGNOSTICS_PERIOD
        statuses = []
        last = lo
        for rec in record.axes.values():
            t = np.asarray(rec.t, dtype=np.float64)
            inside = (t >= lo - 1e-12) & (t < hi - 1e-12)
            if inside.any():
                last = max(last, float(t[inside][-1]))
            faults = int(np.count_nonzero(np.asarray(rec.fault, dtype=bool)[inside]))
            statuses.append(messages.DiagnosticStatusData(
                level=messages.ERROR if faults else messages.OK,
                name=f'hydroservo_ros/{rec.name}',
                message='controller fault' if faults else 'OK', hardware_id=rec.name,
                values={'controller': str(rec.controller), 'fault_samples': str(faults)}))
        stamp_ns = messages.stamp_to_ns(last)
        stamps.append(stamp_ns)
        data.append(ts.serialize_cdr(
            types.diagnostic_array((stamp_ns // _NS, stamp_ns % _NS), statuses),
            topics.DIAGNOSTIC_ARRAY))
    return _Stream(topics.DIAGNOSTICS, topics.DIAGNOSTIC_ARRAY, diagnostics_qos(),
                   np.asarray(stamps, dtype=np.int64), data)


def _check_record(record: RunRecord) -> None:
    if not record.axes:
        raise ValueError('record has no axes')
    for name, rec in record.axes.items():
        n = len(rec.t)
        if n == 0:
            raise ValueError(f'axis {name!r} has no samples')
        for attr, shape in (('measurement', (n, 5)), ('reference_position', (n,)),
                            ('reference_velocity', (n,)), ('command', (n,)), ('fault', (n,))):
            got = np.shape(getattr(rec, attr))
            if got != shape:
                raise ValueError(f'axis {name!r}: {attr} has shape {got}, expected {shape}')


def write_bag(record: RunRecord, path: str | Path, storage: str = 'mcap') -> Path:
    """Record ``record`` as a rosbag2 bag (version 9) at ``path``.

    Args:
        record: The run; its sample times [s] become the header stamps and bag timestamps.
        path: Bag directory to create; must not exist.
        storage: 'mcap' (ROS 2 Jazzy default) or 'sqlite3'.

    Returns:
        The bag directory.

    Raises:
        BagError: ``path`` exists already.
        ValueError: unknown storage, or a record without axes or with inconsistent shapes.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if storage not in STORAGES:
        raise ValueError(f'unknown bag storage {storage!r}; allowed: {", ".join(STORAGES)}')
    if path.exists():
        raise BagError(f'{path}: exists already; rosbag2 bags are never overwritten, '
                       'choose a new path or delete the old bag')
    _check_record(record)

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = messages.MessageTypes.from_typestore(ts)
    streams: list[_Stream] = []
    for rec in record.axes.values():
        streams.extend(_axis_streams(ts, types, rec))
    first = next(iter(record.axes.values()))
    t_ns = np.rint(np.asarray(first.t, dtype=np.float64) * 1e9).astype(np.int64)
    sec, nanosec = _split_ns(t_ns)
    pump = _fluid_pressure_template(ts, types, FRAME_PUMP).serialize(
        {'sec': sec, 'nanosec': nanosec, 'pressure': np.asarray(first.measurement)[:, 3],
         'variance': np.zeros(t_ns.size)})
    streams.append(_Stream(topics.PUMP_PRESSURE, topics.FLUID_PRESSURE, sensor_qos(), t_ns,
                           pump))
    streams.append(_diagnostics_stream(ts, types, record))
    t0_ns = int(min(s.stamps_ns[0] for s in streams if s.stamps_ns.size))
    streams.insert(0, _Stream(topics.CONFIG, topics.STRING, latched_qos(),
                              np.asarray([t0_ns], dtype=np.int64),
                              [ts.serialize_cdr(types.string(config_yaml(record)),
                                                topics.STRING)]))

    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(s.topic, s.msgtype, typestore=ts,
                                       offered_qos_profiles=[s.qos]) for s in streams]
        # Merge every stream in time order (ties keep the stream order).
        stamps = np.concatenate([s.stamps_ns for s in streams])
        which = np.concatenate([np.full(s.stamps_ns.size, i) for i, s in enumerate(streams)])
        index = np.concatenate([np.arange(s.stamps_ns.size) for s in streams])
        order = np.lexsort((which, stamps))
        write = writer.write
        datas = [s.data for s in streams]
        for stamp, i, k in zip(stamps[order].tolist(), which[order].tolist(),
                               index[order].tolist()):
            write(conns[i], stamp, datas[i][k])
    return path


# -- reading ----------------------------------------------------------------------------------
@dataclass
class _Series:
    stamps_ns: np.ndarray  # header stamps (bag timestamps for header-less types), sorted
    values: dict[str, np.ndarray]
    bag_ns: np.ndarray  # bag (receive) timestamps of the same messages


def _zoh(src: _Series | None, key: str, t_ns: np.ndarray, fill: float) -> np.ndarray:
    """Zero-order hold of ``src.values[key]`` at ``t_ns`` (last value at or before each)."""
    if src is None or src.stamps_ns.size == 0:
        return np.full(t_ns.size, fill)
    idx = np.searchsorted(src.stamps_ns, t_ns, side='right') - 1
    out = src.values[key][np.maximum(idx, 0)].astype(np.float64)
    out[idx < 0] = fill
    return out


def _sorted(stamps: np.ndarray, values: dict[str, np.ndarray], bag_ns: np.ndarray) -> _Series:
    if stamps.size and not stamps.any():
        stamps = bag_ns  # unstamped messages (header stamp 0): use the receive times
    order = np.argsort(stamps, kind='stable')
    return _Series(stamps[order], {k: np.asarray(v, dtype=np.float64)[order]
                                   for k, v in values.items()}, bag_ns[order])


def _one_per_stamp(src: _Series | None) -> _Series | None:
    """Keep the last message of each stamp: a sample published again (lockstep) is one row."""
    if src is None or src.stamps_ns.size < 2:
        return src
    last = np.append(src.stamps_ns[1:] != src.stamps_ns[:-1], True)
    if last.all():
        return src
    return _Series(src.stamps_ns[last], {k: v[last] for k, v in src.values.items()},
                   src.bag_ns[last])


class _Decoder:
    """Decodes the raw messages of one topic into a :class:`_Series`."""

    def __init__(self, reader: Any, path: Path) -> None:
        from rosbags.typesys import Stores, get_typestore
        self.reader = reader
        self.path = path
        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.types = messages.MessageTypes.from_typestore(self.ts)

    def _slow(self, topic: str, msgtype: str, raws: list[bytes]) -> list[Any]:
        try:
            return [self.reader.deserialize(r, msgtype) for r in raws]
        except Exception as err:  # rosbags raises various errors on corrupt data
            raise BagError(f'{self.path}: cannot decode {topic} ({msgtype}): {err}') from err

    def _fast(self, template_of: Callable[[Any], _CdrTemplate | None], topic: str,
              msgtype: str, raws: list[bytes]) -> dict[str, np.ndarray] | None:
        first = self._slow(topic, msgtype, raws[:1])[0]
        try:
            template = template_of(first)
        except (RuntimeError, KeyError, TypeError, ValueError):
            return None
        return None if template is None else template.deserialize(raws)

    def joint_state(self, topic: str, axis: str, raws: list[bytes],
                    bag_ns: np.ndarray) -> _Series:
        """Position [m] and velocity [m/s] of joint ``axis`` (or the first joint)."""
        def template_of(m: Any) -> _CdrTemplate | None:
            if len(m.position) != 1 or len(m.velocity) > 1 or len(m.effort):
                return None
            return _joint_state_template(self.ts, self.types, list(m.name),
                                         m.header.frame_id, len(m.velocity) == 1)
        cols = self._fast(template_of, topic, topics.JOINT_STATE, raws)
        if cols is not None:
            stamps = cols['sec'].astype(np.int64) * _NS + cols['nanosec'].astype(np.int64)
            velocity = cols.get('velocity', np.full(len(raws), np.nan))
            return _sorted(stamps, {'position': cols['position'], 'velocity': velocity},
                           bag_ns)
        stamps, position, velocity = [], [], []
        for m in self._slow(topic, topics.JOINT_STATE, raws):
            _, names, pos, vel = messages.read_joint_state(m)
            i = names.index(axis) if axis in names else 0
            stamps.append(messages.read_stamp_ns(m))
            position.append(pos[i] if i < pos.size else np.nan)
            velocity.append(vel[i] if i < vel.size else np.nan)
        return _sorted(np.asarray(stamps, dtype=np.int64),
                       {'position': np.asarray(position), 'velocity': np.asarray(velocity)},
                       bag_ns)

    def fluid_pressure(self, topic: str, raws: list[bytes], bag_ns: np.ndarray) -> _Series:
        """Pressure [Pa]."""
        def template_of(m: Any) -> _CdrTemplate:
            return _fluid_pressure_template(self.ts, self.types, m.header.frame_id)
        cols = self._fast(template_of, topic, topics.FLUID_PRESSURE, raws)
        if cols is not None:
            stamps = cols['sec'].astype(np.int64) * _NS + cols['nanosec'].astype(np.int64)
            return _sorted(stamps, {'value': cols['pressure']}, bag_ns)
        msgs = self._slow(topic, topics.FLUID_PRESSURE, raws)
        return _sorted(np.asarray([messages.read_stamp_ns(m) for m in msgs], dtype=np.int64),
                       {'value': np.asarray([float(m.fluid_pressure) for m in msgs])}, bag_ns)

    def wrench(self, topic: str, raws: list[bytes], bag_ns: np.ndarray) -> _Series:
        """force.z [N]."""
        def template_of(m: Any) -> _CdrTemplate:
            return _wrench_template(self.ts, self.types, m.header.frame_id)
        cols = self._fast(template_of, topic, topics.WRENCH_STAMPED, raws)
        if cols is not None:
            stamps = cols['sec'].astype(np.int64) * _NS + cols['nanosec'].astype(np.int64)
            return _sorted(stamps, {'value': cols['fz']}, bag_ns)
        msgs = self._slow(topic, topics.WRENCH_STAMPED, raws)
        return _sorted(np.asarray([messages.read_stamp_ns(m) for m in msgs], dtype=np.int64),
                       {'value': np.asarray([float(m.wrench.force.z) for m in msgs])}, bag_ns)

    def command(self, topic: str, axis: str, raws: list[bytes],
                bag_ns: np.ndarray) -> _Series:
        """Decode the valve commands (effort of joint ``axis``, else the first) at their stamps."""
        def template_of(m: Any) -> _CdrTemplate | None:
            if len(m.position) or len(m.velocity) or len(m.effort) != 1:
                return None
            return _command_template(self.ts, self.types, list(m.name), m.header.frame_id)
        cols = self._fast(template_of, topic, topics.VALVE_COMMAND, raws)
        if cols is not None:
            stamps = cols['sec'].astype(np.int64) * _NS + cols['nanosec'].astype(np.int64)
            return _sorted(stamps, {'value': cols['effort']}, bag_ns)
        pairs = [messages.read_valve_command(m, axis)
                 for m in self._slow(topic, topics.VALVE_COMMAND, raws)]
        return _sorted(np.asarray([p[0] for p in pairs], dtype=np.int64),
                       {'value': np.asarray([p[1] for p in pairs])}, bag_ns)

    def float64(self, topic: str, raws: list[bytes], bag_ns: np.ndarray) -> _Series:
        """Value, stamped with the bag (receive) timestamps: Float64 has no header."""
        cols = self._fast(lambda m: _float64_template(self.ts, self.types), topic,
                          topics.FLOAT64, raws)
        if cols is not None:
            return _sorted(bag_ns, {'value': cols['data']}, bag_ns)
        msgs = self._slow(topic, topics.FLOAT64, raws)
        return _sorted(bag_ns, {'value': np.asarray([float(m.data) for m in msgs])}, bag_ns)


def _open_reader(path: Path) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError(f'{path}: no such bag (the path does not exist)')
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        storage_files = sorted(p.name for p in path.iterdir()
                               if p.suffix in ('.mcap', '.db3'))
        hint = (f'; if the recording was interrupted, pass the storage file itself '
                f'({", ".join(storage_files)})' if storage_files else '')
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml){hint}')
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as err:  # rosbags raises many error types on damaged files
        hint = ('; the file looks truncated (an interrupted recording?): '
                'try `mcap recover` on it' if 'end magic' in str(err) else '')
        raise BagError(f'{path}: cannot open bag: {type(err).__name__}: {err}{hint}') from err
    return reader


def lost_in_transport(path: str | Path) -> dict[str, int] | None:
    """Return the recorder node's count of messages lost before they reached it, by topic.

    Args:
        path: A bag directory written by the recorder node (``custom_data`` of its
            metadata.yaml, key ``LOST_KEY``).

    Returns:
        The counts; None for a bag that has none (written by ``experiment`` or ``ros2 bag``).
    """
    meta = Path(path) / 'metadata.yaml'
    if not meta.is_file():
        return None
    info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information', {})
    text = (info.get('custom_data') or {}).get(LOST_KEY)
    if text is None:
        return None
    return {str(topic): int(n) for topic, n in (yaml.safe_load(text) or {}).items()}


def _axis_order(names: list[str]) -> list[str]:
    known = [a for a in AXES if a in names]
    return known + sorted(a for a in names if a not in AXES)


def read_bag(path: str | Path, relative_time: bool | None = None) -> RunRecord:
    """Read a bench bag (mcap or sqlite3, written by :func:`write_bag` or ``ros2 bag record``).

    The axes are those with a /<axis>/position topic; one row per position sample, at its
    header stamp (a sample published twice, as plant_sim does in lockstep when an answer is
    late, is one row). Every other signal is aligned to those times by zero-order hold (last value
    at or before each sample): before its first value a command reads 0 and a reference,
    pressure or force NaN (missing); a missing topic reads the same. A valve command
    (sensor_msgs/JointState) is placed at its stamp, the stamp of the sample it answers. The
    std_msgs/Float64 command of older bags has no header: its bag timestamps are used, moved
    to the header clock by the median header-stamp minus bag-timestamp offset of the axis'
    position; a topic whose stamps are all zero (unstamped) is timed by its bag timestamps
    too. The true state is unknown:
    ``state`` is NaN but for its position column (the measured position). ``fault`` is False
    (the bag holds faults only at 1 Hz in /diagnostics). ``config`` comes from
    /hydroservo/config when present, else ``{}``; the controller names too ('unknown').

    Args:
        path: Bag directory, or a single .mcap/.db3 storage file.
        relative_time: Subtract the first position stamp from every time; None (default)
            does it only for wall-clock stamps (first stamp above 1e6 s), so that simulated
            bags keep their simulated time.

    Raises:
        BagError: missing path, not a bag, damaged file, no /<axis>/position topic, a topic
            of an unexpected type, or undecodable messages.
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        return _read(reader, path, relative_time)
    finally:
        reader.close()


def _read(reader: Any, path: Path, relative_time: bool | None) -> RunRecord:
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    axes = _axis_order([m.group(1) for t in by_topic if (m := _POSITION_RE.match(t))])
    if not axes:
        listed = ', '.join(sorted(by_topic)) or 'none'
        raise BagError(f'{path}: no /<axis>/position topic ({topics.JOINT_STATE}) in the bag; '
                       f'topics found: {listed}')
    wanted = topics.all_topics(tuple(axes))
    legacy = {topics.valve_cmd(a): topics.FLOAT64 for a in axes}  # commands of older bags
    for topic, conns in by_topic.items():
        if topic in wanted:
            bad = sorted({c.msgtype for c in conns
                          if c.msgtype not in (wanted[topic], legacy.get(topic))})
            if bad or len({c.msgtype for c in conns}) > 1:
                raise BagError(f'{path}: topic {topic} has type '
                               f'{", ".join(bad or sorted({c.msgtype for c in conns}))}, '
                               f'expected {wanted[topic]}')
    types_of = {t: cs[0].msgtype for t, cs in by_topic.items()}
    skip = {topics.DIAGNOSTICS}
    conns = [c for t, cs in by_topic.items() if t in wanted and t not in skip for c in cs]
    raws: dict[str, list[bytes]] = {}
    bag_ns: dict[str, list[int]] = {}
    try:
        for conn, stamp, raw in reader.messages(connections=conns):
            raws.setdefault(conn.topic, []).append(raw)
            bag_ns.setdefault(conn.topic, []).append(stamp)
    except Exception as err:  # rosbags raises many error types on damaged files
        raise BagError(f'{path}: cannot read messages: {type(err).__name__}: {err}') from err

    decoder = _Decoder(reader, path)

    def series(topic: str, kind: str, axis: str = '') -> _Series | None:
        if topic not in raws:
            return None
        stamps = np.asarray(bag_ns[topic], dtype=np.int64)
        if kind == 'joint':
            return decoder.joint_state(topic, axis, raws[topic], stamps)
        if kind == 'pressure':
            return decoder.fluid_pressure(topic, raws[topic], stamps)
        if kind == 'wrench':
            return decoder.wrench(topic, raws[topic], stamps)
        if types_of[topic] == topics.VALVE_COMMAND:
            return decoder.command(topic, axis, raws[topic], stamps)
        return decoder.float64(topic, raws[topic], stamps)

    bag_config = BagConfig(config={})
    if topics.CONFIG in raws:
        texts = [messages.read_string(m) for m in
                 decoder._slow(topics.CONFIG, topics.STRING, raws[topics.CONFIG])]
        try:
            bag_config = merge_configs([parse_config_yaml(text) for text in texts])
        except (ValueError, yaml.YAMLError) as err:
            raise BagError(f'{path}: {topics.CONFIG} is not a YAML mapping: {err}') from err

    positions = {axis: _one_per_stamp(series(topics.position(axis), 'joint', axis))
                 for axis in axes}
    axes = [a for a in axes if positions[a] is not None]
    if not axes:
        raise BagError(f'{path}: the /<axis>/position topics hold no messages')
    origin = min(int(positions[a].stamps_ns[0]) for a in axes)
    if relative_time is None:
        relative_time = origin > 1_000_000 * _NS
    if not relative_time:
        origin = 0
    pump = series(topics.PUMP_PRESSURE, 'pressure')
    controllers = bag_config.controllers or {}
    records: dict[str, AxisRecord] = {}
    for axis in axes:
        pos = positions[axis]
        t_ns = pos.stamps_ns
        n = t_ns.size
        ref = series(topics.reference(axis), 'joint', axis)
        # A stamped command is at the stamp of the sample it answers: row k holds the command
        # computed from sample k. An older bag's Float64 command (no header) is timed by the
        # recorder's clock: moved to the header clock by the position's median stamp -
        # receive offset (0 in simulated bags; also right when the nodes ran on simulated
        # time but the recorder on wall-clock time).
        cmd = series(topics.valve_cmd(axis), 'command', axis)
        if cmd is not None and types_of[topics.valve_cmd(axis)] == topics.FLOAT64:
            cmd.stamps_ns = cmd.stamps_ns + int(np.median(pos.stamps_ns - pos.bag_ns))
        measurement = np.column_stack([
            pos.values['position'],
            _zoh(series(topics.pressure_bottom(axis), 'pressure'), 'value', t_ns, np.nan),
            _zoh(series(topics.pressure_rod(axis), 'pressure'), 'value', t_ns, np.nan),
            _zoh(pump, 'value', t_ns, np.nan),
            _zoh(series(topics.load_cell(axis), 'wrench'), 'value', t_ns, np.nan),
        ])
        state = np.full((n, 4), np.nan)
        state[:, 0] = measurement[:, 0]
        records[axis] = AxisRecord(
            name=axis, controller=controllers.get(axis, 'unknown'),
            t=(t_ns - origin) * 1e-9, state=state, measurement=measurement,
            reference_position=_zoh(ref, 'position', t_ns, np.nan),
            reference_velocity=_zoh(ref, 'velocity', t_ns, np.nan),
            command=_zoh(cmd, 'value', t_ns, 0.0),
            fault=np.zeros(n, dtype=bool))
    period = bag_config.control_period
    if period is None:
        t = records[axes[0]].t
        period = float(np.median(np.diff(t))) if t.size > 1 else float('nan')
    return RunRecord(axes=records, control_period=float(period), config=bag_config.config)
