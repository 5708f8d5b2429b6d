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


"""RosGraph's spinning on real rclpy: every ready callback runs, not only the first one.

rclpy's executor keeps the ready callbacks of one wait only while spin_once gets the same
arguments; the harness must not pass a new timeout each call (spin_for did), or a node's first
subscription starves the later ones whenever messages come faster than the callbacks run.
"""

import time

from std_msgs.msg import Float64


def test_spin_once_serves_the_ready_subscriptions_in_turn(ros):
    received = {'a': [], 'b': []}
    ros.probe.create_subscription(Float64, '/harness_spin/a', received['a'].append, 10)
    ros.probe.create_subscription(Float64, '/harness_spin/b', received['b'].append, 10)
    pub_a = ros.probe.create_publisher(Float64, '/harness_spin/a', 10)
    pub_b = ros.probe.create_publisher(Float64, '/harness_spin/b', 10)
    assert ros.spin_until(lambda: pub_a.get_subscription_count() == 1
                          and pub_b.get_subscription_count() == 1)
    for k in range(5):
        pub_a.publish(Float64(data=float(k)))
        pub_b.publish(Float64(data=float(k)))
    time.sleep(0.5)                       # delivered to both readers in the background
    ros.spin_once(0.01)                   # different timeouts, as spin_for passes them
    ros.spin_once(0.02)
    assert (len(received['a']), len(received['b'])) == (1, 1)
    ros.spin_for(0.5)
    assert [m.data for m in received['b']] == [0.0, 1.0, 2.0, 3.0, 4.0]
