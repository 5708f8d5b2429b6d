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

"""What a 1 kHz message costs a process on the EventsExecutor (issue 10): prints numbers.

    python tools/message_cost.py                 # 8 s per case
    python tools/message_cost.py --seconds 4

One process, one node, one EventsExecutor, a 1 ms timer that publishes plant_sim's nine
sensor topics (:func:`hydroservo_ros.nodes.common.sensor_outputs`), in these cases:

- ``messages``: as Python messages (``fill_sensor_message``, then ``publish(msg)``);
- ``bytes``: as their serialized bytes (:class:`~hydroservo_ros.nodes.common.
  SerializedSensor`, ``publish(bytes)``), what plant_sim does;
- ``bytes + k subscriptions``: the same, with k of the topics also subscribed to in the
  process (a callback that does nothing): what each subscription of a 1 kHz topic costs,
  its take, deserialization and callback;
- ``bytes + k decoded``: the same subscriptions taken serialized and read by rosbags
  (:meth:`~hydroservo_ros.nodes.common.BenchNode.create_decoded_subscription`), what the
  controllers and plant_sim do.

Each case prints the process's CPU (user + system over the window, 100 = one core) and the
timer's achieved rate. Private DDS graph (random domain, shared memory). Other load on the
machine changes the numbers: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import time

os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'SHM')
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 232)))


def measure(seconds: float, serialized: bool, subscriptions: int,
            decoded: bool = False) -> tuple[float, float]:
    """Run one case; return (CPU % of one core, timer rate [Hz])."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from hydroservo_ros.model.measurement import AxisMeasurement
    from hydroservo_ros.nodes.common import (fill_sensor_message, SENSOR_QOS, sensor_outputs,
                                             SerializedSensor)
    context = rclpy.Context()
    rclpy.init(context=context)
    from hydroservo_ros.nodes.common import BenchNode
    node = BenchNode('message_cost', context=context)
    outputs = sensor_outputs()
    pubs = [(node.create_publisher(t, topic, SENSOR_QOS), msg, kind,
             SerializedSensor(msg, kind, axis)) for t, topic, axis, kind, msg in outputs]
    subscribe = node.create_decoded_subscription if decoded else node.create_subscription
    for t, topic, _, _, _ in outputs[:subscriptions]:
        subscribe(t, topic, lambda msg: None, SENSOR_QOS)
    measurement = AxisMeasurement(0.0, 0.2, 4.8e6, 5.3e6, 1.01e7, 2.7e3)
    ticks = [0]

    def tick() -> None:
        stamp = time.time_ns()
        for pub, msg, kind, sensor in pubs:
            if serialized:
                pub.publish(sensor.fill(measurement, stamp))
            else:
                fill_sensor_message(msg, kind, measurement, stamp)
                pub.publish(msg)
        ticks[0] += 1
    node.create_timer(1.0e-3, tick)
    executor = EventsExecutor(context=context)
    executor.add_node(node)

    def spin(duration: float) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    spin(1.0)
    before, t0, n0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic(), ticks[0]
    spin(seconds)
    after, wall = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - t0
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / wall
    return 100.0 * cpu, (ticks[0] - n0) / wall


def main() -> None:
    """Print the CPU of each case."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=8.0, help='window per case [s]')
    args = parser.parse_args()
    print(f'load average before: {os.getloadavg()[0]:.2f}')
    cases = [('messages', False, 0, False), ('bytes', True, 0, False)] + [
        (f'bytes + {k} subscriptions', True, k, False) for k in (3, 6, 9)] + [
        (f'bytes + {k} decoded', True, k, True) for k in (3, 6, 9)]
    for name, serialized, k, decoded in cases:
        cpu, rate = measure(args.seconds, serialized, k, decoded)
        print(f'{name:26s} CPU {cpu:5.1f} % of a core, timer {rate:6.1f} Hz')
    print(f'load average after: {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
