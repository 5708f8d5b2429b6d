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

"""smc_controller node: the sliding-mode controllers (paper section 4) on one axis.

    ros2 run hydroservo_ros smc_controller --ros-args
        --params-file config/smc_controller.yaml -p axis:=compression -p variant:=sigmoid

``variant`` (classic | feedforward | sigmoid | super_twisting) is a parameter of the law
(:class:`hydroservo_ros.control.smc.SmcParams`) and can be changed at run time like the gains.
Everything but the law lives in :mod:`hydroservo_ros.nodes.controller_common`. With
``deadzone: adaptive`` the node adds a second /diagnostics status,
``smc_controller: <axis> dead zone``, with the estimates and the switching gain in use (so the
recorder's bags hold them too), and keeps the estimates across its resets.
"""

from __future__ import annotations

from hydroservo_ros.control.smc import NODE_NAME, SmcController, SmcParams
from hydroservo_ros.nodes.common import run
from hydroservo_ros.nodes.controller_common import (ControllerNode, POSITION, PRESSURE_BOTTOM,
                                                    PRESSURE_PUMP, PRESSURE_ROD)


class SmcControllerNode(ControllerNode):
    """Sliding-mode controller node (one axis, parameters ``axis`` and ``variant``)."""

    NODE_NAME = NODE_NAME
    LAW_PARAMS = SmcParams

    def make_controller(self, law: SmcParams, control_period: float) -> SmcController:
        """Build the core sliding-mode controller (adapted estimates survive its resets)."""
        controller = SmcController(law, control_period)
        controller.keep_deadzone = True
        return controller

    def required_channels(self, law: SmcParams) -> tuple[int, ...]:
        """Return the channels the law uses: the pressures too for the feed-forward variants."""
        if law.variant == 'classic':
            return (POSITION,)
        return (POSITION, PRESSURE_BOTTOM, PRESSURE_ROD, PRESSURE_PUMP)


def main(args: list[str] | None = None) -> int:
    """Run the smc_controller node until SIGINT/SIGTERM."""
    return run(SmcControllerNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
