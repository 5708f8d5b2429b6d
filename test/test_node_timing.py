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

"""The controllers' timing monitor on real ROS: a loop that cannot keep its period is stopped.

In-process: smc_controller at a 10 ms control period, fed by the test's rig, runs while the
samples come every period, goes neutral with an ERROR naming the p95 interval when they come
every 5 periods, and resumes once they are regular again for ``timing_recovery``.

As processes: plant_sim, reference and smc_controller with their shipped files (the monitor
on) while CPU hogs, ``HOGS_PER_CORE`` per core, take the machine and the plant process stalls
now and then (``STALL_PERIODS``, SIGSTOP then SIGCONT): the monitor stops the loop,
and the load stays within the profile's range plus ``ENVELOPE_MARGIN``, far from the end
stops. At the shipped 1 kHz only with ``--realtime`` (a slow machine never lets the 1 kHz
loop take control before the hogs start: CI's did not); at ``OVERLOAD_RATE`` always, a rate
such a machine holds until the hogs come (the hogs run niced at ``HOG_NICE`` where the test
may raise their priority, as root).
"""

import os
import signal
import subprocess
import sys
import threading
import time

from hydroservo_ros import topics
from hydroservo_ros.nodes.smc_controller import SmcControllerNode
from node_checks import (collect_diagnostics, CONFIG, ControllerRig, node_statuses,
                         params_file, ros_args)
import pytest
from requires import requires

pytestmark = requires('rclpy')


NAME = 'smc_controller'
YAML = CONFIG / 'smc_controller.yaml'
AXIS = 'compression'
PERIOD = 0.01
#: How far [m] the load may leave the profile's range under overload: half the way to the end
#: stops, which are 0.15 m beyond it.
ENVELOPE_MARGIN = 0.075
#: Hz: the rate of the overload run that CI makes (the files' rates and control periods)
OVERLOAD_RATE = 250.0
HOGS_PER_CORE = 2
HOG_NICE = -5
#: The plant process is also stopped for STALL_PERIODS sample periods every STALL_EVERY s
#: during the overload (the 0.1-0.15 s stalls a starved plant_sim showed in issue 10, made
#: certain: in CI, the hogs alone left the 250 Hz loop inside the envelope, never tripping).
STALL_PERIODS = 15
STALL_EVERY = 0.5
TIMING = {'control_period': PERIOD, 'stale_timeout': 1.0, 'timing_window': 30.0,
          'timing_recovery': 0.3, 'diagnostics_period': 0.1}


def test_irregular_samples_give_neutral_with_an_error_then_control_resumes(ros, tmp_path):
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **TIMING))
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0, period=PERIOD), \
        f'the controller never left neutral: {node._reason}'
    rig.run(0.5, period=PERIOD)
    assert node._timing.trips == 0, node._timing.reason
    # Every 5th period: the loop the law was discretized for is gone.
    assert rig.run_until(lambda: node._timing.tripped, timeout=10.0, period=5 * PERIOD)
    rig.run(0.3, period=5 * PERIOD)
    assert rig.commands()[-5:] == [0.0] * 5
    assert 'timing: p95 sample interval' in node._reason
    assert ros.spin_until(lambda: any(
        s['level'] == 2 and 'timing: p95 sample interval' in s['message']
        for s in node_statuses(diagnostics, NAME)), 5.0)
    assert ros.logs(name=NAME, severity='WARN', contains='neutral command: timing:')
    # Regular again: the window empties, timing_recovery and recovery_time pass, it resumes.
    resumed = len(ros.logs(name=NAME, contains='control resumed'))
    assert rig.run_until(lambda: len(ros.logs(name=NAME, contains='control resumed')) > resumed,
                         timeout=20.0, period=PERIOD)
    rig.run(0.2, period=PERIOD)
    assert rig.commands()[-1] != 0.0
    status = node_statuses(diagnostics, NAME)[-1]
    assert status['values']['timing_trips'] == '1', status


#: The pause test: the controller's executor held this long, longer than its stale_timeout.
PAUSE = 0.3
PAUSED = dict(TIMING, stale_timeout=0.1)


@pytest.mark.slow
def test_a_paused_process_resumes_on_the_stale_path_not_the_timing_monitor(ros, tmp_path):
    """A pause longer than stale_timeout is the watchdog's case, whichever callback runs first.

    The node spins on rclpy's EventsExecutor (as the nodes do), in a thread of its own that
    the test holds for PAUSE s, as SIGSTOP holds the process, while the other inputs and then
    a position queue up. Resumed, the executor runs those callbacks before the watchdog's
    timer. Before the fix the position's gap (PAUSE > timing_max_gap) tripped the timing
    monitor, which held the valve for timing_recovery plus a window: in the fault suite
    control came back 1.12 s instead of 0.11 s after a 0.5 s SIGSTOP, in 3 of 13 runs. Now:
    neutral for a stale position, and control back after recovery_time.
    """
    import threading
    from rclpy.experimental import EventsExecutor
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **PAUSED), add=False)
    executor = EventsExecutor(context=ros.context)
    executor.add_node(node)
    run, held, done = threading.Event(), threading.Event(), threading.Event()
    run.set()

    def spin():
        while not done.is_set():
            if run.is_set():
                held.clear()
                executor.spin_once(timeout_sec=0.005)
            else:
                held.set()
                time.sleep(0.001)
    thread = threading.Thread(target=spin)
    thread.start()
    try:
        rig = ControllerRig(ros)
        assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0,
                             period=PERIOD), f'the controller never left neutral: {node._reason}'
        rig.run(0.3, period=PERIOD)
        for _ in range(5):
            resumed = len(ros.logs(name=NAME, contains='control resumed'))
            run.clear()
            held.wait(5.0)
            time.sleep(PAUSE)
            rig.send_position = False
            rig.sample()                   # the reference and the pressures queue first,
            rig.send_position = True
            rig.sample()                   # then a whole sample with its position
            run.set()
            started = time.monotonic()
            assert rig.run_until(
                lambda: len(ros.logs(name=NAME, contains='control resumed')) > resumed,
                timeout=5.0, period=PERIOD), node._reason
            # recovery_time (0.1 s) of fresh inputs, not timing_recovery plus a window
            assert time.monotonic() - started < 0.6, time.monotonic() - started
            rig.run(0.2, period=PERIOD)
    finally:
        done.set()
        thread.join()
        executor.shutdown()
    assert node._timing.trips == 0, node._timing.reason
    assert not ros.logs(name=NAME, contains='neutral command: timing')
    assert ros.logs(name=NAME, severity='WARN', contains='no position for more than 0.1 s')


def test_diagnostics_give_the_p99_delay_of_every_command_between_two_reports(ros, tmp_path):
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **TIMING))
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0, period=PERIOD)
    before = node._counts['computed']     # answers to unstamped samples: no delay
    for _ in range(60):               # stamped samples: the delay runs from the stamp
        rig.position_stamp_ns = time.time_ns()
        assert rig.step(PERIOD)
    stamped = node._counts['computed'] - before
    statuses = [s['values'] for s in node_statuses(diagnostics, NAME)]
    counted = [int(v['delays_counted']) for v in statuses]
    # Each command answering a stamped sample counted in exactly one report (the newest
    # ones may not be reported yet); a report's p99 covers its own commands only.
    assert 0.5 * stamped < sum(counted) <= stamped, (counted, stamped)
    p99 = [float(v['delay_p99_ms']) for v, n in zip(statuses, counted) if n]
    assert p99 and all(0.0 < d < 50.0 for d in p99), p99
    assert all(v['delay_p99_ms'] == 'nan' for v, n in zip(statuses, counted) if not n)
    # The totals since the start: every report's count added, the p99 over all of them.
    totals = [int(v['delays_counted_total']) for v in statuses]
    assert totals[0] >= counted[0] and all(
        b - a == n for a, b, n in zip(totals, totals[1:], counted[1:])), (totals, counted)
    assert min(p99) <= float(statuses[-1]['delay_p99_total_ms']) <= max(p99), statuses[-1]


def test_timing_parameters_are_validated(ros, tmp_path):
    node = ros.start(SmcControllerNode, YAML)
    answer = ros.set_parameter(NAME, 'timing_max_interval', 0.5)
    assert answer.startswith('Setting parameter failed') and 'timing_max_interval' in answer, \
        answer
    assert ros.set_parameter(NAME, 'timing_max_interval', 4.0) == 'Set parameter successful'
    assert node._timing.limits.max_interval == pytest.approx(4.0 * node._options.control_period)


def _hog() -> subprocess.Popen:
    """Start a busy loop, niced to HOG_NICE where allowed (root), else at the default."""
    def nice() -> None:
        try:
            os.nice(HOG_NICE)
        except PermissionError:
            pass
    return subprocess.Popen([sys.executable, '-c', 'while True: pass'], preexec_fn=nice)


def _stall(proc, seconds: float, done: threading.Event) -> None:
    """Stop ``proc`` for ``seconds`` every STALL_EVERY s until ``done`` (SIGSTOP, SIGCONT)."""
    while not done.wait(STALL_EVERY):
        proc.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        proc.send_signal(signal.SIGCONT)


@pytest.mark.slow
@pytest.mark.parametrize('rate', [pytest.param(1000.0, marks=pytest.mark.realtime),
                                  OVERLOAD_RATE])
def test_an_overloaded_graph_never_drives_the_load_into_an_end_stop(ros, processes, tmp_path,
                                                                    rate):
    from launch_runs import write_config
    from sensor_msgs.msg import JointState
    # (1 kHz: the shipped files as they are; else a copy at the rate, 50 periods stale)
    config = (CONFIG if rate == 1000.0
              else write_config(tmp_path / 'config', rate, rate, 50.0 / rate))
    positions = ros.collect(topics.position(AXIS), JointState)
    plant = processes(['plant_sim', *ros_args(config / 'bench.yaml', config / 'plant_sim.yaml')])
    controller = processes([NAME, *ros_args(config / 'smc_controller.yaml')])
    reference = processes(['reference', *ros_args(config / 'reference.yaml')])
    assert ros.spin_until(lambda: 'control resumed' in controller.output(), 120.0), \
        controller.output()[-3000:]
    hogs = [_hog() for _ in range(HOGS_PER_CORE * (os.cpu_count() or 1))]
    done = threading.Event()
    stalls = threading.Thread(target=_stall, args=(plant, STALL_PERIODS / rate, done))
    stalls.start()
    try:
        ros.spin_for(8.0)
    finally:
        done.set()
        stalls.join()
        for hog in hogs:
            hog.kill()
            hog.wait()
    ros.spin_for(0.5)
    for proc in (reference, controller, plant):
        assert proc.stop(timeout=30.0) == 0, proc.output()[-3000:]
    x = [m.position[0] for m in positions]
    assert len(x) > 100
    trips = controller.output().count('neutral command: timing')
    print(f'{len(x)} samples, position {min(x):.4f}-{max(x):.4f} m; controller: {trips} '
          'timing neutral lines')
    # The overload is seen: the monitor stopped the loop at least once.
    assert trips >= 1, controller.output()[-3000:]
    # config/reference.yaml: a sine of 0.05 m around 0.2 m; the stroke is 0.4 m. Measured with
    # the monitor: 0.148-0.259 m at the worst (without it, under the same hogs, 0.141-0.262 m
    # in 8 s; issue 10 saw the unmonitored 1 kHz loop swing into the end stop).
    low, high = 0.2 - 0.05 - ENVELOPE_MARGIN, 0.2 + 0.05 + ENVELOPE_MARGIN
    assert low < min(x) and max(x) < high, (min(x), max(x))


def _held_lines(ros, name: str) -> list:
    return [log for log in ros.rosout if log.name == name and 'valve held neutral for' in log.msg]


def _held_for(text: str) -> float:
    return float(text.split('valve held neutral for ', 1)[1].split(' s', 1)[0])


@pytest.mark.slow
def test_a_held_neutral_is_logged_every_2_s_with_its_duration_reason_and_remedy(ros, tmp_path):
    """The loud neutral: a timing trip that lasts is repeated, never only logged once."""
    node = ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **TIMING))
    diagnostics = collect_diagnostics(ros)
    rig = ControllerRig(ros)
    assert rig.run_until(lambda: rig.commands() and rig.commands()[-1] != 0.0, period=PERIOD)
    assert rig.run_until(lambda: node._timing.tripped, timeout=10.0, period=5 * PERIOD)
    assert rig.run_until(lambda: len(_held_lines(ros, NAME)) >= 2, timeout=8.0,
                         period=5 * PERIOD)
    first, second = _held_lines(ros, NAME)[:2]
    assert first.level == second.level == 30, (first, second)        # WARN
    stamps = [log.stamp.sec + log.stamp.nanosec * 1e-9 for log in (first, second)]
    assert 1.9 <= stamps[1] - stamps[0] <= 2.15, stamps
    assert 2.0 <= _held_for(first.msg) <= 2.2 and 4.0 <= _held_for(second.msg) <= 4.2
    for log in (first, second):
        assert 'timing: p95 sample interval' in log.msg, log.msg
        assert 'remedy: ' in log.msg and 'realtime_priority' in log.msg, log.msg
        assert 'clock:=lockstep' in log.msg and 'process:=composed' in log.msg, log.msg
    assert ros.spin_until(lambda: any(
        s['message'].startswith('neutral for ') and 'timing:' in s['message']
        and 'remedy' in s['values'] and float(s['values']['neutral_for_s']) >= 2.0
        for s in node_statuses(diagnostics, NAME)), 5.0)


@pytest.mark.slow
def test_a_controller_without_data_says_every_2_s_that_the_valve_is_held(ros, tmp_path):
    ros.start(SmcControllerNode, params_file(tmp_path, YAML, NAME, **TIMING))
    assert ros.spin_until(lambda: len(_held_lines(ros, NAME)) >= 2, 6.0)
    lines = [log.msg for log in _held_lines(ros, NAME)]
    assert all(line.endswith(': no position for more than 1 s') for line in lines), lines
    assert not any('remedy' in line for line in lines)          # a timing reason's only
    assert ros.spin_until(lambda: len(_held_lines(ros, NAME)) >= 3, 3.0)
    assert len(_held_lines(ros, NAME)) == 3          # throttled: one every 2 s, no flood
