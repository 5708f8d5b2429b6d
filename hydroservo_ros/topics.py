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

"""Topic names and message types of the bench graph.

Shared by the simulator, the CAN bridge, the controllers, the recorder and the bag code:

* /<axis>/position: sensor_msgs/msg/JointState, position [m] (potentiometer)
* /<axis>/pressure/bottom and /<axis>/pressure/rod: sensor_msgs/msg/FluidPressure [Pa abs]
* /pump/pressure: sensor_msgs/msg/FluidPressure [Pa abs]
* /<axis>/load_cell: geometry_msgs/msg/WrenchStamped, force.z [N]
* /<axis>/reference: sensor_msgs/msg/JointState, position [m] and velocity [m/s]
* /<axis>/valve_cmd: sensor_msgs/msg/JointState, the valve PWM in [-1, 1] as ``effort[0]`` of
  joint ``<axis>``; its header stamp is the stamp of the position sample the command answers
  (:data:`VALVE_COMMAND`)
* /diagnostics: diagnostic_msgs/msg/DiagnosticArray
* /hydroservo/config: std_msgs/msg/String (latched), the run configuration as YAML
"""

from __future__ import annotations

from hydroservo_ros.model.measurement import AXES

JOINT_STATE = 'sensor_msgs/msg/JointState'
FLUID_PRESSURE = 'sensor_msgs/msg/FluidPressure'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
FLOAT64 = 'std_msgs/msg/Float64'
#: Type of /<axis>/valve_cmd: a stamped command (std_msgs/Float64 carries no time). Its stamp
#: is the header stamp of the position sample it was computed from, on the clock of whoever
#: published that sample (plant_sim, can_bridge). That node thus ages the command on its own
#: clock, whatever the controller's host: a command answering an old sample is old, however
#: late it arrives (a queued backlog never looks fresh), and the stamp says which sample the
#: command answers. Bags with the older Float64 commands are still read
#: (:func:`hydroservo_ros.experiment.bag.read_bag`).
VALVE_COMMAND = JOINT_STATE
STRING = 'std_msgs/msg/String'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'

PUMP_PRESSURE = '/pump/pressure'
DIAGNOSTICS = '/diagnostics'
CONFIG = '/hydroservo/config'


def position(axis: str) -> str:
    """Return the potentiometer topic of ``axis``."""
    return f'/{axis}/position'


def pressure_bottom(axis: str) -> str:
    """Return the bottom chamber pressure topic of ``axis``."""
    return f'/{axis}/pressure/bottom'


def pressure_rod(axis: str) -> str:
    """Return the rod chamber pressure topic of ``axis``."""
    return f'/{axis}/pressure/rod'


def load_cell(axis: str) -> str:
    """Return the load-cell topic of ``axis``."""
    return f'/{axis}/load_cell'


def reference(axis: str) -> str:
    """Return the reference topic of ``axis``."""
    return f'/{axis}/reference'


def valve_cmd(axis: str) -> str:
    """Return the valve command topic of ``axis``."""
    return f'/{axis}/valve_cmd'


def sensor_topics(axes: tuple[str, ...] = AXES) -> dict[str, str]:
    """Return every sensor topic the simulator (or the CAN bridge) publishes, with its type."""
    out = {PUMP_PRESSURE: FLUID_PRESSURE}
    for axis in axes:
        out[position(axis)] = JOINT_STATE
        out[pressure_bottom(axis)] = FLUID_PRESSURE
        out[pressure_rod(axis)] = FLUID_PRESSURE
        out[load_cell(axis)] = WRENCH_STAMPED
    return out


def all_topics(axes: tuple[str, ...] = AXES) -> dict[str, str]:
    """Return every topic of the table above, with its type."""
    out = sensor_topics(axes)
    for axis in axes:
        out[reference(axis)] = JOINT_STATE
        out[valve_cmd(axis)] = VALVE_COMMAND
    out[DIAGNOSTICS] = DIAGNOSTIC_ARRAY
    out[CONFIG] = STRING
    return out
