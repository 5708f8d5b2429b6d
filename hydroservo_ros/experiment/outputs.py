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

"""Result files of a run (bag, metrics, figure) and the ``report`` command on any bag.

``write_outputs`` lays out one run's directory::

    out_dir/bag/           the rosbag2 bag (mcap or sqlite3)
    out_dir/metrics.json   run_metrics plus metadata
    out_dir/run.png        the report figure

``report`` recomputes the metrics and the figure from any bench bag (simulated or recorded on
the rig with ``ros2 bag record``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Any

import hydroservo_ros
from hydroservo_ros.analysis.metrics import format_table, jsonable, run_metrics
from hydroservo_ros.analysis.plots import plot_run
from hydroservo_ros.claim import add_force_argument, claim, OutputExistsError
from hydroservo_ros.experiment.bag import BagError, read_bag, write_bag
from hydroservo_ros.experiment.record import RunRecord

BAG_DIR = 'bag'
METRICS_FILE = 'metrics.json'
FIGURE_FILE = 'run.png'
METRICS_CONFIG = 'metrics_window'   # section of the run configuration holding t_start_s
#: What ``write_outputs`` owns in its directory; ``report`` owns the last two.
RUN_OUTPUTS = (BAG_DIR, METRICS_FILE, FIGURE_FILE)
REPORT_OUTPUTS = (METRICS_FILE, FIGURE_FILE)


def metrics_document(record: RunRecord, t_start: float = 0.0,
                     source: str | None = None, t_end: float | None = None) -> dict[str, Any]:
    """Metrics of ``record`` with metadata, as written to metrics.json (NaN kept as floats).

    Args:
        record: The run.
        t_start: Start of the analysis window [s].
        source: Where the record comes from (e.g. the bag path), or None.
        t_end: End of the analysis window [s] (included); None for the end of the record.

    Returns:
        ``{'metadata': {...}, 'metrics': {axis: {...}}}`` where metadata holds the package
        version, the control period [s], the duration [s], the controller per axis,
        ``t_start`` [s] and, when given, ``t_end`` [s].
    """
    durations = [float(a.t[-1] - a.t[0]) for a in record.axes.values() if len(a.t)]
    metadata: dict[str, Any] = {
        'hydroservo_ros_version': hydroservo_ros.__version__,
        'control_period_s': float(record.control_period),
        'duration_s': max(durations) if durations else float('nan'),
        'controllers': {name: a.controller for name, a in record.axes.items()},
        't_start_s': float(t_start),
    }
    if t_end is not None:
        metadata['t_end_s'] = float(t_end)
    if source is not None:
        metadata['source'] = source
    return {'metadata': metadata, 'metrics': run_metrics(record, t_start, t_end=t_end)}


def _write_json(doc: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(jsonable(doc), indent=2, allow_nan=False) + '\n')


def write_outputs(record: RunRecord, out_dir: str | Path, storage: str = 'mcap',
                  t_start: float = 0.0) -> dict[str, Path]:
    """Write the bag, metrics.json and run.png of a run into ``out_dir``.

    Args:
        record: The run.
        out_dir: Output directory (created if needed; ``out_dir/bag`` must not exist).
        storage: Bag storage, 'mcap' or 'sqlite3'.
        t_start: Start of the metrics window [s].

    Returns:
        Paths by kind: 'bag', 'metrics', 'figure'.

    Raises:
        BagError: ``out_dir/bag`` exists already.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # The bag remembers the window so that `report` on it reproduces metrics.json.
    record.config[METRICS_CONFIG] = {'t_start_s': float(t_start)}
    bag = write_bag(record, out_dir / BAG_DIR, storage)
    metrics = out_dir / METRICS_FILE
    _write_json(metrics_document(record, t_start), metrics)
    figure = plot_run(record, out_dir / FIGURE_FILE, window=(t_start, None))
    return {'bag': bag, 'metrics': metrics, 'figure': figure}


def report_title(bag_path: str | Path, record: RunRecord) -> str:
    """Title of a report figure: the bag's name and the controller of each axis.

    A bag directory named ``bag`` (what ``experiment`` writes) is named with its parent,
    ``runs/linear_step/bag`` as ``linear_step/bag``.
    """
    path = Path(bag_path)
    named_by_parent = path.name == BAG_DIR and path.parent.name
    name = f'{path.parent.name}/{path.name}' if named_by_parent else path.name
    return f'{name}: ' + ', '.join(f'{a.controller} on {axis}'
                                   for axis, a in record.axes.items())


def default_report_dir(bag_path: str | Path) -> Path:
    """Return the default report directory of a bag: next to it, named ``<bagname>_report``.

    The storage file of a bag directory (``runs/demo/bag/bag.mcap``) stands for the bag: its
    report goes beside the directory (``runs/demo/bag_report``), never into it.
    """
    bag_path = Path(bag_path)
    if bag_path.is_file() and (bag_path.parent / 'metadata.yaml').is_file():
        bag_path = bag_path.parent
    stem = bag_path.name if bag_path.is_dir() else bag_path.stem
    return bag_path.parent / f'{stem}_report'


def stored_t_start(record: RunRecord) -> float:
    """Return the metrics window start [s] stored in a bag's configuration, else 0."""
    section = record.config.get(METRICS_CONFIG)
    value = section.get('t_start_s') if isinstance(section, dict) else None
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else 0.0


class WindowError(ValueError):
    """The metrics window asked for does not fit the bag (the message says why)."""


def check_window(record: RunRecord, t_start: float, t_end: float | None) -> None:
    """Check a metrics window against a record: finite, t_start >= 0, within the record.

    t_start must leave samples (below the record's last time); t_end, when given, must be
    greater than t_start and within the record.

    Raises:
        WindowError: naming the option, its value and the bag's time span.
    """
    spans = [(float(a.t[0]), float(a.t[-1])) for a in record.axes.values() if len(a.t)]
    first = min((lo for lo, _ in spans), default=math.nan)
    last = max((hi for _, hi in spans), default=math.nan)
    span = f'the bag spans [{first:.6g}, {last:.6g}] s'
    if not math.isfinite(t_start):
        raise WindowError(f'--t-start {t_start!r} is not a finite number of seconds')
    if t_start < 0.0:
        raise WindowError(f'--t-start {t_start:g} s is negative: times are relative to the '
                          'first position sample (0 s)')
    if spans and t_start >= last:
        raise WindowError(f'--t-start {t_start:g} s leaves no sample to analyse: {span} '
                          '(times relative to the first position sample of a wall-clock bag)')
    if t_end is None:
        return
    if not math.isfinite(t_end):
        raise WindowError(f'--t-end {t_end!r} is not a finite number of seconds')
    if t_end <= t_start:
        raise WindowError(f'--t-end {t_end:g} s must be greater than --t-start {t_start:g} s')
    if not spans or not first < t_end <= last:
        raise WindowError(f'--t-end {t_end:g} s is outside the bag: {span} (times relative '
                          'to the first position sample of a wall-clock bag)')


def report(bag_path: str | Path, out_dir: str | Path | None = None,
           t_start: float | None = None,
           t_end: float | None = None) -> dict[str, dict[str, float]]:
    """Compute the metrics and the figure of any bench bag.

    Writes ``out_dir/metrics.json`` and ``out_dir/run.png``.

    Args:
        bag_path: Bag directory or storage file.
        out_dir: Output directory; None for :func:`default_report_dir`.
        t_start: Start of the metrics window [s] (relative to the first sample of a
            wall-clock bag, see :func:`read_bag`); None for the window that
            :func:`write_outputs` stored in the bag's configuration, else 0.
        t_end: End of the metrics window [s] (same time base, included), to leave out the
            tail of a recording (after the controller stopped); None for the end of the bag.

    Returns:
        The metrics by axis (as :func:`run_metrics`).

    Raises:
        BagError: the bag cannot be read (see :func:`read_bag`).
        WindowError: ``t_end`` is not after ``t_start`` or not within the bag.
    """
    record = read_bag(bag_path)
    if t_start is None:
        t_start = stored_t_start(record)
    check_window(record, t_start, t_end)
    out = default_report_dir(bag_path) if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = metrics_document(record, t_start, source=str(bag_path), t_end=t_end)
    _write_json(doc, out / METRICS_FILE)
    plot_run(record, out / FIGURE_FILE, title=report_title(bag_path, record),
             window=(t_start, t_end))
    return doc['metrics']


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``report BAG [--out DIR] [--t-start S] [--t-end S]``."""
    parser.add_argument('bag', type=Path, help='bag directory (or .mcap/.db3 file)')
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='output directory (default: <bag>_report next to the bag)')
    parser.add_argument('--t-start', type=float, default=None, metavar='S',
                        help='start of the metrics window [s] (default: the window that '
                             '`experiment` stored in the bag, else 0)')
    parser.add_argument('--t-end', type=float, default=None, metavar='S',
                        help='end of the metrics window [s], included, after --t-start and '
                             'within the bag: leaves out the tail of a recording, e.g. after '
                             'the controller stopped (default: the end of the bag)')
    add_force_argument(parser)


def run_report(args: argparse.Namespace) -> int:
    """Run ``report`` from parsed arguments: print the metrics table.

    Returns:
        0 on success, 2 (argparse's code for a usage error) when the bag cannot be read, the
        window does not fit it or an earlier report is in the way without ``--force``
        (message on stderr).
    """
    out = default_report_dir(args.bag) if args.out is None else args.out
    try:
        claim(out, REPORT_OUTPUTS, getattr(args, 'force', False))
        metrics = report(args.bag, out, args.t_start, getattr(args, 't_end', None))
    except (BagError, WindowError, OutputExistsError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    print(format_table(metrics))
    print(f'wrote {out / METRICS_FILE} and {out / FIGURE_FILE}')
    return 0
