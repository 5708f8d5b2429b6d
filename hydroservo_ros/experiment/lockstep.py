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

"""Lockstep over ROS: when the simulated plant may take its next sample period.

In lockstep (plant_sim ``clock_mode: lockstep``) the plant publishes sample k, stamped with
its simulated instant, and integrates the period after it only once the valve command that
answers sample k (stamped with sample k's stamp, :data:`hydroservo_ros.topics.VALVE_COMMAND`)
has arrived from every controlled axis. The run then is the in-process lockstep run
(:mod:`hydroservo_ros.experiment.runner`), message for message, at whatever speed the
machine allows. :class:`LockstepGate` is that rule, free of ROS; the node publishes and
integrates.

Waiting is bounded on the wall clock (``timeout``):

* before the first complete answer (controllers still starting, discovery still matching) the
  first sample is published again every ``timeout``, for as long as it takes;
* later, a sample unanswered after ``timeout`` is published again once (a sensor sample is
  best effort, and may be lost); unanswered after twice ``timeout``, the missing axes are
  neutral (0.0) for that period, the plant advances, and it is counted: the run no longer
  equals the offline one, and /diagnostics says so.

An answer to another sample (a late answer to a sample that already timed out) is ignored
and counted; a non-finite command is neutral and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

#: Actions of :meth:`LockstepGate.on_wall`.
WAIT = ''
RESEND = 'resend'
NEUTRAL = 'neutral'


@dataclass
class LockstepCounts:
    """What the gate counted.

    Attributes:
        samples: Samples opened (published for the first time).
        resent: Samples published again after a timeout (start-up included).
        neutral: Periods integrated with a neutral command per axis (no answer in time).
        late: Answers to a sample other than the open one, per axis.
        invalid: Non-finite answers (taken as neutral), per axis.
    """

    samples: int = 0
    resent: int = 0
    neutral: dict[str, int] = field(default_factory=dict)
    late: dict[str, int] = field(default_factory=dict)
    invalid: dict[str, int] = field(default_factory=dict)


class LockstepGate:
    """Collects the answers to the open sample and says when the plant may advance.

    Args:
        axes: The controlled axes: each must answer every sample.
        timeout_ns: Wall time to wait for the answers of a sample [ns] (see the module).
    """

    def __init__(self, axes: tuple[str, ...], timeout_ns: int) -> None:
        if not axes:
            raise ValueError('a lockstep gate needs at least one controlled axis')
        if timeout_ns <= 0:
            raise ValueError(f'timeout_ns = {timeout_ns!r} must be positive')
        self.axes = tuple(axes)
        self.timeout_ns = int(timeout_ns)
        self.counts = LockstepCounts(neutral=dict.fromkeys(self.axes, 0),
                                     late=dict.fromkeys(self.axes, 0),
                                     invalid=dict.fromkeys(self.axes, 0))
        self.sample_ns: int | None = None   # stamp of the open sample
        self.started = False                 # a sample was answered completely once
        self._answers: dict[str, float] = {}
        self._since_ns = 0
        self._resent = False

    def open_sample(self, sample_ns: int, wall_ns: int) -> None:
        """Wait for the answers to a new sample, stamped ``sample_ns``, sent at ``wall_ns``."""
        self.sample_ns = int(sample_ns)
        self._answers = {}
        self._since_ns = wall_ns
        self._resent = False
        self.counts.samples += 1

    def answer(self, axis: str, stamp_ns: int, value: float) -> bool:
        """Take the command of ``axis`` stamped ``stamp_ns``; True when the sample is answered.

        Commands of axes that are not controlled, and answers to another sample, are ignored
        (the latter counted).
        """
        if axis not in self.axes:
            return False
        if self.sample_ns is None or stamp_ns != self.sample_ns:
            self.counts.late[axis] += 1
            return False
        if not math.isfinite(value):
            self.counts.invalid[axis] += 1
            value = 0.0
        self._answers[axis] = float(value)
        if len(self._answers) < len(self.axes):
            return False
        self.started = True
        return True

    def commands(self) -> dict[str, float]:
        """Return the commands for the open sample's period: each answer, else neutral."""
        return {axis: self._answers.get(axis, 0.0) for axis in self.axes}

    def missing(self) -> tuple[str, ...]:
        """Return the controlled axes that have not answered the open sample."""
        return tuple(a for a in self.axes if a not in self._answers)

    def on_wall(self, wall_ns: int) -> str:
        """Return what to do at wall time ``wall_ns``: WAIT, RESEND or NEUTRAL.

        :data:`NEUTRAL` counts the missing axes; the caller integrates the period with
        :meth:`commands` and opens the next sample.
        """
        if self.sample_ns is None or wall_ns - self._since_ns < self.timeout_ns:
            return WAIT
        if not self.started or not self._resent:
            self._since_ns = wall_ns
            self._resent = True
            self.counts.resent += 1
            return RESEND
        for axis in self.missing():
            self.counts.neutral[axis] += 1
        return NEUTRAL
