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

"""smc_controller node with variant super_twisting, on real rclpy (the ``ros`` fixture)."""

import math

from hydroservo_ros.control import smc
from hydroservo_ros.control.smc import SmcController
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.nodes.smc_controller import SmcControllerNode
from node_checks import collect_diagnostics, ControllerRig, diagnostics_levels, RIG_PARAMS
import pytest
from ros_harness import CONFIG

YAML = CONFIG / 'smc_controller.yaml'
NODE = '/smc_controller'
PERIOD = 0.01


def start(ros, **params):
    # A generous stale_timeout: the rig's 1 ms cadence is not kept on a loaded machine.
    params.setdefault('stale_timeout', 2.0)
    params.update(RIG_PARAMS)
    node = ros.start(SmcControllerNode, YAML, variant='super_twisting', **params)
    rig = ControllerRig(ros)
    # Discovery of the pressure topics is not instant: feed samples until control runs.
    assert rig.run_until(lambda: any(u != 0.0 for u in rig.commands()), timeout=60.0,
                         period=PERIOD), \
        'the node never left neutral'
    return node, rig


def run(rig, samples):
    """Feed ``samples`` samples, 10 ms apart (wall time).

    10 ms, not the bench's 1 ms: with five input topics per sample, a faster feed on a loaded
    machine lets the single-threaded executor starve the later subscriptions (reference,
    pump pressure) behind the position's, which is always ready again.
    """
    rig.run(samples * PERIOD, period=PERIOD)


def last_block(commands):
    """Return the commands since the last neutral one (the node resets when it resumes)."""
    zeros = [i for i, u in enumerate(commands) if u == 0.0]
    return commands[zeros[-1] + 1:] if zeros else commands


def is_subsequence(got, expected):
    it = iter(expected)
    return all(any(g == pytest.approx(e, rel=1e-12, abs=1e-15) for e in it) for g in got)


def test_node_runs_the_core_super_twisting_law(ros):
    node, rig = start(ros)
    assert node.controller.name == 'smc_st'
    assert node.controller.config.variant == 'super_twisting'
    run(rig, 60)
    running = last_block(rig.commands())
    assert len(running) >= 30
    # Same law, same inputs, steps counted from the reset: the node's commands are the core
    # controller's, sample by sample (a command lost on the way may be missing).
    core = SmcController(node.controller.config, node.controller.control_period)
    meas = AxisMeasurement(0.0, rig.position, rig.p1, rig.p2, rig.pump, 0.0)
    expected = [core.update(0.0, meas, Reference(rig.reference, 0.0))
                for _ in range(node._counts['computed'] + 10)]
    assert running[0] == pytest.approx(expected[0], rel=1e-12)
    assert is_subsequence(running, expected)
    assert running[-1] > running[0] > 0.0   # v integrates the positive error


def test_runtime_gain_update_keeps_the_integrator_and_rejects_bad_values(ros):
    node, rig = start(ros)
    run(rig, 20)
    v_before = node.controller.state[smc.S_ST_V]
    assert v_before > 0.0
    assert ros.set_parameter(NODE, 'st_k2', 3.0) == 'Set parameter successful'
    assert node.controller.config.st_k2 == 3.0
    assert node.controller.state[smc.S_ST_V] == pytest.approx(v_before, rel=0.05)
    for name, bad in (('st_k2', -1.0), ('st_discretization', 'tustin'),
                      ('st_error_band', 1.0)):
        answer = ros.set_parameter(NODE, name, bad)
        assert answer.startswith('Setting parameter failed') and name in answer, answer
    assert node.controller.config.st_k2 == 3.0
    assert node.controller.config.st_discretization == 'implicit'
    n = len(rig.commands())
    run(rig, 20)
    assert all(u > 0.0 for u in rig.commands()[n + 5:])   # still controlling


def test_nan_pressure_gives_neutral_and_error_diagnostics(ros):
    # The super-twisting law uses the pressures (H0/H1): they are required channels.
    node, rig = start(ros)
    diags = collect_diagnostics(ros)
    rig.p1 = math.nan
    assert rig.run_until(lambda: rig.commands()[-20:] == [0.0] * 20, timeout=20.0, period=PERIOD)
    assert ros.wait_for_log('pressure_bottom not finite', severity='WARN')
    assert ros.spin_until(lambda: any(d['level'] == 2 for d in diagnostics_levels(diags)),
                          timeout=5.0)
    rig.p1 = 4.8e6
    # Fresh again for longer than recovery_time: reset, control resumes.
    assert rig.run_until(lambda: rig.commands()[-1] != 0.0, timeout=20.0, period=PERIOD)
    assert not node.controller.fault
