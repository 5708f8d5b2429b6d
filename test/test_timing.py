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

"""The timing monitor of the controllers: intervals, gaps, delays, recovery (no ROS)."""

from hydroservo_ros.control.timing import DelayHistogram, TimingLimits, TimingMonitor
import numpy as np
import pytest

MS = 1_000_000
#: The controllers' defaults at 1 kHz: 50 ms window, p95 3 ms, gap 10 ms, delay 3 ms, 0.5 s.
LIMITS = TimingLimits(window=0.05, max_interval=3e-3, max_gap=10e-3, max_delay=3e-3,
                      recovery=0.5)


def _feed(monitor, intervals_ms, t0=0):
    """Feed samples at the given intervals [ms]; return (end time [ns], trip flags)."""
    t, flags = t0, []
    for interval in intervals_ms:
        t += round(interval * MS)
        flags.append(monitor.sample(t))
    return t, flags


def test_a_regular_loop_never_trips():
    monitor = TimingMonitor(LIMITS)
    _, flags = _feed(monitor, [1.0] * 5000)
    assert not any(flags) and monitor.trips == 0
    assert monitor.figures()['interval_p95'] == pytest.approx(1e-3)


@pytest.mark.parametrize('long_ones, trips', [(2, False), (3, True)])
def test_the_p95_interval_trips_above_five_percent_of_the_window(long_ones, trips):
    # 50 ms window at 1 kHz: about 48 intervals; 2 long ones are 4 %, 3 are 6 %.
    monitor = TimingMonitor(LIMITS)
    t, flags = _feed(monitor, [1.0] * 200)
    pattern = [1.0] * 10 + [4.0] * long_ones + [1.0] * 10
    _, flags = _feed(monitor, pattern, t)
    assert any(flags) is trips
    if trips:
        assert 'p95 sample interval 4.00 ms > 3 ms over 50 ms' in monitor.reason


def test_one_gap_trips_at_once_and_recovery_takes_the_window_and_recovery_time():
    monitor = TimingMonitor(LIMITS)
    t, _ = _feed(monitor, [1.0] * 100)
    assert monitor.sample(t + 12 * MS)           # the sample after the gap: tripped
    assert monitor.reason == 'sample gap 12.0 ms > 10 ms'
    t += 12 * MS
    # Regular again: the gap leaves the window after 50 ms, then 0.5 s must pass.
    t_clear, flags = _feed(monitor, [1.0] * 600, t)
    first_clear = flags.index(False)
    assert first_clear + 1 == pytest.approx(50 + 500, abs=2)   # ms after the gap
    assert not any(flags[first_clear:])
    assert monitor.trips == 1


def test_a_slow_loop_stays_tripped():
    # The loop runs at a quarter of its rate: every interval 4 ms, always outside.
    monitor = TimingMonitor(LIMITS)
    _, flags = _feed(monitor, [4.0] * 1000)
    assert all(flags[2:])


def test_long_delays_trip_and_short_ones_do_not():
    monitor = TimingMonitor(LIMITS)
    t = 0
    for k in range(1000):
        t += MS
        assert not monitor.sample(t)
        monitor.delay(t, int(0.5 * MS))
    assert monitor.figures()['delay_p95'] == pytest.approx(0.5e-3)
    tripped = False
    for k in range(100):
        t += MS
        tripped = monitor.sample(t) or tripped
        monitor.delay(t, (5 if k % 10 == 0 else 0.5) * MS)   # 10 % at 5 ms
    assert tripped and 'p95 sensor-to-command delay 5.00 ms > 3 ms' in monitor.reason


def test_reset_clears_the_trip():
    monitor = TimingMonitor(LIMITS)
    _feed(monitor, [1.0, 20.0])
    assert monitor.tripped
    monitor.reset()
    assert not monitor.tripped and monitor.figures()['interval_max'] != monitor.figures()[
        'interval_max']   # NaN: empty window


@pytest.mark.parametrize('field, value', [('window', 0.0), ('max_gap', -1.0),
                                          ('max_delay', float('nan')), ('recovery', -0.1)])
def test_invalid_limits_are_refused(field, value):
    kwargs = {'window': 0.05, 'max_interval': 3e-3, 'max_gap': 10e-3, 'max_delay': 3e-3,
              'recovery': 0.5}
    kwargs[field] = value
    with pytest.raises(ValueError, match=f'TimingLimits.{field}'):
        TimingLimits(**kwargs)


def test_delay_histogram_p99_is_the_bin_above_the_nearest_rank_value():
    rng = np.random.default_rng(7)
    delays_ns = rng.gamma(2.0, 250e3, size=1000).astype(int)     # about 0.5 ms, a long tail
    hist = DelayHistogram(resolution=1e-5, limit=0.05)
    for d in delays_ns:
        hist.add(int(d))
    assert hist.count == 1000
    for q in (0.5, 0.95, 0.99):
        exact = np.sort(delays_ns)[int(np.ceil(q * 1000)) - 1] * 1e-9    # nearest rank
        assert exact < hist.quantile(q) <= exact + 1e-5, q
    hist.reset()
    assert hist.count == 0 and np.isnan(hist.quantile(0.99))


def test_delay_histogram_clips_to_its_range():
    hist = DelayHistogram(resolution=1e-5, limit=1e-3)
    for d in (-5, 0, 2 * MS, 3 * MS):           # a negative delay counts as 0; 2 ms overflow
        hist.add(d)
    assert hist.quantile(0.25) == pytest.approx(1e-5)
    assert hist.quantile(0.99) == pytest.approx(1e-3)           # reported as the limit
    with pytest.raises(ValueError, match='resolution'):
        DelayHistogram(resolution=1e-3, limit=1e-3)
