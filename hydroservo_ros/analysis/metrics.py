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

"""Tracking and chattering metrics of a run, as reported for the bench.

Errors use the measured position (potentiometer), as the rig does: e = x_p^0 - x_p. Every
metric is computed over the analysis window t >= ``t_start`` (and t <= ``t_end`` when
given); samples whose error is not finite (missing reference) are left out of the error
metrics. All values are plain floats
(NaN when undefined); :func:`jsonable` turns NaN into None for JSON.
"""

from __future__ import annotations

import math
from typing import Any

from hydroservo_ros.experiment.record import AxisRecord, RunRecord
import numpy as np

#: Tolerance [m] under which two reference samples count as equal (hold segments, steps).
REFERENCE_TOLERANCE = 1e-9
#: Fraction of the window, at its end, over which the steady-state error is averaged.
STEADY_FRACTION = 0.1

_NAN = float('nan')


def _final_hold_start(t: np.ndarray, r: np.ndarray) -> float | None:
    """Start time [s] of the final hold segment of reference ``r``, None if it ends moving."""
    finite = np.isfinite(r)
    if r.size < 2 or not finite[-1]:
        return None
    moving = ~finite | (np.abs(r - r[-1]) > REFERENCE_TOLERANCE)
    if not moving.any():
        return float(t[0])
    last_moving = int(np.flatnonzero(moving)[-1])
    if last_moving >= r.size - 2:
        return None
    return float(t[last_moving + 1])


def _last_step(r: np.ndarray) -> int | None:
    """Index of the first sample after the last step of a piecewise-constant reference.

    The reference is a step (or a staircase) when it only ever changes by isolated jumps
    between constant segments; None otherwise (sine, ramp, smoothed step, no jump, gaps).
    """
    if r.size < 3 or not np.all(np.isfinite(r)):
        return None
    jumps = np.flatnonzero(np.abs(np.diff(r)) > REFERENCE_TOLERANCE)
    if jumps.size == 0 or np.any(np.diff(jumps) == 1) or jumps.size > r.size // 10:
        return None
    return int(jumps[-1]) + 1


def axis_metrics(rec: AxisRecord, t_start: float = 0.0, settle_band: float = 0.002,
                 t_end: float | None = None) -> dict[str, float]:
    """Metrics of one axis over t_start <= t (<= ``t_end``).

    Args:
        rec: The axis record.
        t_start: Start of the analysis window [s] (skip the initial transient).
        settle_band: Half-width [m] of the band around the reference for the settling time.
        t_end: End of the analysis window [s], included (leave out a recording's tail, e.g.
            after the controller stopped); None for the end of the record.

    Returns:
        A dict of floats:

        * ``max_abs_error_m``, ``rms_error_m``: max and RMS of |e| [m];
        * ``steady_state_error_m``: mean |e| [m] over the last 10 % of the window, or over the
          final hold segment of the reference when that is shorter;
        * ``chattering_tv_per_s``: total variation of the command per second,
          sum |u[k+1] - u[k]| / duration [1/s];
        * ``sign_changes_per_s``: sign changes of the command per second, exact zeros ignored;
        * ``overshoot_percent``: for a step reference (or the last step of a staircase), the
          largest excursion of the position beyond the final reference, in the direction of
          the step, relative to the step size [%]; 0 if none; NaN if the reference is not a
          step;
        * ``settling_time_s``: time from the step until |e| stays within ``settle_band`` [s];
          NaN if not a step or if it never settles;
        * window info: ``t_start_s``, ``t_end_s``, ``duration_s``, ``samples``,
          ``steady_window_start_s``, ``step_time_s`` and ``step_size_m`` (NaN if no step),
          ``settle_band_m``.
    """
    t_all = np.asarray(rec.t, dtype=np.float64)
    sel = t_all >= t_start
    if t_end is not None:
        sel &= t_all <= t_end
    t = t_all[sel]
    e = np.asarray(rec.error, dtype=np.float64)[sel]
    u = np.asarray(rec.command, dtype=np.float64)[sel]
    r = np.asarray(rec.reference_position, dtype=np.float64)[sel]
    x = np.asarray(rec.position, dtype=np.float64)[sel]
    out: dict[str, float] = {
        'max_abs_error_m': _NAN, 'rms_error_m': _NAN, 'steady_state_error_m': _NAN,
        'chattering_tv_per_s': _NAN, 'sign_changes_per_s': _NAN,
        'overshoot_percent': _NAN, 'settling_time_s': _NAN,
        't_start_s': float(t[0]) if t.size else _NAN,
        't_end_s': float(t[-1]) if t.size else _NAN,
        'duration_s': float(t[-1] - t[0]) if t.size else _NAN,
        'samples': float(t.size), 'steady_window_start_s': _NAN,
        'step_time_s': _NAN, 'step_size_m': _NAN, 'settle_band_m': float(settle_band),
    }
    if t.size == 0:
        return out
    duration = float(t[-1] - t[0])

    ok = np.isfinite(e)
    if ok.any():
        abs_e = np.abs(e[ok])
        out['max_abs_error_m'] = float(abs_e.max())
        out['rms_error_m'] = float(np.sqrt(np.mean(abs_e ** 2)))
        steady_start = float(t[-1] - STEADY_FRACTION * duration)
        hold = _final_hold_start(t, r)
        if hold is not None:
            steady_start = max(steady_start, hold)
        steady = ok & (t >= steady_start)
        out['steady_window_start_s'] = steady_start
        if steady.any():
            out['steady_state_error_m'] = float(np.mean(np.abs(e[steady])))

    if duration > 0.0:
        finite_u = u[np.isfinite(u)]
        out['chattering_tv_per_s'] = float(np.sum(np.abs(np.diff(finite_u))) / duration)
        signs = np.sign(finite_u)
        signs = signs[signs != 0]
        out['sign_changes_per_s'] = float(np.count_nonzero(np.diff(signs)) / duration)

    k = _last_step(r)
    if k is not None:
        r0, r1 = float(r[k - 1]), float(r[k])
        size = r1 - r0
        direction = math.copysign(1.0, size)
        out['step_time_s'] = float(t[k])
        out['step_size_m'] = size
        excursion = (x[k:] - r1) * direction
        excursion = excursion[np.isfinite(excursion)]
        peak = float(excursion.max()) if excursion.size else _NAN
        out['overshoot_percent'] = max(0.0, peak) / abs(size) * 100.0
        outside = np.flatnonzero(~(np.abs(e[k:]) <= settle_band))
        if outside.size == 0:
            out['settling_time_s'] = 0.0
        elif outside[-1] < e.size - k - 1:
            out['settling_time_s'] = float(t[k + outside[-1] + 1] - t[k])
    return out


def run_metrics(record: RunRecord, t_start: float = 0.0, settle_band: float = 0.002,
                t_end: float | None = None) -> dict[str, dict[str, float]]:
    """:func:`axis_metrics` of every axis of ``record``, by axis name."""
    return {name: axis_metrics(rec, t_start, settle_band, t_end)
            for name, rec in record.axes.items()}


def jsonable(value: Any) -> Any:
    """``value`` with NaN/inf floats replaced by None and numpy scalars made plain, for JSON."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


#: Metrics shown by :func:`format_table`, with their display unit and scale.
TABLE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ('max_abs_error_m', 'max|e| [mm]', 1e3),
    ('rms_error_m', 'rms e [mm]', 1e3),
    ('steady_state_error_m', 'ss |e| [mm]', 1e3),
    ('chattering_tv_per_s', 'TV(u) [1/s]', 1.0),
    ('sign_changes_per_s', 'sign chg [1/s]', 1.0),
    ('overshoot_percent', 'overshoot [%]', 1.0),
    ('settling_time_s', 'settling [s]', 1.0),
)


def format_table(metrics: dict[str, dict[str, float]]) -> str:
    """Plain-text table of :func:`run_metrics` output, one row per axis (NaN shown as '-')."""
    header = ['axis'] + [label for _, label, _ in TABLE_COLUMNS]
    rows = [header]
    for axis, m in metrics.items():
        row = [axis]
        for key, _, scale in TABLE_COLUMNS:
            value = m.get(key, _NAN)
            row.append('-' if value is None or not math.isfinite(value)
                       else f'{value * scale:.4g}')
        rows.append(row)
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = ['  '.join(cell.rjust(w) if i else cell.ljust(w)
                       for i, (cell, w) in enumerate(zip(row, widths))) for row in rows]
    return '\n'.join(lines)
