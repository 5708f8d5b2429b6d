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

"""Report figures of a run (PNG), drawn with matplotlib's Agg canvas (never opens a window).

The figures are built on :class:`matplotlib.figure.Figure` directly rather than through
pyplot, so no global backend is selected or changed and nothing stays in pyplot's registry.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from hydroservo_ros.experiment.record import AxisRecord, RunRecord
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

#: Resolution of the saved figures [dot/inch].
DPI = 120
#: Size of one axis column of :func:`plot_run` [inch].
COLUMN_SIZE = (6.4, 9.6)
#: Width of :func:`plot_comparison`, height of its error rows and of its command rows
#: (one per run), title margin [inch].
COMPARISON_WIDTH, ERROR_ROW, COMMAND_ROW, TITLE_MARGIN = 9.6, 3.2, 1.6, 0.8


def comparison_size(runs: int, zoom: bool) -> tuple[float, float]:
    """Return the size [inch] of :func:`plot_comparison` for ``runs`` runs."""
    return (COMPARISON_WIDTH,
            ERROR_ROW * (2 if zoom else 1) + COMMAND_ROW * runs + TITLE_MARGIN)


_MM = 1e3
_BAR = 1e-5


def _find_deadzone(config: Any, axis: str) -> tuple[float, float] | None:
    """(d_z-, d_z+) of ``axis`` searched in a run configuration, None if absent.

    Accepts nested mappings ``...{axis: {valve: {deadzone_neg, deadzone_pos}}}`` at any depth
    and flat dotted keys ``...<axis>.valve.deadzone_pos``.
    """
    if not isinstance(config, Mapping):
        return None
    neg = config.get(f'{axis}.valve.deadzone_neg')
    pos = config.get(f'{axis}.valve.deadzone_pos')
    if isinstance(neg, (int, float)) and isinstance(pos, (int, float)):
        return float(neg), float(pos)
    valve = config.get(axis, {}).get('valve') if isinstance(config.get(axis), Mapping) else None
    if isinstance(valve, Mapping):
        neg, pos = valve.get('deadzone_neg'), valve.get('deadzone_pos')
        if isinstance(neg, (int, float)) and isinstance(pos, (int, float)):
            return float(neg), float(pos)
    for value in config.values():
        found = _find_deadzone(value, axis)
        if found is not None:
            return found
    return None


def _new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format='png')
    return path


def _finite_any(values: np.ndarray) -> bool:
    return bool(np.isfinite(values).any())


def _mark_window(col: Sequence[Any], t: np.ndarray,
                 window: tuple[float, float | None]) -> None:
    """Grey the parts of every row outside the metrics window [t_start, t_end]."""
    if not t.size:
        return
    start, end = window
    first, last = float(t[0]), float(t[-1])
    for i, ax in enumerate(col):
        label = None
        if start > first:
            label = f'outside the metrics window (t >= {start:g} s)' if i == 1 else None
            ax.axvspan(first, start, color='0.85', alpha=0.5, lw=0, label=label, zorder=0)
        if end is not None and end < last:
            ax.axvspan(end, last, color='0.85', alpha=0.5, lw=0, zorder=0,
                       label=None if label or i != 1 else 'outside the metrics window')
    col[0].set_xlim(first, last)


def _plot_axis(col: Sequence[Any], rec: AxisRecord, deadzone: tuple[float, float] | None,
               window: tuple[float, float | None] | None = None) -> None:
    t = np.asarray(rec.t, dtype=np.float64)
    if window is not None:
        _mark_window(col, t, window)
    ax_pos, ax_err, ax_cmd, ax_p = col
    ax_pos.set_title(f'{rec.name} ({rec.controller})')
    if _finite_any(rec.reference_position):
        ax_pos.plot(t, rec.reference_position * _MM, color='k', lw=1.0, ls='--',
                    label='reference $x_p^0$')
    ax_pos.plot(t, rec.position * _MM, color='C0', lw=1.0, label='position $x_p$ (measured)')
    ax_pos.set_ylabel('position [mm]')

    if _finite_any(rec.error):
        ax_err.plot(t, rec.error * _MM, color='C3', lw=0.8, label='error $e = x_p^0 - x_p$')
    else:
        ax_err.text(0.5, 0.5, 'no reference: error unknown', transform=ax_err.transAxes,
                    ha='center', va='center', color='0.5')
    ax_err.axhline(0.0, color='k', lw=0.5)
    ax_err.set_ylabel('error [mm]')

    if deadzone is not None:
        ax_cmd.axhspan(deadzone[0], deadzone[1], color='0.6', alpha=0.25, lw=0,
                       label=f'valve dead zone [{deadzone[0]:g}, {deadzone[1]:g}]')
    ax_cmd.plot(t, rec.command, color='C2', lw=0.6, label='valve command $u$')
    fault = np.asarray(rec.fault, dtype=bool)
    if fault.any():
        ax_cmd.fill_between(t, -1.05, 1.05, where=fault, color='C3', alpha=0.15, lw=0,
                            label='controller fault')
    ax_cmd.set_ylim(-1.1, 1.1)
    ax_cmd.set_ylabel('valve command [-]')

    meas = np.asarray(rec.measurement, dtype=np.float64)
    for column, label, color in ((1, 'bottom chamber $P_1$', 'C0'),
                                 (2, 'rod chamber $P_2$', 'C1'), (3, 'pump $P_p$', 'C7')):
        if _finite_any(meas[:, column]):
            ax_p.plot(t, meas[:, column] * _BAR, color=color, lw=0.8, label=label)
    if not ax_p.lines:
        ax_p.text(0.5, 0.5, 'no pressure data', transform=ax_p.transAxes, ha='center',
                  va='center', color='0.5')
    else:
        # Headroom above the traces for a one-row legend, so that it covers none of them.
        low, high = ax_p.get_ylim()
        ax_p.set_ylim(low, high + 0.3 * (high - low))
    ax_p.set_ylabel('pressure [bar abs]')
    ax_p.set_xlabel('time [s]')
    for ax in col:
        ax.grid(True, lw=0.4, alpha=0.6)
        if ax.get_legend_handles_labels()[0]:
            if ax is ax_p:
                ax.legend(loc='upper center', ncol=3, fontsize='small')
            else:
                ax.legend(loc='best', fontsize='small')


def plot_run(record: RunRecord, path: str | Path, title: str | None = None,
             axes: Iterable[str] | None = None,
             deadzones: Mapping[str, tuple[float, float]] | None = None,
             window: tuple[float, float | None] | None = None) -> Path:
    """Write the report figure of a run: one column per axis, four rows.

    Rows: (a) reference and measured position [mm], (b) tracking error [mm], (c) valve
    command [-] with the valve dead zone when known, (d) chamber and pump pressures [bar].

    Args:
        record: The run.
        path: PNG file to write (parent directories are created).
        title: Figure title; None for the controllers of the axes (no title for one axis,
            whose column title names it).
        axes: Names of the axes to draw; None for all.
        deadzones: (d_z-, d_z+) per axis; None to look them up in ``record.config``.
        window: The metrics window (t_start, t_end or None) [s]; the times outside it are
            greyed. None: no window drawn.

    Returns:
        The PNG path.

    Raises:
        ValueError: an unknown axis is asked for, or there is nothing to draw.
    """
    names = list(record.axes) if axes is None else list(axes)
    unknown = [n for n in names if n not in record.axes]
    if unknown:
        raise ValueError(f'unknown axis {", ".join(unknown)}; the record has '
                         f'{", ".join(record.axes) or "none"}')
    if not names:
        raise ValueError('no axis to plot')
    fig = _new_figure((COLUMN_SIZE[0] * len(names), COLUMN_SIZE[1]))
    grid = fig.subplots(4, len(names), sharex='col', squeeze=False)
    for j, name in enumerate(names):
        deadzone = (deadzones or {}).get(name) or _find_deadzone(record.config, name)
        _plot_axis(grid[:, j], record.axes[name], deadzone, window)
    if title is None and len(names) > 1:
        title = ' | '.join(f'{n}: {record.axes[n].controller}' for n in names)
    if title:   # one axis: its column title already names the axis and the controller
        fig.suptitle(title)
    return _save(fig, path)


def _rms_mm(rec: AxisRecord, t_start: float = 0.0) -> float:
    e = np.asarray(rec.error, dtype=np.float64)[np.asarray(rec.t) >= t_start]
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e ** 2)) * _MM) if e.size else math.nan


def _total_variation(rec: AxisRecord) -> float:
    u = np.asarray(rec.command, dtype=np.float64)
    return float(np.nansum(np.abs(np.diff(u)))) if u.size > 1 else 0.0


def plot_comparison(records: Mapping[str, AxisRecord], path: str | Path,
                    title: str | None = None, t_start: float = 0.0,
                    zoom_after: float | None = None) -> Path:
    """Write a figure comparing several runs of one axis (e.g. one per controller).

    Rows: tracking error [mm] (legend with each run's RMS error over t >= ``t_start``, the
    window of the comparison's table), with ``zoom_after`` a zoomed error row whose range is
    the largest |e| after that time (the steady errors a step's transient dwarfs; traces
    drawn most chattering first, so a smooth one on top hides little of a chattering one),
    then one valve-command row [-] per run: two chattering commands in one row would hide
    each other.

    Args:
        records: Axis records by label (e.g. controller name).
        path: PNG file to write.
        title: Figure title; None for the axis names.
        t_start: Start of the RMS window [s].
        zoom_after: Time [s] after which the zoomed row's range is taken; None: no zoom row.

    Returns:
        The PNG path.

    Raises:
        ValueError: ``records`` is empty.
    """
    if not records:
        raise ValueError('no record to compare')
    errors = 2 if zoom_after is not None else 1
    heights = [ERROR_ROW] * errors + [COMMAND_ROW] * len(records)
    fig = _new_figure(comparison_size(len(records), zoom_after is not None))
    panels = fig.subplots(len(heights), 1, sharex=True, squeeze=False,
                          gridspec_kw={'height_ratios': heights})[:, 0]
    ax_err, commands = panels[0], panels[errors:]
    colors = {label: f'C{i % 10}' for i, label in enumerate(records)}
    window = f'from t = {t_start:g} s' if t_start > 0.0 else 'whole run'
    steady = 0.0
    for label, rec in records.items():
        t = np.asarray(rec.t, dtype=np.float64)
        ax_err.plot(t, rec.error * _MM, color=colors[label], lw=0.8,
                    label=f'{label} (rms {window}: {_rms_mm(rec, t_start):.3g} mm)')
        if zoom_after is not None:
            late = np.abs(np.asarray(rec.error)[t >= zoom_after])
            late = late[np.isfinite(late)]
            steady = max(steady, float(late.max()) * _MM if late.size else 0.0)
    if zoom_after is not None:
        for label, rec in sorted(records.items(), key=lambda item: -_total_variation(item[1])):
            panels[1].plot(rec.t, rec.error * _MM, color=colors[label], lw=0.8)
    for ax_cmd, (label, rec) in zip(commands, records.items()):
        ax_cmd.plot(rec.t, rec.command, color=colors[label], lw=0.6, label=label)
        ax_cmd.set_ylim(-1.1, 1.1)
        ax_cmd.set_ylabel('$u$ [-]')
        ax_cmd.legend(loc='upper right', fontsize='small')
    commands[0].set_title('valve command', fontsize='small')
    if zoom_after is not None:
        span = 1.2 * max(steady, 0.05)
        panels[1].set_ylim(-span, span)
        panels[1].axhline(0.0, color='k', lw=0.5)
        panels[1].set_ylabel('error, zoomed [mm]')
        panels[1].set_title(f'zoom: the range of |e| after t = {zoom_after:g} s',
                            fontsize='small')
    ax_err.axhline(0.0, color='k', lw=0.5)
    ax_err.set_ylabel('error $x_p^0 - x_p$ [mm]')
    ax_err.legend(loc='best', fontsize='small')
    commands[-1].set_xlabel('time [s]')
    for ax in panels:
        ax.grid(True, lw=0.4, alpha=0.6)
    if title is None:
        axes = sorted({rec.name for rec in records.values()})
        title = 'comparison: ' + ', '.join(axes)
    fig.suptitle(title)
    return _save(fig, path)
