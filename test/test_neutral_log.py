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

"""The loud neutral's schedule and lines (hydroservo_ros.control.neutral_log), no ROS."""

from hydroservo_ros.control.neutral_log import (describe_neutral, NEUTRAL_LOG_PERIOD,
                                                NeutralEpisode, TIMING_REMEDY)

S = 1_000_000_000


def test_reminders_every_period_from_the_start_of_the_episode():
    episode = NeutralEpisode()
    assert not episode.due(10 * S)                      # no episode: nothing to say
    episode.neutral(1 * S)
    episode.neutral(2 * S)                              # the same episode goes on
    due = [t for t in range(1 * S, 8 * S, S // 100) if episode.due(t)]
    assert NEUTRAL_LOG_PERIOD == 2.0
    assert due == [3 * S, 5 * S, 7 * S]
    assert episode.duration(7 * S) == 6.0


def test_a_late_check_keeps_the_grid_and_a_pause_gives_one_reminder():
    episode = NeutralEpisode()
    episode.neutral(0)
    assert episode.due(2 * S + S // 20)                 # 50 ms late
    assert not episode.due(4 * S - 1) and episode.due(4 * S)   # the grid, not late + 2 s
    assert episode.due(11 * S)                          # after a pause: one line
    assert not episode.due(11 * S + 1) and episode.due(12 * S)


def test_resumed_control_ends_the_episode_and_a_new_one_starts_afresh():
    episode = NeutralEpisode()
    episode.neutral(0)
    episode.resumed()
    assert episode.duration(5 * S) == 0.0 and not episode.due(5 * S)
    episode.neutral(5 * S)
    assert not episode.due(6 * S) and episode.due(7 * S)


def test_the_line_names_duration_and_reason_and_for_timing_the_remedy():
    assert describe_neutral(4.04, 'reference stale') == \
        'valve held neutral for 4.0 s: reference stale'
    line = describe_neutral(2.0, 'timing: p95 sample interval 5.00 ms > 3 ms over 50 ms')
    assert line.startswith('valve held neutral for 2.0 s: timing: p95 sample interval 5.00')
    assert line.endswith(TIMING_REMEDY)
