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

"""The machine probe of bench --ros: wake-up latency and CPU steal."""

import time

from hydroservo_ros.experiment import machine
import pytest


def test_wakeup_latency_counts_the_late_wakeups_and_skips_the_missed_instants(monkeypatch):
    real_sleep = time.sleep
    calls = []

    def sleep(seconds):
        calls.append(seconds)
        # Every 25th wake-up 4.5 ms late: a hiccup that misses 4 instants of 1 ms.
        real_sleep(seconds + (4.5e-3 if len(calls) % 25 == 0 else 0.0))
    monkeypatch.setattr(machine.time, 'sleep', sleep)
    out = machine.wakeup_latency(0.5, 1.0e-3)
    hiccups = len(calls) // 25
    assert hiccups >= 4
    assert out['hiccups'] >= hiccups          # (a loaded machine adds its own)
    assert out['max'] >= 4.5
    assert out['p50'] >= 0.0 and out['p50'] <= out['p99'] <= out['p999'] <= out['max']
    # The instants a late wake-up missed are skipped, not bunched up afterwards.
    assert out['samples'] <= 500 - 3 * hiccups
    assert out['samples'] >= len(calls)       # one per wake-up, slept or found due


def test_cpu_times_and_steal_from_proc_stat(tmp_path):
    stat = tmp_path / 'stat'
    stat.write_text('cpu  100 5 50 800 10 0 5 30 7 0\ncpu0 50 2 25 400 5 0 2 15 3 0\n')
    before = machine.cpu_times(stat)
    assert before == (30, 100 + 5 + 50 + 800 + 10 + 0 + 5 + 30)   # guest is inside user
    stat.write_text('cpu  200 5 100 1500 10 0 10 80 7 0\n')
    after = machine.cpu_times(stat)
    assert machine.steal_percent(before, after) == pytest.approx(
        100.0 * 50 / (after[1] - before[1]))
    assert machine.steal_percent(None, after) is None
    assert machine.steal_percent(after, after) is None
    assert machine.cpu_times(tmp_path / 'missing') is None
