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

"""The composed process's intra-process queue (hydroservo_ros.nodes.intra_process).

The queue on its own, with an executor that runs its tasks when told, as the EventsExecutor
runs them from its event queue; the composed graph over it runs on real rclpy in
test_sim_graph.py, test_lockstep_ros.py and test_launch_sim.py.
"""

from hydroservo_ros import graph, topics
from hydroservo_ros.model.parameters import default_config_path
from hydroservo_ros.nodes.intra_process import DEPTH, IntraProcess


class Tasks:
    """Holds the tasks created until :meth:`run` (the executor's event queue)."""

    def __init__(self):
        self.tasks = []

    def create_task(self, callback):
        self.tasks.append(callback)

    def run(self):
        tasks, self.tasks = self.tasks, []
        for task in tasks:
            task()


def test_messages_wait_for_the_executor_then_reach_every_subscriber_in_order():
    hub = IntraProcess(frozenset({'/a', '/b'}))
    got = []
    hub.subscribe('/a', lambda data: got.append(('first', data)))
    hub.subscribe('/a', lambda data: got.append(('second', data)))
    hub.subscribe('/b', lambda data: got.append(('b', data)))
    hub.deliver('/a', b'1')                # before the executor spins: queued
    hub.deliver('/b', b'2')
    hub.deliver('/c', b'x')                # no subscriber: dropped at once
    tasks = Tasks()
    hub.bind(tasks)
    assert got == [] and len(tasks.tasks) == 1
    tasks.run()
    assert got == [('first', b'1'), ('second', b'1'), ('b', b'2')]


def test_a_message_published_while_draining_waits_for_the_next_task():
    """No re-entry: an answer published from a callback is delivered by a later task."""
    hub = IntraProcess(frozenset({'/sample', '/answer'}))
    tasks = Tasks()
    hub.bind(tasks)
    answers = []
    hub.subscribe('/sample', lambda data: hub.deliver('/answer', data + b'!'))
    hub.subscribe('/answer', answers.append)
    hub.deliver('/sample', b's')
    tasks.run()
    assert answers == [] and len(tasks.tasks) == 1
    tasks.run()
    assert answers == [b's!'] and tasks.tasks == []


def test_a_late_drain_delivers_the_newest_messages_of_each_topic_only():
    hub = IntraProcess(frozenset({'/fast', '/slow'}))
    tasks = Tasks()
    hub.bind(tasks)
    fast, slow = [], []
    hub.subscribe('/fast', fast.append)
    hub.subscribe('/slow', slow.append)
    for k in range(20):
        hub.deliver('/fast', bytes([k]))
    hub.deliver('/slow', b'only')
    tasks.run()
    assert fast == [bytes([k]) for k in range(20 - DEPTH, 20)] and slow == [b'only']


def test_an_unsubscribed_callback_gets_nothing_more():
    hub = IntraProcess(frozenset({'/a'}))
    tasks = Tasks()
    hub.bind(tasks)
    got = []
    subscription = hub.subscribe('/a', got.append)
    hub.deliver('/a', b'1')
    subscription.destroy()
    tasks.run()
    assert got == []


def test_a_composed_process_serves_what_its_nodes_publish_and_nothing_else():
    config = default_config_path().parent
    one = graph.published_topics(graph.sim_specs(config, axis='compression'))
    driven = {topics.reference('compression'), topics.valve_cmd('compression')}
    assert one == set(topics.sensor_topics()) | driven
    # the traction valve command has no publisher in the process: plant_sim takes it via DDS
    assert topics.valve_cmd('traction') not in one
    both = graph.published_topics(graph.sim_specs(config, axis='both'))
    assert both == (set(topics.sensor_topics()) | {topics.reference(a) for a in graph.AXES}
                    | {topics.valve_cmd(a) for a in graph.AXES})
