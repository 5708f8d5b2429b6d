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

pytest.importorskip('rclpy')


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
