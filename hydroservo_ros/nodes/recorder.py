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

"""recorder node: records bench topics to a rosbag2 bag with rosbags, for machines without rosbag2.

    ros2 run hydroservo_ros recorder --ros-args --params-file config/recorder.yaml
        -p output:=runs/sine_smc

The bag is what ``ros2 bag record -s mcap`` writes (metadata.yaml plus one .mcap or .db3
file, rosbag2 format version 9): messages are received serialized (``raw=True``) and written
unchanged, stamped with the receive time, each topic with the QoS its publishers offer
(sensor topics, references and valve commands best effort, /diagnostics reliable,
/hydroservo/config transient local) so that ``ros2 bag play`` republishes them the same way.
``python -m hydroservo_ros report`` reads this bag and one written by ``ros2 bag record``
alike.

The run's configuration is embedded twice: every node of the package publishes its own
parameters on the latched /hydroservo/config; the recorder writes each such message as it
arrives and, when it stops, one merged /hydroservo/config message (every node's section,
the controllers per axis, the control period and the recorder's own settings), the last one
in the bag, which is the one the report reads. The merged YAML also goes to the bag's
metadata (``custom_data['hydroservo_config']``).

Keeping every sample
    The recorder takes about 11 000 messages a second (nine sensor topics, a reference and a
    valve command at 1 kHz) on a machine whose cores also run the simulator and the
    controller. So its subscriptions of those 1 kHz streams keep a history of
    ``RECORDER_DEPTH`` messages (1 s at 1 kHz; the reliability and durability stay the
    table's, best effort on the sensors to match their publishers) instead of the table's 5
    or 10: a scheduling gap of the recorder shorter than that loses nothing. The node spins
    with rclpy's EventsExecutor by default (parameter ``executor``; in C++: a fraction of the
    SingleThreadedExecutor's cost per message) and the callback does nothing but hand the
    serialized bytes to the
    writer, stamped with the system clock (``time.time_ns``, as ``ros2 bag record`` without
    ``--use-sim-time``; the node clock when ``use_sim_time`` is set at start-up).

What the recorder cannot keep: the sensor topics are best effort, and a sample that never
reaches the recorder's process is gone. Each subscription counts those through its DDS
``message_lost`` event (sequence gaps of a publisher); /diagnostics reports them per window
(WARN), the final log line and the bag's metadata per topic (custom_data, read by
:func:`hydroservo_ros.experiment.bag.lost_in_transport`). Measured with
tools/recorder_loss.py in the 1 kHz closed loop on an idle 2-core machine: the recorder gets
more position samples than a plain rclpy subscriber next to it, and the few of the
subscriber's that it misses (0-5 %, in runs of 10-100 ms that hit every topic at once) are
fewer than, or as many as, DDS reports lost: everything that reaches the process is written
(before the fix, 12-20 % of the subscriber's samples were missing).

A topic that has publishers in the graph but never reached the recorder (a QoS mismatch, or
a DDS match that never happened: once in CI the recorder got no /compression/reference
while the controller did) is named on /diagnostics (WARN, ``silent_with_publishers``), and
the final log lines name every topic with no message recorded.

A bag from sample 0 (lockstep): with ``await_publishers`` (topics, not the positions) the
recorder subscribes to the positions only once each of those topics has a matched publisher
(``Subscription.get_publisher_count``, polled on the steady clock), or after
``await_timeout`` with a warning. plant_sim's ``lockstep_wait_for: recorder`` holds sample 0
until it sees the recorder's position subscription, so the controllers' and references'
first messages reach the bag as well (sim.launch.py sets both for ``clock:=lockstep``;
/diagnostics lists the topics still awaited, ``awaiting_publishers``).

Stopping: SIGINT or SIGTERM (``ros2 launch`` sends SIGINT) closes the bag cleanly.
"""

from __future__ import annotations

from pathlib import Path
import re
import time
from typing import Any

import hydroservo_ros
from hydroservo_ros import messages, topics
from hydroservo_ros.experiment import bag
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.nodes.common import (BenchNode, ConfigPublisher, DiagnosticsPublisher,
                                         now_ns, ParameterGroups, qos_for, RECORDER, run)
from hydroservo_ros.nodes.options import RECORDER_READ_ONLY, RecorderParams
from hydroservo_ros.params import ParameterError
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSSubscriptionEventType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
import yaml

NODE_NAME = RECORDER
#: Key of the merged configuration in the bag's metadata custom_data.
CUSTOM_DATA_KEY = 'hydroservo_config'
#: History depth of the recorder's subscriptions of the 1 kHz topics: 1 s of samples.
RECORDER_DEPTH = 1000
#: How often the recorder looks for the ``await_publishers`` matches [s] (steady clock).
AWAIT_POLL_PERIOD = 0.01


def _names(text: str) -> list[str]:
    """Return the topic names in ``text``, separated by commas or whitespace."""
    return [t for t in re.split(r'[\s,]+', text.strip()) if t]


def topic_list(text: str) -> list[str]:
    """Return the topics named in ``text`` (commas or whitespace); empty: the whole table.

    Raises:
        ParameterError: for a topic that is not in the table.
    """
    table = topics.all_topics(AXES)
    names = _names(text)
    if not names:
        return list(table)
    unknown = [t for t in names if t not in table]
    if unknown:
        raise ParameterError(f'parameter topics = {text!r}: not in the topic table: '
                             f'{", ".join(unknown)}; allowed: {", ".join(table)}')
    return list(dict.fromkeys(names))


def position_topics() -> set[str]:
    """Return the position topics of both axes (the ones ``await_publishers`` defers)."""
    return {topics.position(axis) for axis in AXES}


def awaited_topics(text: str, recorded: list[str]) -> list[str]:
    """Return the topics of ``await_publishers``: recorded ones, not positions.

    Raises:
        ParameterError: for a topic that is not recorded, or a position.
    """
    names = _names(text)
    allowed = [t for t in recorded if t not in position_topics()]
    wrong = [t for t in names if t not in allowed]
    if wrong:
        raise ParameterError(f'parameter await_publishers = {text!r}: {", ".join(wrong)} '
                             'not allowed; allowed: the recorded topics but the positions: '
                             f'{", ".join(allowed)}')
    return list(dict.fromkeys(names))


def subscription_qos(topic: str) -> QoSProfile:
    """Return the QoS of the recorder's subscription of ``topic``.

    The table's (:func:`~hydroservo_ros.nodes.common.qos_for`), but keep last
    ``RECORDER_DEPTH`` on the 1 kHz streams (sensors, references, valve commands); /diagnostics
    and /hydroservo/config keep the table's depth.
    """
    qos = qos_for(topic, subscriber=True)
    if topic in (topics.CONFIG, topics.DIAGNOSTICS):
        return qos
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORDER_DEPTH,
                      reliability=qos.reliability, durability=qos.durability)


def bag_qos(topic: str) -> Any:
    """Return the rosbags Qos its publishers offer on ``topic`` (for ``ros2 bag play``)."""
    if topic == topics.CONFIG:
        return bag.latched_qos()
    if qos_for(topic).reliability == ReliabilityPolicy.BEST_EFFORT:
        return bag.sensor_qos()
    return bag.diagnostics_qos()


class RecorderNode(BenchNode):
    """Records the configured topics to a rosbag2 bag (see the module docstring).

    Raises:
        ParameterError: invalid parameters, an unknown topic or an existing output path.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        from rosbags.typesys import get_typestore, Stores
        self.param_groups = ParameterGroups(self, [RecorderParams],
                                            read_only=RECORDER_READ_ONLY,
                                            on_change=self._on_change)
        params: RecorderParams = self.param_groups.objects[0]
        self._params = params
        self.topics = topic_list(params.topics)
        self._awaited = awaited_topics(params.await_publishers, self.topics)
        output = params.output or time.strftime('hydroservo_%Y%m%d_%H%M%S')
        self.path = Path(output).expanduser().resolve()
        if self.path.exists():
            raise ParameterError(f'parameter output = {output!r}: {self.path} exists already; '
                                 'rosbag2 bags are never overwritten, choose a new path')
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        plugin = StoragePlugin.MCAP if params.storage == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        try:
            self._writer.open()
        except (OSError, WriterError) as exc:
            cause = exc.__cause__ if isinstance(exc.__cause__, OSError) else exc
            reason = (f'{self.path.parent} does not exist'
                      if isinstance(cause, FileNotFoundError)
                      else getattr(cause, 'strerror', None) or str(cause))
            raise ParameterError(f'parameter output = {output!r}: cannot create the bag '
                                 f'{self.path}: {reason}') from None
        self._closed = False
        self._table = topics.all_topics(AXES)
        self._connections: dict[str, Any] = {}
        # One [count] list per topic: the callback's only bookkeeping is one increment.
        self._counts = {topic: [0] for topic in self.topics}
        self._lost_events: dict[str, Any] = {}
        self._lost_final: dict[str, int] | None = None
        self._window_start = dict.fromkeys(self.topics, 0)
        self._lost_window_start = dict.fromkeys(self.topics, 0)
        self._configs: dict[str, str] = {}
        use_sim_time = self.get_parameter('use_sim_time').value
        self._receive_ns = (lambda: now_ns(self)) if use_sim_time else time.time_ns
        self._types = messages.MessageTypes.from_ros()
        self._recorded_subscriptions: dict[str, Any] = {}
        for topic in self.topics:
            self._connections[topic] = self._writer.add_connection(
                topic, self._table[topic], typestore=self._typestore,
                offered_qos_profiles=[bag_qos(topic)])
        # The positions last: plant_sim's lockstep_wait_for sees this node's subscription of
        # them, so sample 0 is published once the awaited publishers are matched here too.
        self._deferred = ([t for t in self.topics if t in position_topics()]
                          if self._awaited else [])
        for topic in self.topics:
            if topic not in self._deferred:
                self._subscribe(topic)
        self._await_timer = None
        self._await_started = time.monotonic()
        if self._deferred:
            self._await_timer = self.create_timer(
                AWAIT_POLL_PERIOD, self._check_awaited,
                clock=Clock(clock_type=ClockType.STEADY_TIME))
        if topics.CONFIG not in self._connections:
            self._connections[topics.CONFIG] = None   # merged config only, see on_shutdown
        self._started_ns = now_ns(self)
        self._diagnostics = DiagnosticsPublisher(self)
        self._config = ConfigPublisher(self)
        self._config.publish(self.param_groups.flat(), bag=str(self.path))
        self._diag_timer = self.create_timer(params.diagnostics_period,
                                             self._publish_diagnostics)
        self.get_logger().info(
            f'recording {len(self.topics)} topics to {self.path} ({params.storage})'
            + (f'; the positions once a publisher is matched on {", ".join(self._awaited)}'
               if self._deferred else ''))

    def _subscribe(self, topic: str) -> None:
        subscription = self.create_subscription(
            self._types.get(self._table[topic]), topic, self._callback(topic),
            subscription_qos(topic), raw=True)
        self._recorded_subscriptions[topic] = subscription
        # The message_lost status is polled (lost()), not given to the executor as an
        # event callback: rclpy's EventsExecutor runs such a Waitable through asyncio at
        # every event, and a recorder that stopped answering SIGINT under load (twice in
        # CI) had 15 of them. The handle is the one rclpy's EventHandler wraps.
        with subscription.handle:
            self._lost_events[topic] = _rclpy.EventHandle(
                subscription.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)

    def awaiting(self) -> list[str]:
        """Return the awaited topics with no matched publisher while the positions wait."""
        if not self._deferred:
            return []
        subscriptions = self._recorded_subscriptions
        return [t for t in self._awaited if subscriptions[t].get_publisher_count() < 1]

    def _check_awaited(self) -> None:
        missing = self.awaiting()
        waited = time.monotonic() - self._await_started
        if missing and waited < self._params.await_timeout:
            return
        self.destroy_timer(self._await_timer)
        self._await_timer = None
        if missing:
            self.get_logger().warn(
                f'no publisher matched on {", ".join(missing)} after {waited:.1f} s '
                f'(await_timeout): subscribing to the positions anyway; the bag may lack '
                'the first messages of those topics')
        else:
            self.get_logger().info(
                f'publishers matched on {", ".join(self._awaited)} after {waited:.2f} s: '
                f'subscribing to {", ".join(self._deferred)}')
        deferred, self._deferred = self._deferred, []
        for topic in deferred:
            self._subscribe(topic)

    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        params: RecorderParams = new[0]
        if params.diagnostics_period != self._params.diagnostics_period:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(params.diagnostics_period,
                                                 self._publish_diagnostics)
        self._params = params

    def _callback(self, topic: str):
        connection = self._connections[topic]
        write = self._writer.write
        receive_ns = self._receive_ns
        counter = self._counts[topic]

        if topic == topics.CONFIG:
            def config_callback(data: bytes) -> None:
                if not self._closed:
                    write(connection, receive_ns(), data)
                    counter[0] += 1
                    self._remember_config(data)
            return config_callback

        def callback(data: bytes) -> None:   # the 1 kHz path: keep it this short
            if not self._closed:
                write(connection, receive_ns(), data)
                counter[0] += 1
        return callback

    def counts(self) -> dict[str, int]:
        """Return the number of messages written so far, by topic."""
        return {topic: counter[0] for topic, counter in self._counts.items()}

    def lost(self) -> dict[str, int]:
        """Return the messages DDS reported lost before they reached the recorder, by topic.

        The subscriptions' ``message_lost`` event (rmw ``RMW_EVENT_MESSAGE_LOST``; Fast DDS
        raises it for the gaps in a writer's sequence numbers): samples that never reached
        this process, e.g. while its DDS receive thread got no CPU. Every sample that does
        reach it is written. Read from each subscription's status (cumulative counts).
        """
        if self._lost_final is not None:
            return dict(self._lost_final)
        out = {}
        for topic, event in self._lost_events.items():
            with event:
                out[topic] = int(event.take_event().total_count)
        return out

    def unmatched(self, candidates: list[str] | None = None) -> list[str]:
        """Return the topics with publishers in the graph and no message recorded yet.

        Args:
            candidates: Topics to check (default: every recorded topic but the config).
        """
        counts = self.counts()
        if candidates is None:
            candidates = [t for t in self.topics if t != topics.CONFIG]
        return [t for t in candidates if counts.get(t) == 0 and self.count_publishers(t) > 0]

    def _remember_config(self, data: bytes) -> None:
        try:
            text = self._typestore.deserialize_cdr(data, topics.STRING).data
            doc = yaml.safe_load(text)
        except Exception as exc:  # noqa: BLE001 - a foreign publisher; keep recording
            self.warn_throttled('config', f'{topics.CONFIG}: undecodable message ignored: {exc!r}')
            return
        key = str(doc.get('node', len(self._configs))) if isinstance(doc, dict) else ''
        self._configs[key] = text

    def merged_config(self) -> str:
        """Return the YAML of the merged /hydroservo/config (as :func:`bag.config_yaml`)."""
        merged: dict[str, Any] = {}
        controllers: dict[str, str] = {}
        control_period = None
        extra: dict[str, Any] = {}
        for text in self._configs.values():
            try:
                parsed = bag.parse_config_yaml(text)
                doc = yaml.safe_load(text)
            except (ValueError, yaml.YAMLError):
                continue
            merged.update(parsed.config)
            controllers.update(parsed.controllers or {})
            if parsed.control_period is not None:
                control_period = parsed.control_period
            for key, value in doc.items():
                if key not in ('config', 'controllers', 'control_period', 'node',
                               bag.VERSION_KEY):
                    extra[key] = value
        merged[self.get_fully_qualified_name()] = dict(self.param_groups.flat(),
                                                       bag=str(self.path), topics=self.topics)
        doc: dict[str, Any] = {bag.VERSION_KEY: hydroservo_ros.__version__}
        if control_period is not None:
            doc['control_period'] = control_period
        doc['controllers'] = controllers
        doc.update(extra)
        doc['config'] = merged
        return yaml.safe_dump(doc, sort_keys=False)

    def _publish_diagnostics(self) -> None:
        counts, lost = self.counts(), self.lost()
        silent = [t for t, n in counts.items()
                  if n == self._window_start[t] and t != topics.CONFIG]
        lost_now = {t: n - self._lost_window_start[t] for t, n in lost.items()
                    if n > self._lost_window_start[t]}
        # A silent topic that has publishers: their QoS does not match, or DDS never matched
        # this reader (seen once in CI: the recorder got nothing on a topic the controller got).
        unmatched = self.unmatched(silent)
        problems = []
        if unmatched:
            problems.append(f'no messages on {", ".join(unmatched)} although it has '
                            'publishers: QoS mismatch or no DDS match')
        if silent:
            problems.append(f'no messages on {len(silent)} topics')
        if lost_now:
            problems.append(f'{sum(lost_now.values())} messages lost in transport on '
                            f'{len(lost_now)} topics')
        self._diagnostics.publish([messages.DiagnosticStatusData(
            level=messages.WARN if problems else messages.OK,
            name=f'{self.get_name()}: bag', hardware_id='recorder',
            message='; '.join(problems) or 'recording',
            values={'bag': str(self.path), 'messages': str(sum(counts.values())),
                    'silent_topics': ' '.join(silent),
                    'silent_with_publishers': ' '.join(unmatched),
                    'awaiting_publishers': ' '.join(self.awaiting()),
                    'lost_in_transport': str(sum(lost.values())),
                    'lost_in_transport_window': ' '.join(f'{t}={n}'
                                                         for t, n in lost_now.items())})])
        self._window_start = counts
        self._lost_window_start = lost

    def close(self) -> None:
        """Write the merged configuration and close the bag (idempotent)."""
        if self._closed:
            return
        self._closed = True
        text = self.merged_config()
        try:
            connection = self._connections.get(topics.CONFIG)
            if connection is None:
                connection = self._writer.add_connection(
                    topics.CONFIG, topics.STRING, typestore=self._typestore,
                    offered_qos_profiles=[bag.latched_qos()])
            types = messages.MessageTypes.from_typestore(self._typestore)
            self._writer.write(connection, max(now_ns(self), self._started_ns),
                               self._typestore.serialize_cdr(types.string(text),
                                                             topics.STRING))
            if hasattr(self._writer, 'set_custom_data'):
                self._writer.set_custom_data(CUSTOM_DATA_KEY, text)
                self._writer.set_custom_data(bag.LOST_KEY, yaml.safe_dump(self.lost()))
        finally:
            self._writer.close()
            self._lost_final = self.lost()
            for event in self._lost_events.values():
                event.destroy_when_not_in_use()
        total = sum(self.counts().values())
        lost = {t: n for t, n in self.lost().items() if n}
        empty = [t for t, n in self.counts().items() if n == 0 and t != topics.CONFIG]
        self.get_logger().info(
            f'bag closed: {self.path} ({total} messages; lost in transport before reaching '
            f'the recorder: {sum(lost.values())}'
            + (f': {", ".join(f"{t} {n}" for t, n in lost.items())})' if lost else ')'))
        if empty:
            self.get_logger().warn(f'no message recorded on {len(empty)} topics: '
                                   f'{", ".join(empty)}')

    def on_shutdown(self) -> None:
        """Close the bag cleanly."""
        self.close()


def main(args: list[str] | None = None) -> int:
    """Run the recorder node until SIGINT/SIGTERM, then close the bag."""
    return run(RecorderNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
