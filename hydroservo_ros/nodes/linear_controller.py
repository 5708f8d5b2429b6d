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

"""linear_controller node: the P-PI cascade (paper section 3.2) on one axis.

    ros2 run hydroservo_ros linear_controller --ros-args
        --params-file config/linear_controller.yaml -p axis:=compression

Everything but the law lives in :mod:`hydroservo_ros.nodes.controller_common` (topics,
QoS, stale and NaN handling, fault reset, parameters, diagnostics, shutdown). With
``deadzone: adaptive`` the node adds a second /diagnostics status,
``linear_controller: <axis> dead zone``, with the estimates in use (so the recorder's bags hold
them too), in the same /diagnostics message as the node's own status.
"""

from __future__ import annotations

from typing import Any

from hydroservo_ros.control.linear import LinearController, LinearParams, NODE_NAME
from hydroservo_ros.nodes.common import run
from hydroservo_ros.nodes.controller_common import ControllerNode, POSITION


class LinearControllerNode(ControllerNode):
    """P-PI cascade controller node (one axis, parameter ``axis``)."""

    NODE_NAME = NODE_NAME
    LAW_PARAMS = LinearParams

    def make_controller(self, law: LinearParams, control_period: float) -> LinearController:
        """Build the core P-PI controller (adapted dead-zone estimates survive its resets)."""
        controller = LinearController(law, control_period)
        controller.keep_deadzone = True
        return controller

    def required_channels(self, law: Any) -> tuple[int, ...]:
        """Return the channels the P-PI law uses: the position only."""
        return (POSITION,)


def main(args: list[str] | None = None) -> int:
    """Run the linear_controller node until SIGINT/SIGTERM."""
    return run(LinearControllerNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
