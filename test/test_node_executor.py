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


"""The ``executor`` and ``cpu_affinity`` parameters of every node on real rclpy.

The controllers' and the can_bridge's signal tests run with both executors in their own
modules; here: plant_sim and reference as real processes stopped by SIGINT/SIGTERM, the
parameter's descriptor, the fallback, and the EventsExecutor limitation the nodes avoid.
"""

import os
import signal
import time

from hydroservo_ros import topics
from hydroservo_ros.nodes import common
from hydroservo_ros.nodes.options import EXECUTORS
from hydroservo_ros.nodes.reference import ReferenceNode
from hydroservo_ros.params import ParameterError
from hydroservo_ros.scheduling import available_cpus, format_cpu_list
from node_checks import SIGNAL_CASES, SPUN
import pytest
from ros_harness import CONFIG, ros_args


def stop_process(proc, signum, timeout=20.0):
    """Signal ``proc`` and return its exit code (-9 if it had to be killed)."""
    proc.send_signal(signum)
    end = time.monotonic() + timeout
    while proc.proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    if proc.proc.poll() is None:
        proc.kill()
        return -9
    return proc.proc.returncode


def check_clean_exit(proc, code, executor):
    out = proc.output()
    assert code == 0, out                      # never 139 (SIGSEGV at exit)
    assert 'Traceback' not in out, out
    assert f'executor {executor}: spinning {SPUN[executor]}' in out, out
    return out


@pytest.mark.slow
@pytest.mark.parametrize('signum, executor', SIGNAL_CASES)
def test_plant_sim_process_stops_on_signal_with_its_final_report(ros, processes, signum,
                                                                 executor):
    from sensor_msgs.msg import JointState
    proc = processes(['plant_sim', *ros_args(CONFIG / 'bench.yaml', CONFIG / 'plant_sim.yaml',
                                             executor=executor)])
    positions = ros.collect(topics.position('compression'), JointState)
    assert ros.spin_until(lambda: len(positions) > 50, timeout=60.0), proc.output()
    code = stop_process(proc, signum)
    out = check_clean_exit(proc, code, executor)
    assert 'stopped after' in out, out         # on_shutdown ran with the context valid


@pytest.mark.slow
@pytest.mark.parametrize('signum, executor', SIGNAL_CASES)
def test_reference_process_stops_on_signal(ros, processes, signum, executor):
    from sensor_msgs.msg import JointState
    proc = processes(['reference', *ros_args(CONFIG / 'reference.yaml', executor=executor,
                                             start_with_position=False)])
    refs = ros.collect(topics.reference('compression'), JointState)
    assert ros.spin_until(lambda: len(refs) > 50, timeout=60.0), proc.output()
    check_clean_exit(proc, stop_process(proc, signum), executor)


def test_executor_parameter_is_read_only_with_its_choices(ros):
    node = ros.start(ReferenceNode, CONFIG / 'reference.yaml', executor='single')
    assert node.get_parameter('executor').value == 'single'
    desc = node.describe_parameter('executor')
    assert desc.read_only
    for choice in EXECUTORS:
        assert repr(choice) in desc.additional_constraints
    assert common.executor_kind(node) == 'single'
    result = node.set_parameters([node.get_parameter('executor').__class__(
        'executor', value='events')])[0]
    assert not result.successful


def test_invalid_executor_exits_1_naming_the_choices(processes):
    proc = processes(['reference', *ros_args(CONFIG / 'reference.yaml', executor='multi')])
    assert proc.proc.wait(timeout=60.0) == 1, proc.output()
    assert "parameter executor = 'multi'" in proc.output()
    assert "'events', 'single'" in proc.output()


def test_events_falls_back_to_single_where_rclpy_has_no_events_executor(ros, monkeypatch):
    from rclpy.executors import SingleThreadedExecutor
    monkeypatch.setattr(common, 'EventsExecutor', None)
    executor = common.make_executor('events', ros.context)
    try:
        assert isinstance(executor, SingleThreadedExecutor)
    finally:
        executor.shutdown(timeout_sec=0.0)


@pytest.mark.skipif(common.EventsExecutor is None, reason='this rclpy has no EventsExecutor')
def test_events_executor_refuses_two_argument_subscription_callbacks(ros):
    # The limitation the nodes work around (rclpy 7.1.6): a (msg, MessageInfo) callback
    # raises SystemError in the EventsExecutor. If this fails, rclpy fixed it: update the
    # note in hydroservo_ros/nodes/common.py and docs/ros.md.
    from rclpy.node import Node
    from std_msgs.msg import Float64
    node = Node('two_args', context=ros.context, start_parameter_services=False)
    got = []
    node.create_subscription(Float64, '/two_args', lambda msg, info: got.append(info), 10)
    pub = node.create_publisher(Float64, '/two_args', 10)
    executor = common.make_executor('events', ros.context)
    executor.add_node(node)
    try:
        end = time.monotonic() + 10.0
        with pytest.raises(SystemError, match='null argument'):
            while time.monotonic() < end:
                pub.publish(Float64(data=1.0))
                executor.spin_once(timeout_sec=0.05)
        assert not got
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()


def test_now_ns_reads_the_node_clock_with_and_without_simulated_time(ros):
    import rclpy
    from rclpy.parameter import Parameter

    from hydroservo_ros.nodes.common import now_ns
    node = rclpy.create_node('now_ns_probe', context=ros.context)
    try:
        clock = node.get_clock()
        for _ in range(200):      # the system time, read directly: between two clock readings
            before = clock.now().nanoseconds
            t = now_ns(node)
            assert before <= t <= clock.now().nanoseconds
        # Simulated time with no /clock yet: the clock reads 0, and so does now_ns.
        node.set_parameters([Parameter('use_sim_time', value=True)])
        assert clock.ros_time_is_active
        assert now_ns(node) == clock.now().nanoseconds == 0
    finally:
        node.destroy_node()


def test_cpu_affinity_parameter_is_read_only_takes_a_cpu_or_a_list_and_names_the_allowed(ros):
    cpu = max(available_cpus())
    as_int = ros.start(ReferenceNode, CONFIG / 'reference.yaml', cpu_affinity=cpu)
    assert as_int.get_parameter('cpu_affinity').value == cpu       # -p cpu_affinity:=1: an int
    desc = as_int.describe_parameter('cpu_affinity')
    assert desc.read_only and desc.dynamic_typing
    assert 'taskset -c form' in desc.additional_constraints
    result = as_int.set_parameters([as_int.get_parameter('cpu_affinity').__class__(
        'cpu_affinity', value='')])[0]
    assert not result.successful
    with pytest.raises(ParameterError, match=r"parameter cpu_affinity = '0-a': '0-a' is not "
                                             r'a CPU number or range; allowed: CPUs of'):
        ros.start(ReferenceNode, CONFIG / 'reference.yaml', cpu_affinity='0-a')


@pytest.fixture
def own_cpus():
    """Give the test process its CPU set back after the test, whatever the test did."""
    before = os.sched_getaffinity(0)
    yield before
    os.sched_setaffinity(0, before)


def test_composed_nodes_that_ask_for_different_cpus_fail_naming_them(ros, own_cpus):
    """One process, one CPU set: two nodes asking for two is a start-up error (nothing set)."""
    cpus = sorted(available_cpus())
    first = ros.start(ReferenceNode, CONFIG / 'reference.yaml', cpu_affinity=cpus[0])
    second = ros.start(ReferenceNode, CONFIG / 'reference.yaml', cpu_affinity=f"'{cpus[-1]}'",
                       axis='traction')
    empty = ros.start(ReferenceNode, CONFIG / 'reference.yaml', axis='traction')
    before = own_cpus
    if len(cpus) > 1:
        with pytest.raises(ParameterError, match='parameter cpu_affinity differs between the '
                                                 'nodes of one process'):
            common.apply_cpu_affinity([first, second, empty])
    assert os.sched_getaffinity(0) == before
    assert common.apply_cpu_affinity([empty]).cpus == frozenset()     # '' asks for nothing
    assert os.sched_getaffinity(0) == before


@pytest.mark.slow
@pytest.mark.skipif(len(available_cpus()) < 2, reason='needs two CPUs to pin to one')
def test_a_node_process_runs_every_thread_on_its_cpu_affinity(ros, processes):
    from sensor_msgs.msg import JointState
    cpu = max(available_cpus())
    proc = processes(['reference', *ros_args(CONFIG / 'reference.yaml', cpu_affinity=cpu,
                                             start_with_position=False)])
    refs = ros.collect(topics.reference('compression'), JointState)
    assert ros.spin_until(lambda: len(refs) > 50, timeout=60.0), proc.output()
    sets = {frozenset(os.sched_getaffinity(int(tid)))
            for tid in os.listdir(f'/proc/{proc.pid}/task')}
    assert sets == {frozenset({cpu})}, sets            # the middleware's threads as well
    assert f'[reference]: scheduling: CPUs {cpu} for ' in proc.output(), proc.output()
    check_clean_exit(proc, stop_process(proc, signal.SIGINT), 'events')


def test_invalid_cpu_affinity_exits_1_naming_it_and_the_cpus_allowed(processes):
    proc = processes(['reference', *ros_args(CONFIG / 'reference.yaml', cpu_affinity=100000)])
    assert proc.proc.wait(timeout=60.0) == 1, proc.output()
    assert ('parameter cpu_affinity = 100000: CPU 100000 is not one this process may run on; '
            f'allowed: CPUs of {format_cpu_list(available_cpus())}') in proc.output()
