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

"""The loud neutral: while a controller holds the valve neutral, it says so periodically.

A controller that cannot control (stale or bad data, a fault, a loop too irregular for the
law) holds the valve neutral, which looks like a bench that does nothing. Each reason is
logged when it starts; this says, every :data:`NEUTRAL_LOG_PERIOD` s for as long as the
neutral lasts, how long it has lasted and why, and for timing reasons what to do.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Period of the reminder while the valve is held neutral [s].
NEUTRAL_LOG_PERIOD = 2.0
#: What to do when the loop cannot keep its sample period (a ``timing: ...`` reason).
TIMING_REMEDY = ('remedy: the loop cannot keep its sample period on this machine; run the '
                 'composed graph (sim.launch.py process:=composed), let it run under SCHED_FIFO '
                 '(realtime_priority; see the scheduling line at start-up), or run in lockstep '
                 '(clock:=lockstep); docs/ros.md, Real-time scheduling')


def is_timing_reason(reason: str) -> bool:
    """Return whether ``reason`` is one of the timing monitor's (``timing: ...``)."""
    return reason.startswith('timing:')


def describe_neutral(duration: float, reason: str) -> str:
    """Return the reminder line: duration, reason and, for timing reasons, the remedy.

    Args:
        duration: How long the valve has been held neutral [s].
        reason: Why (the reason the controller logged when the neutral started).
    """
    line = f'valve held neutral for {duration:.1f} s: {reason}'
    return f'{line}; {TIMING_REMEDY}' if is_timing_reason(reason) else line


@dataclass
class NeutralEpisode:
    """When a neutral episode started and when its next reminder is due.

    Attributes:
        period_ns: Period of the reminder [ns].
        since_ns: Start of the episode [ns]; None while the controller controls.
        next_ns: When the next reminder is due [ns].
    """

    period_ns: int = int(NEUTRAL_LOG_PERIOD * 1e9)
    since_ns: int | None = None
    next_ns: int = 0

    def neutral(self, t_ns: int) -> None:
        """Register a neutral command at ``t_ns``: the episode starts if none runs."""
        if self.since_ns is None:
            self.since_ns = t_ns
            self.next_ns = t_ns + self.period_ns

    def resumed(self) -> None:
        """Control resumed: the episode ends."""
        self.since_ns = None

    def duration(self, t_ns: int) -> float:
        """Return how long the episode has lasted at ``t_ns`` [s] (0.0 when none runs)."""
        return 0.0 if self.since_ns is None else (t_ns - self.since_ns) * 1e-9

    def due(self, t_ns: int) -> bool:
        """Return whether a reminder is due at ``t_ns``; if so the next one is scheduled.

        The reminders keep the grid of the episode's start (a late check does not delay
        the next one); after a pause of the caller, one reminder, not one per missed period.
        """
        if self.since_ns is None or t_ns < self.next_ns:
            return False
        missed = (t_ns - self.next_ns) // self.period_ns
        self.next_ns += (missed + 1) * self.period_ns
        return True
