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

"""recorder node on real rclpy: parameters, topics, the bag it writes, clean close.

The probe publishes the bench's topics over DDS to the recorder (in the test's process, or
the console script for the signals); the bag is read back with
:func:`hydroservo_ros.experiment.bag.read_bag` (rosbags). Fed messages carry simulated
stamps (1 s + 10 ms k), so the bag keeps them as its time base. That the recorder keeps every
sample of the 1 kHz closed loop is checked in test_node_sim_loop.py.
"""

import signal
import sys

from hydroservo_ros import topics
from hydroservo_ros.experiment.bag import lost_in_transport, read_bag
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.nodes.options import RECORDER_READ_ONLY, RecorderParams
from node_checks import (check_defaults_match_yaml, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, joint_state, node_statuses, pressure,
                         ros_args, valve_command)
import numpy as np
import pytest
from requires import requires
import yaml

pytestmark = requires('rclpy')

YAML = CONFIG / 'recorder.yaml'
AXIS = 'compression'
CONTROLLER_CONFIG = {
    'hydroservo_ros_version': '0.1.0', 'node': '/smc_controller', 'control_period': 1.0e-3,
    'controllers': {AXIS: 'smc_ff_sigmoid'},
    'config': {'/smc_controller': {'axis': AXIS, 'kp': 4.5, 'variant': 'sigmoid'}}}
FED = (topics.reference(AXIS), topics.pressure_bottom(AXIS), topics.pressure_rod(AXIS),
       topics.PUMP_PRESSURE, topics.position(AXIS), topics.valve_cmd(AXIS))


def _yaml(tmp_path, **changes):
    """Return a copy of recorder.yaml with ``changes`` (-p cannot override the file's keys)."""
    doc = yaml.safe_load(YAML.read_text())
    doc['recorder']['ros__parameters'].update(changes)
    path = tmp_path / 'recorder.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def _node(ros, tmp_path, **changes):
    from hydroservo_ros.nodes.recorder import RecorderNode
    path = _yaml(tmp_path, **changes) if changes else YAML
    return ros.start(RecorderNode, path, output=str(tmp_path / 'bag'))


def _writers(ros):
    """Return the probe's publishers of the fed topics once each matched a reader."""
    from sensor_msgs.msg import FluidPressure, JointState
    types = {topics.reference(AXIS): JointState, topics.position(AXIS): JointState,
             topics.valve_cmd(AXIS): JointState}
    writers = [ros.publisher(t, types.get(t, FluidPressure)) for t in FED]
    assert ros.spin_until(lambda: all(w.get_subscription_count() >= 1 for w in writers),
                          timeout=30.0), 'the recorder did not match the probe'
    # The writer side matching first is not the reader side matching too: a best-effort
    # message before that is dropped at the reader. Give the recorder's side time.
    ros.spin_for(1.0)
    return writers


def _feed(ros, count=200, period=0.01):
    """Publish the topics of one axis like the bench does, every ``period``; stamps 1 s + kT."""
    _writers(ros)
    for k in range(count):
        stamp = 1_000_000_000 + k * 10_000_000
        ros.publish(topics.reference(AXIS), joint_state(AXIS, 0.21, 0.0, stamp))
        for topic, value in ((topics.pressure_bottom(AXIS), 4.8e6),
                             (topics.pressure_rod(AXIS), 5.3e6), (topics.PUMP_PRESSURE, 1.01e7)):
            msg = pressure(value)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            ros.publish(topic, msg)
        ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2 + 1e-4 * k, None, stamp))
        ros.publish(topics.valve_cmd(AXIS), valve_command(AXIS, 0.1, stamp))
        ros.spin_for(period)


def _wait_recorded(ros, node, topic, count, timeout=10.0):
    assert ros.spin_until(lambda: node.counts()[topic] >= count, timeout), node.counts()


def _publish_config(ros, doc, publisher=None):
    from std_msgs.msg import String
    msg = String(data=yaml.safe_dump(doc))
    if publisher is None:
        ros.publish(topics.CONFIG, msg)
    else:
        publisher.publish(msg)


def test_parameters_and_defaults_match_yaml(ros, tmp_path):
    node = _node(ros, tmp_path)
    check_parameters(node, [RecorderParams], [(YAML, 'recorder')], RECORDER_READ_ONLY,
                     overrides={'output': str(tmp_path / 'bag')})
    check_defaults_match_yaml(RecorderParams, YAML, 'recorder')
    node.close()


def test_topics_types_and_qos_match_the_table(ros, tmp_path):
    node = _node(ros, tmp_path)
    check_endpoints(ros, node, publishes={topics.DIAGNOSTICS, topics.CONFIG},
                    subscribes=set(topics.all_topics(AXES)), recorder=True)
    node.close()


@pytest.mark.slow
def test_records_a_bag_that_the_report_reads(ros, tmp_path):
    node = _node(ros, tmp_path)
    _publish_config(ros, CONTROLLER_CONFIG)
    _feed(ros)
    _wait_recorded(ros, node, topics.position(AXIS), 200)
    _wait_recorded(ros, node, topics.valve_cmd(AXIS), 200)
    _wait_recorded(ros, node, topics.CONFIG, 2)   # the controller's and its own
    node.close()
    path = tmp_path / 'bag'
    assert (path / 'metadata.yaml').exists()
    assert list(path.glob('*.mcap'))
    record = read_bag(path)
    rec = record.axes[AXIS]
    np.testing.assert_allclose(rec.t, 1.0 + 0.01 * np.arange(200), atol=1e-9)  # every one
    assert rec.position == pytest.approx(0.2 + 1e-4 * np.arange(200))
    assert rec.reference_position[-1] == pytest.approx(0.21)
    assert rec.command[-1] == pytest.approx(0.1)
    assert rec.controller == 'smc_ff_sigmoid'
    assert record.control_period == pytest.approx(1e-3)
    assert record.config['/smc_controller']['kp'] == 4.5
    assert record.config['/recorder']['storage'] == 'mcap'
    metadata = yaml.safe_load((path / 'metadata.yaml').read_text())
    info = metadata['rosbag2_bagfile_information']
    assert 'hydroservo_config' in info.get('custom_data', {})
    # every message arrived (above): DDS reported none lost on the way, on any topic
    assert lost_in_transport(path) == dict.fromkeys(node.topics, 0)
    from hydroservo_ros.__main__ import main
    assert main(['report', str(path), '--out', str(tmp_path / 'report')]) == 0
    assert (tmp_path / 'report' / 'metrics.json').exists()


def test_latched_configs_of_every_node_arriving_together_are_all_kept(ros, tmp_path):
    from hydroservo_ros.nodes.common import LATCHED_QOS
    from std_msgs.msg import String
    names = ['/plant_sim', '/reference', '/smc_controller', '/compression/smc_controller']
    for name in names:   # all latched before the recorder starts (a late-joining recorder)
        doc = dict(CONTROLLER_CONFIG, node=name, config={name: {'tag': name}})
        _publish_config(ros, doc, ros.probe.create_publisher(String, topics.CONFIG,
                                                             LATCHED_QOS))
    node = _node(ros, tmp_path)
    _wait_recorded(ros, node, topics.CONFIG, len(names) + 1)   # and its own
    _feed(ros, count=10)
    _wait_recorded(ros, node, topics.position(AXIS), 10)
    node.close()
    config = read_bag(tmp_path / 'bag').config
    assert {name: config[name]['tag'] for name in names} == {name: name for name in names}


def test_sqlite3_storage(ros, tmp_path):
    node = _node(ros, tmp_path, storage='sqlite3')
    _feed(ros, count=20)
    _wait_recorded(ros, node, topics.position(AXIS), 20)
    node.close()
    assert list((tmp_path / 'bag').glob('*.db3'))
    assert len(read_bag(tmp_path / 'bag').axes[AXIS].t) == 20


def test_invalid_updates_are_refused(ros, tmp_path):
    node = _node(ros, tmp_path)
    out = ros.set_parameter('recorder', 'output', '/tmp/elsewhere')
    assert out.startswith('Setting parameter failed') and 'read-only' in out
    out = ros.set_parameter('recorder', 'diagnostics_period', 0.0)
    assert out.startswith('Setting parameter failed') and 'diagnostics_period' in out
    assert node.get_parameter('output').value == str(tmp_path / 'bag')
    assert node.get_parameter('diagnostics_period').value == 1.0
    assert ros.set_parameter('recorder', 'diagnostics_period', 0.5) == \
        'Set parameter successful'
    node.close()


@pytest.mark.slow
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_closes_the_bag_cleanly(ros, processes, tmp_path, signum):
    bag = tmp_path / 'bag'
    proc = processes(['recorder', *ros_args(YAML, output=str(bag))])
    assert proc.wait_for_output('recording', timeout=30.0), proc.output()
    _publish_config(ros, CONTROLLER_CONFIG)
    _feed(ros, count=100)
    ros.spin_for(0.5)
    assert proc.stop(signum) == 0, proc.output()
    out = proc.output()
    assert 'bag closed' in out and 'Traceback' not in out, out
    assert (bag / 'metadata.yaml').exists()
    record = read_bag(bag)
    # The console script (EventsExecutor, deep history) kept every fed sample.
    np.testing.assert_allclose(record.axes[AXIS].t, 1.0 + 0.01 * np.arange(100), atol=1e-9)
    assert record.axes[AXIS].controller == 'smc_ff_sigmoid'
    assert record.config['/recorder']['bag'] == str(bag)


def test_existing_output_is_refused(processes, tmp_path):
    (tmp_path / 'bag').mkdir()
    proc = processes(['recorder', *ros_args(YAML, output=str(tmp_path / 'bag'))])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'FATAL' in out and 'parameter output' in out and 'exists already' in out, out


def test_unknown_topic_is_refused(processes, tmp_path):
    path = _yaml(tmp_path, topics='/compression/positon')
    proc = processes(['recorder', *ros_args(path, output=str(tmp_path / 'bag'))])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'FATAL' in out and '/compression/positon' in out, out
    assert not (tmp_path / 'bag').exists()


#: A process publishing std_msgs/String on the topic of argv[1] (another type than the table's).
OTHER_TYPE_PUBLISHER = r"""
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('other_type_publisher')
publisher = node.create_publisher(String, sys.argv[1], 10)
while rclpy.ok():
    publisher.publish(String(data='0.1'))
    time.sleep(0.05)
"""


def test_a_topic_with_publishers_but_no_message_is_reported(ros, tmp_path, processes):
    """A publisher the recorder cannot hear (here: another message type on the topic's name).

    The recorder subscribes to the 1 kHz topics best effort and volatile, which a publisher's
    QoS always matches; a publisher of another type (in its own process: one participant
    refuses two types on one topic) is in the graph but never matched by DDS.
    """
    node = _node(ros, tmp_path, diagnostics_period=0.2)
    arrays = collect_diagnostics(ros)
    topic = topics.valve_cmd(AXIS)
    processes([sys.executable, '-c', OTHER_TYPE_PUBLISHER, topic])
    assert ros.spin_until(lambda: node.count_publishers(topic) >= 1, timeout=30.0)
    ros.spin_for(1.0)

    def reported():
        return [s for s in node_statuses(arrays, 'recorder')
                if topic in s['values'].get('silent_with_publishers', '').split()]
    assert ros.spin_until(lambda: reported(), timeout=5.0), node_statuses(arrays, 'recorder')
    status = reported()[-1]
    assert status['level'] == 1 and 'QoS mismatch or no DDS match' in status['message']
    assert node.counts()[topic] == 0 and topic in node.unmatched()
    assert topics.valve_cmd('traction') not in node.unmatched()   # no publisher: not listed


def _subscribers(ros, topic):
    return {info.node_name for info in ros.probe.get_subscriptions_info_by_topic(topic)}


@pytest.fixture
def quiet_ros(processes):
    """Yield a probe graph in a ROS domain of its own: no publisher of an earlier process.

    A process killed earlier in the session stays in the discovery data of its domain until
    its lease ends, and the recorder matches its publishers (once in CI: both awaited topics
    matched 0.5 s after start, before the test published them).
    """
    from ros_harness import private_domain, RosGraph
    with private_domain():
        graph = RosGraph()
        try:
            yield graph
        finally:
            graph.close()


@pytest.mark.slow
def test_await_publishers_hold_the_positions_until_they_match(quiet_ros, tmp_path):
    """The positions wait for matched command and reference publishers; then all is recorded."""
    from sensor_msgs.msg import JointState
    ros = quiet_ros
    position, command = topics.position(AXIS), topics.valve_cmd(AXIS)
    node = _node(ros, tmp_path, await_publishers=f'{command}, {topics.reference(AXIS)}')
    assert ros.spin_until(lambda: 'recorder' in _subscribers(ros, topics.pressure_rod(AXIS)),
                          timeout=10.0)
    ros.spin_for(0.5)
    assert node.count_publishers(command) == 0, 'a foreign publisher in the private domain'
    assert 'recorder' not in _subscribers(ros, position)
    assert sorted(node.awaiting()) == sorted([command, topics.reference(AXIS)])
    ros.publisher(command, JointState)
    assert ros.spin_until(lambda: node.awaiting() == [topics.reference(AXIS)], timeout=10.0)
    ros.spin_for(0.2)
    assert 'recorder' not in _subscribers(ros, position)
    ros.publisher(topics.reference(AXIS), JointState)
    assert ros.spin_until(lambda: 'recorder' in _subscribers(ros, position), timeout=10.0)
    assert node.awaiting() == []
    _feed(ros, count=20)
    _wait_recorded(ros, node, position, 20)
    _wait_recorded(ros, node, command, 20)
    node.close()
    np.testing.assert_allclose(read_bag(tmp_path / 'bag').axes[AXIS].t,
                               1.0 + 0.01 * np.arange(20), atol=1e-9)


def test_await_timeout_subscribes_the_positions_anyway_and_warns(quiet_ros, tmp_path, capfd):
    # The console line (capfd: rcutils writes it to fd 2), not /rosout: after
    # test_a_topic_with_publishers_but_no_message_is_reported this process's /rosout
    # reached the probe with nothing at all, the recorder's publisher matched.
    ros = quiet_ros
    command = topics.valve_cmd('traction')
    node = _node(ros, tmp_path, await_publishers=command, await_timeout=0.5)
    assert ros.spin_until(lambda: 'recorder' in _subscribers(ros, topics.position(AXIS)),
                          timeout=10.0)
    assert node.awaiting() == [] and node.count_publishers(command) == 0
    err = ''

    def warned():
        nonlocal err
        err += capfd.readouterr().err
        return [line for line in err.splitlines()
                if '[WARN]' in line and '[recorder]: no publisher matched on' in line]
    assert ros.spin_until(lambda: bool(warned()), timeout=10.0), err[-2000:]
    line = warned()[-1]
    assert command in line and 'await_timeout' in line, line
    node.close()


@pytest.mark.parametrize('value, wrong', [
    (topics.position(AXIS), topics.position(AXIS)),             # the deferred topics themselves
    ('/compression/valve_command', '/compression/valve_command'),  # not in the table
])
def test_bad_await_publishers_are_refused(processes, tmp_path, value, wrong):
    path = _yaml(tmp_path, await_publishers=value)
    proc = processes(['recorder', *ros_args(path, output=str(tmp_path / 'bag'))])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'FATAL' in out and 'parameter await_publishers' in out and wrong in out, out
    assert 'allowed: the recorded topics but the positions' in out, out
    assert not (tmp_path / 'bag').exists()


def test_await_publishers_outside_the_recorded_topics_is_refused(processes, tmp_path):
    path = _yaml(tmp_path, topics=topics.position(AXIS), await_publishers=topics.valve_cmd(AXIS))
    proc = processes(['recorder', *ros_args(path, output=str(tmp_path / 'bag'))])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'parameter await_publishers' in out and topics.valve_cmd(AXIS) in out, out
