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

"""plant_sim's serialized sensor messages read back as the messages, by rclpy and by rosbags."""

import copy
import random

from hydroservo_ros.model.measurement import AxisMeasurement
import pytest
from requires import requires

pytestmark = requires('rclpy')


def _measurements(n: int, seed: int) -> list[tuple[AxisMeasurement, int]]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        m = AxisMeasurement(0.0, rng.uniform(-0.1, 0.5), rng.uniform(1.0e5, 3.0e7),
                            rng.uniform(1.0e5, 3.0e7), rng.uniform(1.0e5, 3.0e7),
                            rng.uniform(-3.0e4, 3.0e4))
        out.append((m, rng.randrange(0, 2 ** 31 * 10 ** 9)))
    return out + [(AxisMeasurement(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0),
                  (AxisMeasurement(0.0, -0.0, float('inf'), 1e-300, -1e300, 5e-324),
                   2 ** 31 * 10 ** 9 - 1)]


@pytest.mark.parametrize('index', range(9))
def test_bytes_read_back_as_the_filled_message(index):
    from hydroservo_ros.nodes.common import (fill_sensor_message, SENSOR_FIELDS,
                                             sensor_outputs, SerializedSensor)
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    msg_type, topic, axis, kind, template = sensor_outputs()[index]
    type_name = f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'
    sensor = SerializedSensor(template, kind, axis)
    for measurement, stamp in _measurements(200, index):
        expected = copy.deepcopy(template)
        fill_sensor_message(expected, kind, measurement, stamp)
        data = sensor.fill(measurement, stamp)
        assert deserialize_message(data, msg_type) == expected, topic
        # rosbags' reader (the report's) is strict about the length: no trailing bytes.
        back = typestore.deserialize_cdr(data, type_name)
        assert back.header.stamp.sec * 10 ** 9 + back.header.stamp.nanosec == stamp
        assert back.header.frame_id == template.header.frame_id
        value = getattr(measurement, SENSOR_FIELDS[kind])
        if kind == 'position':
            got = back.position[0]
        elif kind == 'force':
            got = back.wrench.force.z
        else:
            got = back.fluid_pressure
        assert got == value


def test_a_message_of_another_layout_is_refused():
    # The position template with a velocity entry: the bag layout has none, so the bytes do
    # not read back as this message and plant_sim would publish messages instead.
    from hydroservo_ros.nodes.common import sensor_outputs, SerializedSensor
    msg_type, _, axis, kind, template = sensor_outputs()[0]
    other = copy.deepcopy(template)
    other.velocity = [0.0]
    with pytest.raises(ValueError, match='do not read back'):
        SerializedSensor(other, kind, axis)


@pytest.mark.parametrize('kind', ['command', 'reference'])
def test_commands_and_references_read_back_as_the_filled_message(kind):
    """The controllers' commands and the references' bytes (SerializedMessage), both readers."""
    from hydroservo_ros.nodes.common import (command_message, fill_command, fill_reference,
                                             MessageDecoder, SerializedMessage)
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header
    if kind == 'command':
        template = command_message('traction')

        def fill(msg, stamp, value):
            fill_command(msg, value, stamp)
    else:
        template = JointState(header=Header(frame_id=''), name=['traction'], position=[0.0],
                              velocity=[0.0], effort=[])
        fill = fill_reference
    message = SerializedMessage(template, kind, 'traction', fill)
    decoder = MessageDecoder(JointState)
    rng = random.Random(7)
    for _ in range(200):
        stamp = rng.randrange(0, 2 ** 31 * 10 ** 9)
        values = [rng.uniform(-1.0, 1.0) for _ in range(1 if kind == 'command' else 2)]
        expected = copy.deepcopy(template)
        fill(expected, stamp, *values)
        data = message.serialize(stamp, *values)
        assert deserialize_message(data, JointState) == expected
        back = decoder.decode(data)                                    # rosbags
        assert back.header.stamp.sec * 10 ** 9 + back.header.stamp.nanosec == stamp
        assert list(back.name) == ['traction']
        got = [back.effort[0]] if kind == 'command' else [back.position[0], back.velocity[0]]
        assert got == values
    assert (decoder.fallbacks, decoder.dropped) == (0, 0)


def test_the_decoder_reads_what_rosbags_refuses_with_rclpy_and_drops_what_neither_reads():
    from hydroservo_ros.nodes.common import MessageDecoder
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import FluidPressure
    decoder = MessageDecoder(FluidPressure)
    msg = FluidPressure(fluid_pressure=4.8e6, variance=2.5e3)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    data = bytes(serialize_message(msg))
    read = decoder.decode(data)
    assert (read.fluid_pressure, read.variance, read.header.stamp.nanosec) == (4.8e6, 2.5e3, 345)
    assert type(read) is not FluidPressure and decoder.fallbacks == 0      # rosbags read it
    # Trailing bytes: rosbags refuses the length, rclpy (Fast CDR) reads the message.
    padded = decoder.decode(data + bytes(8))
    assert type(padded) is FluidPressure and padded == msg and decoder.fallbacks == 1
    assert decoder.decode(b'\x00\x01\x00\x00\x07') is None and decoder.dropped == 1
    assert decoder.decode(b'') is None and decoder.dropped == 2


def test_a_decoded_subscription_hands_over_messages_and_drops_unreadable_bytes(ros):
    """Real rclpy: a message, unreadable bytes (warned, not handed over), a message."""
    from hydroservo_ros import topics
    from hydroservo_ros.nodes.common import BenchNode, SENSOR_QOS
    from sensor_msgs.msg import FluidPressure
    topic = topics.PUMP_PRESSURE
    node = BenchNode('decoded_subscriber', context=ros.context)
    ros.nodes.append(node)
    ros.executor.add_node(node)
    got = []
    node.create_decoded_subscription(FluidPressure, topic, got.append, SENSOR_QOS)
    publisher = ros.publisher(topic, FluidPressure)
    assert ros.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout=10.0)
    publisher.publish(FluidPressure(fluid_pressure=1.0e5))
    assert ros.spin_until(lambda: len(got) == 1, timeout=10.0)
    publisher.publish(b'\x00\x01\x00\x00\x07')          # serialized bytes nobody can read
    publisher.publish(FluidPressure(fluid_pressure=2.0e5))
    assert ros.spin_until(lambda: len(got) == 2, timeout=10.0)
    assert [m.fluid_pressure for m in got] == [1.0e5, 2.0e5]
    assert node.decoders[topic].dropped == 1
    assert ros.spin_until(lambda: ros.logs(name='decoded_subscriber', contains=(
        f'{topic}: 1 message(s) that neither rosbags nor rclpy read as '
        'sensor_msgs/msg/FluidPressure: dropped')), timeout=10.0)
