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

"""Launch the real rig: the can_bridge lifecycle node, reference and one position controller.

    ros2 launch hydroservo_ros rig.launch.py controller:=smc variant:=sigmoid
        axis:=compression profile:=sine record:=true

The same arguments as sim.launch.py (``--show-args``), with the CAN bridge in place of
plant_sim, plus:

* ``bridge_params``: the bridge's parameter file (empty: <config_dir>/can_bridge.yaml);
* ``interface``, ``channel``: the python-can interface and channel of the bus (empty: the
  bridge file's, socketcan can0), e.g. ``channel:=can1``;
* ``auto_configure`` (default true): emit the lifecycle ``configure`` transition at start;
* ``auto_activate`` (default true): ``activate`` once the bridge has *configured* (only the
  configuring -> inactive transition triggers it, so a later ``ros2 lifecycle set
  /can_bridge deactivate`` is not undone). With both false, drive it by hand:
  ``ros2 lifecycle set /can_bridge configure`` then ``activate``. The bridge's own
  ``autostart`` parameter is always false here, whatever its file says.

The loop runs at the rig's rate: the controllers' ``control_period`` is the DBC cycle time
of the position frames the bridge file maps (config/bench.dbc: 2 ms), and the reference
publishes at that rate, whatever the controller and reference files say
(:mod:`hydroservo_ros.can.period`); the launch logs the period and where it comes from.
"""

import importlib.util
import os

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition


def _load_sim_launch():
    """Load the sim launch file as a module (its argument and node helpers are shared)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'sim.launch.py')
    spec = importlib.util.spec_from_file_location('hydroservo_sim_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


sim = _load_sim_launch()

# process:=composed is the simulated bench's (sim_graph builds plant_sim too): not here.
ARGUMENTS = tuple(a for a in sim.ARGUMENTS if a[0] != 'process') + (
    ('bridge_params', '', 'can_bridge parameter file (empty: <config_dir>/can_bridge.yaml)'),
    ('interface', '', "python-can interface of the bus (empty: the bridge file's)"),
    ('channel', '', "CAN channel, e.g. can1 (empty: the bridge file's)"),
    ('auto_configure', 'true', 'configure the can_bridge lifecycle node at start'),
    ('auto_activate', 'true', 'activate the can_bridge once it has configured'),
)


def bridge_parameters(context, params_file: str):
    """Return the bridge's parameters: its file, or with ``interface``/``channel`` one dict.

    As a dict (the file's section with the two applied) a relative ``dbc_file`` is made
    absolute against the file's directory, where the bridge would have looked for it.
    """
    overrides = {name: LaunchConfiguration(name).perform(context).strip()
                 for name in ('interface', 'channel')}
    overrides = {name: value for name, value in overrides.items() if value}
    if not overrides:
        return params_file
    params = sim.graph.node_parameters(params_file, 'can_bridge', overrides)
    dbc = params.get('dbc_file', '')
    local = os.path.join(os.path.dirname(os.path.abspath(params_file)), dbc)
    if dbc and not os.path.isabs(dbc) and os.path.exists(local):
        params['dbc_file'] = local
    return params


def bridge_file(context, directory: str) -> str:
    """Return the bridge's parameter file: ``bridge_params``, or the config directory's."""
    return (LaunchConfiguration('bridge_params').perform(context).strip()
            or os.path.join(directory, 'can_bridge.yaml'))


def controller_specs(context, directory: str) -> tuple:
    """Return the rig's period and the reference(s) and controller(s) at it (NodeSpecs)."""
    from hydroservo_ros.can.period import rig_period
    from hydroservo_ros.params import ParameterError
    try:
        period = rig_period(bridge_file(context, directory))
    except ParameterError as exc:
        raise RuntimeError(f'rig.launch.py: {exc}') from None
    return period, sim.controller_specs(context, directory, period.period)


def controller_actions(context, directory: str) -> list:
    """Return the period's log line, the reference(s) and the controller(s) at that period."""
    period, specs = controller_specs(context, directory)
    return [LogInfo(msg=f'rig: {period.describe()}')] + sim.spec_nodes(specs)


def bridge_actions(context, directory: str) -> list:
    """Return the can_bridge lifecycle node and its configure/activate transitions."""
    params_file = bridge_file(context, directory)
    bridge = LifecycleNode(package=sim.PACKAGE, executable='can_bridge', name='can_bridge',
                           namespace='', output='screen',
                           # The launch drives the lifecycle: never the node's autostart.
                           parameters=[bridge_parameters(context, params_file),
                                       {'autostart': False}])
    actions = []
    if sim.flag(context, 'auto_activate'):
        actions.append(RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=bridge, start_state='configuring', goal_state='inactive',
            entities=[EmitEvent(event=ChangeState(
                lifecycle_node_matcher=matches_action(bridge),
                transition_id=Transition.TRANSITION_ACTIVATE))])))
    actions.append(bridge)
    if sim.flag(context, 'auto_configure'):
        actions.append(EmitEvent(event=ChangeState(
            lifecycle_node_matcher=matches_action(bridge),
            transition_id=Transition.TRANSITION_CONFIGURE)))
    return actions


def _setup(context, *args, **kwargs) -> list:
    directory = sim.config_dir(LaunchConfiguration('config_dir').perform(context).strip())
    return (sim.recording_actions(context, directory) + bridge_actions(context, directory)
            + controller_actions(context, directory))


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of the rig."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS]
        + [OpaqueFunction(function=_setup)])
