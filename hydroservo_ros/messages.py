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

"""Builders and readers of the bench's ROS messages (see :mod:`hydroservo_ros.topics`).

The builders turn plain values into messages and work with two kinds of message classes:

* the dataclasses of a rosbags typestore (bag writing and tests, no ROS needed), and
* the real ROS 2 Python message classes (the rclpy nodes).

Both accept keyword arguments for every field, so each message is built by calling its class
with all of its fields, nested messages built the same way. ``float64[]`` fields are passed as
float64 numpy arrays (real ROS classes copy them into ``array.array('d')``), ``string[]`` fields
as lists, integers as Python ints and floats as Python floats. The only field whose Python type
differs is ``DiagnosticStatus.level`` (``byte``): an int in rosbags, a length-1 ``bytes`` in
real ROS; :meth:`MessageTypes.diagnostic_array` picks the right one from the class constants.

The readers (``read_*``) turn either kind of message back into plain values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import importlib
import math
from typing import Any, Callable, Sequence, Union

from hydroservo_ros import topics
import numpy as np

#: A time stamp: seconds as a float, or an exact (sec, nanosec) pair (e.g. from
#: ``rclpy.time.Time.seconds_nanoseconds()``).
Stamp = Union[float, tuple[int, int]]

#: DiagnosticStatus levels (diagnostic_msgs/msg/DiagnosticStatus byte constants).
OK = 0
WARN = 1
ERROR = 2
STALE = 3

TIME = 'builtin_interfaces/msg/Time'
HEADER = 'std_msgs/msg/Header'
VECTOR3 = 'geometry_msgs/msg/Vector3'
WRENCH = 'geometry_msgs/msg/Wrench'
DIAGNOSTIC_STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
KEY_VALUE = 'diagnostic_msgs/msg/KeyValue'

_EMPTY = np.zeros(0, dtype=np.float64)
_NS_PER_S = 1_000_000_000


@dataclass
class DiagnosticStatusData:
    """Plain content of one diagnostic_msgs/msg/DiagnosticStatus.

    Attributes:
        level: OK, WARN, ERROR or STALE (0..3, the byte constants of DiagnosticStatus).
        name: Component name (e.g. 'hydroservo/compression').
        message: Human-readable state (e.g. 'OK', 'controller fault').
        hardware_id: Hardware identifier (the axis name here).
        values: Key/value pairs, both strings.
    """

    level: int
    name: str
    message: str = ''
    hardware_id: str = ''
    values: dict[str, str] = field(default_factory=dict)


def stamp_to_sec_nanosec(stamp: Stamp) -> tuple[int, int]:
    """Split a stamp into builtin_interfaces/Time (sec, nanosec), correctly rounded.

    Args:
        stamp: Time [s] as a float, or a (sec, nanosec) pair returned unchanged (normalised).

    Returns:
        (sec, nanosec) with 0 <= nanosec < 1e9 (sec negative for negative times).
    """
    if isinstance(stamp, tuple):
        total = int(stamp[0]) * _NS_PER_S + int(stamp[1])
    else:
        total = round(float(stamp) * 1e9)
    sec, nanosec = divmod(total, _NS_PER_S)
    return int(sec), int(nanosec)


def stamp_to_ns(stamp: Stamp) -> int:
    """Time [s] (float or (sec, nanosec)) as integer nanoseconds, correctly rounded."""
    sec, nanosec = stamp_to_sec_nanosec(stamp)
    return sec * _NS_PER_S + nanosec


def _float_array(values: Sequence[float] | np.ndarray | None) -> np.ndarray:
    if values is None:
        return _EMPTY.copy()
    return np.array(values, dtype=np.float64).reshape(-1)


class MessageTypes:
    """Resolves ROS type names ('sensor_msgs/msg/JointState') to classes and builds messages.

    Build one with :meth:`from_typestore` (rosbags) or :meth:`from_ros` (rclpy message
    packages); both resolve lazily and cache the classes.
    """

    def __init__(self, resolve: Callable[[str], type]) -> None:
        """Wrap a resolver.

        Args:
            resolve: Function returning the class of a type name like 'std_msgs/msg/String'.
        """
        self._resolve = resolve
        self._cache: dict[str, type] = {}

    @classmethod
    def from_typestore(cls, typestore: Any = None) -> MessageTypes:
        """Resolve type names in a rosbags typestore.

        Args:
            typestore: A ``rosbags.typesys`` typestore; None for ``Stores.ROS2_JAZZY``.
        """
        if typestore is None:
            from rosbags.typesys import Stores, get_typestore
            typestore = get_typestore(Stores.ROS2_JAZZY)
        return cls(lambda name: typestore.types[name])

    @classmethod
    def from_ros(cls) -> MessageTypes:
        """Resolve type names by importing the ROS 2 Python message packages (needs ROS)."""
        def resolve(name: str) -> type:
            package, kind, type_name = name.split('/')
            return getattr(importlib.import_module(f'{package}.{kind}'), type_name)
        return cls(resolve)

    def get(self, name: str) -> type:
        """Class of type ``name`` (e.g. 'sensor_msgs/msg/JointState').

        Raises:
            KeyError: the type is unknown to the typestore.
            ImportError: the ROS message package is not installed.
        """
        try:
            return self._cache[name]
        except KeyError:
            out = self._cache[name] = self._resolve(name)
            return out

    # -- building blocks -------------------------------------------------------------------
    def time(self, stamp: Stamp) -> Any:
        """builtin_interfaces/msg/Time of ``stamp`` [s] (float or (sec, nanosec))."""
        sec, nanosec = stamp_to_sec_nanosec(stamp)
        return self.get(TIME)(sec=sec, nanosec=nanosec)

    def header(self, stamp: Stamp, frame_id: str = '') -> Any:
        """std_msgs/msg/Header with ``stamp`` [s] and ``frame_id``."""
        return self.get(HEADER)(stamp=self.time(stamp), frame_id=str(frame_id))

    # -- the messages of the topic table -----------------------------------------------------
    def joint_state(self, stamp: Stamp, name: Sequence[str],
                    position: Sequence[float] | np.ndarray,
                    velocity: Sequence[float] | np.ndarray | None = None,
                    frame_id: str = '',
                    effort: Sequence[float] | np.ndarray | None = None) -> Any:
        """sensor_msgs/msg/JointState (position topics, references and valve commands).

        Args:
            stamp: Header stamp [s].
            name: Joint names (one per position value).
            position: Positions [m], or None for an empty array.
            velocity: Velocities [m/s], or None for an empty array.
            frame_id: Header frame id.
            effort: Efforts (the valve command in [-1, 1]), or None for an empty array.
        """
        return self.get(topics.JOINT_STATE)(
            header=self.header(stamp, frame_id), name=[str(n) for n in name],
            position=_float_array(position), velocity=_float_array(velocity),
            effort=_float_array(effort))

    def valve_command(self, stamp: Stamp, axis: str, value: float) -> Any:
        """/<axis>/valve_cmd: the PWM ``value`` in [-1, 1] as ``effort[0]`` of joint ``axis``.

        Args:
            stamp: The header stamp of the position sample the command answers [s].
            axis: The axis (the joint's name).
            value: Valve PWM duty in [-1, 1].
        """
        return self.joint_state(stamp, [axis], None, None, '', [float(value)])

    def fluid_pressure(self, stamp: Stamp, pressure: float, frame_id: str,
                       variance: float = 0.0) -> Any:
        """sensor_msgs/msg/FluidPressure.

        Args:
            stamp: Header stamp [s].
            pressure: Absolute pressure [Pa].
            frame_id: Header frame id.
            variance: Pressure variance [Pa^2], 0 for unknown.
        """
        return self.get(topics.FLUID_PRESSURE)(
            header=self.header(stamp, frame_id), fluid_pressure=float(pressure),
            variance=float(variance))

    def wrench_stamped(self, stamp: Stamp, force_z: float, frame_id: str) -> Any:
        """geometry_msgs/msg/WrenchStamped with only force.z set [N]."""
        vector3 = self.get(VECTOR3)
        wrench = self.get(WRENCH)(force=vector3(x=0.0, y=0.0, z=float(force_z)),
                                  torque=vector3(x=0.0, y=0.0, z=0.0))
        return self.get(topics.WRENCH_STAMPED)(header=self.header(stamp, frame_id),
                                               wrench=wrench)

    def float64(self, value: float) -> Any:
        """std_msgs/msg/Float64 (the valve command of older bags, in [-1, 1])."""
        return self.get(topics.FLOAT64)(data=float(value))

    def string(self, text: str) -> Any:
        """std_msgs/msg/String."""
        return self.get(topics.STRING)(data=str(text))

    def diagnostic_array(self, stamp: Stamp,
                         statuses: Sequence[DiagnosticStatusData]) -> Any:
        """diagnostic_msgs/msg/DiagnosticArray of plain statuses, stamped ``stamp`` [s]."""
        status_cls = self.get(DIAGNOSTIC_STATUS)
        key_value = self.get(KEY_VALUE)
        as_bytes = isinstance(status_cls.OK, (bytes, bytearray))
        status = [
            status_cls(
                level=bytes([int(s.level)]) if as_bytes else int(s.level),
                name=str(s.name), message=str(s.message), hardware_id=str(s.hardware_id),
                values=[key_value(key=str(k), value=str(v)) for k, v in s.values.items()])
            for s in statuses]
        return self.get(topics.DIAGNOSTIC_ARRAY)(header=self.header(stamp), status=status)


# -- readers ---------------------------------------------------------------------------------
def read_stamp(msg: Any) -> float:
    """Header stamp [s] of a stamped message (float; use :func:`read_stamp_ns` for exact)."""
    return read_stamp_ns(msg) * 1e-9


def read_stamp_ns(msg: Any) -> int:
    """Header stamp of a stamped message as integer nanoseconds."""
    stamp = msg.header.stamp
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def read_joint_state(msg: Any) -> tuple[float, list[str], np.ndarray, np.ndarray]:
    """(stamp [s], names, positions [m], velocities [m/s]) of a JointState."""
    return (read_stamp(msg), [str(n) for n in msg.name],
            np.asarray(msg.position, dtype=np.float64),
            np.asarray(msg.velocity, dtype=np.float64))


def read_fluid_pressure(msg: Any) -> tuple[float, float]:
    """(stamp [s], pressure [Pa]) of a FluidPressure."""
    return read_stamp(msg), float(msg.fluid_pressure)


def read_wrench_force_z(msg: Any) -> tuple[float, float]:
    """(stamp [s], force.z [N]) of a WrenchStamped."""
    return read_stamp(msg), float(msg.wrench.force.z)


def read_float64(msg: Any) -> float:
    """Value of a std_msgs/msg/Float64."""
    return float(msg.data)


def read_valve_command(msg: Any, axis: str = '') -> tuple[int, float]:
    """(stamp [ns], PWM) of a valve command; NaN if it carries no value.

    Reads the JointState command (``effort`` of joint ``axis``, else of the first joint) and
    the unstamped std_msgs/Float64 of older bags (stamp 0).
    """
    if hasattr(msg, 'data'):
        return 0, float(msg.data)
    names = list(msg.name)
    index = names.index(axis) if axis in names else 0
    effort = msg.effort
    value = float(effort[index]) if index < len(effort) else math.nan
    return read_stamp_ns(msg), value


#: Results of :func:`command_time_ns` besides a time.
UNSTAMPED = 'unstamped'
AHEAD = 'stamped ahead of the clock'


def command_time_ns(stamp_ns: int, received_ns: int,
                    max_ahead_ns: int) -> tuple[int | None, str]:
    """Return the time a valve command counts its age from, on the clock of the samples.

    A command is as old as the sample it answers: its stamp (the position sample's header
    stamp, echoed by the controller) on the clock of the node that published that sample.
    A command stamped 0 (a hand-made one, e.g. from ``ros2 topic pub``) carries no such time
    and counts from its receipt (it cannot reveal a queued backlog). A stamp more than
    ``max_ahead_ns`` after its receipt answers no sample of this clock (another clock, a
    wrong stamp) and is refused.

    Args:
        stamp_ns: The command's header stamp [ns].
        received_ns: Its receipt time, on the same clock [ns].
        max_ahead_ns: The largest accepted lead of the stamp over the receipt [ns].

    Returns:
        (time [ns] or None when refused, '' or :data:`UNSTAMPED` or :data:`AHEAD`).
    """
    if stamp_ns == 0:
        return received_ns, UNSTAMPED
    if stamp_ns - received_ns > max_ahead_ns:
        return None, AHEAD
    return stamp_ns, ''


def read_string(msg: Any) -> str:
    """Text of a std_msgs/msg/String."""
    return str(msg.data)


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return int(value[0])
    return int(value)


def read_diagnostic_array(msg: Any) -> tuple[float, list[DiagnosticStatusData]]:
    """(stamp [s], plain statuses) of a DiagnosticArray."""
    statuses = [
        DiagnosticStatusData(level=_level(s.level), name=str(s.name), message=str(s.message),
                             hardware_id=str(s.hardware_id),
                             values={str(kv.key): str(kv.value) for kv in s.values})
        for s in msg.status]
    return read_stamp(msg), statuses
