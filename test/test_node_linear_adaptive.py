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

"""linear_controller node with the adaptive dead zone, on real rclpy (the ``ros`` fixture)."""

import math
import time

from hydroservo_ros.nodes.linear_controller import LinearControllerNode
from node_checks import collect_diagnostics, ControllerRig, diagnostics_levels, RIG_PARAMS
from ros_harness import CONFIG

YAML = CONFIG / 'linear_controller.yaml'
NODE = '/linear_controller'
PERIOD = 0.03   # see test_node_smc_super_twisting.run: slow samples on a loaded machine


def run(rig, samples):
    rig.run(samples * PERIOD, period=PERIOD)


def run_until(rig, condition, timeout=60.0):
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        run(rig, 5)
    return True


def estimates(diags):
    out = [d['values'] for d in diagnostics_levels(diags) if d['name'].endswith('dead zone')]
    return [(float(v['deadzone_pos_estimate']), float(v['deadzone_neg_estimate'])) for v in out]


def start(ros, **params):
    params.setdefault('stale_timeout', 2.0)
    params.update(RIG_PARAMS)
    node = ros.start(LinearControllerNode, YAML, deadzone='adaptive',
                     diagnostics_period=0.2, deadzone_hold_time=0.05, **params)
    rig = ControllerRig(ros)
    # Discovery is not instant: feed samples until the node computes.
    assert run_until(rig, lambda: node._counts['computed'] > 0), \
        f'the node never left neutral: {node._reason}, {node._counts}'
    return node, rig


def test_estimates_on_diagnostics_follow_a_load_that_does_not_move(ros):
    # The reference is above the position and the load stays put (the rig's position is
    # constant): the PI ramps the command beyond the estimate dz+^ = 0.2 without motion, so
    # the edge must be higher, and the estimate rises towards the command (control/deadzone.py).
    diags = collect_diagnostics(ros)
    node, rig = start(ros)
    assert node.controller.name == 'linear_adaptive'
    assert ros.spin_until(lambda: bool(estimates(diags)), timeout=10.0)
    first = estimates(diags)[0]
    assert first == (0.2, -0.2)
    run_until(rig, lambda: estimates(diags)[-1][0] > 0.25, timeout=60.0)
    pos, neg = estimates(diags)[-1]
    assert pos > 0.25 and neg == -0.2     # only the edge with evidence moved
    assert pos <= 0.5                     # projection bound deadzone_max
    assert pos <= node._last_command + 1e-9   # towards the command, never beyond it


def test_runtime_updates_validated_and_neutral_on_nan(ros):
    node, rig = start(ros)
    assert ros.set_parameter(NODE, 'deadzone_adaptation_rate', 5.0) == \
        'Set parameter successful'
    assert node.controller.config.deadzone_adaptation_rate == 5.0
    for name, bad in (('deadzone', 'magic'), ('deadzone_max', 0.1),
                      ('deadzone_hold_time', -1.0)):
        answer = ros.set_parameter(NODE, name, bad)
        assert answer.startswith('Setting parameter failed') and name in answer, answer
    assert node.controller.config.deadzone == 'adaptive'
    rig.position = math.nan
    assert run_until(rig, lambda: rig.commands()[-10:] == [0.0] * 10, timeout=20.0)
    assert ros.wait_for_log('position not finite', severity='WARN')
