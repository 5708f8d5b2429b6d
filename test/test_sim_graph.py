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

"""Real rclpy: the composed graph (sim_graph: plant_sim, references, controllers in one process).

The process is ``python -m hydroservo_ros.nodes.sim_graph`` and is talked to only through
DDS (the harness' probe) and its output:

- with both axes, it has the nodes and names of the separate graph
  (:func:`hydroservo_ros.graph.sim_specs`, what sim.launch.py starts) and publishes every
  topic of the table, the controllers commanding; SIGINT or SIGTERM, with either executor,
  gives each controller's final neutral command and exit code 0 (the four runs at once,
  each in a ROS domain of its own, to save time). These runs use the shipped files at
  ``RATE`` with the timing monitor's limits widened to ``TIMING_LIMIT`` periods
  (:func:`launch_runs.write_config`): the test checks the process, not its timing (four
  graphs on two cores: a CI run's single-threaded graph never commanded, its p95 delay
  71 ms against the 30 ms of 3 periods at 100 Hz; ``bench --ros --process composed``
  measures the 1 kHz timing);
- a bad parameter of one node fails the start-up in one line naming the node and the
  parameter (exit code 1), a bad option with argparse's exit code 2;
- in lockstep, the positions and commands it publishes equal the in-process run
  (:func:`hydroservo_ros.experiment.runner.run_axis`) sample by sample; its end comes from a
  global parameter file whose section names plant_sim alone.
"""

import os
import random
import re
import signal
import time

from hydroservo_ros import graph, topics
from hydroservo_ros.nodes.options import EXECUTORS
from hydroservo_ros.scheduling import available_cpus
from node_checks import SPUN
import pytest
from requires import requires
from ros_harness import CONFIG

pytestmark = requires('rclpy')


MODULE = 'hydroservo_ros.nodes.sim_graph'
RATE = 50.0           # Hz: the signal runs (plant, reference, control period)
TIMING_LIMIT = 25.0   # control periods: the timing monitor's limits there (interval, gap, delay)
NS = 1_000_000_000
AXES = ('compression', 'traction')
#: SCHED_FIFO priority the first run of the signal test asks for.
PRIORITY = 30
#: The CPU the first composed graph is pinned to.
PINNED = max(available_cpus())


def sim_graph(processes, *args):
    """Start the composed graph as a real process (its own session)."""
    import sys
    return processes([sys.executable, '-m', MODULE, *args])


@pytest.fixture(scope='module')
def slow_config(tmp_path_factory):
    """Return a copy of the shipped files at RATE, stale timeout 10 periods, wide timing."""
    from launch_runs import write_config
    return write_config(tmp_path_factory.mktemp('sim_graph') / 'config', RATE, RATE,
                        10.0 / RATE, timing_max_interval=TIMING_LIMIT,
                        timing_max_delay=TIMING_LIMIT, timing_max_gap=TIMING_LIMIT)


#: (executor, signal) of the four runs of the signal test.
CASES = [(executor, signum) for executor in EXECUTORS
         for signum in (signal.SIGINT, signal.SIGTERM)]


class Run:
    """One composed graph in a ROS domain of its own, and a probe graph in the same domain."""

    def __init__(self, processes, domain, config, executor, signum, *extra):
        from ros_harness import RosGraph
        from sensor_msgs.msg import JointState
        self.executor, self.signum = executor, signum
        previous = os.environ['ROS_DOMAIN_ID']
        os.environ['ROS_DOMAIN_ID'] = str(domain)   # read by rclpy.init and the process
        try:
            self.ros = RosGraph()
            self.commands = {axis: self.ros.collect(topics.valve_cmd(axis), JointState)
                             for axis in AXES}
            self.proc = sim_graph(processes, '--axis', 'both', '--config-dir', str(config),
                                  '--executor', executor, *extra)
        finally:
            os.environ['ROS_DOMAIN_ID'] = previous

    def commanding(self):
        return all(any(m.effort[0] != 0.0 for m in self.commands[axis][-5:])
                   for axis in AXES)

    def __repr__(self):
        return f'{self.executor}, {signal.Signals(self.signum).name}'


def spin_all(runs, condition, timeout):
    """Spin every run's probe until ``condition()`` holds (True) or ``timeout`` s passed."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            return False
        for run in runs:
            run.ros.spin_once(0.002)
    return True


@pytest.mark.slow
def test_composed_graph_publishes_the_graph_and_stops_with_neutral_commands(processes,
                                                                            slow_config):
    """SIGINT and SIGTERM with each executor: four graphs at once, each in its own domain."""
    expected = {spec.name for spec in graph.sim_specs(slow_config, axis='both')}
    assert expected == {'plant_sim', 'reference_compression', 'reference_traction',
                        'smc_controller_compression', 'smc_controller_traction'}
    domains = random.SystemRandom().sample(range(101, 233), len(CASES))
    runs = []
    try:
        for index, (domain, (executor, signum)) in enumerate(zip(domains, CASES)):
            # The first asks for SCHED_FIFO and one CPU (--realtime-priority, --cpu-affinity:
            # every node's parameter).
            extra = (('--realtime-priority', str(PRIORITY), '--cpu-affinity', str(PINNED))
                     if index == 0 else ('--realtime-priority', '0'))
            runs.append(Run(processes, domain, slow_config, executor, signum, *extra))
        assert spin_all(runs, lambda: all(r.commanding() for r in runs), 120.0), \
            [(r, r.proc.output()[-2000:]) for r in runs if not r.commanding()]
        _check_scheduling(runs[0].proc.pid, runs[0].proc.output())
        # One process: the nodes of the separate graph, every topic of the table (the graph
        # information follows the data by a moment).
        table = set(topics.all_topics(AXES))

        def names(run):
            return set(run.ros.probe.get_node_names())

        def published(run):
            return {name for name, _ in run.ros.probe.get_topic_names_and_types()
                    if run.ros.probe.count_publishers(name)}
        assert spin_all(runs, lambda: all(expected <= names(r) and table <= published(r)
                                          for r in runs), 30.0), \
            [(r, sorted(names(r)), sorted(table - published(r))) for r in runs]
        before = [{axis: len(r.commands[axis]) for axis in AXES} for r in runs]
        for run in runs:
            run.proc.send_signal(run.signum)
        assert spin_all(runs, lambda: all(r.proc.proc.poll() is not None for r in runs),
                        60.0), [r for r in runs if r.proc.proc.poll() is None]
        spin_all(runs, lambda: False, 0.2)
        for run, counts in zip(runs, before):
            out = run.proc.output()
            assert run.proc.proc.returncode == 0, (run, out)    # never 139 (SIGSEGV at exit)
            assert 'Traceback' not in out, (run, out)
            assert (f'executor {run.executor}: spinning {SPUN[run.executor]} with '
                    'reference_compression, smc_controller_compression, reference_traction, '
                    'smc_controller_traction, plant_sim') in out, (run, out)
            for axis in AXES:
                assert f'[smc_controller_{axis}]: shutdown: neutral published' in out, out
                assert len(run.commands[axis]) > counts[axis], (run, axis)
                assert run.commands[axis][-1].effort[0] == 0.0, (run, axis)
            assert 'stopped after' in out, (run, out)      # plant_sim's final work ran too
            # Real time: DDS written by the writer thread, every message, flushed at the stop
            # (the neutral commands above came that way).
            assert 'their DDS writes on a thread of their own' in out, out
            written = re.search(r'DDS writer thread: (\d+) messages written, 0 dropped '
                                r'\(queue full\), 0 failed', out)
            assert written and int(written[1]) > 100, out
    finally:
        for run in runs:
            run.ros.close()


def _check_scheduling(pid, out):
    """Every thread of ``pid`` on CPU PINNED and under SCHED_FIFO at PRIORITY (or refused)."""
    tids = [int(tid) for tid in os.listdir(f'/proc/{pid}/task')]
    assert {frozenset(os.sched_getaffinity(tid)) for tid in tids} == {frozenset({PINNED})}
    assert f'scheduling: CPUs {PINNED} for ' in out, out
    policies = {(os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
                for tid in tids}
    if f'realtime_priority {PRIORITY}: ' in out:      # no right to ask: logged, unchanged
        assert policies == {(os.SCHED_OTHER, 0)}, (policies, out)
    else:
        assert f'scheduling: SCHED_FIFO priority {PRIORITY} on ' in out, out
        assert policies == {(os.SCHED_FIFO, PRIORITY)}, policies


def test_a_bad_parameter_of_one_node_fails_the_start_in_one_line(processes, tmp_path):
    bad = tmp_path / 'smc.yaml'
    bad.write_text((CONFIG / 'smc_controller.yaml').read_text().replace('kp: 4.5', "kp: '4.5'"))
    proc = sim_graph(processes, '--controller-params', str(bad))
    assert proc.proc.wait(timeout=60) == 1, proc.output()
    out = proc.output()
    errors = [line for line in out.splitlines() if '[FATAL]' in line or '[ERROR]' in line]
    assert len(errors) == 1, out
    assert '[smc_controller]' in errors[0] and 'parameter kp' in errors[0], errors
    assert 'Traceback' not in out, out


@pytest.mark.parametrize('option, message', [
    (('--axis', 'sideways'), "invalid choice: 'sideways'"),
    (('--realtime-priority', '100'), 'realtime_priority = 100: allowed 0 (the default '
                                     'scheduler) to 99'),
    (('--cpu-affinity', '0-x'), "cpu_affinity = '0-x': '0-x' is not a CPU number or range; "
                                'allowed: CPUs of')])
def test_a_bad_option_is_exit_code_2_naming_it(processes, option, message):
    proc = sim_graph(processes, *option)
    assert proc.proc.wait(timeout=60) == 2, proc.output()
    assert message in proc.output()


@pytest.mark.slow
def test_lockstep_composed_graph_equals_the_in_process_run(ros, processes, tmp_path):
    import numpy as np
    from sensor_msgs.msg import JointState

    from hydroservo_ros.control.registry import make_controller
    from hydroservo_ros.experiment.profiles import ProfileParams
    from hydroservo_ros.experiment.runner import run_axis
    from hydroservo_ros.model.parameters import load_bench
    from hydroservo_ros.nodes.common import stamp_ns
    from hydroservo_ros.params import from_mapping, read_ros_params
    # Sample 0 waits for the probe's subscription (lockstep_wait_for): without it the probe
    # saw only the samples published after discovery matched it with the process (0.3-1.3 s),
    # and once in a hook run none of the 5 s simulated.
    end, period, axis = 5.0, 1e-3, 'compression'
    extra = tmp_path / 'end.yaml'
    extra.write_text(f'plant_sim:\n  ros__parameters:\n    lockstep_end_time: {end!r}\n'
                     f'    lockstep_wait_for: {ros.probe.get_name()}\n')
    positions = ros.collect(topics.position(axis), JointState)
    commands = ros.collect(topics.valve_cmd(axis), JointState)
    proc = sim_graph(processes, '--controller', 'linear', '--clock', 'lockstep', '--ros-args',
                     '--params-file', str(extra))
    assert ros.spin_until(lambda: 'lockstep: end of run' in proc.output(), timeout=120.0), \
        proc.output()[-3000:]
    ros.spin_for(0.3)
    assert proc.stop(signal.SIGINT) == 0, proc.output()
    # The global parameter file reached plant_sim alone (the others do not know the key).
    assert f'end of run at {end:.3f} s simulated' in proc.output(), proc.output()
    # Lockstep never idles: the DDS writes stay in the executor thread.
    assert 'their DDS writes in the executor thread' in proc.output(), proc.output()
    assert len(positions) >= 100, len(positions)
    k = np.array([stamp_ns(m.header.stamp) for m in positions]) / (period * NS)
    j = np.rint(k).astype(int)
    assert np.allclose(k, j, atol=1e-6) and j.max() == int(round(end / period))
    bench = load_bench(CONFIG / 'bench.yaml')
    profile = from_mapping(ProfileParams,
                           read_ros_params(CONFIG / 'reference.yaml', 'reference')['profile'])
    law = make_controller('linear', bench, axis, CONFIG / 'linear_controller.yaml', period)
    offline = run_axis(bench, axis, law, profile, end + period, period)
    x = np.array([m.position[0] for m in positions])
    assert np.max(np.abs(x - offline.measurement[j, 0])) < 1e-9
    stamps = np.array([stamp_ns(m.header.stamp) for m in commands])
    u = np.array([m.effort[0] for m in commands])
    i = np.rint(stamps / (period * NS)).astype(int)
    answered = i < j.max()            # the last sample's answer is the final neutral
    assert answered.sum() >= 100 and np.count_nonzero(u[answered])
    assert np.max(np.abs(u[answered] - offline.command[i[answered]])) < 1e-9


def test_lockstep_wait_for_reaches_plant_sim_alone_and_only_in_lockstep():
    """``--lockstep-wait-for recorder``: plant_sim's lockstep_wait_for; real time: not set."""
    from hydroservo_ros.nodes.sim_graph import parser, specs

    def extras(*argv):
        return {s.name: {k: v for p in s.parameters if isinstance(p, dict) for k, v in p.items()
                         if k == 'lockstep_wait_for'}
                for s in specs(parser().parse_args(list(argv)))}
    waits = extras('--axis', 'both', '--clock', 'lockstep', '--lockstep-wait-for', 'recorder')
    assert waits.pop('plant_sim') == {'lockstep_wait_for': 'recorder'}
    assert waits and not any(waits.values()), waits
    assert not any(extras('--clock', 'realtime', '--lockstep-wait-for', 'recorder').values())
    assert not any(extras('--clock', 'lockstep').values())


def test_recorder_awaits_the_commands_and_references_of_the_controlled_axes():
    assert graph.recorder_awaits('compression') == '/compression/valve_cmd,/compression/reference'
    assert graph.recorder_awaits('both').split(',') == [
        '/compression/valve_cmd', '/compression/reference', '/traction/valve_cmd',
        '/traction/reference']
    with pytest.raises(ValueError, match='axis'):
        graph.recorder_awaits('left')
