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

"""Both controller nodes with the adaptive dead zone, on real rclpy (the ``ros`` fixture).

linear_controller (linear_adaptive) and smc_controller with variant sigmoid
(smc_ff_sigmoid_adaptive): the estimates on /diagnostics, validated updates, neutral on NaN.
"""

import math

from hydroservo_ros import topics
from hydroservo_ros.nodes.linear_controller import LinearControllerNode
from hydroservo_ros.nodes.smc_controller import SmcControllerNode
from node_checks import collect_diagnostics, ControllerRig, diagnostics_levels, RIG_PARAMS
import pytest
from ros_harness import CONFIG

#: Node class, parameter file, catalog name with the adaptive dead zone, initial estimates.
NODES = {
    'linear_controller': (LinearControllerNode, CONFIG / 'linear_controller.yaml',
                          'linear_adaptive', (0.2, -0.2)),
    'smc_controller': (SmcControllerNode, CONFIG / 'smc_controller.yaml',
                       'smc_ff_sigmoid_adaptive', (0.23, -0.25)),
}
PERIOD = 0.03   # see test_node_smc_super_twisting.run: slow samples on a loaded machine


def run(rig, samples):
    rig.run(samples * PERIOD, period=PERIOD)


def estimates(diags):
    out = [d['values'] for d in diagnostics_levels(diags) if d['name'].endswith('dead zone')]
    return [(float(v['deadzone_pos_estimate']), float(v['deadzone_neg_estimate'])) for v in out]


def start(ros, name, **params):
    params.setdefault('stale_timeout', 2.0)
    params.update(RIG_PARAMS)
    cls, yaml, _, _ = NODES[name]
    node = ros.start(cls, yaml, deadzone='adaptive',
                     diagnostics_period=0.2, deadzone_hold_time=0.05, **params)
    # The rig waits for the subscriptions the node has: the P-PI law reads no pressure.
    pressures = any(s.topic_name == topics.PUMP_PRESSURE for s in node.subscriptions)
    rig = ControllerRig(ros, pressures=pressures)
    # Discovery is not instant: feed samples until the node computes.
    assert rig.run_until(lambda: node._counts['computed'] > 0, timeout=60.0, period=PERIOD), \
        f'the node never left neutral: {node._reason}, {node._counts}'
    return node, rig


@pytest.mark.slow
@pytest.mark.parametrize('name', NODES)
def test_estimates_on_diagnostics_follow_a_load_that_does_not_move(ros, name):
    # The reference is above the position and the load stays put (the rig's position is
    # constant): the command goes beyond the estimate dz+^ without motion (the PI ramps it;
    # the SMC holds psi(kp e + ks sig(e)), about 0.33), so the edge must be higher, and the
    # estimate rises towards the command (control/deadzone.py).
    diags = collect_diagnostics(ros)
    node, rig = start(ros, name)
    assert node.controller.name == NODES[name][2]
    assert ros.spin_until(lambda: bool(estimates(diags)), timeout=10.0)
    first = estimates(diags)[0]
    assert first == NODES[name][3]
    rig.run_until(lambda: estimates(diags)[-1][0] > 0.25, timeout=60.0, period=PERIOD)
    pos, neg = estimates(diags)[-1]
    assert pos > 0.25 and neg == first[1]     # only the edge with evidence moved
    assert pos <= 0.5                         # projection bound deadzone_max
    assert pos <= node._last_command + 1e-9   # towards the command, never beyond it
    if name == 'smc_controller':              # (33) on the estimate: ks follows it
        # No sample from now on, so the estimates stand still; the next report is of them
        # (the last one may be older than a sample the same spin handled: once 0.07439
        # reported against 0.07536 in use).
        count = len(diags)
        assert ros.spin_until(lambda: len(diags) > count, timeout=5.0)
        gains = [float(d['values']['switching_gain']) for d in diagnostics_levels(diags)
                 if d['name'].endswith('dead zone')]
        assert gains[-1] == pytest.approx(node.controller.switching_gain(), rel=1e-5)
        assert gains[-1] > node.controller.config.ks


@pytest.mark.parametrize('name', NODES)
def test_runtime_updates_validated_and_neutral_on_nan(ros, name):
    node, rig = start(ros, name)
    path = f'/{name}'
    assert ros.set_parameter(path, 'deadzone_adaptation_rate', 5.0) == \
        'Set parameter successful'
    assert node.controller.config.deadzone_adaptation_rate == 5.0
    bad_values = [('deadzone', 'magic'), ('deadzone_max', 0.1), ('deadzone_hold_time', -1.0)]
    if name == 'smc_controller':   # adaptive needs a switching gain: not the super-twisting
        bad_values.append(('variant', 'super_twisting'))
    for param, bad in bad_values:
        answer = ros.set_parameter(path, param, bad)
        assert answer.startswith('Setting parameter failed') and param in answer, answer
    assert node.controller.config.deadzone == 'adaptive'
    rig.position = math.nan
    assert rig.run_until(lambda: rig.commands()[-10:] == [0.0] * 10, timeout=20.0, period=PERIOD)
    assert ros.wait_for_log('position not finite', severity='WARN')
