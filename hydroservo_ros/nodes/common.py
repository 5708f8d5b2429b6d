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

"""What every bench node shares: parameters from the core's specs, QoS, time, shutdown.

Parameters
    Every ROS parameter of a node is a field of one of the core's parameter dataclasses
    (:func:`hydroservo_ros.params.param`). :class:`ParameterGroups` declares each leaf with a
    ``ParameterDescriptor`` built from its spec (description and unit, ``floating_point_range``
    or ``integer_range``, the allowed values of a string in ``additional_constraints``),
    validates the values the node starts with (cross-field checks included) and validates
    every later ``ros2 param set`` by rebuilding the dataclass with
    :func:`hydroservo_ros.params.from_flat`: a bad value is refused with the reason (which
    names the parameter, its value and the allowed range). Several dataclasses may share a
    node's flat namespace (node options next to a control law's gains), exactly as
    :func:`hydroservo_ros.params.load_split` reads the same file without ROS.

QoS (the table of :mod:`hydroservo_ros.topics`)
    Sensor topics, references and valve commands: ``qos_profile_sensor_data`` (best effort,
    keep last 5) on both ends. A reference or a command is a stream at the control rate where
    only the newest sample matters: as a reliable topic, one sample lost in transport held
    the later ones back until its repair, and a controller saw its reference stall for
    0.3-0.4 s (twice in 13 runs of the 100 Hz loop) and went neutral while the reference node
    kept publishing. The plant's and the bridge's command timeout covers a lost command (the
    final neutral included); a reliable command writer and its readers also cost the composed
    graph about 75 us of each 1 ms sample (issue 10). /diagnostics: reliable, volatile, keep
    last 10.
    /hydroservo/config: reliable, transient local, keep last 1 ("latched"); its subscribers
    keep the last 100, one per publishing node.

Shutdown
    :func:`run` is the ``main()`` of every node; :func:`run_nodes` is the same for several
    nodes in one process on one executor (the composed graph,
    :mod:`hydroservo_ros.nodes.sim_graph`). ``rclpy.init`` is called with
    ``SignalHandlerOptions.NO``: rclpy's own SIGINT/SIGTERM handler would ``rcl_shutdown``
    the context from its signal thread, after which the node could no longer publish its
    neutral valve command. Instead SIGINT and SIGTERM set a flag; the executor loop checks
    it every 0.02 s at most (``STOP_POLL_PERIOD``), then the node's
    :meth:`BenchNode.on_shutdown` publishes its final messages while the context is still
    valid, and only then are the node destroyed and ``rclpy.try_shutdown()`` called.
    ``KeyboardInterrupt`` and ``ExternalShutdownException`` are caught as in the Jazzy
    examples, so a node stopped by ``ros2 launch`` exits with code 0. The teardown after the
    final work (destroying the nodes, shutting the context down) is bounded by
    ``TEARDOWN_LIMIT``: it hung in rclpy's ``destroy_node`` (in the rmw layer, holding the
    GIL) at the end of one of four CAN fault-suite runs, 12 s after a peer had been killed;
    past the limit :func:`faulthandler.dump_traceback_later` prints every thread's stack and
    ends the process with exit code 1, the neutral command being out already. A lifecycle node
    (``rclpy.lifecycle.LifecycleNode``, the can_bridge) gets the same path; its final work is
    its ``shutdown`` transition, taken from whatever primary state it is in (its
    ``on_shutdown(state)`` callback sends the neutral commands), unless it is finalized
    already.

Executor
    Every node has the read-only parameter ``executor``: ``events`` (default) spins
    ``rclpy.experimental.EventsExecutor``, which at 1 kHz costs about a quarter of the CPU of
    the ``SingleThreadedExecutor`` (``single``); an rclpy without it falls back to
    ``single``. The nodes of one process share one executor, so they must ask for the same
    (a start-up error names them otherwise). The executor is shut down, and lets go of the
    nodes, before the final work: an EventsExecutor that still holds a node when the context
    is shut down crashes the process at exit. The EventsExecutor of rclpy 7.1.6 fails
    (``SystemError: null argument to internal routine``) on subscription callbacks that take
    ``(msg, MessageInfo)``: the nodes' callbacks take the message only.

Scheduling
    Every node has the read-only parameter ``realtime_priority`` (0, the default scheduler,
    unless its file says otherwise; config/can_bridge.yaml: 50). Above 0, every thread of the
    process runs under SCHED_FIFO at that priority from the end of the start-up on
    (:mod:`hydroservo_ros.scheduling`), logged; where the process may not ask for it, a
    warning says so and the node runs at the default scheduler. The read-only parameter
    ``cpu_affinity`` ('' by default: every CPU) keeps every thread of the process on the CPUs
    it lists (``taskset -c`` form), e.g. the 1 kHz graph on a core of its own; the nodes of
    one process that set it must agree (a start-up error names them otherwise).

Logging
    :class:`RosLogHandler` forwards Python ``logging`` records to a node's ROS logger, so a
    core that reports through ``logging`` (the CAN bridge core) stays free of rclpy while its
    warnings reach /rosout (:func:`ros_python_logger`).
"""

from __future__ import annotations

import faulthandler
import functools
import gc
import logging
import math
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, Mapping, Sequence

from hydroservo_ros import messages, topics
from hydroservo_ros.dds_profile import apply_default_profile
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.nodes import intra_process
from hydroservo_ros.nodes.options import SPIN_READ_ONLY, SpinOptions
from hydroservo_ros.params import (from_flat, iter_specs, load_ros_yaml, node_sections,
                                   ParameterError, ParamSpec, section_matches)
from hydroservo_ros.scheduling import (AffinityResult, format_cpu_list, guard_runaway,
                                       parse_cpu_list, SchedulingResult, set_cpu_affinity,
                                       set_realtime_priority)
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
try:
    from rclpy.experimental import EventsExecutor
except ImportError:     # rclpy before 7.1 (Jazzy) has no EventsExecutor
    EventsExecutor = None
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import LifecycleNode
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
import yaml

#: Sensor topics, both ends: best effort, keep last 5.
SENSOR_QOS = qos_profile_sensor_data
#: References: the sensor-data QoS (see the module docstring).
REFERENCE_QOS = SENSOR_QOS
#: Valve commands: the sensor-data QoS too (best effort, keep last 5). At 1 kHz the newest
#: command is the one that counts (a lost one is replaced a period later, and the receiver's
#: watchdog covers a stream that stops); as reliable, a reliable writer and reader cost the
#: composed graph about 75 us of its 1 ms a sample (issue 10), and a lost sample would hold
#: the later ones back until its repair, as it did the references. In lockstep a sample that
#: plant_sim publishes again (no command within lockstep_timeout) gets its command again.
COMMAND_QOS = SENSOR_QOS
#: /clock (plant_sim in lockstep): best effort, keep last 1, as rclcpp's ClockQoS and as
#: rclpy's TimeSource subscribes.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: /diagnostics: the usual diagnostic_msgs QoS (reliable, keep last 10).
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
#: /hydroservo/config: reliable, transient local, keep last 1 (late joiners get it).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscribers of /hydroservo/config: latched, and a history deep enough for the latched
#: message of every node (a topic's history is shared by all its publishers).
LATCHED_SUBSCRIBER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                                    reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Largest time the executor loop blocks before it checks for a stop request [s]. Short: a
#: SIGINT/SIGTERM of can_bridge must put its neutral frames on the bus within the command
#: watchdog's bound (command_timeout + 2 periods = 54 ms); at 0.1 s they took 30-66 ms
#: (test/test_can_fault_suite.py). The EventsExecutor returns only at the timeout, and only
#: once its queue is empty (see :func:`spin_until_stopped`).
STOP_POLL_PERIOD = 0.02
NS_PER_S = 1_000_000_000
#: Node names of the nodes of this package (the YAML section names).
PLANT_SIM = 'plant_sim'
REFERENCE = 'reference'
LINEAR_CONTROLLER = 'linear_controller'
SMC_CONTROLLER = 'smc_controller'
RECORDER = 'recorder'


def qos_for(topic: str, subscriber: bool = False) -> QoSProfile:
    """Return the QoS of a topic of the table (:mod:`hydroservo_ros.topics`).

    The same on both ends, but for the depth of a /hydroservo/config subscriber.
    """
    if topic == topics.CONFIG:
        return LATCHED_SUBSCRIBER_QOS if subscriber else LATCHED_QOS
    if topic in topics.sensor_topics(AXES) or topic.endswith(('/position', '/pressure/bottom',
                                                              '/pressure/rod', '/load_cell')):
        return SENSOR_QOS
    if topic.endswith('/reference'):
        return REFERENCE_QOS
    if topic.endswith('/valve_cmd'):
        return COMMAND_QOS
    return DIAGNOSTICS_QOS


# -- parameters --------------------------------------------------------------------------------
def descriptor(kind: Any, spec: ParamSpec, read_only: bool = False) -> ParameterDescriptor:
    """Build the ParameterDescriptor of one spec (description, unit, range or choices).

    Args:
        kind: Python type of the field (float, int, bool or str).
        spec: Its spec.
        read_only: True for parameters that only take effect at start-up.
    """
    unit = '' if spec.unit in ('', '-') else f' [{spec.unit}]'
    text = f'{spec.description}{unit}; source: {spec.source}'
    if read_only:
        text += ' (read-only: set it in the parameter file)'
    # A checked string that may come as an int (cpu_affinity: 1) takes either type.
    desc = ParameterDescriptor(description=text, read_only=read_only,
                               dynamic_typing=spec.check is not None)
    if kind is float and (spec.low is not None or spec.high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.low is None else float(spec.low),
            to_value=math.inf if spec.high is None else float(spec.high), step=0.0)]
        desc.additional_constraints = f'allowed {spec.range_text()}'
    elif kind is int and (spec.low is not None or spec.high is not None):
        desc.integer_range = [IntegerRange(
            from_value=-2 ** 63 if spec.low is None else int(spec.low),
            to_value=2 ** 63 - 1 if spec.high is None else int(spec.high), step=1)]
        desc.additional_constraints = f'allowed {spec.range_text()}'
    elif spec.choices is not None or spec.allowed:
        desc.additional_constraints = f'allowed {spec.range_text()}'
    return desc


class ParameterGroups:
    """The ROS parameters of a node, declared from one or more parameter dataclasses.

    The dataclasses share the node's namespace: each top-level field name belongs to one
    class (e.g. the controller node options and the law's gains). :class:`SpinOptions` (the
    read-only ``executor`` parameter every node has) is always added after them; it is left
    out of :attr:`objects` and of ``on_change`` (read it with :meth:`get`). Construction
    declares every leaf (dotted names for nested groups) and validates the whole set;
    :meth:`on_set` is the node's ``add_on_set_parameters_callback``.

    Args:
        node: The node.
        classes: Parameter dataclasses, in the order of :attr:`objects`.
        read_only: Dotted names (or prefixes ending with '.') declared read-only.
        on_change: Called as ``on_change(old_objects, new_objects)`` after an update was
            validated (before rclpy stores the values); may raise ParameterError or
            ValueError to refuse the update.
        spin: The node's spin options class: :class:`SpinOptions`, or
            :class:`~hydroservo_ros.nodes.options.LoopSpinOptions` for the nodes of the
            1 kHz loop (SCHED_FIFO by default).

    Raises:
        ParameterError: a value of the parameter files is of the wrong type, out of range,
            fails a cross-field check, or the files name a parameter the node does not have.
    """

    def __init__(self, node: Node, classes: Sequence[type],
                 read_only: Iterable[str] = (),
                 on_change: Callable[[list[Any], list[Any]], None] | None = None,
                 spin: type = SpinOptions) -> None:
        self._node = node
        self._classes = list(classes)
        self._count = len(self._classes)        # the caller's classes: those of `objects`
        self._classes.append(spin)
        self._on_change = on_change
        self._read_only = tuple(read_only) + SPIN_READ_ONLY
        self.specs: dict[str, tuple[int, Any, ParamSpec]] = {}
        self.values: list[dict[str, Any]] = [{} for _ in self._classes]
        for index, cls in enumerate(self._classes):
            for name, kind, spec, default in iter_specs(cls):
                if name in self.specs:
                    raise ValueError(f'parameter {name} is declared by two classes')
                self.specs[name] = (index, kind, spec)
                self.values[index][name] = self._declare(name, kind, spec, default)
        check_unknown_overrides(node)
        self._objects: list[Any] = [self._build(i, v) for i, v in enumerate(self.values)]
        node.add_on_set_parameters_callback(self.on_set)

    @property
    def objects(self) -> list[Any]:
        """The current validated objects of the node's classes, in their order."""
        return self._objects[:self._count]

    def is_read_only(self, name: str) -> bool:
        """Return True if ``name`` was declared read-only."""
        return any(name == r or (r.endswith('.') and name.startswith(r))
                   for r in self._read_only)

    def _declare(self, name: str, kind: Any, spec: ParamSpec, default: Any) -> Any:
        desc = descriptor(kind, spec, self.is_read_only(name))
        # An int in a file or -p where a float is declared (mass: 282) is that float, as the
        # offline loader reads the same file; rclpy would refuse it as INTEGER.
        override = getattr(self._node, '_parameter_overrides', {}).get(name)
        as_float = kind is float and override is not None and type(override.value) is int
        try:
            if as_float:
                value = self._node.declare_parameter(name, float(override.value), desc,
                                                     ignore_override=True).value
            else:
                value = self._node.declare_parameter(name, default, desc).value
        except InvalidParameterTypeException as exc:
            expected = {float: 'a number (unquoted)', int: 'an integer',
                        bool: 'true or false', str: 'a string'}[kind]
            raise ParameterError(f'parameter {name} has the wrong type: {exc}; expected '
                                 f'{expected}, allowed {spec.range_text()}') from None
        except InvalidParameterValueException as exc:
            raise ParameterError(f'parameter {name}: {exc}; allowed '
                                 f'{spec.range_text()}') from None
        return value

    def _build(self, index: int, flat: Mapping[str, Any]) -> Any:
        return from_flat(self._classes[index], flat)

    def get(self, cls: type) -> Any:
        """Return the current validated object of dataclass ``cls``."""
        return self._objects[self._classes.index(cls)]

    def flat(self) -> dict[str, Any]:
        """Return every parameter of the groups by dotted name (for the config topic)."""
        out: dict[str, Any] = {}
        for values in self.values:
            out.update(values)
        return out

    def validate(self, changes: Mapping[str, Any]) -> list[Any]:
        """Return the objects that the update ``changes`` (dotted name -> value) would give.

        Raises:
            ParameterError: naming the parameter, its value and the allowed range.
        """
        proposed = [dict(v) for v in self.values]
        for name, value in changes.items():
            index, kind, spec = self.specs[name]
            if isinstance(value, float) and not math.isfinite(value):
                raise ParameterError(f'parameter {name} = {value!r} is not finite; allowed '
                                     f'range {spec.range_text()}')
            proposed[index][name] = value
        touched = {self.specs[name][0] for name in changes}
        return [self._build(i, proposed[i]) if i in touched else self._objects[i]
                for i in range(len(self._classes))]

    def on_set(self, parameters: list[Any]) -> SetParametersResult:
        """Validate a parameter update; refuse it with the reason if it is invalid."""
        changes = {p.name: p.value for p in parameters if p.name in self.specs}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            objects = self.validate(changes)
            if self._on_change is not None:
                self._on_change(self.objects, objects[:self._count])
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for name, value in changes.items():
            self.values[self.specs[name][0]][name] = value
        self._objects = objects
        return SetParametersResult(successful=True)


def check_unknown_overrides(node: Node) -> None:
    """Refuse parameter-file entries for this node that it does not declare (typos).

    rclpy silently ignores overrides of undeclared parameters; a mistyped gain would then
    keep its default without a word. ``qos_overrides.*`` entries are left to rclpy.

    Raises:
        ParameterError: naming the unknown parameters.
    """
    overrides = getattr(node, '_parameter_overrides', None)   # rclpy's own (no public API)
    if overrides is None:
        node.get_logger().warning('cannot check the parameter file for unknown entries: this '
                                  'rclpy has no Node._parameter_overrides')
        return
    unknown = sorted(name for name in overrides
                     if not node.has_parameter(name) and not name.startswith('qos_overrides.'))
    if unknown:
        raise ParameterError(f'unknown parameter(s) for node {node.get_name()}: '
                             f'{", ".join(unknown)} (a typo in the parameter file?)')


# -- time --------------------------------------------------------------------------------------
def now_ns(node: Node) -> int:
    """Return the current time of the node's clock [ns].

    A node's clock is ROS time; while no /clock drives it (``use_sim_time`` false) that is
    rcl's system time, CLOCK_REALTIME, which ``time.time_ns()`` reads in 0.1 us, where
    ``Clock.now()`` takes about 4 us with its Time object, at several calls a sample. With
    simulated time active, the clock's own reading. A :class:`BenchNode` keeps whether
    simulated time is active (``sim_time_active``), which asking the clock took 1-2 us.
    """
    active = getattr(node, 'sim_time_active', None)
    if active is None:
        clock = node.get_clock()
        active = clock.clock_type is not ClockType.ROS_TIME or clock.ros_time_is_active
    return node.get_clock().now().nanoseconds if active else time.time_ns()


def set_stamp(stamp: Any, ns: int) -> None:
    """Set a builtin_interfaces/Time message in place to ``ns`` nanoseconds."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    stamp.sec = sec
    stamp.nanosec = nanosec


def stamp_ns(stamp: Any) -> int:
    """Return the nanoseconds of a builtin_interfaces/Time message."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


# -- diagnostics and configuration ---------------------------------------------------------------
class DiagnosticsPublisher:
    """/diagnostics publisher of a node (diagnostic_msgs/DiagnosticArray)."""

    def __init__(self, node: Node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        self._node = node
        self._types = messages.MessageTypes.from_ros()
        self._pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, DIAGNOSTICS_QOS)

    def publish(self, statuses: Sequence[messages.DiagnosticStatusData]) -> None:
        """Publish ``statuses`` stamped now."""
        sec, nanosec = divmod(now_ns(self._node), NS_PER_S)
        self._pub.publish(self._types.diagnostic_array((sec, nanosec), statuses))


def config_text(node: Node, parameters: Mapping[str, Any], **extra: Any) -> str:
    """Return the YAML of a node's /hydroservo/config message (experiment.bag format).

    Args:
        node: The publishing node.
        parameters: Its parameters by dotted name.
        extra: Top-level keys (``control_period``, ``controllers``).
    """
    import hydroservo_ros
    fqn = node.get_fully_qualified_name()
    doc: dict[str, Any] = {'hydroservo_ros_version': hydroservo_ros.__version__, 'node': fqn}
    doc.update(extra)
    doc['config'] = {fqn: {k: parameters[k] for k in sorted(parameters)}}
    return yaml.safe_dump(doc, sort_keys=False)


class ConfigPublisher:
    """Latched /hydroservo/config publisher: the node's parameters, republished on change."""

    def __init__(self, node: Node) -> None:
        from std_msgs.msg import String
        self._node = node
        self._cls = String
        self._pub = node.create_publisher(String, topics.CONFIG, LATCHED_QOS)

    def publish(self, parameters: Mapping[str, Any], **extra: Any) -> None:
        """Publish the configuration ``parameters`` (and ``extra`` top-level keys)."""
        self._pub.publish(self._cls(data=config_text(self._node, parameters, **extra)))


# -- sensor outputs ----------------------------------------------------------------------------
def sensor_outputs() -> list[tuple[Any, str, str, str, Any]]:
    """Return the sensor topics of the bench as (type, topic, axis, kind, message template).

    The one list both plant_sim and can_bridge publish, so the simulator and the bridge cannot
    differ: kind is 'position', 'p1', 'p2', 'force' or 'pump' (the pump sensor is listed with
    the first axis). Templates carry their frame ids; callbacks only fill in values and stamps.
    """
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import FluidPressure, JointState
    from std_msgs.msg import Header

    from hydroservo_ros.experiment.bag import (frame_load_cell, frame_pressure_bottom,
                                               frame_pressure_rod, FRAME_PUMP)

    def pressure(frame: str) -> Any:
        return FluidPressure(header=Header(frame_id=frame), fluid_pressure=0.0, variance=0.0)

    out: list[tuple[Any, str, str, str, Any]] = []
    for axis in AXES:
        out += [
            (JointState, topics.position(axis), axis, 'position',
             JointState(header=Header(frame_id=''), name=[axis], position=[0.0], velocity=[],
                        effort=[])),
            (FluidPressure, topics.pressure_bottom(axis), axis, 'p1',
             pressure(frame_pressure_bottom(axis))),
            (FluidPressure, topics.pressure_rod(axis), axis, 'p2',
             pressure(frame_pressure_rod(axis))),
            (WrenchStamped, topics.load_cell(axis), axis, 'force',
             WrenchStamped(header=Header(frame_id=frame_load_cell(axis)))),
        ]
    out.append((FluidPressure, topics.PUMP_PRESSURE, AXES[0], 'pump', pressure(FRAME_PUMP)))
    return out


def fill_sensor_message(msg: Any, kind: str, m: Any, stamp_ns: int) -> None:
    """Write one measurement into a template of :func:`sensor_outputs` (SI units).

    Args:
        msg: The message template of that output.
        kind: Its kind: 'position' [m], 'p1', 'p2', 'pump' [Pa abs] or 'force' [N].
        m: The axis' :class:`~hydroservo_ros.model.measurement.AxisMeasurement`.
        stamp_ns: Header stamp [ns].
    """
    set_stamp(msg.header.stamp, stamp_ns)
    if kind == 'position':
        msg.position[0] = m.position
    elif kind == 'p1':
        msg.fluid_pressure = m.pressure_bottom
    elif kind == 'p2':
        msg.fluid_pressure = m.pressure_rod
    elif kind == 'force':
        msg.wrench.force.z = m.load_force
    else:
        msg.fluid_pressure = m.pressure_pump


#: Field of the AxisMeasurement each sensor kind of :func:`sensor_outputs` carries.
SENSOR_FIELDS = {'position': 'position', 'p1': 'pressure_bottom', 'p2': 'pressure_rod',
                 'force': 'load_force', 'pump': 'pressure_pump'}


class SerializedMessage:
    """The CDR bytes of one topic's message, filled in place and published as bytes.

    rclpy's ``Publisher.publish`` takes serialized bytes as well as a message (rcl's
    ``publish_serialized_message``); a message of the bench's 1 kHz topics differs from
    sample to sample only in its stamp and one or two float64 values, so a node keeps its
    bytes and writes those fields at their offsets, skipping the conversion of a Python
    message that ``publish`` does otherwise: about 3-5 us of the 8-9 us a publish costs (a
    JointState, with its four arrays, more), nine times a sample in plant_sim at 1 kHz, once
    in each controller (the command) and reference (issue 10).

    The bytes and offsets are those the bags are written with
    (:func:`hydroservo_ros.experiment.bag.message_layout`, rosbags' serialization: rclpy's
    own ``serialize_message`` returns trailing bytes past the message, which rosbags' reader
    refuses). At start-up a filled copy is read back with rclpy's ``deserialize_message``
    and must equal the topic's message filled the usual way (``fill``).

    Args:
        msg: The topic's message template (its rclpy class and fixed fields).
        kind: The topic's kind in :func:`~hydroservo_ros.experiment.bag.message_layout`.
        axis: Its axis.
        fill: ``fill(msg, stamp_ns, *values)`` writes the values (in :meth:`serialize`'s
            order) into a copy of ``msg`` the usual way, for the start-up check.

    Raises:
        ValueError: the bytes do not read back as that message (another message layout):
            publish messages instead.
    """

    #: The float64 fields of :meth:`serialize`, by kind ('value' for every other kind).
    FIELDS = {'reference': ('value', 'velocity')}

    def __init__(self, msg: Any, kind: str, axis: str,
                 fill: Callable[..., None]) -> None:
        import copy
        import struct

        from rclpy.serialization import deserialize_message

        from hydroservo_ros.experiment.bag import message_layout
        template, offsets = message_layout(kind, axis)
        self._buffer = bytearray(template)
        self._stamp = ((struct.Struct('<i'), offsets['sec']),
                       (struct.Struct('<I'), offsets['nanosec']))
        double = struct.Struct('<d')
        self._fields = tuple((double, offsets[name])
                             for name in self.FIELDS.get(kind, ('value',)))
        stamp = 1_234_567_890_123_456_789
        values = [-0.123456789e5 * (1 + i) for i in range(len(self._fields))]
        expected = copy.deepcopy(msg)
        fill(expected, stamp, *values)
        if deserialize_message(self.serialize(stamp, *values), type(msg)) != expected:
            raise ValueError(f'the CDR bytes of {kind} ({axis}) do not read back as the '
                             'message')

    def serialize(self, stamp_ns: int, *values: float) -> bytes:
        """Return the message's bytes with this stamp [ns] and values (SI units)."""
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        buf = self._buffer
        (sec_packer, sec_at), (nanosec_packer, nanosec_at) = self._stamp
        sec_packer.pack_into(buf, sec_at, sec)
        nanosec_packer.pack_into(buf, nanosec_at, nanosec)
        for (packer, offset), value in zip(self._fields, values):
            packer.pack_into(buf, offset, value)
        return bytes(buf)


def message_payload(node: 'BenchNode', msg: Any, kind: str, axis: str,
                    fill: Callable[..., None]) -> Callable[..., Any]:
    """Return ``payload(stamp_ns, *values)``: what a node publishes for one sample.

    The topic's CDR bytes (:class:`SerializedMessage`); where its layout is not the one
    expected, ``msg`` itself, filled in place by ``fill(msg, stamp_ns, *values)`` (warned).
    """
    try:
        return SerializedMessage(msg, kind, axis, fill).serialize
    except ValueError as exc:   # not a fixed CDR layout: publish the message itself
        node.warn_throttled('serialized', f'publishing messages, not bytes: {exc}')

    def filled(stamp_ns: int, *values: float) -> Any:
        fill(msg, stamp_ns, *values)
        return msg
    return filled


class SerializedSensor(SerializedMessage):
    """A sensor topic's :class:`SerializedMessage`, filled from an AxisMeasurement.

    Args:
        msg: The topic's message template (:func:`sensor_outputs`).
        kind: Its sensor kind ('position', 'p1', 'p2', 'force' or 'pump').
        axis: Its axis.

    Raises:
        ValueError: as :class:`SerializedMessage`.
    """

    def __init__(self, msg: Any, kind: str, axis: str) -> None:
        import operator

        from hydroservo_ros.model.measurement import AxisMeasurement
        self._value_of = operator.attrgetter(SENSOR_FIELDS[kind])

        def fill(m: Any, stamp: int, value: float) -> None:
            fill_sensor_message(m, kind, AxisMeasurement(0.0, *[value] * 5), stamp)
        super().__init__(msg, kind, axis, fill)

    def fill(self, measurement: Any, stamp_ns: int) -> bytes:
        """Return the bytes of this topic's sample of an AxisMeasurement, stamped ``stamp_ns``."""
        return self.serialize(stamp_ns, self._value_of(measurement))


# -- valve commands ----------------------------------------------------------------------------
def command_message(axis: str) -> Any:
    """Return a /<axis>/valve_cmd message (sensor_msgs/JointState, joint ``axis``, effort)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    return JointState(header=Header(frame_id=''), name=[axis], position=[], velocity=[],
                      effort=[0.0])


def fill_command(msg: Any, value: float, stamp_ns: int) -> None:
    """Write a valve command into a :func:`command_message` in place.

    Args:
        msg: The command message.
        value: Valve PWM in [-1, 1].
        stamp_ns: The header stamp of the position sample the command answers [ns].
    """
    set_stamp(msg.header.stamp, stamp_ns)
    msg.effort[0] = value


def fill_reference(msg: Any, stamp_ns: int, position: float, velocity: float) -> None:
    """Write a reference into its /<axis>/reference JointState in place (m, m/s, ns)."""
    set_stamp(msg.header.stamp, stamp_ns)
    msg.position[0] = position
    msg.velocity[0] = velocity


class CommandClock:
    """Ages the valve commands a node receives on the clock that stamped its samples.

    plant_sim and can_bridge publish the position samples; each command echoes the stamp of
    the sample it answers (:data:`hydroservo_ros.topics.VALVE_COMMAND`), so its age is
    measured from that stamp (:func:`hydroservo_ros.messages.command_time_ns`), not from when
    its callback ran. A command stamped 0 counts from its receipt; one stamped more than
    ``max_ahead`` s after its receipt is refused. Both are counted, and warned once per axis
    (the counts are on /diagnostics).

    Args:
        logger: The node's logger.
        max_ahead: The largest accepted lead of a stamp over its receipt [s].
    """

    def __init__(self, logger: Any, max_ahead: float) -> None:
        self.logger = logger
        self.max_ahead_ns = int(max_ahead * NS_PER_S)
        self.counts = {'commands_unstamped': 0, 'commands_ahead': 0}
        self._warned: set[tuple[str, str]] = set()

    def time_ns(self, axis: str, msg: Any, received_ns: int) -> tuple[int | None, float]:
        """Return (the time the command counts from [ns], or None if refused; its value)."""
        stamp, value = messages.read_valve_command(msg, axis)
        t, status = messages.command_time_ns(stamp, received_ns, self.max_ahead_ns)
        if status:
            key = 'commands_unstamped' if status == messages.UNSTAMPED else 'commands_ahead'
            self.counts[key] += 1
            if (axis, status) not in self._warned:
                self._warned.add((axis, status))
                self.logger.warning(
                    f'{topics.valve_cmd(axis)}: unstamped command (stamp 0), aged from its '
                    'receipt: a queued backlog cannot be told from a fresh command'
                    if status == messages.UNSTAMPED else
                    f'{topics.valve_cmd(axis)}: command stamped '
                    f'{(stamp - received_ns) / NS_PER_S:.3f} s after its receipt refused: it '
                    "answers no sample of this node's clock (counted on /diagnostics, "
                    'warned once)')
        return t, value


# -- logging ---------------------------------------------------------------------------------
class RosLogHandler(logging.Handler):
    """``logging`` handler that writes each record to a ROS logger (console and /rosout).

    rclpy's logging is thread-safe (one mutex around rcutils' output handler), so records may
    come from any thread, e.g. python-can's Notifier thread. The ROS logger's own severity
    threshold (``--log-level``) filters them.

    Args:
        ros_logger: The node's logger (``node.get_logger()``).
    """

    def __init__(self, ros_logger: Any) -> None:
        super().__init__(logging.DEBUG)
        self._ros = ros_logger

    def emit(self, record: logging.LogRecord) -> None:
        """Log ``record`` (its traceback included) at the matching ROS severity."""
        # One call site per severity: rclpy keys its logging context by the calling line and
        # refuses a second severity from the same line.
        try:
            text = self.format(record)
            if record.levelno >= logging.CRITICAL:
                self._ros.fatal(text)
            elif record.levelno >= logging.ERROR:
                self._ros.error(text)
            elif record.levelno >= logging.WARNING:
                self._ros.warning(text)
            elif record.levelno >= logging.INFO:
                self._ros.info(text)
            else:
                self._ros.debug(text)
        except Exception:  # noqa: BLE001 - logging must never raise (logging's own rule)
            self.handleError(record)


def ros_python_logger(node: Node, name: str) -> logging.Logger:
    """Return a ``logging.Logger`` whose records go to ``node``'s ROS logger only.

    The logger is not registered in ``logging``'s tree (it does not propagate to the root
    logger), so nothing is printed twice and no other handler sees the records.

    Args:
        node: The node whose logger (console, /rosout) receives the records.
        name: Name of the Python logger (e.g. the core's module name).
    """
    logger = logging.Logger(name, logging.DEBUG)
    logger.propagate = False
    logger.addHandler(RosLogHandler(node.get_logger()))
    return logger


# -- the node base and main() ------------------------------------------------------------------
def ros_typename(msg_type: type) -> str:
    """Return the ROS name of a message class, e.g. ``sensor_msgs/msg/JointState``."""
    package, kind = msg_type.__module__.split('.')[:2]
    return f'{package}/{kind}/{msg_type.__name__}'


@functools.lru_cache(maxsize=1)
def decoding_typestore() -> Any:
    """Return the rosbags typestore of ROS 2 Jazzy's messages (built once per process)."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


class MessageDecoder:
    """Turns a subscription's serialized message into a message object, cheaply.

    At 1 kHz, what a subscription costs the process is mostly rclpy's conversion of each
    message into a Python message object: six subscriptions of the sensor topics took
    31-33 % of a core taken as messages and 10-12 % taken serialized (``raw=True``, not
    read; issue 10). rosbags' CDR deserializer (generated per type) reads a FluidPressure in
    3.6 us and a JointState in 9 us, where rclpy's ``deserialize_message`` takes 12-19 and
    15 us. Its messages have the fields of rclpy's (``header.stamp.sec``, ``position``,
    ``fluid_pressure``, ...; float64 arrays as numpy arrays), so the nodes' callbacks read
    either.

    A message rosbags refuses (another encapsulation than plain CDR, as another middleware
    may send) is read with rclpy's ``deserialize_message`` instead (:attr:`fallbacks`); one
    that neither reads is dropped (:attr:`dropped`, ``decode`` returns None), never raised
    into the executor.

    Args:
        msg_type: The topic's rclpy message class.
    """

    def __init__(self, msg_type: type) -> None:
        from rosbags.serde import SerdeError
        self.msg_type = msg_type
        self.typename = ros_typename(msg_type)
        self._deserialize = decoding_typestore().deserialize_cdr
        self._refused = SerdeError
        self.fallbacks = 0
        self.dropped = 0
        self._warm_up()

    def _warm_up(self) -> None:
        # rosbags writes the type's reader at its first message (20-30 ms): here, at the
        # start-up, not in the first callback under SCHED_FIFO.
        from rclpy.serialization import serialize_message
        try:
            self._deserialize(serialize_message(self.msg_type()), self.typename)
        except Exception:  # noqa: BLE001 - only the side effect counts
            pass

    def decode(self, raw: bytes) -> Any:
        """Return the message of ``raw`` (rosbags', or rclpy's), or None if it is unreadable."""
        try:
            return self._deserialize(raw, self.typename)
        except self._refused:
            pass
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(raw, self.msg_type)
        except Exception:  # noqa: BLE001 - rclpy raises several kinds; the message is lost
            self.dropped += 1
            return None
        self.fallbacks += 1
        return msg


class BytesPublisher:
    """A publisher of a topic's CDR bytes that also delivers them in-process where served.

    Args:
        publisher: The rclpy publisher.
        hub: The process's :class:`~hydroservo_ros.nodes.intra_process.IntraProcess`, or
            None; the bytes reach its subscribers of the topic if it serves the topic.
    """

    def __init__(self, publisher: Any, hub: intra_process.IntraProcess | None) -> None:
        self.publisher = publisher
        self.topic_name = publisher.topic_name
        self._hub = hub
        served = hub is not None and self.topic_name in hub.served
        self.publish: Callable[[Any], None] = self._both if served else publisher.publish

    def _both(self, data: Any) -> None:
        if not isinstance(data, bytes):    # message_payload's fallback
            from rclpy.serialization import serialize_message
            data = serialize_message(data)
        writer = self._hub.writer
        if writer is not None:     # the loop never waits on DDS (nodes.dds_writer)
            writer.write(self.publisher, data)
        else:
            self.publisher.publish(data)
        self._hub.deliver(self.topic_name, data)


class BenchNode(Node):
    """Base of the bench nodes: a shutdown hook, throttled warnings, decoded subscriptions.

    In a composed process with intra-process delivery (:mod:`hydroservo_ros.nodes.
    intra_process`), the subscriptions of :meth:`create_decoded_subscription` and the
    publishers of :meth:`create_bytes_publisher` on a served topic go through it.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._warned_ns: dict[str, int] = {}
        self.decoders: dict[str, MessageDecoder] = {}
        self.sim_time_active = self.get_clock().ros_time_is_active
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.intra_process = intra_process.current()

    def create_bytes_publisher(self, msg_type: type, topic: str, qos: Any) -> BytesPublisher:
        """Create a publisher of ``topic`` for CDR bytes (or messages), see the class doc."""
        return BytesPublisher(self.create_publisher(msg_type, topic, qos), self.intra_process)

    def destroy_subscription(self, subscription: Any) -> bool:
        """Destroy a subscription, an in-process one included."""
        if isinstance(subscription, intra_process.IntraProcessSubscription):
            subscription.destroy()
            return True
        return super().destroy_subscription(subscription)

    def _on_parameters_set(self, parameters: list[Any]) -> None:
        # rclpy's TimeSource switches the clock when use_sim_time changes (before this).
        if any(p.name == 'use_sim_time' for p in parameters):
            self.sim_time_active = self.get_clock().ros_time_is_active

    def create_decoded_subscription(self, msg_type: type, topic: str,
                                    callback: Callable[[Any], None], qos: QoSProfile) -> Any:
        """Subscribe to ``topic`` serialized; ``callback`` gets each message decoded.

        :class:`MessageDecoder` (rosbags) does what rclpy's conversion of a message does, at
        about a third of the cost: for the 1 kHz topics. A message that cannot be read is
        dropped with a throttled warning naming the topic (the callback does not see it).

        Returns:
            The rclpy subscription.
        """
        decoder = self.decoders[topic] = MessageDecoder(msg_type)
        decode = decoder.decode

        def on_serialized(raw: bytes) -> None:
            msg = decode(raw)
            if msg is None:
                self.warn_throttled(f'undecodable {topic}',
                                    f'{topic}: {decoder.dropped} message(s) that neither '
                                    f'rosbags nor rclpy read as {decoder.typename}: dropped')
                return
            callback(msg)
        hub = self.intra_process
        if hub is not None and topic in hub.served:
            return hub.subscribe(topic, on_serialized)
        return self.create_subscription(msg_type, topic, on_serialized, qos, raw=True)

    def on_shutdown(self) -> None:
        """Publish the final messages (neutral commands); called before rclpy shuts down."""

    def warn_throttled(self, key: str, text: str, period: float = 1.0) -> bool:
        """Log a warning at most once per ``period`` [s] for each ``key``.

        Not rclpy's ``throttle_duration_sec``: that throttles per call site, which is this
        method's one line for every warning of the node.

        Returns:
            True if the warning was logged, False if it was throttled.
        """
        now = now_ns(self)
        last = self._warned_ns.get(key)
        if last is not None and 0 <= now - last < period * NS_PER_S:
            return False
        self._warned_ns[key] = now
        self.get_logger().warning(text)
        return True


class _StopFlag:
    """SIGINT/SIGTERM handler that only records the request (see the module docstring)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handle)

    def restore(self, exiting: bool = False) -> None:
        """Put the previous handlers back; ``exiting``: ignore SIGINT instead (see run())."""
        for signum, handler in self._previous.items():
            if exiting and signum == signal.SIGINT:
                handler = signal.SIG_IGN
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: Any) -> None:
        # Never raise here: the handler runs between two bytecodes of whatever Python code is
        # running, under the EventsExecutor inside a callback, which would turn a second
        # Ctrl-C into a FATAL callback exception with a traceback. The loop sees the flag
        # within STOP_POLL_PERIOD. Only the first signal sets the event: a second one (launch
        # and the test or terminal both send SIGINT to the process group) can come while the
        # first handler is inside Event.set, and Event.set again would wait for the lock
        # that the interrupted frame of this same thread holds, forever (seen in CI: a
        # composed graph deaf to SIGINT and SIGTERM until launch killed it).
        if self.signum is not None:
            return
        self.signum = signum
        self.event.set()


#: Primary states from which rcl_lifecycle has a shutdown transition.
_SHUTDOWN_FROM = ('unconfigured', 'inactive', 'active')


def lifecycle_state(node: LifecycleNode) -> str:
    """Return the label of a lifecycle node's current state ('inactive', 'finalized'...).

    rclpy 7.1 offers no public getter (its get_state service reads the same field).
    """
    return node._state_machine.current_state[1]


def final_work(node: Node) -> None:
    """Do a node's last work while the context is still valid (see Shutdown above).

    A :class:`BenchNode` runs :meth:`BenchNode.on_shutdown`; a lifecycle node takes its
    ``shutdown`` transition unless it is finalized already.
    """
    if isinstance(node, LifecycleNode):
        if lifecycle_state(node) in _SHUTDOWN_FROM:
            node.trigger_shutdown()
    else:
        node.on_shutdown()


def executor_kind(node: Node) -> str:
    """Return the executor a node asks for: its ``executor`` parameter, else 'events'."""
    if node.has_parameter('executor'):
        return str(node.get_parameter('executor').value)
    return SpinOptions.executor


def common_executor_kind(nodes: Sequence[Node]) -> str:
    """Return the one executor all ``nodes`` ask for (:func:`executor_kind`).

    Raises:
        ParameterError: the nodes ask for different executors (one process spins one).
    """
    kinds = {node.get_name(): executor_kind(node) for node in nodes}
    if len(set(kinds.values())) > 1:
        asked = ', '.join(f'{name}: {kind}' for name, kind in kinds.items())
        raise ParameterError(f'parameter executor differs between the nodes of one process '
                             f'({asked}); they share one executor: give them the same')
    return next(iter(kinds.values()), SpinOptions.executor)


def apply_realtime_priority(nodes: Sequence[Node]) -> SchedulingResult:
    """Schedule the process as the highest ``realtime_priority`` of ``nodes`` asks; log it.

    Every thread the process has gets SCHED_FIFO (:mod:`hydroservo_ros.scheduling`), with
    the runaway guard (a thread that does not block for ``RUNAWAY_LIMIT`` s demotes the
    process, logged as an error). A refusal is one warning that says how to permit it, and
    the process runs on at the default scheduler. Nodes in lockstep (``clock_mode``) ask for
    nothing: simulated time has no deadline, and real-time threads that run flat out would
    starve the recorder beside them.
    """
    asked = [int(node.get_parameter('realtime_priority').value) for node in nodes
             if node.has_parameter('realtime_priority')]
    priority = max(asked, default=0)
    logger = nodes[0].get_logger()
    lockstep = [node.get_name() for node in nodes if node.has_parameter('clock_mode')
                and node.get_parameter('clock_mode').value == 'lockstep']
    if priority and lockstep:
        logger.info(f'scheduling: the default scheduler in lockstep (realtime_priority '
                    f'{priority} applies to clock_mode realtime)')
        priority = 0
    if priority:
        guard_runaway(logger.error)
    result = set_realtime_priority(priority)
    if result.priority:
        (logger.info if result.applied else logger.warning)(f'scheduling: {result.describe()}')
    return result


def apply_cpu_affinity(nodes: Sequence[Node]) -> AffinityResult:
    """Keep every thread of the process on the CPUs ``cpu_affinity`` of ``nodes`` asks; log it.

    Raises:
        ParameterError: the nodes that set it ask for different CPUs (one process has one
            set), or a value is not a CPU list this process may run on.
    """
    asked: list[tuple[str, frozenset[int]]] = []
    for node in nodes:
        if node.has_parameter('cpu_affinity'):
            value = node.get_parameter('cpu_affinity').value
            try:
                cpus = parse_cpu_list(value, f'parameter cpu_affinity = {value!r} of '
                                             f'{node.get_name()}')
            except ValueError as exc:
                raise ParameterError(str(exc)) from None
            if cpus:
                asked.append((node.get_name(), cpus))
    if len({cpus for _, cpus in asked}) > 1:
        text = ', '.join(f'{name}: {format_cpu_list(cpus)!r}' for name, cpus in asked)
        raise ParameterError(f'parameter cpu_affinity differs between the nodes of one process '
                             f'({text}); one process runs on one CPU set: give them the same')
    result = set_cpu_affinity(asked[0][1] if asked else frozenset())
    if result.cpus:
        logger = nodes[0].get_logger()
        (logger.info if result.applied else logger.warning)(f'scheduling: {result.describe()}')
    return result


def make_executor(kind: str, context: Any) -> Executor:
    """Return a new executor of ``kind`` ('events' or 'single') for ``context``.

    'events' is ``rclpy.experimental.EventsExecutor`` where this rclpy has it, else the
    ``SingleThreadedExecutor`` (logged by :func:`spin_until_stopped`).
    """
    if kind == 'events' and EventsExecutor is not None:
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_stopped(nodes: Node | Sequence[Node], stop: threading.Event,
                       kind: str | None = None) -> None:
    """Spin ``nodes`` on one executor until ``stop`` is set or the context is shut down.

    The loop spins until a future completes or :data:`STOP_POLL_PERIOD` passed, then looks
    at ``stop``. The EventsExecutor returns at its timeout only when its queue is empty
    (rclpy's ``EventsQueue::RunUntil``): nodes that keep each other busy in one process (the
    composed graph in lockstep: the plant's sample, the controller's answer, the plant's next
    sample, ...) never leave it idle, and it would never return. So a watcher thread
    completes the future when ``stop`` is set (not the signal handler itself: ``Future``
    takes a lock the interrupted main thread may hold), which stops the executor at once.
    The executor lets go of the nodes and is shut down before anything else happens: an
    EventsExecutor that still holds a node when the context is shut down crashes the
    process at exit (SIGSEGV).

    Args:
        nodes: The node, or the nodes of one process (one context).
        stop: Set by the signal handler.
        kind: 'events' or 'single'; None for the nodes' ``executor`` parameter (all alike,
            :func:`common_executor_kind`).
    """
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    kind = common_executor_kind(nodes) if kind is None else kind
    context = nodes[0].context
    executor = make_executor(kind, context)
    logger = nodes[0].get_logger()
    if kind == 'events' and EventsExecutor is None:
        logger.warning('executor events: this rclpy has no EventsExecutor; '
                       'spinning the SingleThreadedExecutor')
    names = '' if len(nodes) == 1 else ' with ' + ', '.join(n.get_name() for n in nodes)
    logger.info(f'executor {kind}: spinning {type(executor).__name__}{names}')
    added: list[Node] = []
    stopped = Future()
    finished = threading.Event()

    def watch() -> None:
        while not finished.is_set():
            if stop.wait(0.1):
                stopped.set_result(None)
                return
    watcher = threading.Thread(target=watch, name='stop watcher', daemon=True)
    try:
        for node in nodes:
            executor.add_node(node)
            added.append(node)
        hub = intra_process.current()
        if hub is not None:
            logger.info(f'intra-process delivery of {len(hub.served)} topics published in '
                        'this process (hydroservo_ros.nodes.intra_process); their DDS '
                        + ('writes on a thread of their own (nodes.dds_writer)'
                           if hub.writer is not None else 'writes in the executor thread'))
            hub.bind(executor)      # and what the nodes published while they were built
        watcher.start()
        while context.ok() and not stop.is_set():
            executor.spin_until_future_complete(stopped, timeout_sec=STOP_POLL_PERIOD)
    finally:
        finished.set()
        if intra_process.current() is not None:
            intra_process.current().bind(None)
        for node in added:
            executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)


def freeze_startup_objects() -> None:
    """Move every object alive after the start-up out of the garbage collector's sight.

    A node process holds some 160 000 objects after its imports (numba, numpy, rclpy, the
    kernels); a full collection of them took 75-94 ms here, a stall of 75-94 samples at
    1 kHz whenever the collector's third generation ran. ``gc.freeze()`` (Python 3.7+) keeps
    them out of later collections, which then scan only what the run allocates.
    """
    gc.collect()
    gc.freeze()


#: s that destroying the nodes and shutting the context down may take at exit (module
#: docstring, Shutdown); Fast DDS' own teardown takes 2-5 s on a loaded machine.
TEARDOWN_LIMIT = 10.0

#: A node of a process: (its name for the start-up error, a callable that builds it).
NodeFactory = tuple[str, Callable[[], Node]]


def ros_arguments(args: Sequence[str]) -> list[tuple[str, str]]:
    """Return the (flag, value) pairs of the ``--ros-args`` sections of ``args``."""
    pairs: list[tuple[str, str]] = []
    in_ros = False
    for index, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg.startswith('-') and index + 1 < len(args):
            pairs.append((arg, args[index + 1]))
    return pairs


def check_params_files(args: Sequence[str], names: Sequence[str]) -> None:
    """Check the ``--params-file`` arguments of a process's command line before rclpy starts.

    rcl's own errors (a missing file, broken YAML) end ``rclpy.init`` in a traceback, and
    rcl takes an empty file, or one whose sections name no node of the process, as no
    parameters: every parameter would keep its default without a word. Each file is read
    as rcl reads it and must hold a section for one of the nodes (``names``, as a
    ``-r __node:=`` / ``-r __ns:=`` of the command line renames them), as the offline
    loader requires.

    Raises:
        ParameterError: naming the file and what is wrong with it.
    """
    pairs = ros_arguments(args)
    namespace = '/'
    for flag, value in pairs:
        if flag in ('-r', '--remap') and value.startswith('__node:='):
            names = [value.split(':=', 1)[1]] * len(names)
        elif flag in ('-r', '--remap') and value.startswith('__ns:='):
            namespace = value.split(':=', 1)[1]
    for path in (value for flag, value in pairs if flag == '--params-file'):
        sections = node_sections(load_ros_yaml(path), path)
        if not any(section_matches(section, name, namespace)
                   for section in sections for name in names):
            wanted = ', '.join(repr(f'{namespace.rstrip("/")}/{name}') for name in names)
            raise ParameterError(f'{path}: no section for node {wanted} (sections: '
                                 f'{", ".join(sections)})')


def run_nodes(factories: Sequence[NodeFactory], args: list[str] | None = None,
              executor: str | None = None) -> int:
    """Run several nodes in one process on ONE executor, as the process's ``main()``.

    Composition as rclpy's examples do it (``examples_rclpy_executors/composed.py``): every
    node is built in one context and added to one executor. The shutdown is that of one node
    (module docstring, Shutdown): SIGINT/SIGTERM set a flag, the executor lets go of the
    nodes and is shut down, then every node's final work runs while the context is still
    valid (in the order of ``factories``), then the nodes are destroyed and the context is
    shut down.

    Before ``rclpy.init`` the process takes the package's Fast DDS profile unless one was
    chosen (:func:`hydroservo_ros.dds_profile.apply_default_profile`; logged).

    Args:
        factories: (name, factory) per node, built in this order after ``rclpy.init``; a
            factory returns a :class:`BenchNode` or a ``LifecycleNode`` (its final work is its
            shutdown transition, see :func:`final_work`). A node's own command line (its
            parameters, name) goes in as ``cli_args`` of the factory.
        args: Command-line arguments (``--ros-args ...``: global, they reach every node);
            None for ``sys.argv``.
        executor: 'events' or 'single'; None for the nodes' ``executor`` parameter, which
            must then be the same for all (:func:`common_executor_kind`).

    Returns:
        Exit code: 0 after a normal stop, 1 if the parameters of a node were invalid (logged
        in one line by the name of that node; the nodes built before it are shut down).
    """
    name = factories[0][0] if factories else 'main'
    try:
        check_params_files(sys.argv if args is None else args, [n for n, _ in factories])
    except ParameterError as exc:
        print(f'{name}: invalid parameter file: {exc}', file=sys.stderr)
        return 1
    # Before rclpy.init: Fast DDS reads its profile when it creates the participant.
    profile = apply_default_profile()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except rclpy_implementation.RCLError as exc:     # what rcl refuses beyond the check above
        print(f'{name}: cannot start: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    stop = _StopFlag()
    stop.install()
    nodes: list[Node] = []
    code = 0
    if profile is not None:
        get_logger(name).info(f'Fast DDS profile {profile} (hydroservo_ros.dds_profile: '
                              'discovery announced every 0.25 s)')
    try:
        for name, factory in factories:
            nodes.append(factory())
        apply_cpu_affinity(nodes)
        freeze_startup_objects()        # its full collection before SCHED_FIFO's guard counts
        apply_realtime_priority(nodes)
        spin_until_stopped(nodes, stop.event, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        get_logger(name).fatal(f'invalid parameters: {exc}')
        code = 1
    finally:
        for node in nodes:
            try:
                final_work(node)
            except Exception as exc:  # noqa: BLE001 - report, then still shut down
                node.get_logger().error(f'shutdown work failed: {exc!r}')
        hub = intra_process.current()
        writer = hub.stop_writer() if hub is not None else None   # the neutral commands too
        if writer is not None:
            (get_logger(name).info if not (writer.dropped or writer.failed)
             else get_logger(name).warning)(
                f'DDS writer thread: {writer.written} messages written, {writer.dropped} '
                f'dropped (queue full), {writer.failed} failed')
        # In C (no GIL needed): a hang in rmw cannot keep the process alive past the limit.
        faulthandler.dump_traceback_later(TEARDOWN_LIMIT, exit=True)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        # As the process's main (args None: console script, ros2 run, launch) only the exit
        # follows, which takes seconds in Fast DDS' atexit teardown on a loaded machine. Python's
        # default SIGINT handler would turn the second Ctrl-C (the terminal's and launch's
        # SIGINT) into a KeyboardInterrupt traceback at interpreter exit, or exit code -2.
        stop.restore(exiting=args is None)
    return code


def run(factory: Callable[[], BenchNode], name: str, args: list[str] | None = None) -> int:
    """Run a node as its ``main()``: init, spin until SIGINT/SIGTERM, final messages, shutdown.

    :func:`run_nodes` with one node.

    Args:
        factory: Builds the node (after ``rclpy.init``): a :class:`BenchNode`, or a
            ``LifecycleNode`` (its final work is its shutdown transition, see
            :func:`final_work`).
        name: Node name, for the error message when the node cannot start.
        args: Command-line arguments (``--ros-args ...``); None for ``sys.argv``.

    Returns:
        Exit code: 0 after a normal stop, 1 if the parameters were invalid.
    """
    return run_nodes([(name, factory)], args)
