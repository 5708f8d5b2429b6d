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

"""Timing monitor of a sampled loop: is it still the loop the law was discretized for.

Every control law of the package is discretized for a fixed control period T (eqs (26)-(40)
and the P-PI cascade use T in their filters and integrators). A real-time graph that cannot
keep T (a late simulator tick, a starved controller process, a bus backlog) runs another,
slower and irregular loop, which is not the one the gains were checked for: on a 2-core
machine the shipped 1 kHz sliding-mode graph swung the load into the end stop (max |e|
158-177 mm against 3.1 mm in lockstep; the real-time graph issue, issue 10).

The monitor watches, over a sliding ``window`` of receive times:

- the interval between consecutive samples: more than 5 % of them above ``max_interval``
  (the p95 above it) trips;
- a single interval above ``max_gap`` trips at once;
- the sensor-to-command delay (command time minus the sample's stamp), when the samples are
  stamped: more than 5 % of them above ``max_delay`` trips.

Once tripped it stays tripped until the envelope has held without a break for ``recovery``
seconds. The controller node commands neutral while it is tripped and reports the figures
(:meth:`TimingMonitor.figures`) with an ERROR on /diagnostics. The defaults
(:class:`hydroservo_ros.nodes.options.ControllerNodeOptions`, in control periods T) and why:

- p95 interval 3 T over a window of 50 T: the lockstep runs at 2 T and 4 T stay stable (3.15
  and 3.29 mm against 3.09 mm at T); a loop sampled slower than every 3 T for 5 % of the
  window is outside what was checked;
- one gap of 10 T (at 1 kHz 10 ms, a tenth of plant_sim's command_timeout);
- p95 delay 3 T;
- recovery 0.5 s.

:class:`DelayHistogram` counts the delays between two /diagnostics reports in fixed bins, so a
report can give their p99 over a whole period (a thousand samples at 1 kHz), which the 50-sample
window cannot.

Pure Python, allocation-light (one deque entry per sample, one bin increment); no ROS.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Callable, Sequence

#: The quantile the interval and delay limits apply to: more than this fraction of the
#: window's values above a limit trips.
OUTSIDE_FRACTION = 0.05


@dataclass(frozen=True)
class TimingLimits:
    """The envelope of :class:`TimingMonitor`, in seconds.

    Attributes:
        window: Length of the sliding window of samples [s].
        max_interval: Limit of the p95 of the sample intervals in the window [s].
        max_gap: Limit of any single interval [s].
        max_delay: Limit of the p95 of the sensor-to-command delays in the window [s].
        recovery: How long the envelope must hold before the monitor clears [s].
    """

    window: float
    max_interval: float
    max_gap: float
    max_delay: float
    recovery: float

    def __post_init__(self) -> None:
        for name in ('window', 'max_interval', 'max_gap', 'max_delay'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'TimingLimits.{name} = {value!r}: must be finite and > 0')
        if not (math.isfinite(self.recovery) and self.recovery >= 0.0):
            raise ValueError(f'TimingLimits.recovery = {self.recovery!r}: must be finite '
                             'and >= 0')


class TimingMonitor:
    """Sliding-window check of the sample intervals and delays (see the module docstring).

    Args:
        limits: The envelope.
    """

    def __init__(self, limits: TimingLimits) -> None:
        """Start with an empty window, not tripped."""
        self.limits = limits
        self._window_ns = int(limits.window * 1e9)
        self._interval_ns = int(limits.max_interval * 1e9)
        self._gap_ns = int(limits.max_gap * 1e9)
        self._delay_ns = int(limits.max_delay * 1e9)
        self._recovery_ns = int(limits.recovery * 1e9)
        self._intervals: deque[tuple[int, int]] = deque()   # (receive time, interval) [ns]
        self._delays: deque[tuple[int, int]] = deque()      # (time, delay) [ns]
        self._long_intervals = 0
        self._long_delays = 0
        self._last_ns: int | None = None
        self._ok_since: int | None = None
        self.tripped = False
        self.reason = ''
        self.trips = 0

    def reset(self) -> None:
        """Forget every sample and clear the trip (after a pause of the loop)."""
        self.__init__(self.limits)

    def sample(self, t_ns: int) -> bool:
        """Register a sample received at ``t_ns``; return True while the monitor is tripped."""
        limits = self.limits
        if self._last_ns is not None:
            interval = t_ns - self._last_ns
            self._intervals.append((t_ns, interval))
            if interval > self._interval_ns:
                self._long_intervals += 1
            if interval > self._gap_ns:
                self._trip(lambda: f'sample gap {interval * 1e-6:.1f} ms > '
                                   f'{limits.max_gap * 1e3:g} ms')
        self._last_ns = t_ns
        self._expire(t_ns)
        intervals = len(self._intervals)
        if intervals and self._long_intervals > OUTSIDE_FRACTION * intervals:
            self._trip(lambda: f'p95 sample interval {self._p95(self._intervals) * 1e3:.2f} '
                               f'ms > {limits.max_interval * 1e3:g} ms over '
                               f'{limits.window * 1e3:g} ms')
        delays = len(self._delays)
        if delays and self._long_delays > OUTSIDE_FRACTION * delays:
            self._trip(lambda: f'p95 sensor-to-command delay {self._p95(self._delays) * 1e3:.2f}'
                               f' ms > {limits.max_delay * 1e3:g} ms over '
                               f'{limits.window * 1e3:g} ms')
        if self.tripped and self._ok_since is not None \
                and t_ns - self._ok_since >= self._recovery_ns:
            self.tripped = False
        return self.tripped

    def delay(self, t_ns: int, delay_ns: int) -> None:
        """Register the sensor-to-command delay of the command sent at ``t_ns``."""
        self._delays.append((t_ns, delay_ns))
        if delay_ns > self._delay_ns:
            self._long_delays += 1

    def figures(self) -> dict[str, float]:
        """Return the window's p95 and largest interval, p50 and p95 delay [s] (NaN: none)."""
        nan = math.nan
        return {'interval_p95': self._p95(self._intervals) if self._intervals else nan,
                'interval_max': (max(i for _, i in self._intervals) * 1e-9
                                 if self._intervals else nan),
                'delay_p50': self._quantile(self._delays, 0.5) if self._delays else nan,
                'delay_p95': self._p95(self._delays) if self._delays else nan}

    def _trip(self, reason: Callable[[], str]) -> None:
        # The reason (it sorts the window) is written when the monitor trips, not again at
        # every sample while it stays outside the envelope.
        if not self.tripped:
            self.trips += 1
            self.reason = reason()
        self.tripped = True
        self._ok_since = None

    def _expire(self, t_ns: int) -> None:
        start = t_ns - self._window_ns
        intervals, delays = self._intervals, self._delays
        while intervals and intervals[0][0] < start:
            if intervals.popleft()[1] > self._interval_ns:
                self._long_intervals -= 1
        while delays and delays[0][0] < start:
            if delays.popleft()[1] > self._delay_ns:
                self._long_delays -= 1
        # The envelope holds from the moment no long value is left in the window.
        if self.tripped and self._ok_since is None and not self._long_intervals \
                and not self._long_delays:
            self._ok_since = t_ns

    @classmethod
    def _p95(cls, values: deque[tuple[int, int]]) -> float:
        return cls._quantile(values, 0.95)

    @staticmethod
    def _quantile(values: deque[tuple[int, int]], q: float) -> float:
        """Return the ``q`` quantile (nearest rank) of the values [s]."""
        ordered = sorted(v for _, v in values)
        return ordered[max(0, min(len(ordered) - 1, int(math.ceil(q * len(ordered))) - 1))] * 1e-9


#: A median sample interval further than this (relative) from ``control_period`` is another
#: loop than the law's: the controller node warns (:func:`period_mismatch`).
PERIOD_TOLERANCE = 0.2
#: Stamp intervals, the last ones, :func:`period_mismatch` takes the median of.
PERIOD_SAMPLES = 64


def period_mismatch(intervals_ns: Sequence[int], control_period: float) -> str:
    """Return why the samples' stamps say another period than ``control_period`` ('' if not).

    '' while their median interval is within :data:`PERIOD_TOLERANCE` of it, or with fewer
    than :data:`PERIOD_SAMPLES` intervals. The monitor does not catch this: samples every 2 ms
    under a law discretized for 1 ms (plant_sim's period on the rig's 2 ms frames) stay inside
    its 3-period limit, and the loop runs at half the rate its gains were made for.
    """
    if len(intervals_ns) < PERIOD_SAMPLES:
        return ''
    median = sorted(intervals_ns)[len(intervals_ns) // 2] * 1e-9
    if abs(median - control_period) <= PERIOD_TOLERANCE * control_period:
        return ''
    return (f'position samples every {median * 1e3:.3g} ms (median of the last '
            f'{len(intervals_ns)} stamp intervals), control_period {control_period * 1e3:g} ms:'
            ' the law is discretized for another period; set control_period to the sample '
            'period (rig.launch.py takes it from the DBC)')


class DelayHistogram:
    """Counts of delays in bins of ``resolution``, for quantiles over a reporting period.

    One list increment per delay; values at or above ``limit`` fall into the last bin (their
    quantile is then reported as ``limit``).

    Args:
        resolution: Bin width [s] (default 10 us).
        limit: Upper end of the bins [s] (default 50 ms).
    """

    def __init__(self, resolution: float = 1e-5, limit: float = 0.05) -> None:
        """Start with no delay counted."""
        if not (resolution > 0.0 and limit > resolution):
            raise ValueError(f'DelayHistogram: resolution {resolution!r} s and limit '
                             f'{limit!r} s must satisfy 0 < resolution < limit')
        self._bin_ns = int(round(resolution * 1e9))
        self._bins = int(math.ceil(limit / resolution))
        self._counts = [0] * (self._bins + 1)
        self.count = 0

    def add(self, delay_ns: int) -> None:
        """Count one delay [ns] (a negative one as 0)."""
        self._counts[min(max(delay_ns, 0) // self._bin_ns, self._bins)] += 1
        self.count += 1

    def quantile(self, q: float) -> float:
        """Return the upper edge [s] of the bin that holds quantile ``q``; NaN if none counted."""
        if not self.count:
            return math.nan
        rank = max(1, int(math.ceil(q * self.count)))
        seen = 0
        for k, n in enumerate(self._counts):
            seen += n
            if seen >= rank:
                return min(k + 1, self._bins) * self._bin_ns * 1e-9
        return self._bins * self._bin_ns * 1e-9   # pragma: no cover - the loop always returns

    def reset(self) -> None:
        """Forget every delay (the start of a new reporting period)."""
        self._counts = [0] * (self._bins + 1)
        self.count = 0
