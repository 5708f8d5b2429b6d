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

"""The composed process's DDS writer thread (hydroservo_ros.nodes.dds_writer), on real rclpy.

Its messages reach a DDS subscriber byte for byte and in order; the queue is written out
before the thread ends; while a write blocks, the thread that queues is not held up.
"""

import threading
import time

from hydroservo_ros.nodes import dds_writer
from requires import requires

pytestmark = requires('rclpy')


def _subscribed(ros, topic):
    """Return (an rclpy publisher of ``topic``, what a DDS subscription of it receives)."""
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64
    node = ros.probe
    publisher = node.create_publisher(Float64, topic, QoSProfile(depth=1000))
    got = ros.collect(topic, Float64, QoSProfile(depth=1000))
    assert ros.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout=10.0)
    return publisher, got


def _cdr(value):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    return serialize_message(Float64(data=value))


def test_queued_bytes_reach_a_dds_subscriber_in_order_and_are_flushed_at_the_stop(ros):
    writer = dds_writer.start()
    assert writer is not None, 'librcl not loadable by ctypes next to rclpy'
    publisher, got = _subscribed(ros, '/dds_writer_order')
    for k in range(200):
        writer.write(publisher, _cdr(float(k)))
    writer.flush_and_stop()
    assert writer.written == 200 and writer.failed == 0 and writer.dropped == 0
    assert ros.spin_until(lambda: len(got) == 200, timeout=10.0), len(got)
    assert [m.data for m in got] == [float(k) for k in range(200)]


def test_a_blocked_write_does_not_hold_up_the_queueing_thread(ros, monkeypatch):
    """The real rcl write, held back by an event: queueing meanwhile costs microseconds."""
    entered, release = threading.Event(), threading.Event()
    publish = dds_writer._load_publish()

    def held_back(*args):
        entered.set()
        release.wait(10.0)         # ctypes released the GIL: the test thread runs on
        return publish(*args)
    monkeypatch.setattr(dds_writer, 'MAX_QUEUED', 50)
    writer = dds_writer.DdsWriter(held_back)
    publisher, got = _subscribed(ros, '/dds_writer_blocked')
    writer.write(publisher, _cdr(0.0))
    assert entered.wait(10.0)
    start = time.perf_counter()
    for k in range(1, 100):
        writer.write(publisher, _cdr(float(k)))
    queued_in = time.perf_counter() - start
    assert queued_in < 0.05, f'queueing 99 messages took {queued_in * 1e3:.1f} ms'
    release.set()
    writer.flush_and_stop()
    # The first message was being written; of the 99 queued behind it the oldest beyond 50
    # were dropped, and counted.
    assert writer.dropped == 49 and writer.written == 51 and writer.failed == 0
    assert ros.spin_until(lambda: len(got) == 51, timeout=10.0), len(got)
    assert [m.data for m in got] == [0.0] + [float(k) for k in range(50, 100)]


def test_a_destroyed_publisher_is_a_failed_write_not_an_exception(ros):
    writer = dds_writer.start()
    publisher, _ = _subscribed(ros, '/dds_writer_destroyed')
    ros.probe.destroy_publisher(publisher)
    writer.write(publisher, _cdr(1.0))
    writer.flush_and_stop()
    assert (writer.written, writer.failed) == (0, 1)
