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

"""The lockstep gate of plant_sim (hydroservo_ros.experiment.lockstep), without ROS."""

import math

from hydroservo_ros.experiment.lockstep import LockstepGate, NEUTRAL, RESEND, WAIT
import pytest

MS = 1_000_000
AXES = ('compression', 'traction')


def test_a_sample_is_answered_when_every_axis_answered_it():
    gate = LockstepGate(AXES, 100 * MS)
    gate.open_sample(0, 0)
    assert not gate.answer('traction', 0, -0.25)
    assert gate.missing() == ('compression',)
    assert gate.answer('compression', 0, 0.5)
    assert gate.commands() == {'compression': 0.5, 'traction': -0.25}
    assert gate.started
    gate.open_sample(MS, 1 * MS)
    assert gate.commands() == {'compression': 0.0, 'traction': 0.0}   # nothing yet: neutral
    assert gate.counts.samples == 2


def test_answers_to_another_sample_and_other_axes_are_ignored():
    gate = LockstepGate(('compression',), 100 * MS)
    gate.open_sample(5 * MS, 0)
    assert not gate.answer('compression', 4 * MS, 0.5)          # late: to the sample before
    assert not gate.answer('traction', 5 * MS, 0.5)             # not a controlled axis
    assert gate.counts.late == {'compression': 1}
    assert gate.answer('compression', 5 * MS, math.nan)          # NaN: neutral, counted
    assert gate.commands() == {'compression': 0.0}
    assert gate.counts.invalid == {'compression': 1}


def test_before_the_first_answer_the_sample_is_sent_again_for_as_long_as_it_takes():
    gate = LockstepGate(AXES, 100 * MS)
    gate.open_sample(0, 0)
    assert gate.on_wall(99 * MS) == WAIT
    assert [gate.on_wall(t * 100 * MS) for t in range(1, 6)] == [RESEND] * 5
    assert gate.counts.resent == 5 and gate.counts.neutral == dict.fromkeys(AXES, 0)


def test_later_an_unanswered_sample_is_sent_again_once_then_the_missing_axes_are_neutral():
    gate = LockstepGate(AXES, 100 * MS)
    gate.open_sample(0, 0)
    gate.answer('compression', 0, 0.1)
    gate.answer('traction', 0, 0.1)
    gate.open_sample(MS, 1000 * MS)
    gate.answer('traction', MS, 0.3)
    assert gate.on_wall(1050 * MS) == WAIT
    assert gate.on_wall(1100 * MS) == RESEND
    assert gate.on_wall(1150 * MS) == WAIT                   # the timeout runs again
    assert gate.on_wall(1200 * MS) == NEUTRAL
    assert gate.counts.neutral == {'compression': 1, 'traction': 0}
    assert gate.commands() == {'compression': 0.0, 'traction': 0.3}


@pytest.mark.parametrize('axes, timeout', [((), 1), (AXES, 0)])
def test_bad_arguments(axes, timeout):
    with pytest.raises(ValueError):
        LockstepGate(axes, timeout)
