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

"""Intra-process delivery of the 1 kHz topics between the nodes of one composed process.

As rclcpp's intra-process communication for composed nodes: a message that a node of the
process publishes on a topic served here goes out over DDS as usual (the recorder, ``ros2
topic echo`` and any other process get it), and reaches the subscribers of the same process
from a queue, not through DDS. The nodes subscribe to such a topic here instead of with
DDS, so a publisher of another process on it is not heard: :func:`install` serves only the
topics the process itself publishes (the composed graph's sensors, references and valve
commands).

A take through DDS cost the one thread of the composed graph 30-45 us per message; from the
queue a message costs its decoding. The queue is drained by a task of the executor
(``create_task``: the EventsExecutor runs it from its event queue, as it would a DDS
message), never inside the publisher's own callback (no re-entry into the plant's tick or
lockstep step); one drain takes only the messages queued when it starts, so the executor's
other events (timers, /clock) interleave.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Callable

from hydroservo_ros.nodes import dds_writer

#: A subscriber's callback: the message's CDR bytes.
BytesCallback = Callable[[bytes], None]
#: Messages of one topic a drain delivers at most, the newest: the depth of the topics'
#: keep-last QoS (the sensor-data profile), as a DDS reader that fell behind would see them.
DEPTH = 5

_hub: IntraProcess | None = None


class IntraProcessSubscription:
    """A subscription served in-process (``destroy_subscription`` of a BenchNode takes it)."""

    def __init__(self, hub: IntraProcess, topic: str, callback: BytesCallback) -> None:
        self.hub = hub
        self.topic_name = topic
        self.callback = callback

    def destroy(self) -> None:
        """Stop the delivery to this subscription."""
        self.hub.unsubscribe(self)


class IntraProcess:
    """The in-process subscribers of the served topics and the queue between them.

    Args:
        served: The topics delivered in-process.
    """

    def __init__(self, served: frozenset[str], writer: dds_writer.DdsWriter | None = None) -> None:
        self.served = frozenset(served)
        self.writer = writer
        self._subscribers: dict[str, list[IntraProcessSubscription]] = {}
        self._queue: deque[tuple[str, bytes]] = deque()
        self._executor: Any = None
        self._pending = False
        self.delivered = 0

    def stop_writer(self) -> dds_writer.DdsWriter | None:
        """Write the DDS messages that wait, then write synchronously; return the writer."""
        writer, self.writer = self.writer, None
        if writer is not None:
            writer.flush_and_stop()
        return writer

    def bind(self, executor: Any) -> None:
        """Drain the queue in ``executor``'s tasks (None: stop); what waits is drained then."""
        self._executor = executor
        self._pending = False
        self.kick()

    def subscribe(self, topic: str, callback: BytesCallback) -> IntraProcessSubscription:
        """Deliver the messages published in-process on ``topic`` to ``callback``."""
        subscription = IntraProcessSubscription(self, topic, callback)
        self._subscribers.setdefault(topic, []).append(subscription)
        return subscription

    def unsubscribe(self, subscription: IntraProcessSubscription) -> None:
        """Stop delivering to ``subscription`` (queued messages are not delivered to it)."""
        subscribers = self._subscribers.get(subscription.topic_name, [])
        if subscription in subscribers:
            subscribers.remove(subscription)

    def deliver(self, topic: str, data: bytes) -> None:
        """Queue ``data`` for the subscribers of ``topic`` in this process."""
        if not self._subscribers.get(topic):
            return
        self._queue.append((topic, data))
        self.kick()

    def kick(self) -> None:
        """Trigger the drain if messages wait (also once the executor spins the nodes)."""
        if self._queue and not self._pending and self._executor is not None:
            self._pending = True
            self._executor.create_task(self._drain)

    def _drain(self) -> None:
        self._pending = False
        queue, subscribers = self._queue, self._subscribers
        batch = [queue.popleft() for _ in range(len(queue))]
        if len(batch) > DEPTH:
            batch = _newest(batch, DEPTH)
        for topic, data in batch:
            for subscription in tuple(subscribers.get(topic, ())):
                self.delivered += 1
                subscription.callback(data)
        self.kick()


def _newest(batch: list[tuple[str, bytes]], depth: int) -> list[tuple[str, bytes]]:
    """Return ``batch`` without all but the newest ``depth`` messages of each topic."""
    seen: dict[str, int] = {}
    keep = []
    for item in reversed(batch):
        seen[item[0]] = seen.get(item[0], 0) + 1
        if seen[item[0]] <= depth:
            keep.append(item)
    keep.reverse()
    return keep


def install(served: frozenset[str], dds_thread: bool = True) -> IntraProcess:
    """Serve ``served`` in-process for the nodes built from now on in this process.

    Args:
        served: The topics delivered in-process.
        dds_thread: Write their DDS messages on a thread of their own
            (:mod:`hydroservo_ros.nodes.dds_writer`) where rcl allows it.
    """
    global _hub
    _hub = IntraProcess(served, dds_writer.start() if dds_thread else None)
    return _hub


def current() -> IntraProcess | None:
    """Return the process's intra-process delivery, None where there is none."""
    return _hub


def uninstall() -> None:
    """Stop serving (the nodes are gone)."""
    global _hub
    if _hub is not None:
        _hub.stop_writer()
    _hub = None
