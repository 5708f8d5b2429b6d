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

"""SCHED_FIFO for every thread of a process (hydroservo_ros.scheduling).

The policy is only ever changed in a child process: the test process itself must stay at
the default scheduler.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from hydroservo_ros.scheduling import SchedulingResult, set_realtime_priority
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: A child with one thread started before the change and one after; prints every thread's
#: policy and priority, and what the call returned.
CHILD = r"""
import json, os, sys, threading
from hydroservo_ros.scheduling import set_realtime_priority
started = threading.Event(); done = threading.Event()
before = threading.Thread(target=lambda: (started.set(), done.wait()), daemon=True)
before.start(); started.wait()
result = set_realtime_priority(int(sys.argv[1]))
seen = {}
def look():
    tid = threading.get_native_id()
    seen[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
after = threading.Thread(target=look); after.start(); after.join()
for tid in os.listdir('/proc/self/task'):
    try:
        seen[int(tid)] = (os.sched_getscheduler(int(tid)),
                          os.sched_getparam(int(tid)).sched_priority)
    except ProcessLookupError:   # a thread that ended after listdir (the joined one, CI)
        pass
done.set(); before.join()
print(json.dumps({'priority': result.priority, 'threads': result.threads,
                  'error': result.error, 'policies': sorted(set(seen.values())),
                  'fifo': os.SCHED_FIFO, 'other': os.SCHED_OTHER, 'n': len(seen)}))
"""


def _child(priority: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run([sys.executable, '-c', CHILD, str(priority)], env=env, text=True,
                         capture_output=True, timeout=60, check=True)
    return json.loads(out.stdout)


@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduling calls')
def test_every_thread_gets_the_policy_or_none_does():
    """Threads before and after the call: all SCHED_FIFO at the priority, or all unchanged."""
    got = _child(37)
    assert got['priority'] == 37 and got['n'] >= 3, got
    if got['error']:              # no right to ask here: nothing changed, and it says why
        assert got['threads'] == 0 and got['policies'] == [[got['other'], 0]], got
    else:
        assert got['threads'] >= 2 and got['policies'] == [[got['fifo'], 37]], got


@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduling calls')
def test_priority_zero_changes_nothing():
    got = _child(0)
    assert (got['priority'], got['threads'], got['error']) == (0, 0, '')
    assert got['policies'] == [[got['other'], 0]], got


@pytest.mark.parametrize('bad', [-1, 100, 2.5, True, '50'])
def test_out_of_range_priority_is_an_error_naming_it(bad):
    with pytest.raises(ValueError, match='realtime_priority'):
        set_realtime_priority(bad)


def test_the_outcome_says_what_was_done():
    assert not SchedulingResult(0, 0).applied
    assert SchedulingResult(50, 4).applied
    assert 'SCHED_FIFO priority 50 on 4 threads' == SchedulingResult(50, 4).describe()
    refused = SchedulingResult(50, 0, 'PermissionError: Operation not permitted')
    assert not refused.applied
    assert 'default scheduler' in refused.describe() and 'rtprio' in refused.describe()
