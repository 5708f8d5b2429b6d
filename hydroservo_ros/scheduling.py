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

"""Real-time scheduling of a process: SCHED_FIFO and a CPU set for every thread it has (Linux).

The rig's safety path (can_bridge, and the rig emulator standing in for the ECU) must keep
its 2 ms frames and its watchdogs while other programs load the PC. At the default
scheduler they do not: beside two busy loops on a 2-core machine the bridge sent 458 command
frames a second instead of 500, 375 of 7000 intervals over two periods (p99 6.3 ms). At
SCHED_FIFO priority 50, the same run gave 500.0 Hz, p99 2.12 ms, the longest interval
2.63 ms (``bench --ros --rig``, docs/can.md). The same policy and default priority as
ros2_control's controller_manager (``thread_priority: 50``), and like it this needs the
right to ask: root, CAP_SYS_NICE, or an ``rtprio`` limit (``/etc/security/limits.conf``:
``@realtime - rtprio 98``); without it the process runs on at the default scheduler, and
the caller logs a warning.

Every thread the process has when this runs gets the policy (the middleware's receive
threads included: a command that waits in a normal-priority DDS thread is late too); threads
started afterwards inherit it from the thread that starts them. The kernel's real-time
throttling (``kernel.sched_rt_runtime_us``, 95 % by default) bounds what a runaway thread
can take, and one Python process holds at most one core at a time (the GIL).

A CPU set (``cpu_affinity``, :func:`set_cpu_affinity`) keeps the 1 kHz graph on a core of its
own, away from the recorder and the rest of the machine, with no rights needed. On a 2-core
machine the composed graph, pinned to CPU 1 with its recorder on CPU 0, met the issue-10
targets in 8 of 10 runs, unpinned in 1 of 8 (docs/ros.md, CPU sets):
on one core its threads (the executor's, the middleware's) hand each sample over without
waking a second core, and the recorder's bursts of bag writing do not preempt it. The same
as ``taskset -c`` at start-up, but for a process started by launch or ``ros2 run``, whose
command line the user does not write.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import re

#: Highest SCHED_FIFO priority Linux offers.
MAX_PRIORITY = 99


@dataclass(frozen=True)
class SchedulingResult:
    """What :func:`set_realtime_priority` did.

    Attributes:
        priority: The priority asked for (0: none asked, nothing done).
        threads: Threads that got it.
        error: Why the process stays at the default scheduler; '' when it does not.
    """

    priority: int
    threads: int
    error: str = ''

    @property
    def applied(self) -> bool:
        """Whether every thread runs at the priority asked for."""
        return self.priority > 0 and not self.error

    def describe(self) -> str:
        """Return one log line on the outcome."""
        if self.priority == 0:
            return 'default scheduler (realtime_priority 0)'
        if self.error:
            return (f'realtime_priority {self.priority}: {self.error}; running at the default '
                    'scheduler (grant root, CAP_SYS_NICE or an rtprio limit)')
        return f'SCHED_FIFO priority {self.priority} on {self.threads} threads'


def check_realtime_priority(priority: object, label: str | None = None) -> int:
    """Return ``priority`` if it is an int from 0 to :data:`MAX_PRIORITY`, else raise.

    Args:
        priority: The value asked for.
        label: How the error names it (default ``realtime_priority = <value>``), e.g. as
            the launch argument or command-line option it came from.

    Raises:
        ValueError: naming the value and the allowed range.
    """
    valid = isinstance(priority, int) and not isinstance(priority, bool)
    if not (valid and 0 <= priority <= MAX_PRIORITY):
        raise ValueError(f'{label or f"realtime_priority = {priority!r}"}: allowed 0 (the '
                         f'default scheduler) to {MAX_PRIORITY}')
    return priority


@dataclass(frozen=True)
class AffinityResult:
    """What :func:`set_cpu_affinity` did.

    Attributes:
        cpus: The CPUs asked for (empty: none asked, nothing done).
        threads: Threads that got them.
        error: Why the threads keep the CPUs they had; '' when they do not.
    """

    cpus: frozenset[int]
    threads: int
    error: str = ''

    @property
    def applied(self) -> bool:
        """Whether every thread runs on the CPUs asked for."""
        return bool(self.cpus) and not self.error

    def describe(self) -> str:
        """Return one log line on the outcome."""
        if not self.cpus:
            return 'every CPU the process was started with (cpu_affinity empty)'
        text = format_cpu_list(self.cpus)
        if self.error:
            return f'cpu_affinity {text!r}: {self.error}; running on the CPUs it had'
        return f'CPUs {text} for {self.threads} threads'


def available_cpus() -> frozenset[int]:
    """Return the CPUs this process may run on (all it sees where the OS cannot say)."""
    if hasattr(os, 'sched_getaffinity'):
        return frozenset(os.sched_getaffinity(0))
    return frozenset(range(os.cpu_count() or 1))


def format_cpu_list(cpus: frozenset[int] | set[int]) -> str:
    """Return ``cpus`` in the kernel's and ``taskset -c``'s list form, e.g. ``0-2,5``."""
    runs: list[list[int]] = []          # [first, last] of each run of consecutive CPUs
    for cpu in sorted(cpus):
        if runs and cpu == runs[-1][1] + 1:
            runs[-1][1] = cpu
        else:
            runs.append([cpu, cpu])
    parts = [str(a) if a == b else f'{a}-{b}' for a, b in runs]
    return ','.join(parts)


def parse_cpu_list(text: object, label: str | None = None) -> frozenset[int]:
    """Return the CPUs of ``text`` (``taskset -c`` form: ``1``, ``0,1``, ``0-1``; '': none).

    Args:
        text: The list asked for; an int is one CPU (``-p cpu_affinity:=1`` and YAML's
            ``cpu_affinity: 1`` give an integer).
        label: How the error names it (default ``cpu_affinity = <value>``), e.g. as the
            launch argument or command-line option it came from.

    Raises:
        ValueError: not such a list, or a CPU this process may not run on, naming the
            value and the CPUs allowed.
    """
    allowed = available_cpus()
    name = label or f'cpu_affinity = {text!r}'
    hint = (f'allowed: CPUs of {format_cpu_list(allowed)} in taskset -c form (e.g. '
            f"'{max(allowed)}', '{format_cpu_list(allowed)}'), or '' for every CPU")
    if isinstance(text, int) and not isinstance(text, bool):
        text = str(text)
    if not isinstance(text, str):
        raise ValueError(f'{name}: not a CPU list; {hint}')
    cpus: set[int] = set()
    for part in (p.strip() for p in text.split(',')):
        if not part and not text.strip():
            continue
        match = re.fullmatch(r'(\d+)(?:-(\d+))?', part)
        if match is None or (match[2] is not None and int(match[2]) < int(match[1])):
            raise ValueError(f'{name}: {part!r} is not a CPU number or range; {hint}')
        cpus.update(range(int(match[1]), int(match[2] or match[1]) + 1))
    if not cpus <= allowed:
        raise ValueError(f'{name}: CPU {format_cpu_list(cpus - allowed)} is not one this '
                         f'process may run on; {hint}')
    return frozenset(cpus)


def cpu_list_parameter(value: object, label: str) -> str:
    """Return the ``cpu_affinity`` parameter ``value`` in the list form (``'0-1'``), checked.

    The check of :class:`hydroservo_ros.nodes.options.SpinOptions` ``cpu_affinity``: a CPU
    number (an int) or a list (a string) in, the string out.

    Raises:
        ValueError: as :func:`parse_cpu_list`, naming ``label``.
    """
    return format_cpu_list(parse_cpu_list(value, label))


def set_cpu_affinity(cpus: frozenset[int] | set[int]) -> AffinityResult:
    """Keep every thread of this process on ``cpus`` (empty: nothing done).

    Threads started afterwards inherit the set from the thread that starts them.

    Args:
        cpus: CPUs from :func:`parse_cpu_list`.

    Returns:
        What was done; a refusal (not Linux, a CPU gone offline) is reported, never raised.
    """
    cpus = frozenset(cpus)
    if not cpus:
        return AffinityResult(cpus, 0)
    if not hasattr(os, 'sched_setaffinity'):
        return AffinityResult(cpus, 0, 'this platform has no sched_setaffinity')
    done = 0
    for tid in _thread_ids():
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue            # the thread ended meanwhile
        except OSError as exc:
            return AffinityResult(cpus, done, f'{type(exc).__name__}: {exc.strerror}')
        done += 1
    return AffinityResult(cpus, done)


def _thread_ids() -> list[int]:
    try:
        return sorted(int(tid) for tid in os.listdir('/proc/self/task'))
    except OSError:
        return [0]          # no /proc: the calling thread only


def set_realtime_priority(priority: int) -> SchedulingResult:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1-99; 0: nothing).

    Args:
        priority: SCHED_FIFO priority, 1 (lowest) to :data:`MAX_PRIORITY`; 0 leaves the
            scheduling as it is.

    Returns:
        What was done; a refusal (no permission, not Linux) is reported, never raised.

    Raises:
        ValueError: ``priority`` outside 0-99.
    """
    if check_realtime_priority(priority) == 0:
        return SchedulingResult(0, 0)
    if not hasattr(os, 'sched_setscheduler'):
        return SchedulingResult(priority, 0, 'this platform has no sched_setscheduler')
    param = os.sched_param(priority)
    done = 0
    for tid in _thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue            # the thread ended meanwhile
        except OSError as exc:
            if done:            # a partial change is undone: one policy for the process
                reset_scheduling()
            return SchedulingResult(priority, 0, f'{type(exc).__name__}: {exc.strerror}')
        done += 1
    return SchedulingResult(priority, done)


def reset_scheduling() -> None:
    """Put every thread of this process back under the default scheduler (SCHED_OTHER)."""
    if not hasattr(os, 'sched_setscheduler'):
        return
    for tid in _thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
