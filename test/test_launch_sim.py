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

"""Real ROS 2 Jazzy: sim.launch.py in closed loop, recorded, compared with the lockstep run.

For the linear controller on the compression axis (smc drives both axes in the ``axis:=both``
test), ``ros2 launch hydroservo_ros sim.launch.py controller:=C axis:=A profile:=hold
record:=true``
runs as a real process (the package found through the ``ros_package`` fixture), with the
parameter set of :func:`launch_runs.write_config` (``config_dir:=``): the bench at 50 Hz.
Once control runs, ``ros2 param set /reference profile.kind sine`` starts the sine (see
:meth:`launch_runs.LaunchRun.start_profile`); after ``SINE`` seconds of it the test presses
Ctrl-C (SIGINT to the process group). Then: ros2 launch exits 0, it reports a clean exit
(code 0) of each of its four processes, nothing printed a traceback, the bag records the
controller and the control period of the run, and its tracking matches the in-process
lockstep run of the same configuration (:func:`hydroservo_ros.experiment.runner.run_axis`,
same law file, profile and period).

Why 50 Hz, not the bench's 1 kHz: with rclpy's SingleThreadedExecutor the 1 kHz graph is
irregular on a 2-core machine (200-480 Hz achieved, stalls of seconds while other jobs run)
and is no replica of the 1 kHz lockstep run (smc sigmoid goes unstable). At 50 Hz the graph
mostly keeps its rate; the lockstep run at a 20 ms period tracks the sine almost as well as
at 1 ms (max |e| smc 5.2 mm against 4.4 mm, linear 12.9 mm either way).

Tolerance, from 21 runs measured while other jobs loaded the machine (load average 8-23 on
2 cores). Where the graph kept its rate (at least 95 % of the samples, no gap over 3 periods)
graph/lockstep of max |e| was 0.8-1.4 (RMS 0.85-1.05); the graph can beat the lockstep run
because the controller's reference is newer than the sample it pairs it with (the reference
comes by its own 100 Hz timer; in these runs a sample was stamped half a period before it
was published, since then at its publication).
Where other jobs starved the graph (50-92 % of the samples, gaps of 60-340 ms; a stalled plant
tick integrates the missed periods with the held command, a late command acts a period late)
max |e| grew to 1.6-5.2 times, RMS to 1.1-3.3 times the lockstep value. So: max |e| and RMS
within 1/2 and 2 times the lockstep value when the graph kept its rate, within 1/2 and 7
(max) or 5 (RMS) times otherwise; the samples at the configured period (median interval), at
least 40 % of them present, and the measured position spanning 80-150 % of the reference's
span. An unstable loop (the 1 kHz smc: x35), no control (span 0), a law or rate that ignores
the parameter files (checked in the bag's configuration) fail. With 100 Hz on a quieter
machine the ratio was 1.15 (4.28 mm against 3.71 mm, smc).

"Kept its rate" also means nothing stopped the loop inside the window for longer than the
stale timeout (:func:`launch_runs.loop_interruptions`): no gap in the positions, references
or commands, no neutral episode in the controller's log. On 2 cores a process of the graph
sometimes stalls for about 0.33 s 2-3 s after another process started (here: the ``ros2
param set`` that starts the profile); the controller then holds the valve neutral, as it
must, and that run is compared with the looser bound. The profile waits ``START_DELAY``
after its restart, longer than the shipped 1 s, so that such a stall mostly falls before the
window. Skipped where rclpy, launch,
launch_ros or ros2cli are missing.
"""

import time

from hydroservo_ros.scheduling import available_cpus
from launch_runs import (CATALOG, check_clean_exits, compare_with_lockstep, LaunchRun,
                         write_config)
import pytest
from requires import requires

pytestmark = [requires('rclpy', 'launch', 'launch_ros'), pytest.mark.slow]

AXES = ('compression', 'traction')

RATE = 50.0             # Hz: plant samples, control period 1 / RATE
REFERENCE_RATE = 100.0  # Hz
STALE_TIMEOUT = 0.2     # s, 10 periods: a short stall of the loaded machine is no fault
SINE = 5.0              # s of the sine compared (one period of the 0.2 Hz sine)
START_DELAY = 3.0       # s, profile.start_delay written into the run's reference.yaml
#: graph / lockstep bounds: (low, high where the graph kept its rate, high otherwise)
MAX_RATIO = (1 / 2, 2.0, 7.0)
RMS_RATIO = (1 / 2, 2.0, 5.0)
#: s of simulated time the clock:=lockstep run records (on /clock) before it is stopped
LOCKSTEP_SIMULATED = 2.0
#: the same for process:=composed (its recorder, lagging on a loaded machine, lost up to
#: half of the samples of 2 s)
COMPOSED_SIMULATED = 3.0


# One pair (each pair costs about 20 s of CI). The sliding-mode law on both axes through
# the launch file is test_sim_launch_drives_both_axes; its real-time tracking against the
# lockstep run is test_node_sim_loop.py (held_loop); the lockstep tests check both laws on
# both axes exactly (test_lockstep_ros.py, and the clock:=lockstep test below).
@pytest.mark.parametrize('controller, axis', [('linear', 'compression')])
def test_sim_launch_tracks_like_lockstep(ros_package, ros2_cli, processes, tmp_path,
                                         controller, axis):
    config = write_config(tmp_path / 'config', RATE, REFERENCE_RATE, STALE_TIMEOUT,
                          START_DELAY)
    bag = tmp_path / 'bag'
    cpus = sorted(available_cpus())      # the graph on the last CPU, the recorder on the first
    run = LaunchRun(processes, 'sim.launch.py', {
        'controller': controller, 'axis': axis, 'profile': 'hold', 'record': 'true',
        'recorder': 'node', 'bag': str(bag), 'config_dir': str(config),
        'cpu_affinity': str(cpus[-1]), 'recorder_cpu_affinity': str(cpus[0])})
    # Printed once the reference and the sensors are fresh; the first start of a process
    # may compile the numba kernels (a minute on a loaded machine).
    run.wait_for('control resumed', timeout=240.0)
    ready = time.monotonic()
    restarted = run.start_profile('sine')
    set_at = time.monotonic()
    time.sleep(START_DELAY + SINE + 1.0)
    stop_at = time.monotonic()
    code = run.stop()
    timing = (f'start {ready - run.started_at:.0f} s, param set {set_at - ready:.1f} s, '
              f'stop {time.monotonic() - stop_at:.1f} s')
    output = run.output()
    assert code == 0, f'ros2 launch exited with {code}\n{output[-4000:]}'
    # The default layout: the recorder and the composed graph, its nodes under their names.
    check_clean_exits(output, {'recorder', 'sim_graph'})
    assert output.count('process started with pid') == 2, output[-4000:]
    for node in ('plant_sim', 'reference', f'{controller}_controller'):
        assert f'[{node}]' in output, node
    assert f'[reference]: scheduling: CPUs {cpus[-1]} for ' in output, output[-4000:]
    assert f'[recorder]: scheduling: CPUs {cpus[0]} for ' in output, output[-4000:]

    cmp = compare_with_lockstep(bag, config, controller, axis, 1.0 / RATE, SINE, restarted)
    print(f'\n{controller} on {axis}: {cmp.summary()}; {timing}')
    assert cmp.controller == CATALOG[controller]
    assert cmp.control_period == pytest.approx(1.0 / RATE)
    assert cmp.reference_amplitude == pytest.approx(0.05, abs=1e-3)
    assert cmp.median_interval == pytest.approx(1.0 / RATE, rel=0.05), cmp.summary()
    assert cmp.samples >= 0.4 * cmp.expected_samples, cmp.summary()
    assert 0.8 <= cmp.position_span <= 1.5, cmp.summary()
    interrupted = cmp.interruptions(bag, axis, output, STALE_TIMEOUT)
    regular = cmp.kept_rate(1.0 / RATE) and not interrupted
    for key, (low, high, starved) in (('max_abs_error_m', MAX_RATIO),
                                      ('rms_error_m', RMS_RATIO)):
        assert low <= cmp.ratio(key) <= (high if regular else starved), (
            f'{key} ({"kept its rate" if regular else "starved"}): {cmp.summary()}; '
            f'interrupted: {interrupted or "no"}')


@pytest.mark.extended     # axis:=both in CI: the clock:=lockstep launch test below
def test_sim_launch_drives_both_axes(ros_package, ros2_cli, processes, tmp_path):
    """``axis:=both``: a reference and a controller per axis; each axis follows its step."""
    from hydroservo_ros.experiment.bag import read_bag
    from hydroservo_ros.params import read_ros_params
    import numpy as np
    config = write_config(tmp_path / 'config', RATE, REFERENCE_RATE, STALE_TIMEOUT, 1.0)
    bag = tmp_path / 'bag'
    run = LaunchRun(processes, 'sim.launch.py', {
        'controller': 'smc', 'axis': 'both', 'profile': 'step', 'record': 'true',
        'process': 'separate', 'recorder': 'node', 'bag': str(bag), 'config_dir': str(config)})
    for axis in ('compression', 'traction'):
        run.wait_for(f'[smc_controller_{axis}]: inputs fresh and finite for 0.1 s',
                     timeout=240.0)
    time.sleep(6.0)   # the step comes 1 s after the references' start, settles within 2 s
    code = run.stop()
    output = run.output()
    assert code == 0, f'ros2 launch exited with {code}\n{output[-4000:]}'
    check_clean_exits(output, {'recorder', 'plant_sim', 'reference', 'smc_controller'})
    # Six processes (two references, two controllers), each reported its clean exit.
    assert output.count('process started with pid') == 6, output[-4000:]
    assert output.count('process has finished cleanly') == 6, output[-4000:]
    # Positions and commands, not the references of the bag: in one CI run the recorder got
    # no /compression/reference at all (the controller did), a DDS matching failure of one
    # reader that issue 15 saw too; the step's target comes from the run's reference.yaml.
    profile = read_ros_params(config / 'reference.yaml', 'reference')['profile']
    target = profile['offset'] + profile['amplitude']
    record = read_bag(bag)
    for axis in ('compression', 'traction'):
        rec = record.axes[axis]
        assert rec.controller == CATALOG['smc'], axis
        # (The traction cylinder starts near the step's target, compression 50 mm off it.)
        x, u = np.asarray(rec.position), np.asarray(rec.command)
        assert abs(x[-1] - target) < 2e-3, (axis, x[0], x[-1], target)
        assert np.count_nonzero(u) > 0.3 * u.size, f'{axis}: the controller hardly commanded'


def _until_simulated(run, seconds, timeout=240.0):
    """Wait until the launch's /clock reaches ``seconds``; return None, or what went wrong.

    The probe joins the launch's ROS domain (:attr:`LaunchRun.env`) for the wait only.
    """
    import os

    from hydroservo_ros.nodes.common import CLOCK_QOS, stamp_ns
    from ros_harness import RosGraph
    from rosgraph_msgs.msg import Clock
    previous = os.environ['ROS_DOMAIN_ID']
    os.environ['ROS_DOMAIN_ID'] = run.env['ROS_DOMAIN_ID']      # read by rclpy.init
    try:
        ros = RosGraph()
    finally:
        os.environ['ROS_DOMAIN_ID'] = previous
    try:
        clock = ros.collect('/clock', Clock, CLOCK_QOS)
        if ros.spin_until(lambda: bool(clock) and stamp_ns(clock[-1].clock) >= seconds * 1e9,
                          timeout):
            return None
        last = stamp_ns(clock[-1].clock) * 1e-9 if clock else None
        return f'/clock at {last} s after {timeout} s'
    finally:
        ros.close()


def test_sim_launch_clock_lockstep_equals_the_in_process_run(ros_package, ros2_cli, processes,
                                                             tmp_path):
    """``clock:=lockstep axis:=both``: the recorded bag equals the in-process run, per axis.

    Six node processes (plant_sim, a reference and a linear controller per axis) and the
    recorder. The graph runs until the probe sees ``LOCKSTEP_SIMULATED`` s on /clock, however
    long the machine takes (a slow one: 1.5 s simulated in 10 s of wall time).
    """
    from hydroservo_ros.control.registry import make_controller
    from hydroservo_ros.experiment.bag import read_bag
    from hydroservo_ros.experiment.profiles import ProfileParams
    from hydroservo_ros.experiment.ros_benchmark import recorded_commands
    from hydroservo_ros.experiment.runner import run_axis
    from hydroservo_ros.model.parameters import load_bench
    from hydroservo_ros.params import from_mapping, read_ros_params
    from node_checks import CONFIG
    import numpy as np
    bag = tmp_path / 'bag'
    run = LaunchRun(processes, 'sim.launch.py', {
        'controller': 'linear', 'axis': 'both', 'profile': 'sine', 'clock': 'lockstep',
        'process': 'separate', 'record': 'true', 'recorder': 'node', 'bag': str(bag),
        'config_dir': str(CONFIG)})
    run.wait_for('lockstep on /clock, waiting for the commands of compression, traction',
                 timeout=240.0)
    for axis in AXES:
        run.wait_for(f'[linear_controller_{axis}]: linear controller on axis {axis}',
                     timeout=240.0)
    simulated = _until_simulated(run, LOCKSTEP_SIMULATED)
    code = run.stop()
    output = run.output()
    assert code == 0, f'ros2 launch exited with {code}\n{output[-4000:]}'
    check_clean_exits(output, {'recorder', 'plant_sim', 'reference', 'linear_controller'})
    # Six processes (two references, two controllers), each reported its clean exit.
    assert output.count('process started with pid') == 6, output[-4000:]
    assert output.count('process has finished cleanly') == 6, output[-4000:]
    assert simulated is None, simulated
    record = read_bag(bag)
    bench = load_bench(CONFIG / 'bench.yaml')
    profile = from_mapping(ProfileParams,
                           read_ros_params(CONFIG / 'reference.yaml', 'reference')['profile'])
    period = 1e-3
    for axis in AXES:
        rec = record.axes[axis]
        k = np.rint(np.asarray(rec.t) / period).astype(int)
        assert k[-1] * period >= LOCKSTEP_SIMULATED - 0.1, f'{axis}: {k[-1] * period:.2f} s'
        # In order; the recorder's best-effort readers may lose a sample when it lags.
        assert (np.diff(k) > 0).all() and k.size >= 0.9 * (k[-1] - k[0] + 1), (k.size, k[:3])
        law = make_controller('linear', bench, axis, CONFIG / 'linear_controller.yaml',
                              period)
        offline = run_axis(bench, axis, law, profile, (k[-1] + 1) * period, period)
        # The last rows: the nodes stopped (a final neutral, samples nobody answered in time).
        inside = slice(0, k.size - 50)
        dx = np.abs(rec.measurement[inside, 0] - offline.measurement[k[inside], 0])
        # The commands at their own stamps (a lagging recorder may lose one: its row holds
        # the one before; the positions prove what the plant applied).
        stamps, u = recorded_commands(bag, axis)
        j = np.rint(stamps / (period * 1e9)).astype(int)
        mine = (j >= k[0]) & (j <= k[-1] - 50)
        du = np.abs(u[mine] - offline.command[j[mine]])
        assert dx.max() < 1e-9 and du.max() < 1e-9, (axis, dx.max(), du.max())
        # The bag starts at sample 0: sample 0 waited for the recorder, and the recorder for
        # the controllers' and references' publishers (once in CI, before that wait, the
        # recorder matched one controller 1.6 s of simulated time late). A few samples'
        # slack: each side of a DDS match comes in its own discovery message.
        assert k[0] <= 5 and j.min() <= 5, (axis, k[0], j.min())
        assert mine.sum() >= 0.9 * (k[-1] - 50 - k[0]), (axis, mine.sum(), k[0], k[-1])
    assert '[recorder]: publishers matched on ' in output, output[-4000:]
    assert 'lockstep: recorder subscribed: sample 0' in output, output[-4000:]


def test_sim_launch_composed_lockstep_equals_the_in_process_run(ros_package, ros2_cli,
                                                                processes, tmp_path):
    """``process:=composed clock:=lockstep``: one sim_graph process, the bag is run_axis."""
    from hydroservo_ros.experiment.ros_benchmark import lockstep_figures
    from node_checks import CONFIG
    bag = tmp_path / 'bag'
    run = LaunchRun(processes, 'sim.launch.py', {
        'controller': 'smc', 'axis': 'compression', 'profile': 'sine', 'clock': 'lockstep',
        'process': 'composed', 'record': 'true', 'recorder': 'node', 'bag': str(bag),
        'config_dir': str(CONFIG)})
    run.wait_for('executor events: spinning EventsExecutor with reference, smc_controller, '
                 'plant_sim', timeout=240.0)
    simulated = _until_simulated(run, COMPOSED_SIMULATED)
    code = run.stop()
    output = run.output()
    assert code == 0, f'ros2 launch exited with {code}\n{output[-4000:]}'
    # Two processes: the recorder and the composed graph (its nodes log under their names).
    check_clean_exits(output, {'recorder', 'sim_graph'})
    assert output.count('process started with pid') == 2, output[-4000:]
    for node in ('plant_sim', 'reference', 'smc_controller'):
        assert f'[{node}]' in output, node
    assert simulated is None, simulated
    figures = lockstep_figures(bag, CONFIG, 'smc', 'compression', 1e-3, '')
    # From the first recorded sample to the last the nodes answered (the last 50: stopped).
    assert figures['samples_recorded'] > 1000, figures
    assert figures['first_sample_recorded'] <= 5, figures
    assert figures['first_command_recorded'] <= 5, figures
    assert '[recorder]: publishers matched on /compression/valve_cmd, ' in output, \
        output[-4000:]
    assert 'lockstep: recorder subscribed: sample 0' in output, output[-4000:]
    assert figures['max_abs_dx_m'] < 1e-9 and figures['max_abs_du'] < 1e-9, figures


@pytest.mark.parametrize('name, value, message', [
    ('realtime_priority', '100', 'allowed 0 (the default scheduler) to 99'),
    ('realtime_priority', 'fifty', 'allowed 0 (the default scheduler) to 99'),
    ('cpu_affinity', '0-x', "'0-x' is not a CPU number or range; allowed: CPUs of"),
    ('recorder_cpu_affinity', '0-x', "'0-x' is not a CPU number or range; allowed: CPUs of"),
])
def test_sim_launch_refuses_a_bad_scheduling_argument(ros_package, ros2_cli, processes, name,
                                                      value, message):
    """A bad priority or CPU list fails the launch in one line naming the argument."""
    run = LaunchRun(processes, 'sim.launch.py', {name: value, 'record': 'true'})
    code = run.proc.proc.wait(timeout=120)
    output = run.output()
    assert code != 0, output[-4000:]
    assert f"{name}:='{value}': {message}" in output, output[-4000:]
    assert 'process started with pid' not in output, output[-4000:]
