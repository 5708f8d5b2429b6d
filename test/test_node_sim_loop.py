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

"""The simulated bench in closed loop on real ROS: plant_sim, reference, smc_controller, recorder.

Two runs serve the tests of the module: the four console scripts run as processes (the
recorder first, then the plant and the sliding-mode controller, the reference last, so the
profile starts with the loop closed) for a few seconds of the profile,
while the test's probe, a plain rclpy subscriber (``qos_profile_sensor_data``,
SingleThreadedExecutor), takes the position topics alongside the recorder. Then SIGINT stops
them, the recorder last. ``loop`` runs the shipped parameter files (1 kHz); ``held_loop`` the
same files at ``HELD_RATE`` (:func:`launch_runs.write_config`).

Checked:

- in both runs, every process exits with 0 and its final message, no traceback, and the
  controller's last command is neutral;
- in both runs, the recorder kept every position sample that reached it: each sample the
  plain subscriber got is in the bag or among those DDS reported lost on the way to the
  recorder (its message_lost count, in the bag's metadata);
- in ``held_loop``, the loop kept its rate (a sample in at least ``MIN_RATE`` of the periods,
  a command for that fraction of the samples) and the recorded max |e| over the first
  ``DURATION`` s of the sine is within a factor of 2 of the lockstep run
  (:func:`launch_runs.compare_with_lockstep`: same bench, controller file, profile and
  period; a factor because the real loop has a transport delay and jitter the lockstep run
  has not; test_launch_sim.py checks the same through sim.launch.py). Where something
  stopped the loop inside the window for longer than the stale timeout (a gap in the
  positions, references or commands, or a neutral episode in the controller's log:
  :func:`launch_runs.loop_interruptions`), the bound is ``STARVED_RATIO``: on 2 cores a
  process of the graph sometimes stalls for about 0.33 s, 2-3 s after another one started,
  and the controller then holds the valve neutral, as it must. The sine starts
  ``HELD_START_DELAY`` s after the reference node, so such a stall mostly falls before it.

The 1 kHz run is marked ``realtime`` (``--realtime``): it needs a machine that keeps the rate
(CI's 2 cores did not: the timing monitor held the valve neutral for the whole run, as it
must). Why the tracking is compared at ``HELD_RATE``, not at 1 kHz: on a 2-core machine the 1 kHz
graph does not keep its rate (a late tick of plant_sim integrates several periods and
publishes once, the sliding-mode loop then runs at a fraction of its rate), and that loop is
not the one the lockstep run computes. At 100 Hz the graph keeps its rate and tracks within
15 % of the lockstep run (the real-time graph issue, issue 10, measured 4.28 against 3.71 mm).
"""

import signal

from hydroservo_ros import topics
from hydroservo_ros.experiment.bag import lost_in_transport, read_bag
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.model.plant import BenchPlant
from node_checks import CONFIG, ros_args
import numpy as np
import pytest
from requires import requires

pytestmark = [requires('rclpy'), pytest.mark.slow]


AXIS = 'compression'
CONTROLLER = 'smc_ff_sigmoid'   # the catalog name of smc_controller.yaml (variant sigmoid)
DURATION = 5.0                  # s of the sine compared with the lockstep run: one period
#: s the 1 kHz loop runs (its checks: clean exits, the recorder kept what reached it)
LOOP_SECONDS = 4.0
RATIO = 2.0
#: Upper bound of graph / lockstep max |e| where something stopped the loop in the window for
#: longer than the stale timeout (the launch test's bound for a starved graph).
STARVED_RATIO = 7.0
#: Smallest fraction of the periods with a sample (and of samples with a command) in the
#: held loop's window: it fails below, with the numbers.
MIN_RATE = 0.9
#: Rate [Hz] of the loop compared with the lockstep run; HELD_STALE_TIMEOUT [s], 5 periods.
HELD_RATE = 100.0
HELD_STALE_TIMEOUT = 0.05
#: s the reference holds its offset before the sine starts (the shipped file: 1 s).
HELD_START_DELAY = 3.0
NS = 1_000_000_000
#: The two runs; the shipped 1 kHz one only with --realtime: on a slow or loaded machine its
#: controller holds the valve neutral (the timing monitor) and never resumes control.
RUNS = [pytest.param('loop', marks=pytest.mark.realtime), 'held_loop']


def _wait(ros, condition, timeout, what, procs):
    if not ros.spin_until(condition, timeout):
        logs = '\n'.join(f'--- {p.argv[0]}\n{p.output()[-2000:]}' for p in procs)
        raise AssertionError(f'{what} after {timeout} s\n{logs}')


def _closed_loop(tmp, config, rate, seconds):
    """Run the closed loop with the parameter files of ``config`` (plant_sim at ``rate``).

    The loop runs ``seconds`` after the controller resumed control.

    Yield its bag, processes, exit codes, the commands and the probe's position stamps [ns].
    """
    from ros_harness import private_domain
    with private_domain():      # the processes inherit it; restored afterwards
        yield from _loop(tmp, config, rate, seconds)


def _loop(tmp, config, rate, seconds):
    from ros_harness import NodeProcess, RosGraph
    from sensor_msgs.msg import JointState
    bag = tmp / 'bag'
    ros = RosGraph()
    procs = {}
    try:
        plain = {axis: ros.collect(topics.position(axis), JointState) for axis in AXES}
        commands = ros.collect(topics.valve_cmd(AXIS), JointState)

        def start(name, *args):
            procs[name] = NodeProcess([name, *args], log_dir=tmp / 'proc')
            return procs[name]

        start('recorder', *ros_args(config / 'recorder.yaml', output=str(bag)))
        _wait(ros, lambda: 'recording' in procs['recorder'].output(), 30.0, 'recorder',
              procs.values())
        start('plant_sim', *ros_args(config / 'bench.yaml', config / 'plant_sim.yaml'))
        start('smc_controller', *ros_args(config / 'smc_controller.yaml'))
        _wait(ros, lambda: all(plain.values()), 120.0, 'no position samples', procs.values())
        _wait(ros, lambda: ros.probe.count_publishers(topics.valve_cmd(AXIS)) >= 1, 120.0,
              'no controller', procs.values())
        start('reference', *ros_args(config / 'reference.yaml'))
        _wait(ros, lambda: 'control resumed' in procs['smc_controller'].output(), 60.0,
              'the controller never resumed control', procs.values())
        ros.spin_for(seconds)
        codes = {}
        for name in ('reference', 'smc_controller', 'plant_sim', 'recorder'):
            codes[name] = procs[name].stop(signal.SIGINT, timeout=30.0)
            ros.spin_for(0.2)
        yield {'bag': bag, 'procs': procs, 'codes': codes, 'commands': commands,
               'config': config, 'period': 1.0 / rate,
               'plain': {axis: sorted(m.header.stamp.sec * NS + m.header.stamp.nanosec
                                      for m in msgs) for axis, msgs in plain.items()}}
    finally:
        for proc in procs.values():
            proc.close()
        ros.close()


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    """Run the loop as shipped: every node with its parameter file, at the bench's 1 kHz."""
    yield from _closed_loop(tmp_path_factory.mktemp('sim_loop'), CONFIG, 1000.0, LOOP_SECONDS)


@pytest.fixture(scope='module')
def held_loop(tmp_path_factory):
    """Run the loop at ``HELD_RATE``, a rate the graph holds on a loaded 2-core machine."""
    from launch_runs import write_config
    tmp = tmp_path_factory.mktemp('sim_loop_held')
    config = write_config(tmp / 'config', HELD_RATE, HELD_RATE, HELD_STALE_TIMEOUT,
                          HELD_START_DELAY)
    yield from _closed_loop(tmp, config, HELD_RATE, HELD_START_DELAY + DURATION + 1.0)


def _bag_times(bag, topic):
    """Return the bag (receive) timestamps [ns] of the messages on ``topic`` in ``bag``."""
    from launch_runs import bag_rows
    return [t for _, t in bag_rows(bag, topic, stamped=False)]


def _bag_stamps(bag, topic):
    """Return the header stamps [ns] of the messages on ``topic`` in ``bag``."""
    from launch_runs import bag_rows
    return [s for s, _ in bag_rows(bag, topic)]


def _check_exits(loop):
    assert loop['codes'] == dict.fromkeys(loop['codes'], 0)
    # (the reference node has no final message: its start line shows it ran)
    final = {'plant_sim': 'stopped after', 'smc_controller': 'shutdown: neutral published',
             'recorder': 'bag closed', 'reference': 'sine reference on'}
    for name, text in final.items():
        out = loop['procs'][name].output()
        assert text in out and 'Traceback' not in out, (name, out[-3000:])
    # The controller's last command, the one of its shutdown, is neutral.
    assert loop['commands'] and loop['commands'][-1].effort[0] == 0.0


def _loop_rate(bag, start_ns, end_ns):
    """Return (positions, commands) in the window [start_ns, end_ns] of the bag.

    Positions by header stamp; the commands (no header) by receive time between the first and
    last position of the window.
    """
    from launch_runs import bag_rows
    pos = [(s, t) for s, t in bag_rows(bag, topics.position(AXIS)) if start_ns <= s <= end_ns]
    if not pos:
        return 0, 0
    commands = [t for t in _bag_times(bag, topics.valve_cmd(AXIS)) if pos[0][1] <= t <= pos[-1][1]]
    return len(pos), len(commands)


@pytest.mark.parametrize('run', RUNS)
def test_every_process_exits_cleanly_with_its_final_message(request, run):
    _check_exits(request.getfixturevalue(run))


def test_closed_loop_tracks_like_the_lockstep_run(held_loop):
    from launch_runs import compare_with_lockstep
    period = held_loop['period']
    bag, config = held_loop['bag'], held_loop['config']
    # The window: DURATION s from the sample where the sine leaves its offset, the lockstep
    # run's from its start delay.
    cmp = compare_with_lockstep(bag, config, 'smc', AXIS, period, DURATION, after=0.0)
    start = int(cmp.window_start * NS)
    positions, commands = _loop_rate(bag, start, start + int(DURATION * NS))
    # The graph at HELD_RATE keeps its rate on these machines (issue 10 measured 1 kHz, which
    # it does not hold on 2 cores: that loop is no replica of the lockstep run).
    assert positions >= MIN_RATE * DURATION / period and commands >= MIN_RATE * positions, (
        f'the loop did not run at its {1 / period:g} Hz: {positions} position samples and '
        f'{commands} commands in the {DURATION:g} s window')
    assert cmp.controller == CONTROLLER
    assert cmp.control_period == pytest.approx(period)
    assert cmp.reference_amplitude == pytest.approx(0.05, abs=1e-3)
    interrupted = cmp.interruptions(bag, AXIS, held_loop['procs']['smc_controller'].output(),
                                    HELD_STALE_TIMEOUT)
    print(f'{cmp.summary()}; {commands} commands; interrupted: {interrupted or "no"}')
    high = STARVED_RATIO if interrupted else RATIO
    assert 1.0 / RATIO <= cmp.ratio('max_abs_error_m') <= high, (
        f'{cmp.summary()}; interrupted: {interrupted or "no"}')

    record = read_bag(bag)
    bench = load_bench(config / 'bench.yaml')
    # The traction axis got no command: neutral valve, only the slow leakage creep of the
    # closed valve, at most as fast as the core plant's over the bag's span.
    traction = record.axes['traction']
    assert not np.any(traction.command)
    idle = BenchPlant(bench)
    x0 = idle.state('traction')[0]
    for _ in range(int((traction.t[-1] - traction.t[0]) / period) + 1):
        idle.step(period, {})
    creep = abs(idle.state('traction')[0] - x0)
    assert np.ptp(traction.position) <= 1.1 * creep + 1e-5, (np.ptp(traction.position), creep)


@pytest.mark.parametrize('run', RUNS)
def test_recorder_kept_every_sample_that_reached_it(request, run):
    """Every sample the plain subscriber got is in the bag, or DDS reported it lost.

    The recorder counts, per topic, the samples DDS reports lost on their way to it (its
    subscriptions' message_lost event, a gap in the publisher's sequence numbers): those never
    reached its process. A sample the subscriber got, missing from the bag and not counted
    lost would be one the recorder dropped itself.
    """
    loop = request.getfixturevalue(run)
    period_ns = round(loop['period'] * NS)
    lost = lost_in_transport(loop['bag'])
    assert lost is not None and set(lost) >= {topics.position(a) for a in AXES}, lost
    for axis in AXES:
        topic = topics.position(axis)
        recorded = _bag_stamps(loop['bag'], topic)
        plain = loop['plain'][axis]
        assert len(recorded) > 500 and len(plain) > 100, (len(recorded), len(plain))
        assert len(set(recorded)) == len(recorded), 'a sample recorded twice'
        assert all((s - recorded[0]) % period_ns == 0 for s in recorded)   # plant_sim's grid
        lo, hi = recorded[0], recorded[-1]
        seen = {s for s in plain if lo <= s <= hi}
        missed = seen - set(recorded)
        grid = (hi - lo) // period_ns + 1
        print(f'{run} {axis}: grid {grid}, recorder {len(recorded)} '
              f'({len(recorded) / grid:.1%}), plain subscriber {len(seen)} '
              f'({len(seen) / grid:.1%}), recorder missed {len(missed)} of the plain '
              f"subscriber's, DDS reported {lost[topic]} lost on the way to the recorder")
        assert len(missed) <= lost[topic], (
            f'{len(missed)} of the {len(seen)} samples the plain subscriber got are not in the '
            f'bag, but DDS reported only {lost[topic]} lost on the way to the recorder')
