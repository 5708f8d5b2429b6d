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

"""Node-level parameters of the bench nodes, as rclpy-free parameter dataclasses.

The nodes declare their ROS parameters from these (and from the core's own dataclasses: the
bench model, the control laws, the profiles); the lockstep core and the documentation
generator (tools/ros_param_table.py) import them without ROS. A controller's parameter file
holds :class:`ControllerNodeOptions` next to the law's gains in one flat namespace, read
without ROS by ``params.load_split(path, node, ControllerNodeOptions, LawParams)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.params import param, spec_of
from hydroservo_ros.scheduling import cpu_list_parameter, DEFAULT_PRIORITY

#: Storage plugins of the recorder (those of hydroservo_ros.experiment.bag.STORAGES).
STORAGES = ('mcap', 'sqlite3')
#: Executors a node can spin (:func:`hydroservo_ros.nodes.common.make_executor`).
EXECUTORS = ('events', 'single')
#: Clock modes of the simulated graph: real time, or lockstep with simulated time (/clock).
CLOCK_MODES = ('realtime', 'lockstep')
_CLOCK_MODE_TEXT = ('realtime: run on the clock; lockstep: plant_sim advances one sample when '
                    'every controlled axis answered it and publishes /clock (run every node '
                    'with use_sim_time; launch argument clock:=lockstep)')


@dataclass(frozen=True)
class SpinOptions:
    """How a node is spun: a parameter of every node (declared by ParameterGroups)."""

    executor: str = param(
        'events', '-', 'issue 10 (measured: 1/4 of the CPU of single at 1 kHz)',
        'events: rclpy.experimental.EventsExecutor (single where this rclpy lacks it); '
        'single: rclpy SingleThreadedExecutor', choices=EXECUTORS)
    realtime_priority: int = param(
        0, '-', 'the default scheduler for nodes outside the 1 kHz loop (recorder)',
        'SCHED_FIFO priority of every thread of the process (1-99, Linux; needs root, '
        'CAP_SYS_NICE or an rtprio limit, else one warning and the default scheduler); 0: '
        'the default scheduler. Not applied in lockstep. Nodes composed in one process: the '
        'highest they ask for', low=0, high=99)
    cpu_affinity: str = param(
        '', '-', 'issue 10 (2-core machine: the graph on CPU 1, its recorder on CPU 0)',
        "CPUs every thread of the process runs on, in taskset -c form (1, '0,1', '0-1'; "
        "Linux, no rights needed); '': every CPU the process was started with. Nodes "
        'composed in one process must ask for the same (or leave it empty)',
        check=cpu_list_parameter, allowed="CPUs of this machine in taskset -c form, or ''")


@dataclass(frozen=True)
class LoopSpinOptions(SpinOptions):
    """:class:`SpinOptions` of the nodes of the 1 kHz loop: SCHED_FIFO by default."""

    realtime_priority: int = param(
        DEFAULT_PRIORITY, '-', 'ros2_control controller_manager thread_priority (50)',
        spec_of(SpinOptions, 'realtime_priority').description,
        low=0, high=99)


#: Nodes of the loop (they spin :class:`LoopSpinOptions`), by node name.
LOOP_NODES = ('plant_sim', 'reference', 'linear_controller', 'smc_controller')


def spin_options_for(node_name: str) -> type:
    """Return the spin options class of node ``node_name`` (its defaults differ)."""
    loop = any(node_name == name or node_name.startswith(name + '_') for name in LOOP_NODES)
    return LoopSpinOptions if loop else SpinOptions


@dataclass(frozen=True)
class ControllerNodeOptions:
    """Node-level parameters of the controller nodes (next to the law's gains)."""

    axis: str = param('compression', '-', 'lab setup',
                      'axis this node controls: subscribes /<axis>/position, the pressures '
                      'its law reads and /<axis>/reference, publishes /<axis>/valve_cmd',
                      choices=AXES)
    control_period: float = param(
        1.0e-3, 's', 'plant_sim sensor_rate (1 kHz)',
        'nominal period of the position samples; the law is computed on every sample and '
        'discretized with this period', low=1.0e-5, high=1.0)
    stale_timeout: float = param(
        0.05, 's', 'assumed (50 samples)',
        'a measurement or reference received longer ago than this gives the neutral command',
        low=1.0e-3, high=10.0)
    recovery_time: float = param(
        0.1, 's', 'assumed',
        'after a neutral period (stale, not finite, fault) the inputs must be fresh and '
        'finite for this long before the controller is reset and resumes', low=0.0,
        high=60.0)
    auto_reset: bool = param(
        True, '-', 'assumed',
        'reset the controller (fault latch, integrator, filters) automatically after '
        'recovery_time of good data; false: stay neutral until this is set true again')
    diagnostics_period: float = param(1.0, 's', 'diagnostic_msgs convention (1 Hz)',
                                      'period of the /diagnostics status', low=0.1, high=60.0)
    timing_monitor: bool = param(
        True, '-', 'issue 10 (an irregular 1 kHz graph went unstable)',
        'neutral command and ERROR while the sample timing leaves the envelope of the '
        'timing_* parameters (hydroservo_ros.control.timing)')
    timing_window: float = param(
        50.0, 'control periods', 'issue 10 (50 ms at 1 kHz)',
        'sliding window of the timing monitor', low=5.0, high=1.0e5)
    timing_max_interval: float = param(
        3.0, 'control periods', 'lockstep stable at 2 and 4 periods (3.15, 3.29 mm)',
        'limit of the p95 of the intervals between position samples over timing_window',
        low=1.0, high=1000.0)
    timing_max_gap: float = param(
        10.0, 'control periods', 'assumed (a tenth of plant_sim command_timeout at 1 kHz)',
        'limit of any single interval between position samples', low=1.0, high=1.0e5)
    timing_max_delay: float = param(
        3.0, 'control periods', 'assumed (as timing_max_interval)',
        'limit of the p95 of the sensor-to-command delay (command time minus the sample '
        'stamp; unstamped samples are not counted) over timing_window', low=0.1, high=1.0e5)
    timing_recovery: float = param(
        0.5, 's', 'assumed (10 windows)',
        'the timing must stay inside the envelope this long before control resumes',
        low=0.0, high=60.0)
    clock_mode: str = param(
        'realtime', '-', 'issue 10 (lockstep over ROS)',
        _CLOCK_MODE_TEXT + '. In lockstep the law is computed once per sample, when the '
        'position, the pressures the law reads and the reference of that stamp have all '
        'arrived, from the first complete sample on; the timing monitor is off',
        choices=CLOCK_MODES)


@dataclass(frozen=True)
class PlantSimOptions:
    """Node-level parameters of plant_sim (config/plant_sim.yaml)."""

    command_timeout: float = param(
        0.1, 's', 'assumed (100 control periods)',
        'a valve command received longer ago than this is replaced by neutral (0.0)',
        low=1.0e-3, high=10.0)
    max_catch_up: float = param(
        0.1, 's', 'assumed',
        'longest lag integrated after a late tick; a longer stall is skipped and reported',
        low=1.0e-3, high=10.0)
    diagnostics_period: float = param(1.0, 's', 'diagnostic_msgs convention (1 Hz)',
                                      'period of the /diagnostics status', low=0.1, high=60.0)
    clock_mode: str = param('realtime', '-', 'issue 10 (lockstep over ROS)', _CLOCK_MODE_TEXT,
                            choices=CLOCK_MODES)
    lockstep_axes: str = param(
        'both', '-', 'lab setup',
        'lockstep: the axes whose valve command each sample waits for (the others hold '
        'neutral)', choices=AXES + ('both',))
    lockstep_timeout: float = param(
        1.0, 's', 'assumed (a slow machine answers within 0.1 s)',
        'lockstep: wall time to wait for the commands of a sample; after it the sample is '
        'published again, after twice it the missing axes are neutral for that sample and it '
        'is reported', low=1.0e-3, high=60.0)
    lockstep_end_time: float = param(
        0.0, 's', 'lab setup',
        'lockstep: simulated time of the last sample; the plant then stops advancing and '
        "logs the run's speed; 0: no end", low=0.0, high=1.0e6)
    lockstep_wait_for: str = param(
        '', '-', 'lab setup',
        'lockstep: comma-separated names of nodes (e.g. recorder) that must subscribe to the '
        'position topic of every controlled axis before sample 0 is published, so that a bag '
        "starts at sample 0; '': start at once")


@dataclass(frozen=True)
class ReferenceNodeParams:
    """Parameters of the reference node (config/reference.yaml)."""

    axis: str = param('compression', '-', 'lab setup',
                      'axis whose /<axis>/reference is published', choices=AXES)
    rate: float = param(1000.0, 'Hz', 'control rate (plant_sim sensor_rate)',
                        'publishing rate of the reference', low=1.0, high=10000.0)
    bench_file: str = param('', '-', 'lab setup',
                            'bench parameter file giving the stroke the profile is clamped to; '
                            'empty: the shipped config/bench.yaml')
    restart_on_change: bool = param(True, '-', 'assumed',
                                    'restart the profile time when a profile parameter changes')
    start_with_position: bool = param(
        True, '-', 'assumed',
        'start the profile time at the first /<axis>/position message (the plant or rig is '
        'running); false: at the node start')
    diagnostics_period: float = param(1.0, 's', 'diagnostic_msgs convention (1 Hz)',
                                      'period of the /diagnostics status', low=0.1, high=60.0)
    clock_mode: str = param(
        'realtime', '-', 'issue 10 (lockstep over ROS)',
        _CLOCK_MODE_TEXT + '. In lockstep the reference is published once per position '
        'sample, stamped with it, at the profile time since the first sample (no timer: '
        'rate is unused)', choices=CLOCK_MODES)
    profile: ProfileParams = field(default_factory=ProfileParams)


@dataclass(frozen=True)
class RecorderParams:
    """Parameters of the recorder node (config/recorder.yaml)."""

    output: str = param('', '-', 'lab setup',
                        'bag directory to create (must not exist); empty: '
                        'hydroservo_<date>_<time> in the working directory')
    storage: str = param('mcap', '-', 'rosbag2 Jazzy default',
                         'storage plugin of the bag', choices=STORAGES)
    topics: str = param('', '-', 'hydroservo_ros.topics',
                        'topics to record, separated by commas or spaces, each from the topic '
                        'table; empty: every topic of the table for both axes')
    diagnostics_period: float = param(1.0, 's', 'diagnostic_msgs convention (1 Hz)',
                                      'period of the /diagnostics status', low=0.1, high=60.0)
    await_publishers: str = param(
        '', '-', 'lab setup',
        'recorded topics (commas or spaces; not the positions) on which a publisher must be '
        "matched before the recorder subscribes to the positions; with plant_sim's "
        "lockstep_wait_for: recorder the bag then holds every topic from sample 0; '': "
        'subscribe to everything at once')
    await_timeout: float = param(30.0, 's', 'lab setup',
                                 'longest wait for await_publishers; then the recorder '
                                 'subscribes to the positions anyway and warns',
                                 low=0.1, high=3600.0)


@dataclass(frozen=True)
class BridgeNodeOptions:
    """Node-level parameters of can_bridge (next to the bridge core's BridgeParams)."""

    autostart: bool = param(
        False, '-', 'lab setup (pip installs have no ros2 lifecycle)',
        'configure and activate at start, as ros2 lifecycle or a launch file would; a failed '
        'configure ends the node. rig.launch.py sets it false and drives the lifecycle itself')


#: Read-only parameters every node has (:class:`SpinOptions`).
SPIN_READ_ONLY = ('executor', 'realtime_priority', 'cpu_affinity')
#: Read-only parameters of each node (dotted names, or prefixes ending with '.'): set them in
#: the parameter file or with -p at start-up; ``ros2 param set`` refuses them.
CONTROLLER_READ_ONLY = ('axis', 'clock_mode')
PLANT_SIM_READ_ONLY = ('fluid.', 'supply.', 'compression.', 'traction.', 'pump_sensor.',
                       'simulation.', 'clock_mode', 'lockstep_axes', 'lockstep_end_time',
                       'lockstep_wait_for')
REFERENCE_READ_ONLY = ('axis', 'bench_file', 'clock_mode')
RECORDER_READ_ONLY = ('output', 'storage', 'topics', 'await_publishers', 'await_timeout')
BRIDGE_READ_ONLY = ('autostart',)
