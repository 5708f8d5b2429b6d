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

"""Real-time scheduling of node processes on real rclpy: the default, a refusal, a runaway.

The loop's nodes ask for SCHED_FIFO 50 with the shipped files and no flag; the recorder and
lockstep runs stay at the default scheduler; a process that may not ask logs one warning
saying how to permit it and runs on; a callback that spins under SCHED_FIFO cannot keep a
normal process off its CPU for longer than the runaway limit. Every policy is changed in
the node processes only: the test process stays at the default scheduler (conftest).
"""

import importlib.util
import os
from pathlib import Path
import shutil
import sys
import time

from hydroservo_ros.scheduling import available_cpus, DEFAULT_PRIORITY, RUNAWAY_LIMIT
from node_checks import CONFIG, ros_args
import pytest
from victim import longest_stall, start_victim

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec('rclpy') is None, reason='needs real rclpy'),
    pytest.mark.skipif(not hasattr(os, 'sched_getscheduler'), reason='Linux scheduling'),
]

ROOT = Path(__file__).resolve().parents[1]


def _policies(pid: int) -> set[tuple[int, int]]:
    """Return the (policy, priority) of every thread of process ``pid``."""
    seen = set()
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            seen.add((os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority))
        except ProcessLookupError:
            pass
    return seen


def _may_ask_for_fifo() -> bool:
    import resource
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return os.geteuid() == 0 or soft == resource.RLIM_INFINITY or soft >= DEFAULT_PRIORITY


def test_the_loop_nodes_ask_for_sched_fifo_by_default_and_say_what_they_got(processes):
    proc = processes(['reference', *ros_args(CONFIG / 'reference.yaml')])
    assert proc.wait_for_output('scheduling: ', 60.0), proc.output()[-3000:]
    time.sleep(0.5)
    if _may_ask_for_fifo():
        assert f'scheduling: SCHED_FIFO priority {DEFAULT_PRIORITY} on ' in proc.output()
        assert _policies(proc.pid) == {(os.SCHED_FIFO, DEFAULT_PRIORITY)}
    else:
        assert 'refused' in proc.output() and _policies(proc.pid) == {(os.SCHED_OTHER, 0)}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER       # nothing leaked to the test


def test_the_recorder_and_lockstep_nodes_stay_at_the_default_scheduler(processes, tmp_path):
    recorder = processes(['recorder', *ros_args(CONFIG / 'recorder.yaml',
                                                output=str(tmp_path / 'bag'))])
    lockstep = processes(['reference', *ros_args(CONFIG / 'reference.yaml',
                                                 clock_mode='lockstep', use_sim_time=True)])
    assert recorder.wait_for_output('recording', 60.0), recorder.output()[-3000:]
    assert lockstep.wait_for_output('scheduling: ', 60.0), lockstep.output()[-3000:]
    assert 'scheduling: the default scheduler in lockstep' in lockstep.output()
    assert 'SCHED_FIFO priority' not in recorder.output() + lockstep.output()
    for proc in (recorder, lockstep):
        assert _policies(proc.pid) == {(os.SCHED_OTHER, 0)}


@pytest.mark.skipif(shutil.which('setpriv') is None, reason='needs setpriv (util-linux)')
def test_a_refused_priority_is_one_warning_that_says_how_to_permit_it(processes):
    """Without CAP_SYS_NICE and with an rtprio limit of 0 the node runs on, and says why."""
    import resource
    if resource.getrlimit(resource.RLIMIT_RTPRIO)[0] not in (0,):
        pytest.skip('an rtprio limit above 0 here: the priority would be granted')
    proc = processes(['setpriv', '--bounding-set=-sys_nice', '--inh-caps=-sys_nice',
                      str(Path(sys.executable).with_name('reference')),
                      *ros_args(CONFIG / 'reference.yaml')])
    assert proc.wait_for_output('scheduling: ', 60.0), proc.output()[-3000:]
    time.sleep(1.0)
    lines = [line for line in proc.output().splitlines() if 'scheduling: ' in line]
    assert len(lines) == 1, lines
    assert lines[0].startswith('[WARN]'), lines
    assert f'SCHED_FIFO priority {DEFAULT_PRIORITY} (realtime_priority) refused' in lines[0]
    assert '/etc/security/limits.conf' in lines[0] and 'realtime_priority: 0' in lines[0]
    assert proc.proc.poll() is None, 'the node runs on at the default scheduler'
    assert _policies(proc.pid) == {(os.SCHED_OTHER, 0)}


#: A node of the package's runtime (run_nodes, the loop's spin options) whose timer callback
#: hangs in a busy loop for argv[2] s: a hung callback under SCHED_FIFO.
SPINNING_NODE = r"""
import os, sys, time
from hydroservo_ros.nodes.common import BenchNode, ParameterGroups, run_nodes
from hydroservo_ros.nodes.options import LoopSpinOptions

class SpinningNode(BenchNode):
    def __init__(self):
        super().__init__('spinner')
        ParameterGroups(self, [], spin=LoopSpinOptions)
        self.create_timer(1.5, self.hang)

    def hang(self):
        print('spin starts', flush=True)
        end = time.monotonic() + float(sys.argv[2])
        while time.monotonic() < end:
            pass
        print('spin ends, policy', os.sched_getscheduler(0), flush=True)
        raise KeyboardInterrupt

sys.exit(run_nodes([('spinner', SpinningNode)],
                   ['--ros-args', '-p', f'cpu_affinity:={sys.argv[1]}']))
"""


def test_a_spinning_fifo_node_cannot_starve_its_cpu(processes, tmp_path):
    """The bound: RUNAWAY_LIMIT, then the node is demoted (logged) and the victim runs."""
    if not _may_ask_for_fifo():
        pytest.skip('no right to ask for SCHED_FIFO here')
    cpu = max(available_cpus())
    node = processes([sys.executable, '-c', SPINNING_NODE, str(cpu), '2.0'])
    assert node.wait_for_output('scheduling: SCHED_FIFO priority 50', 60.0), node.output()
    worst = longest_stall(start_victim(cpu, 4.0))
    assert node.wait_for_output('spin ends', 30.0), node.output()[-3000:]
    out = node.output()
    assert out.index('spin starts') < out.index('without blocking (RLIMIT_RTTIME): every thread '
                                                'put back under the default scheduler')
    assert f'spin ends, policy {os.SCHED_OTHER}' in out
    assert worst < RUNAWAY_LIMIT + 0.15, worst       # never the 2 s of the spin
