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

"""What the machine itself gives a 1 kHz loop: its timer wake-up latency and its CPU steal.

``bench --ros`` prints both with its figures, so that a run can be judged against the
machine it ran on. The same code met every real-time target on one 2-core machine of this
project and missed the delay target on another; on the second, an idle process that only
sleeps to each millisecond woke up to 2-5 ms late 10-60 times in 10 s, at times when the
hypervisor took CPU time from the machine (steal). No graph on top of such a machine can
keep a p99 of 1 ms.

- :func:`wakeup_latency`: a cyclictest-like probe in Python: sleep to each period's
  instant on the monotonic clock, measure how late the wake-up was.
- :func:`cpu_times` / :func:`steal_percent`: the ``steal`` column of /proc/stat (time the
  hypervisor ran something else while this machine's CPUs wanted to run), as a share of
  all CPU time between two readings.
"""

from __future__ import annotations

from pathlib import Path
import time

import numpy as np

#: Wake-ups later than this many periods are counted as hiccups.
HICCUP_PERIODS = 2.0


def wakeup_latency(duration: float = 5.0, period: float = 1.0e-3) -> dict[str, float]:
    """Sleep to each ``period`` instant for ``duration`` s; return how late the wake-ups were.

    Args:
        duration: Length of the probe [s].
        period: Period of the wake-ups [s] (1 ms: the sensor rate of the bench).

    Returns:
        p50, p99, p999 and max of the lateness [ms], ``samples`` and ``hiccups`` (wake-ups
        later than ``HICCUP_PERIODS`` periods). A wake-up that was later than a whole
        period skips the instants it missed, as a real-time loop that catches up does.
    """
    late: list[float] = []
    start = time.monotonic()
    due = start + period
    while due - start <= duration:
        wait = due - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)
        woke = time.monotonic()
        late.append(woke - due)
        due += period
        if due < woke:     # missed instants: the next one after now
            due += (int((woke - due) / period) + 1) * period
    ms = np.asarray(late) * 1.0e3
    return {'p50': float(np.percentile(ms, 50)), 'p99': float(np.percentile(ms, 99)),
            'p999': float(np.percentile(ms, 99.9)), 'max': float(ms.max()),
            'samples': int(ms.size), 'hiccups': int(np.sum(ms > HICCUP_PERIODS * period * 1e3))}


def cpu_times(stat: Path = Path('/proc/stat')) -> tuple[int, int] | None:
    """Return (steal, total) jiffies of all CPUs from /proc/stat; None where it is absent."""
    try:
        line = stat.read_text().splitlines()[0]
    except OSError:
        return None
    fields = line.split()
    if fields[0] != 'cpu' or len(fields) < 9:
        return None
    values = [int(v) for v in fields[1:]]
    # user nice system idle iowait irq softirq steal [guest guest_nice: inside user, nice]
    return values[7], sum(values[:8])


def steal_percent(before: tuple[int, int] | None,
                  after: tuple[int, int] | None) -> float | None:
    """Return the CPU time stolen by the hypervisor between two readings [% of CPU time]."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return 100.0 * (after[0] - before[0]) / (after[1] - before[1])
