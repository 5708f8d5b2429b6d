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
                                       format_cpu_list, KILL_LIMIT, parse_cpu_list,
                                       RUNAWAY_LIMIT, SchedulingResult, set_realtime_priority)
import pytest
from victim import longest_stall, start_victim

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
    assert SchedulingResult(50, 4).describe().startswith('SCHED_FIFO priority 50 on 4 threads')
    refused = SchedulingResult(50, 0, 'PermissionError: Operation not permitted')
    assert not refused.applied
    text = refused.describe()
    assert 'refused: PermissionError: Operation not permitted' in text
    assert 'running at the default scheduler' in text
    assert 'rtprio 98" in /etc/security/limits.conf' in text and 'docs/ros.md' in text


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


#: A SCHED_FIFO process on the victim's CPU that spins for ``argv[3]`` s in Python, with the
#: runaway guard (``argv[2]`` 'guard') or with SIGXCPU ignored ('ignore'): the hung callback.
SPINNER = r"""
import json, os, signal, sys, time
from hydroservo_ros import scheduling
os.sched_setaffinity(0, {int(sys.argv[1])})
lines = []
if sys.argv[2] == 'guard':
    scheduling.guard_runaway(lines.append)
else:
    signal.signal(signal.SIGXCPU, signal.SIG_IGN)
result = scheduling.set_realtime_priority(50)
start = time.monotonic()
print(json.dumps({'applied': result.applied, 'error': result.error}), flush=True)
while time.monotonic() - start < float(sys.argv[3]):
    pass
print(json.dumps({'policy': os.sched_getscheduler(0), 'lines': lines,
                  'reason': scheduling.runaway_demotion()}), flush=True)
"""


def _race(mode: str, spin: float) -> tuple[float, subprocess.CompletedProcess]:
    """Run SPINNER beside VICTIM on one CPU; return the victim's longest stall and the spinner."""
    cpu = max(available_cpus())
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    victim = start_victim(cpu, spin + 1.5)
    spinner = subprocess.run([sys.executable, '-c', SPINNER, str(cpu), mode, str(spin)],
                             env=env, capture_output=True, text=True, timeout=60)
    return longest_stall(victim), spinner


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduling calls')
def test_a_spinning_fifo_thread_is_demoted_and_cannot_starve_its_cpu():
    """A SCHED_FIFO spin on a CPU holds a normal process there off for RUNAWAY_LIMIT at most.

    Kernels that do not throttle real-time tasks (sched_rt_runtime_us equal to the period)
    would give the victim nothing for as long as the spin lasts: here 2 s.
    """
    worst, spinner = _race('guard', 2.0)
    started = json.loads(spinner.stdout.splitlines()[0])
    if not started['applied']:
        pytest.skip(f'no right to ask for SCHED_FIFO here: {started["error"]}')
    end = json.loads(spinner.stdout.splitlines()[1])
    assert end['policy'] == os.SCHED_OTHER, spinner.stdout
    assert 'without blocking (RLIMIT_RTTIME)' in end['reason']
    assert len(end['lines']) == 1 and 'default scheduler' in end['lines'][0], end
    assert RUNAWAY_LIMIT * 0.8 < worst < RUNAWAY_LIMIT + 0.15, worst


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, 'sched_setscheduler'), reason='Linux scheduling calls')
def test_a_fifo_spin_that_ignores_the_demotion_is_killed_at_the_hard_limit():
    """Without the handler (SIGXCPU ignored, as when the main thread cannot run it)."""
    worst, spinner = _race('ignore', 3.0)
    started = json.loads(spinner.stdout.splitlines()[0])
    if not started['applied']:
        pytest.skip(f'no right to ask for SCHED_FIFO here: {started["error"]}')
    assert spinner.returncode == -9, (spinner.returncode, spinner.stdout)   # SIGKILL
    assert len(spinner.stdout.splitlines()) == 1       # it never finished its spin
    assert KILL_LIMIT * 0.8 < worst < KILL_LIMIT + 0.2, worst
