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

"""The reference node's excite guard, on real rclpy: NaN reference once the rig leaves the band."""

import math

from hydroservo_ros import topics
from node_checks import collect_diagnostics, diagnostics_levels, joint_state

AXIS = 'compression'
PARAMS = {'profile.kind': 'excite', 'profile.position_min': 0.15, 'profile.position_max': 0.25,
          'profile.guard_margin': 0.01, 'profile.start_delay': 0.0, 'rate': 200.0,
          'diagnostics_period': 0.2}


def _latest(received):
    return received[-1].position[0] if received else None


def test_excite_guard_publishes_nan_until_a_new_profile(ros):
    from hydroservo_ros.nodes.reference import ReferenceNode
    from sensor_msgs.msg import JointState
    ros.start(ReferenceNode, **PARAMS)
    refs = ros.collect(topics.reference(AXIS), JointState)
    diags = collect_diagnostics(ros)
    ros.wait_for_subscribers(topics.position(AXIS))
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2))
    assert ros.spin_until(lambda: len(refs) > 20, timeout=20.0)
    assert all(0.15 <= m.position[0] <= 0.25 for m in refs)

    # Inside the band by less than the margin: still running.
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.255))
    n = len(refs)
    assert ros.spin_until(lambda: len(refs) > n + 10, timeout=20.0)
    assert math.isfinite(_latest(refs))

    # Beyond the margin: NaN from then on (the controller goes neutral), ERROR on /diagnostics.
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.27))
    assert ros.spin_until(lambda: _latest(refs) is not None and math.isnan(_latest(refs)),
                          timeout=20.0)
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2))  # back inside: stays stopped
    n = len(refs)
    assert ros.spin_until(lambda: len(refs) > n + 10, timeout=20.0)
    assert all(math.isnan(m.position[0]) for m in refs[n:])
    assert ros.wait_for_log('position guard', severity='ERROR', timeout=10.0)
    assert ros.spin_until(lambda: any(d['level'] == 2 and 'guard' in d['message']
                                      for d in diagnostics_levels(diags)), timeout=20.0)

    # A new profile is the operator's restart.
    assert ros.set_parameter('/reference', 'profile.amplitude', 0.02) == \
        'Set parameter successful'
    n = len(refs)
    assert ros.spin_until(lambda: len(refs) > n + 10 and math.isfinite(_latest(refs)),
                          timeout=20.0)
