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


"""The ``executor`` parameter of every node (events | single) on real rclpy.

The controllers' and the can_bridge's signal tests run with both executors in their own
modules; here: plant_sim and reference as real processes stopped by SIGINT/SIGTERM, the
parameter's descriptor, the fallback, and the EventsExecutor limitation the nodes avoid.
"""

import time

from hydroservo_ros import topics
from hydroservo_ros.nodes import common
from hydroservo_ros.nodes.options import EXECUTORS
from hydroservo_ros.nodes.reference import ReferenceNode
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
