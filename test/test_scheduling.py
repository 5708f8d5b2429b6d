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

"""SCHED_FIFO and a CPU set for every thread of a process (hydroservo_ros.scheduling).

The policy and the CPU set are only ever changed in a child process: the test process itself
must stay at the default scheduler, on every CPU.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

from hydroservo_ros.scheduling import (AffinityResult, available_cpus, cpu_list_parameter,
                                       format_cpu_list, parse_cpu_list, SchedulingResult,
                                       set_realtime_priority)
import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The start of a child: one thread started before the change (the middleware's threads).
BEFORE = r"""
import json, os, sys, threading
from hydroservo_ros import scheduling
started = threading.Event(); done = threading.Event()
before = threading.Thread(target=lambda: (started.set(), done.wait()), daemon=True)
before.start(); started.wait()
"""

#: A child with one thread started before the change and one after; prints every thread's
#: policy and priority, and what the call returned.
CHILD = BEFORE + r"""
result = scheduling.set_realtime_priority(int(sys.argv[1]))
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


def _child(argument: object, script: str = CHILD) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run([sys.executable, '-c', script, str(argument)], env=env, text=True,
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


#: A child with one thread started before the change and one after; prints every thread's
#: CPU set and what the call returned.
AFFINITY_CHILD = BEFORE + r"""
result = scheduling.set_cpu_affinity(scheduling.parse_cpu_list(sys.argv[1]))
seen = {}
def look():
    seen['after'] = sorted(os.sched_getaffinity(0))
after = threading.Thread(target=look); after.start(); after.join()
for tid in os.listdir('/proc/self/task'):
    try:
        seen[tid] = sorted(os.sched_getaffinity(int(tid)))
    except ProcessLookupError:
        pass
done.set(); before.join()
print(json.dumps({'cpus': sorted(result.cpus), 'threads': result.threads,
                  'error': result.error, 'sets': sorted({tuple(v) for v in seen.values()}),
                  'n': len(seen)}))
"""


def _affinity_child(cpus: str) -> dict:
    return _child(cpus, AFFINITY_CHILD)


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity calls')
def test_every_thread_gets_the_cpu_set():
    """Threads before and after the call (and the main one): all on the CPU asked for."""
    cpu = max(os.sched_getaffinity(0))
    got = _affinity_child(str(cpu))
    assert got['error'] == '' and got['cpus'] == [cpu], got
    assert got['threads'] >= 2 and got['n'] >= 3, got
    assert got['sets'] == [[cpu]], got


@pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity calls')
def test_an_empty_cpu_list_changes_nothing():
    got = _affinity_child('')
    assert (got['cpus'], got['threads'], got['error']) == ([], 0, '')
    assert got['sets'] == [sorted(os.sched_getaffinity(0))], got


@pytest.mark.parametrize('text, cpus', [
    ('', set()), ('0', {0}), (0, {0}), ('0,0', {0}), (' 0 ', {0}), ('0-0', {0})])
def test_cpu_lists_in_taskset_form(text, cpus):
    assert parse_cpu_list(text) == frozenset(cpus)


@pytest.mark.skipif(len(available_cpus()) < 2, reason='needs two CPUs')
def test_cpu_ranges_and_lists_of_two_cpus():
    first, second = sorted(available_cpus())[:2]
    assert parse_cpu_list(f'{first},{second}') == {first, second}
    if second == first + 1:
        assert parse_cpu_list(f'{first}-{second}') == {first, second}
        assert cpu_list_parameter(f'{second},{first}', 'x') == f'{first}-{second}'


@pytest.mark.parametrize('cpus, text', [
    (set(), ''), ({3}, '3'), ({0, 1, 2, 5, 7, 8}, '0-2,5,7-8'), ({4, 6}, '4,6')])
def test_cpu_lists_are_written_as_the_kernel_writes_them(cpus, text):
    assert format_cpu_list(cpus) == text


@pytest.mark.parametrize('bad, reason', [
    ('a', "'a' is not a CPU number or range"), ('1-0', "'1-0' is not a CPU number or range"),
    ('0,,0', "'' is not a CPU number or range"), ('-1', "'-1' is not a CPU number or range"),
    (1.0, 'not a CPU list'), (True, 'not a CPU list'), ('100000', 'CPU 100000 is not one'),
    (100000, 'CPU 100000 is not one')])
def test_a_bad_cpu_list_is_an_error_naming_it_and_the_cpus_allowed(bad, reason):
    with pytest.raises(ValueError) as info:
        parse_cpu_list(bad, f'cpu_affinity:={bad!r}')
    text = str(info.value)
    assert text.startswith(f'cpu_affinity:={bad!r}: ') and reason in text, text
    assert f'allowed: CPUs of {format_cpu_list(available_cpus())} in taskset -c' in text


def test_the_affinity_outcome_says_what_was_done():
    assert not AffinityResult(frozenset(), 0).applied
    assert 'every CPU' in AffinityResult(frozenset(), 0).describe()
    assert AffinityResult(frozenset({1}), 9).applied
    assert AffinityResult(frozenset({0, 1}), 9).describe() == 'CPUs 0-1 for 9 threads'
    refused = AffinityResult(frozenset({1}), 0, 'OSError: Invalid argument')
    assert not refused.applied and 'running on the CPUs it had' in refused.describe()
