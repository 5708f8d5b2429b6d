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

The nodes of the 1 kHz loop (plant_sim, the controllers, the reference, sim_graph) and the
rig path (can_bridge, the rig emulator) ask for SCHED_FIFO at :data:`DEFAULT_PRIORITY`, the
priority ros2_control's controller_manager uses: at the default scheduler, a busy process
beside the graph on a 2-core machine delays samples past what the law was discretized for
(docs/ros.md, Real-time scheduling). It needs the right to ask: root, CAP_SYS_NICE or an
``rtprio`` limit (``/etc/security/limits.conf``); without it the process runs on at the
default scheduler and the caller logs one warning with :data:`PERMIT_HINT`.

Every thread the process has when this runs gets the policy (the middleware's receive
threads included); threads started afterwards inherit it from the thread that starts them.

A runaway real-time thread (a spin, a hung callback that never sleeps) must not starve the
machine, and kernels that run real-time tasks unthrottled (``kernel.sched_rt_runtime_us``
equal to its period) do not stop it. :func:`set_realtime_priority` therefore sets
``RLIMIT_RTTIME``: a thread that runs :data:`RUNAWAY_LIMIT` s under SCHED_FIFO without
blocking makes the kernel send SIGXCPU, on which every thread is put back under the default
scheduler (:func:`guard_runaway`); one that still runs :data:`KILL_LIMIT` s (SIGXCPU not
handled in time) is killed by the kernel. The loop's threads block every sample period.

A CPU set (``cpu_affinity``, :func:`set_cpu_affinity`) keeps a process on CPUs of its own,
with no rights needed: the same as ``taskset -c`` at start-up, for a process started by
launch or ``ros2 run``.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import re
import signal
import threading
from typing import Callable

#: Highest SCHED_FIFO priority Linux offers.
MAX_PRIORITY = 99
#: SCHED_FIFO priority of the loop's nodes and of the rig path unless their parameters say
#: otherwise: ros2_control controller_manager's ``thread_priority``.
DEFAULT_PRIORITY = 50
#: CPU time a thread may run under SCHED_FIFO without blocking before the process is put
#: back under the default scheduler [s] (RLIMIT_RTTIME soft limit). 200 periods of the
#: 1 kHz loop, whose threads block every period; a full start-up garbage collection (under
#: 0.1 s) runs before the policy is set.
RUNAWAY_LIMIT = 0.2
#: CPU time after which the kernel kills such a thread's process (RLIMIT_RTTIME hard limit,
#: SIGKILL) if the demotion did not happen [s]: its commands stop, and the receivers'
#: command timeouts hold the valves neutral.
KILL_LIMIT = 1.0
#: How to permit SCHED_FIFO without root (the log line of a refusal).
PERMIT_HINT = ('permit it with an rtprio limit (a line "@realtime - rtprio 98" in '
               '/etc/security/limits.conf and the user in group realtime, then log in again; '
               'docs/ros.md, Real-time scheduling), or set realtime_priority: 0 to run at '
               'the default scheduler without this warning')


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
            return (f'SCHED_FIFO priority {self.priority} (realtime_priority) refused: '
                    f'{self.error}; running at the default scheduler; {PERMIT_HINT}')
        return (f'SCHED_FIFO priority {self.priority} on {self.threads} threads (a thread '
                f'running {RUNAWAY_LIMIT:g} s without blocking puts the process back under '
                'the default scheduler)')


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
    _limit_realtime_cpu()
    return SchedulingResult(priority, done)


def _limit_realtime_cpu() -> None:
    """Set RLIMIT_RTTIME (module docstring); where it cannot be set, nothing happens."""
    try:
        import resource
        resource.setrlimit(resource.RLIMIT_RTTIME,
                           (int(RUNAWAY_LIMIT * 1e6), int(KILL_LIMIT * 1e6)))
    except (ImportError, AttributeError, OSError, ValueError):
        pass


#: What :func:`guard_runaway` calls when it demoted the process: one line saying so.
RunawayReport = Callable[[str], None]
_runaway: dict[str, str] = {}


def describe_current() -> str:
    """Return this thread's policy for a status report, e.g. ``SCHED_FIFO 50``, and a demotion."""
    if not hasattr(os, 'sched_getscheduler'):
        return 'unknown'
    policy = os.sched_getscheduler(0)
    text = (f'SCHED_FIFO {os.sched_getparam(0).sched_priority}' if policy == os.SCHED_FIFO
            else 'default scheduler')
    reason = runaway_demotion()
    return f'{text} (demoted: {reason})' if reason else text


def runaway_demotion() -> str:
    """Return why the process was put back under the default scheduler ('' if it was not)."""
    return _runaway.get('reason', '')


def guard_runaway(report: RunawayReport | None = None) -> bool:
    """On SIGXCPU (a SCHED_FIFO thread over RLIMIT_RTTIME), demote every thread; report it.

    Call from the main thread before or after :func:`set_realtime_priority`. Python runs the
    handler in the main thread; a spin in Python code there is interrupted by it, and a spin
    elsewhere while the main thread cannot run ends at :data:`KILL_LIMIT` (SIGKILL).

    Args:
        report: Called once with the log line (e.g. a node logger's ``error``).

    Returns:
        Whether the handler was installed (not on a platform without SIGXCPU, nor from a
        thread other than the main one).
    """
    if not hasattr(signal, 'SIGXCPU') or threading.current_thread() is not \
            threading.main_thread():
        return False

    def demote(signum: int, frame: object) -> None:
        reset_scheduling()
        if 'reason' in _runaway:
            return
        _runaway['reason'] = (f'a thread ran {RUNAWAY_LIMIT:g} s under SCHED_FIFO without '
                              'blocking (RLIMIT_RTTIME)')
        if report is not None:
            report(f'scheduling: {_runaway["reason"]}: every thread put back under the '
                   'default scheduler so that it cannot starve the machine')
    signal.signal(signal.SIGXCPU, demote)
    return True


def reset_scheduling() -> None:
    """Put every thread of this process back under the default scheduler (SCHED_OTHER)."""
    if not hasattr(os, 'sched_setscheduler'):
        return
    for tid in _thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
