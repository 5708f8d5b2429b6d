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

"""Checks shared by the node tests (test_node_*.py), on real rclpy.

Each helper works on nodes built from the real node classes in a
:class:`ros_harness.RosGraph` (the ``ros`` fixture), started with the command line ``ros2 run``
gives them; inputs and outputs cross real DDS (shared memory) between the node and the
test's probe node.
"""

from pathlib import Path
import signal
import time
from typing import Any, Iterable, Mapping

from hydroservo_ros import topics
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.params import flatten_mapping, iter_specs, read_ros_params
import pytest
from ros_harness import CONFIG, ROOT, ros_args  # noqa: F401 - re-exported for the tests

#: Topics every rclpy node has on its own (not part of the bench's table).
BUILTIN_TOPICS = ('/parameter_events', '/rosout')


#: (signal, executor) of the signal tests of a node process: each signal and each executor
#: once in CI, the two other pairs with --extended (the shutdown path is one code path per
#: executor; SIGINT and SIGTERM reach the same handler).
SIGNAL_CASES = [
    (signal.SIGINT, 'events'), (signal.SIGTERM, 'single'),
    pytest.param(signal.SIGTERM, 'events', marks=pytest.mark.extended),
    pytest.param(signal.SIGINT, 'single', marks=pytest.mark.extended),
]
#: executor parameter -> the class its start-up line names
SPUN = {'events': 'EventsExecutor', 'single': 'SingleThreadedExecutor'}


def yaml_values(path: Path, node_name: str) -> dict[str, Any]:
    """Return the dotted parameters of section ``node_name`` of a parameter file."""
    return flatten_mapping(read_ros_params(path, node_name))


def check_parameters(node: Any, classes: Iterable[type], files: Iterable[tuple[Path, str]],
                     read_only: Iterable[str] = (),
                     overrides: Mapping[str, Any] | None = None) -> None:
    """Check every spec leaf is declared with its descriptor and the values of the files.

    Args:
        node: The running node.
        classes: The parameter dataclasses the node declares.
        files: (path, section) of the parameter files, later ones override earlier ones.
        read_only: Dotted names or prefixes ending with '.' that must be read-only.
        overrides: Values given with -p (for keys the files do not set).
    """
    from rclpy.parameter import Parameter

    from hydroservo_ros.nodes.options import SPIN_READ_ONLY, spin_options_for, SpinOptions
    # every node also has its read-only spin options (ParameterGroups adds them)
    classes = list(classes)
    if not any(isinstance(c, type) and issubclass(c, SpinOptions) for c in classes):
        classes.append(spin_options_for(node.get_name()))
    expected: dict[str, Any] = {}
    for path, section in files:
        expected.update(yaml_values(path, section))
    expected.update(overrides or {})
    read_only = tuple(read_only) + SPIN_READ_ONLY
    declared = set()
    for cls in classes:
        for name, kind, spec, default in iter_specs(cls):
            declared.add(name)
            assert node.has_parameter(name), name
            value = node.get_parameter(name).value
            want = expected.get(name, default)
            assert value == want, (name, value, want)
            desc = node.describe_parameter(name)
            assert spec.description in desc.description, name
            is_read_only = any(name == r or (r.endswith('.') and name.startswith(r))
                               for r in read_only)
            assert desc.read_only == is_read_only, name
            if kind is float:
                assert node.get_parameter(name).type_ == Parameter.Type.DOUBLE, name
                if spec.low is not None and spec.high is not None:
                    (rng,) = desc.floating_point_range
                    assert (rng.from_value, rng.to_value) == (spec.low, spec.high), name
            elif kind is int and spec.low is not None:
                (rng,) = desc.integer_range
                assert (rng.from_value, rng.to_value) == (spec.low, spec.high), name
            elif spec.choices is not None:
                for choice in spec.choices:
                    assert repr(choice) in desc.additional_constraints, name
    unknown = sorted(set(expected) - declared - set(overrides or {}))
    assert not unknown, f'keys of the parameter files the node does not declare: {unknown}'


def check_defaults_match_yaml(cls: type, path: Path, section: str) -> None:
    """Check the node-level keys present in a parameter file equal the dataclass defaults."""
    values = yaml_values(path, section)
    for name, _, _, default in iter_specs(cls):
        if name in values:
            assert values[name] == default, (path.name, name, values[name], default)


def check_qos(topic: str, qos: Any, subscriber: bool = False, recorder: bool = False) -> None:
    """Check the table's QoS: the 1 kHz topics best effort/5, config latched, diagnostics 10.

    A /hydroservo/config subscriber keeps 100 (one latched message per node), a publisher 1.

    The documented exception, ``recorder``: the recorder's subscriptions of the 1 kHz topics
    (sensors, references, valve commands) keep ``recorder.RECORDER_DEPTH`` (1 s of samples)
    so that a scheduling gap of the recorder process loses no sample; their reliability and
    durability are the table's (best effort, as published).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    deep = recorder and subscriber and topic not in (topics.CONFIG, topics.DIAGNOSTICS)
    if deep:
        from hydroservo_ros.nodes.recorder import RECORDER_DEPTH
    assert qos.history == HistoryPolicy.KEEP_LAST, topic
    if (topic in topics.sensor_topics(AXES) or topic in map(topics.reference, AXES)
            or topic in map(topics.valve_cmd, AXES)):
        assert qos.reliability == ReliabilityPolicy.BEST_EFFORT, topic
        assert qos.durability == DurabilityPolicy.VOLATILE, topic
        assert qos.depth == (RECORDER_DEPTH if deep else 5), topic
    elif topic == topics.CONFIG:
        assert qos.reliability == ReliabilityPolicy.RELIABLE, topic
        assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
        assert qos.depth == (100 if subscriber else 1), topic
    else:
        assert qos.reliability == ReliabilityPolicy.RELIABLE, topic
        assert qos.durability == DurabilityPolicy.VOLATILE, topic
        assert qos.depth == (RECORDER_DEPTH if deep else 10), topic


def type_name(msg_class: Any) -> str:
    """Return ``'pkg/msg/Name'`` of a generated rclpy message class."""
    module = msg_class.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_class.__name__}'


def check_endpoints(ros: Any, node: Any, publishes: Iterable[str],
                    subscribes: Iterable[str], ignore: Iterable[str] = (),
                    recorder: bool = False) -> None:
    """Check the node publishes/subscribes exactly these topics, with the table's types/QoS.

    Reads the node's own endpoints (the QoS it asked for, depth included: DDS discovery does
    not carry the depth) and checks the probe sees the same topics and types in the graph.
    Topics in ``ignore`` (e.g. a lifecycle node's ``/<node>/transition_event``) are not
    checked, like the built-in /rosout and /parameter_events. ``recorder``: the recorder's
    deeper subscriptions (see :func:`check_qos`).
    """
    table = topics.all_topics(AXES)
    skip = set(BUILTIN_TOPICS) | set(ignore)
    pubs = {p.topic_name: p for p in node.publishers if p.topic_name not in skip}
    subs = {s.topic_name: s for s in node.subscriptions if s.topic_name not in skip}
    assert set(pubs) == set(publishes), sorted(pubs)
    assert set(subs) == set(subscribes), sorted(subs)
    for endpoints, subscriber in ((pubs, False), (subs, True)):
        for topic, endpoint in endpoints.items():
            assert type_name(endpoint.msg_type) == table[topic], topic
            check_qos(topic, endpoint.qos_profile, subscriber, recorder)
    name, namespace = node.get_name(), node.get_namespace()

    def graph_matches() -> bool:
        seen_pubs = dict(ros.probe.get_publisher_names_and_types_by_node(name, namespace))
        seen_subs = dict(ros.probe.get_subscriber_names_and_types_by_node(name, namespace))
        return (all(seen_pubs.get(t) == [table[t]] for t in pubs)
                and all(seen_subs.get(t) == [table[t]] for t in subs))
    assert ros.spin_until(graph_matches, timeout=10.0), 'endpoints not seen in the ROS graph'


def joint_state(axis: str, position: float, velocity: float | None = None,
                stamp_ns: int = 0) -> Any:
    """Return a sensor_msgs/JointState with one joint."""
    from sensor_msgs.msg import JointState
    msg = JointState(name=[axis], position=[float(position)],
                     velocity=[] if velocity is None else [float(velocity)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def valve_command(axis: str, value: float, stamp_ns: int = 0) -> Any:
    """Return a /<axis>/valve_cmd message: ``effort[0]``, stamped ``stamp_ns`` (0: unstamped)."""
    from sensor_msgs.msg import JointState
    msg = JointState(name=[axis], effort=[float(value)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def pressure(value: float) -> Any:
    """Return a sensor_msgs/FluidPressure."""
    from sensor_msgs.msg import FluidPressure
    return FluidPressure(fluid_pressure=float(value))


def diagnostics_levels(arrays: Iterable[Any]) -> list[Mapping[str, Any]]:
    """Return (name, level, message, values) of every status in ``arrays``, oldest first."""
    out = []
    for array in arrays:
        for status in array.status:
            level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            out.append({'name': status.name, 'level': level, 'message': status.message,
                        'values': {kv.key: kv.value for kv in status.values}})
    return out


def collect_diagnostics(ros: Any) -> list[Any]:
    """Return the list that gathers the /diagnostics messages the probe receives."""
    from diagnostic_msgs.msg import DiagnosticArray
    return ros.collect(topics.DIAGNOSTICS, DiagnosticArray)


def params_file(directory: Path, path: Path, section: str, **values: Any) -> Path:
    """Write a copy of parameter file ``path`` with ``values`` set in ``section``; return it.

    For options a test needs away from the shipped file, in the file itself (``ros_args``
    puts ``-p`` after the files, where it would override them too).
    """
    import yaml
    doc = yaml.safe_load(path.read_text())
    doc[section]['ros__parameters'].update(values)
    out = directory / f'{path.stem}-{"-".join(sorted(values)) or "copy"}.yaml'
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def node_statuses(arrays: Iterable[Any], node_name: str) -> list[Mapping[str, Any]]:
    """Return the /diagnostics statuses of node ``node_name`` (see diagnostics_levels)."""
    return [s for s in diagnostics_levels(arrays) if s['name'].startswith(f'{node_name}: ')]


#: Parameters of a controller node driven by :class:`ControllerRig`: the rig feeds samples in
#: lockstep with the node's commands, at whatever rate the test machine allows and not at the
#: node's control period, so the timing monitor stays off (test_node_timing.py tests it).
RIG_PARAMS = {'timing_monitor': False}


class ControllerRig:
    """Feeds one controller node like the bench does: sensors and reference, sample by sample.

    Publishes from the probe node over DDS (to a node in the same graph or in another
    process); the node computes on each position message and answers with one valve command.
    Every publisher is created, and matched with the node's subscription, before the first
    sample (a best-effort sample sent before matching is lost), and each sample waits for
    the node's command (lockstep) as well as for ``period``: a rig that outruns the node's
    executor only fills queues and measures the test machine, not the node.

    Args:
        ros: The :class:`ros_harness.RosGraph`.
        axis: The axis of the node.
        timeout: Longest wait for discovery and for one command [s].
        pressures: Whether the node subscribes to the pressures (its law reads them), so
            that the rig waits for them to match too.
    """

    def __init__(self, ros: Any, axis: str = 'compression', timeout: float = 20.0,
                 pressures: bool = True) -> None:
        """Prepare the inputs of ``axis`` and collect its valve commands."""
        from sensor_msgs.msg import FluidPressure, JointState
        self.ros = ros
        self.axis = axis
        self.timeout = timeout
        self.position = 0.2
        self.reference = 0.21
        self.p1, self.p2, self.pump = 4.8e6, 5.3e6, 1.01e7
        self.send_reference = True
        self.send_position = True
        self.send_pressures = True
        self.position_stamp_ns = 0     # stamp of the last position sample (0: unstamped)
        self.stamp_step_ns = 0         # with a step, each position is stamped one step later
        self._commands = ros.collect(topics.valve_cmd(axis), JointState)
        publishers = [ros.publisher(topics.reference(axis), JointState),
                      ros.publisher(topics.position(axis), JointState)]
        pressure_publishers = [ros.publisher(topics.pressure_bottom(axis), FluidPressure),
                               ros.publisher(topics.pressure_rod(axis), FluidPressure),
                               ros.publisher(topics.PUMP_PRESSURE, FluidPressure)]
        if pressures:
            publishers += pressure_publishers
        (collector,) = [s for s in ros.probe.subscriptions
                        if s.topic_name == topics.valve_cmd(axis)]
        matched = ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers)
                                 and collector.get_publisher_count() >= 1, timeout)
        assert matched, f'the controller of {axis} did not match the rig within {timeout} s'

    def sample(self) -> None:
        """Publish one sample of every input (reference first, position last)."""
        ros, axis = self.ros, self.axis
        if self.send_reference:
            ros.publish(topics.reference(axis), joint_state(axis, self.reference, 0.0))
        if self.send_pressures:
            ros.publish(topics.pressure_bottom(axis), pressure(self.p1))
            ros.publish(topics.pressure_rod(axis), pressure(self.p2))
            ros.publish(topics.PUMP_PRESSURE, pressure(self.pump))
        if self.send_position:
            if self.stamp_step_ns:
                self.position_stamp_ns += self.stamp_step_ns
            ros.publish(topics.position(axis), joint_state(axis, self.position,
                                                           stamp_ns=self.position_stamp_ns))

    def step(self, period: float = 1e-3) -> bool:
        """Publish one sample; spin ``period`` and until its command came (False: none came).

        Without a position in the sample no command is due: it only spins ``period``.
        """
        count = len(self._commands)
        self.sample()
        self.ros.spin_for(period)
        if not self.send_position:
            return True
        return self.ros.spin_until(lambda: len(self._commands) > count, self.timeout)

    def steps(self, count: int, period: float = 1e-3) -> None:
        """Run ``count`` samples in lockstep (see :meth:`step`); fail if a command is missing."""
        for index in range(count):
            assert self.step(period), f'no command for sample {index} within {self.timeout} s'

    def run(self, seconds: float, period: float = 1e-3) -> None:
        """Run samples (lockstep, at least ``period`` apart) for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            assert self.step(period), f'no command within {self.timeout} s'

    def run_until(self, condition: Any, timeout: float = 20.0, period: float = 1e-3) -> bool:
        """Run samples until ``condition()`` holds (True) or ``timeout`` [s] passed (False)."""
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= end:
                return False
            self.step(period)
        return True

    def stop_while_driven(self, proc: Any, signum: int, timeout: float = 20.0) -> int:
        """Signal node process ``proc`` while samples keep coming; return its exit code.

        A process still running after ``timeout`` is killed (-9). The commands still in
        flight are collected before this returns.
        """
        proc.send_signal(signum)
        end = time.monotonic() + timeout
        while proc.proc.poll() is None and time.monotonic() < end:
            self.sample()
            self.ros.spin_for(1e-3)
        code = proc.proc.poll()
        if code is None:
            proc.kill()
            code = -9
        self.ros.spin_for(0.5)
        return code

    def commands(self) -> list[float]:
        """Return every valve command received so far."""
        return [m.effort[0] for m in self._commands]

    def command_stamps(self) -> list[int]:
        """Return the header stamps [ns] of every valve command received so far."""
        return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                for m in self._commands]


class LifecycleClient:
    """Drives a lifecycle node through its services, as ``ros2 lifecycle set/get`` do.

    Clients of ``/<node>/change_state`` and ``/<node>/get_state`` (lifecycle_msgs) on the
    probe node of ``ros``; every call spins the graph until the answer arrived.

    Args:
        ros: The :class:`ros_harness.RosGraph`.
        node: Fully qualified node name, e.g. ``'/can_bridge'``.
        timeout: Largest wait for the services and for each answer [s].
    """

    def __init__(self, ros: Any, node: str, timeout: float = 10.0) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState
        self.ros = ros
        self.node = node
        self.timeout = timeout
        self._change = ros.probe.create_client(ChangeState, f'{node}/change_state')
        self._get = ros.probe.create_client(GetState, f'{node}/get_state')
        for client in (self._change, self._get):
            assert ros.spin_until(client.service_is_ready, timeout), \
                f'{client.srv_name} not available after {timeout} s'

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, self.timeout), \
            f'no answer from {client.srv_name} after {self.timeout} s'
        return future.result()

    def change(self, transition: str) -> bool:
        """Request a transition by its label (configure, activate, ...); True on success.

        False when the transition failed or does not exist from the current state, which is
        what ``ros2 lifecycle set`` reports as "Transitioning failed".
        """
        from lifecycle_msgs.srv import ChangeState
        request = ChangeState.Request()
        request.transition.label = transition
        return bool(self._call(self._change, request).success)

    def state(self) -> str:
        """Return the label of the node's current state: unconfigured, inactive, active..."""
        from lifecycle_msgs.srv import GetState
        return self._call(self._get, GetState.Request()).current_state.label
