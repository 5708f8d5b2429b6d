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

"""A controller whose samples come at another period than its law's says so, on real ROS.

smc_controller at a 10 ms control period (its timing monitor off: the test's stamps are not
wall time), fed by the test's rig every 10 ms, with the samples stamped 10 ms apart: no
warning; stamped 20 ms apart (the rig's 2 ms frames under plant_sim's 1 ms, scaled): a WARN
naming both periods and ``period_mismatch`` on /diagnostics.
"""

from hydroservo_ros.nodes.smc_controller import SmcControllerNode
from node_checks import collect_diagnostics, CONFIG, ControllerRig, node_statuses, params_file
import pytest
from requires import requires

NAME = 'smc_controller'
PERIOD = 0.01
OPTIONS = {'control_period': PERIOD, 'stale_timeout': 1.0, 'diagnostics_period': 0.1,
           'timing_monitor': False}
TEXT = 'position samples every 20 ms'

pytestmark = [requires('rclpy'), pytest.mark.slow]


def test_samples_at_another_period_than_control_period_warn(ros, tmp_path):
    node = ros.start(SmcControllerNode,
                     params_file(tmp_path, CONFIG / 'smc_controller.yaml', NAME, **OPTIONS))
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    rig.position_stamp_ns = 1_000_000_000
    rig.stamp_step_ns = int(PERIOD * 1e9)
    rig.run(1.0, period=PERIOD)
    assert not ros.logs(name=NAME, severity='WARN', contains='position samples every')
    assert all('period_mismatch' not in s['values'] for s in node_statuses(diagnostics, NAME))
    rig.stamp_step_ns = int(2 * PERIOD * 1e9)
    assert rig.run_until(lambda: ros.logs(name=NAME, severity='WARN', contains=TEXT),
                         timeout=10.0, period=PERIOD), node._recent_intervals
    (line,) = ros.logs(name=NAME, severity='WARN', contains=TEXT)
    assert 'control_period 10 ms' in line
    assert ros.spin_until(lambda: any(TEXT in s['values'].get('period_mismatch', '')
                                      for s in node_statuses(diagnostics, NAME)), 5.0)
