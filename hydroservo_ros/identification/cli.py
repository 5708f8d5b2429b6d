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

"""CLI of ``python -m hydroservo_ros identify``: fit the bench model to recorded bags.

Writes the identified bench (a complete ``plant_sim`` parameter file), a JSON report and a
figure of measured against simulated position and chamber pressures; prints the estimates with
their 95 % confidence intervals, the strongly correlated pairs and the NRMSE per channel.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Sequence

from hydroservo_ros.claim import add_force_argument, claim_file, OutputExistsError
from hydroservo_ros.experiment.bag import BagError, read_bag
from hydroservo_ros.identification.fit import (CHANNELS, DEFAULT_FIT, format_report, GROUPS,
                                               identify, judge, PARAMETERS, PASS_MARGIN,
                                               PASS_NRMSE, Recording, Result, score, simulate)
from hydroservo_ros.model.parameters import BenchParams, load_bench
from hydroservo_ros.params import ParameterError, to_commented_yaml
import numpy as np

_UNITS = ((1e3, 'position [mm]'), (1e-5, 'P1 [bar abs]'), (1e-5, 'P2 [bar abs]'))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``identify``."""
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG',
                        help='bags with the bench topics (experiment, recorder or ros2 bag)')
    parser.add_argument('--out', type=Path, default=Path('identified.yaml'),
                        help='identified bench file (default: %(default)s)')
    parser.add_argument('--bench', type=Path, default=None,
                        help='start bench: every value not fitted, and the start of the '
                             'fitted ones (default: the shipped config/bench.yaml)')
    parser.add_argument('--axis', choices=('compression', 'traction'), default=None,
                        help='identified axis (default: compression if recorded, else the '
                             "bag's first axis)")
    parser.add_argument('--fit', default=','.join(DEFAULT_FIT),
                        help=f'groups ({", ".join(GROUPS)}) and/or parameters '
                             f'({", ".join(PARAMETERS)}), comma separated '
                             '(default: %(default)s)')
    parser.add_argument('--horizon', type=float, default=1.0,
                        help='segment length of the output-error fit: every segment starts '
                             'from the measured state [s] (default: %(default)s)')
    parser.add_argument('--validate', type=Path, action='append', default=[], metavar='BAG',
                        help='score the identified bench on this bag, not used by the fit '
                             '(repeatable)')
    parser.add_argument('--pass-nrmse', type=float, default=PASS_NRMSE,
                        help='verdict with --validate: PASS when the free-run NRMSE of '
                             'every channel of every held-out bag is at most this, and the '
                             f"position's at most {PASS_MARGIN:g} x the start bench's "
                             '(default: %(default)s)')
    parser.add_argument('--max-ci', type=float, default=0.1,
                        help='not identifiable when the 95 %% interval exceeds +- this fraction '
                             'of the estimate (default: %(default)s)')
    parser.add_argument('--max-nfev', type=int, default=60,
                        help='most function evaluations of the optimiser (default: %(default)s)')
    parser.add_argument('--t-start', type=float, default=0.0,
                        help='ignore the recordings before this time [s] (default: %(default)s)')
    parser.add_argument('--figure', type=Path, default=None,
                        help='figure path (default: --out with .png)')
    parser.add_argument('--report', type=Path, default=None,
                        help='JSON report path (default: --out with .json)')
    add_force_argument(parser)


def load_recordings(paths: Sequence[Path], axis: str | None,
                    t_start: float = 0.0) -> tuple[str, list[Recording]]:
    """Read the recordings of ``axis`` (None: compression if present, else the first axis).

    Raises:
        BagError: unreadable bag, or a bag without the axis.
        ValueError: a recording without usable samples.
    """
    recordings = []
    for path in paths:
        record = read_bag(path)
        if axis is None:
            axis = 'compression' if 'compression' in record.axes else next(iter(record.axes))
        if axis not in record.axes:
            raise BagError(f'{path}: no {axis} axis (axes: {", ".join(record.axes)})')
        rec = Recording.from_axis_record(record.axes[axis], str(path))
        recordings.append(rec.keep(rec.t >= t_start))
    assert axis is not None
    return axis, recordings


def bench_header(result: Result, bags: Sequence[Path]) -> str:
    """Return the comment at the top of an identified bench file."""
    fitted = ', '.join(f'{e.name} = {e.value:.4g}' for e in result.estimates if e.identified)
    kept = ', '.join(e.name for e in result.estimates if not e.identified) or 'none'
    lines = ['Bench parameters identified by: python -m hydroservo_ros identify',
             f'from: {" ".join(str(b) for b in bags)} (axis {result.axis})',
             f'identified: {fitted or "none"}',
             f'not identifiable (start values kept): {kept}',
             *([f'supply from the recorded /pump/pressure (mean {result.supply["relative"]:+.2%} '
                f'from the start bench): {result.supply["written"]}'] if result.supply else []),
             'Everything else is the start bench. plant_sim reads this file:',
             '  ros2 run hydroservo_ros plant_sim --ros-args --params-file THIS_FILE',
             'and so does: python -m hydroservo_ros experiment --bench THIS_FILE']
    return '\n'.join(lines)


def write_bench(bench: BenchParams, path: Path, header: str) -> Path:
    """Write ``bench`` as a plant_sim parameter file and check that it loads back."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(to_commented_yaml(bench, 'plant_sim', header))
    load_bench(path)
    return path


def plot_fit(bench: BenchParams, start: BenchParams | None, axis: str,
             recordings: Sequence[tuple[str, Recording]], horizon: float,
             path: Path) -> Path:
    """Figure: measured against simulated position and pressures, one column per recording."""
    from hydroservo_ros.analysis.plots import _new_figure, _save

    fig = _new_figure((6.4 * len(recordings), 8.0))
    grid = fig.subplots(3, len(recordings), squeeze=False, sharex='col')
    for col, (title, rec) in enumerate(recordings):
        sim, mask = simulate(bench, axis, rec, horizon)
        sim[~mask] = np.nan
        other = None
        if start is not None:
            other, omask = simulate(start, axis, rec, horizon)
            other[~omask] = np.nan
        scores = score(bench, axis, rec, horizon)
        for i, (factor, label) in enumerate(_UNITS):
            ax = grid[i, col]
            ax.plot(rec.t, rec.y[:, i] * factor, color='0.3', lw=1.0, label='measured')
            if other is not None:
                ax.plot(rec.t, other[:, i] * factor, color='tab:orange', lw=0.7, alpha=0.8,
                        label='start bench')
            ax.plot(rec.t, sim[:, i] * factor, color='tab:blue', lw=0.8, ls='--',
                    label=f'identified (NRMSE {100 * scores[CHANNELS[i]]:.2f} %)')
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=7, loc='upper right')
        grid[0, col].set_title(title, fontsize=9)
        grid[-1, col].set_xlabel('time [s]')
    return _save(fig, path)


def _short(path: Path | str) -> str:
    text = str(path)
    return text if len(text) <= 50 else '...' + text[-47:]


def run(args: argparse.Namespace) -> int:
    """Identify, write the bench file, report and figure; returns the exit code."""
    try:
        report = args.report or args.out.with_suffix('.json')
        figure_path = args.figure or args.out.with_suffix('.png')
        for path in (args.out, report, figure_path):
            claim_file(path, args.force)
        start = load_bench(args.bench)
        axis, recordings = load_recordings(args.bags, args.axis, args.t_start)
        _, held_out = (load_recordings(args.validate, axis, args.t_start) if args.validate
                       else (axis, []))
        if not (args.horizon > 0.0 and math.isfinite(args.horizon)):
            raise ValueError(f'--horizon = {args.horizon!r} must be a positive number [s]')
        if not (args.pass_nrmse > 0.0 and math.isfinite(args.pass_nrmse)):
            raise ValueError(f'--pass-nrmse = {args.pass_nrmse!r} must be a positive number')
        result = identify(start, axis, recordings, args.fit, horizon=args.horizon,
                          max_ci=args.max_ci, max_nfev=args.max_nfev)
        for title, horizon in ((f'segments of {args.horizon:g} s', args.horizon),
                               ('free run', math.inf)):
            if held_out:
                result.validation[title] = {
                    'identified': {r.name: score(result.bench, axis, r, horizon)
                                   for r in held_out},
                    'start': {r.name: score(start, axis, r, horizon) for r in held_out}}
        if held_out:
            result.verdict = judge(result, held_out, args.pass_nrmse)
        out = write_bench(result.bench, args.out, bench_header(result, args.bags))
        report.write_text(json.dumps({'bags': [str(b) for b in args.bags],
                                      'validation_bags': [str(b) for b in args.validate],
                                      'fit': args.fit, **result.to_dict()}, indent=2))
        figure = plot_fit(result.bench, start, axis,
                          [(f'fit: {_short(r.name)}', r) for r in recordings[:1]]
                          + [(f'validation: {_short(r.name)}', r) for r in held_out[:1]],
                          args.horizon, figure_path)
    except (ParameterError, BagError, OutputExistsError, ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(f'{format_report(result)}\nbench: {out}\nreport: {report}\nfigure: {figure}')
    if result.verdict is not None:
        print(result.verdict.line().splitlines()[0])
        if not result.verdict.passed:
            print(f'warning: the identified bench does not reproduce the held-out bags; '
                  f'{result.verdict.line().splitlines()[1]}', file=sys.stderr)
            return 1
    return 0


__all__ = ['add_arguments', 'bench_header', 'load_recordings', 'plot_fit', 'run',
           'write_bench']
