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

"""The paper's controller comparison (section 5) on the simulated bench, and the ``compare`` CLI.

Runs the four controllers of the catalog (linear, smc, smc_ff, smc_ff_sigmoid) on three
references of the compression axis (282 kg, the paper's experiments) and writes::

    OUT/compare.md                 table of metrics beside the paper's numbers
    OUT/compare.json               the same, every metric, machine-readable
    OUT/summary_<profile>.png      error and valve command of the four controllers
    OUT/runs/<profile>_<controller>/bag/, metrics.json, run.png
                                   one run: rosbag2 bag, metrics, figure in the style of
                                   the paper's Figures 4-9 (position and reference, error,
                                   valve command, pressures)

References (:func:`paper_profiles`): a 50 mm step from mid-stroke at t = 1 s, a sine of
50 mm amplitude at 0.2 Hz around mid-stroke from t = 1 s, and a 50 mm trapezoid (1 s ramps,
2 s holds) from t = 1 s; 20 s each. The sine's metrics start after its first period
(t >= 6 s), as the paper reports the error "after the initial peak"; the step's and the
trapezoid's start at t = 0 (the reference starts at rest where the load is).

Metrics come from :func:`hydroservo_ros.analysis.metrics.axis_metrics`. One is added here:
``static_offset_m``, |mean(e)| over the same steady window as ``steady_state_error_m``
(mean |e|); the two differ when the position chatters around the set-point (classic SMC),
and the paper's "zero static error" refers to the former.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
import sys
import time
from typing import Any, Callable, Mapping

from hydroservo_ros.claim import add_force_argument, claim, OutputExistsError
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.options import positive_seconds
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
from hydroservo_ros.experiment.runner import run_experiment
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.progress import compile_note, note, Progress
import numpy as np

CONTROLLERS: tuple[str, ...] = ('linear', 'smc', 'smc_ff', 'smc_ff_sigmoid')
#: Also accepted by --controllers: the laws beyond the paper (its section 6).
EXTRA_CONTROLLERS: tuple[str, ...] = ('smc_st', 'linear_adaptive', 'smc_adaptive',
                                      'smc_ff_adaptive', 'smc_ff_sigmoid_adaptive')
PROFILE_NAMES: tuple[str, ...] = ('sine', 'step', 'trapezoid')
DEFAULT_DURATION = 20.0
DEFAULT_AXIS = 'compression'

#: What the paper measured on its rig (section 5), by (profile, controller).
PAPER: dict[tuple[str, str], dict[str, Any]] = {
    ('sine', 'linear'): {'max_abs_error_mm': 13.4,
                         'note': 'largest where the speed changes sign (Fig. 5)'},
    ('sine', 'smc_ff'): {'max_abs_error_mm': 3.3,
                         'note': 'after the initial peak; chattering still visible (Fig. 7)'},
    ('sine', 'smc_ff_sigmoid'): {'max_abs_error_mm': 6.4, 'note': 'smooth command (Fig. 9)'},
    ('step', 'linear'): {'overshoot_percent': 0.0,
                         'note': 'no chattering, converges without oscillating (Fig. 4)'},
    ('step', 'smc'): {'static_error_mm': 0.0,
                      'note': 'chatters at high frequency on the sliding surface (Fig. 6)'},
    ('trapezoid', 'smc_ff_sigmoid'): {'note': 'good tracking, smooth command (Fig. 8)'},
}


@dataclasses.dataclass(frozen=True)
class Case:
    """One reference of the comparison.

    Attributes:
        profile: The reference profile.
        t_start: Start of the metrics window [s].
    """

    profile: ProfileParams
    t_start: float


@dataclasses.dataclass
class CaseResult:
    """One simulated run of the comparison."""

    profile: str
    controller: str
    record: RunRecord
    metrics: dict[str, float]

    @property
    def axis(self) -> AxisRecord:
        """The record of the compared axis."""
        return next(iter(self.record.axes.values()))


def paper_profiles(bench: BenchParams, axis: str = DEFAULT_AXIS) -> dict[str, Case]:
    """Return the comparison's references, around mid-stroke of ``axis``."""
    mid = 0.5 * bench.axis(axis).cylinder.stroke
    sine = ProfileParams(kind='sine', amplitude=0.05, offset=mid, frequency=0.2,
                         start_delay=1.0)
    return {
        'sine': Case(sine, sine.start_delay + 1.0 / sine.frequency),
        'step': Case(ProfileParams(kind='step', amplitude=0.05, offset=mid, start_delay=1.0),
                     0.0),
        'trapezoid': Case(ProfileParams(kind='trapezoid', amplitude=0.05, offset=mid,
                                        ramp_time=1.0, hold_time=2.0, start_delay=1.0), 0.0),
    }


def static_offset(rec: AxisRecord, window_start: float) -> float:
    """|mean(e)| [m] over t >= ``window_start``: the error averaged over any chattering."""
    sel = (rec.t >= window_start) & np.isfinite(rec.error)
    return float(abs(np.mean(rec.error[sel]))) if sel.any() else math.nan


def run_case(bench: BenchParams, controller: str, case: Case, axis: str = DEFAULT_AXIS,
             duration: float = DEFAULT_DURATION, control_period: float = 1e-3,
             config_path: Path | None = None, label: str | None = None) -> CaseResult:
    """Simulate one controller on one reference and compute its metrics.

    Args:
        bench: Bench parameters.
        controller: Catalog name.
        case: Reference and metrics window.
        axis: Axis to simulate.
        duration: Length of the run [s].
        control_period: Control period [s].
        config_path: Controller parameter file (None: the shipped one).
        label: Name of the reference in the results (None: the profile kind).
    """
    from hydroservo_ros.analysis.metrics import axis_metrics

    ctrl = make_controller(controller, bench, axis, config_path, control_period)
    record = run_experiment(bench, {axis: ctrl}, case.profile, duration, control_period)
    rec = record.axes[axis]
    rec.controller = controller
    metrics = axis_metrics(rec, case.t_start)
    metrics['static_offset_m'] = static_offset(rec, metrics['steady_window_start_s'])
    return CaseResult(label or case.profile.kind, controller, record, metrics)


def run_comparison(bench: BenchParams, axis: str = DEFAULT_AXIS,
                   duration: float = DEFAULT_DURATION, control_period: float = 1e-3,
                   controllers: tuple[str, ...] = CONTROLLERS,
                   profiles: tuple[str, ...] = PROFILE_NAMES,
                   configs: Mapping[str, Path | None] | None = None,
                   progress: Callable[[int], None] | None = None) -> list[CaseResult]:
    """Run every controller on every reference.

    Args:
        bench: Bench parameters.
        axis: Axis to simulate.
        duration: Length of each run [s].
        control_period: Control period [s].
        controllers: Catalog names.
        profiles: Names of :func:`paper_profiles`.
        configs: Controller parameter file per name (None or missing: the shipped file).
        progress: Called with the number of runs done after each one, or None.
    """
    cases = paper_profiles(bench, axis)
    results = []
    for prof in profiles:
        for name in controllers:
            results.append(run_case(bench, name, cases[prof], axis, duration,
                                    control_period, (configs or {}).get(name), prof))
            if progress is not None:
                progress(len(results))
    return results


_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ('max_abs_error_m', 'max abs e [mm]', 1e3, '.2f'),
    ('rms_error_m', 'RMS e [mm]', 1e3, '.2f'),
    ('steady_state_error_m', 'steady mean abs e [mm]', 1e3, '.3f'),
    ('static_offset_m', 'static offset abs mean e [mm]', 1e3, '.3f'),
    ('overshoot_percent', 'overshoot [%]', 1.0, '.2f'),
    ('settling_time_s', 'settling 2 mm [s]', 1.0, '.2f'),
    ('chattering_tv_per_s', 'TV(u) [1/s]', 1.0, '.2f'),
    ('sign_changes_per_s', 'sign changes [1/s]', 1.0, '.1f'),
)


def _cell(value: Any, scale: float, fmt: str) -> str:
    if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
        return '-'
    return format(value * scale, fmt)


def _paper_cell(profile: str, controller: str) -> str:
    paper = PAPER.get((profile, controller))
    if not paper:
        return '-'
    parts = []
    if 'max_abs_error_mm' in paper:
        parts.append(f"max abs e {paper['max_abs_error_mm']:g} mm")
    if 'static_error_mm' in paper:
        parts.append('zero static error')
    if 'overshoot_percent' in paper:
        parts.append('no overshoot')
    parts.append(paper['note'])
    return '; '.join(parts)


def markdown_table(results: list[CaseResult]) -> str:
    """Markdown table of the comparison, with the paper's numbers in the last column."""
    header = ['reference', 'controller'] + [c[1] for c in _COLUMNS] + ['paper (rig)']
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for r in results:
        cells = [r.profile, r.controller]
        cells += [_cell(r.metrics.get(key), scale, fmt) for key, _, scale, fmt in _COLUMNS]
        cells.append(_paper_cell(r.profile, r.controller))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def results_document(results: list[CaseResult], bench_source: str, duration: float,
                     control_period: float) -> dict[str, Any]:
    """JSON document of the comparison (metrics, windows, controller parameters, paper)."""
    runs = []
    for r in results:
        cfg = r.record.config.get('controllers', {})
        runs.append({
            'profile': r.profile, 'controller': r.controller, 'metrics': r.metrics,
            'reference': r.record.config.get('profiles', {}),
            'controller_params': next(iter(cfg.values()), {}).get('params', {}),
            'paper': PAPER.get((r.profile, r.controller)),
        })
    return {'bench': bench_source, 'duration_s': duration, 'control_period_s': control_period,
            'runs': runs}


#: What ``compare`` writes into its output directory (:mod:`hydroservo_ros.claim`).
OUTPUTS = ('compare.md', 'compare.json', 'summary_*.png', 'runs')


def write_results(results: list[CaseResult], out_dir: Path, bags: bool = True,
                  bench_source: str = 'config/bench.yaml', duration: float = DEFAULT_DURATION,
                  control_period: float = 1e-3,
                  progress: Callable[[int], None] | None = None) -> dict[str, Path]:
    """Write the table, the JSON, the summary figures and one directory per run.

    ``progress`` is called with the count of runs and summary figures written so far.

    Raises:
        hydroservo_ros.experiment.bag.BagError: a run's bag directory exists already.
    """
    from hydroservo_ros.analysis.metrics import jsonable
    from hydroservo_ros.analysis.plots import plot_comparison, plot_run
    from hydroservo_ros.experiment.outputs import (FIGURE_FILE, METRICS_FILE,
                                                   metrics_document, write_outputs)

    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for r in results:
        run_dir = out_dir / 'runs' / f'{r.profile}_{r.controller}'
        t_start = r.metrics['t_start_s']
        title = f'{r.controller} on the {r.profile} reference ({r.axis.name} axis)'
        if bags:
            write_outputs(r.record, run_dir, t_start=t_start)
            plot_run(r.record, run_dir / FIGURE_FILE, title=title, window=(t_start, None))
        else:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / METRICS_FILE).write_text(json.dumps(
                jsonable(metrics_document(r.record, t_start)), indent=2) + '\n')
            plot_run(r.record, run_dir / FIGURE_FILE, title=title, window=(t_start, None))
        written[f'run:{r.profile}_{r.controller}'] = run_dir
        if progress is not None:
            progress(len(written))
    for prof in dict.fromkeys(r.profile for r in results):
        recs = {r.controller: r.axis for r in results if r.profile == prof}
        t_start = next(r.metrics['t_start_s'] for r in results if r.profile == prof)
        path = out_dir / f'summary_{prof}.png'
        plot_comparison(recs, path, title=f'{prof} reference: tracking error and valve command',
                        t_start=t_start, zoom_after=duration / 2 if prof == 'step' else None)
        written[f'summary:{prof}'] = path
        if progress is not None:
            progress(len(written))
    md = out_dir / 'compare.md'
    md.write_text('# Controller comparison on the simulated bench\n\n'
                  f'Bench: {bench_source}; {duration:g} s runs at a {control_period * 1e3:g} ms '
                  'control period; metrics windows: sine from t = 6 s (after the first '
                  'period), step and trapezoid from t = 0.\n\n' + markdown_table(results) + '\n')
    written['markdown'] = md
    js = out_dir / 'compare.json'
    js.write_text(json.dumps(jsonable(results_document(results, bench_source, duration,
                                                       control_period)), indent=2) + '\n')
    written['json'] = js
    return written


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``compare``."""
    parser.add_argument('--out', type=Path, default=Path('results'),
                        help='output directory (default: results/)')
    parser.add_argument('--bench', type=Path, default=None, metavar='YAML',
                        help='bench parameter file (default: config/bench.yaml)')
    parser.add_argument('--axis', default=DEFAULT_AXIS, choices=('compression', 'traction'),
                        help="simulated cylinder (default: %(default)s, the paper's 282 kg "
                             'compression load)')
    parser.add_argument('--duration', type=positive_seconds, default=DEFAULT_DURATION,
                        metavar='S', help=f'length of each run [s] (default: '
                                          f'{DEFAULT_DURATION:g})')
    parser.add_argument('--control-period', type=positive_seconds, default=1e-3, metavar='S',
                        help='control period of every law [s] (default: %(default)g, the '
                             "bench's 1 kHz)")
    parser.add_argument('--controllers', nargs='+', default=list(CONTROLLERS),
                        choices=CONTROLLERS + EXTRA_CONTROLLERS, metavar='NAME',
                        help='catalog names compared, from: '
                             f'{", ".join(CONTROLLERS + EXTRA_CONTROLLERS)} (default: the '
                             f"paper's {', '.join(CONTROLLERS)})")
    parser.add_argument('--profiles', nargs='+', default=list(PROFILE_NAMES),
                        choices=PROFILE_NAMES, metavar='NAME',
                        help=f'references, from: {", ".join(PROFILE_NAMES)} (default: all)')
    parser.add_argument('--linear-config', type=Path, default=None, metavar='YAML',
                        help='linear controller file (default: config/linear_controller.yaml)')
    parser.add_argument('--smc-config', type=Path, default=None, metavar='YAML',
                        help='SMC file (default: config/smc_controller.yaml)')
    parser.add_argument('--no-bags', action='store_true',
                        help='skip the bags (figures, metrics and tables only)')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar or notes on stderr')
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``compare``; returns the exit code."""
    from hydroservo_ros.control.linearization import load_bench_or_default
    from hydroservo_ros.experiment.bag import BagError

    started = time.time()
    try:
        claim(args.out, OUTPUTS, args.force)
        bench = load_bench_or_default(args.bench)
        configs = {'linear': args.linear_config, 'smc': args.smc_config,
                   'smc_ff': args.smc_config, 'smc_ff_sigmoid': args.smc_config,
                   'smc_st': args.smc_config, 'linear_adaptive': args.linear_config,
                   'smc_adaptive': args.smc_config, 'smc_ff_adaptive': args.smc_config,
                   'smc_ff_sigmoid_adaptive': args.smc_config}
        shown = not args.no_progress
        compile_note('closed_loop', shown)
        progress = Progress(len(args.controllers) * len(args.profiles), 'compare', shown)
        try:
            results = run_comparison(bench, args.axis, args.duration, args.control_period,
                                     tuple(args.controllers), tuple(args.profiles), configs,
                                     progress)
        finally:
            progress.close()
        note(f'writing {"bags, " if not args.no_bags else ""}figures and tables to '
             f'{args.out}', shown)
        writing = Progress(len(results) + len(set(args.profiles)), 'compare: writing', shown,
                           'figure')
        try:
            write_results(results, args.out, not args.no_bags,
                          str(args.bench or 'config/bench.yaml'), args.duration,
                          args.control_period, writing)
        finally:
            writing.close()
    except (ValueError, BagError, OutputExistsError) as exc:
        print(f'compare: {exc}', file=sys.stderr)
        return 2
    print(markdown_table(results))
    print(f'wrote {args.out}/compare.md, compare.json, summary_*.png and runs/ '
          f'({time.time() - started:.1f} s)')
    return 0
