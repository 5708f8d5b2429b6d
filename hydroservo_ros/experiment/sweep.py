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

"""``python -m hydroservo_ros sweep``: Monte Carlo robustness sweep under parametric uncertainty.

Draws N variants of the bench (:mod:`hydroservo_ros.experiment.uncertainty`: ``--vary
mass=20% beta=30% leakage=x10 ...``, uniform by default, ``--distribution normal``), runs
every controller given on the nominal bench and on every variant with the batch simulator
(:mod:`hydroservo_ros.experiment.batch`, all cores, a progress bar), and writes::

    OUT/sweep.md                 per controller: nominal, median, p95 and worst of max |e|,
                                 RMS e, chattering (total variation of the command per
                                 second) and steady-state mean |e| over the variants, and the
                                 worst variant
    OUT/sweep.json               the same plus every variant's factors and metrics
    OUT/sweep.png                box (or violin) plot of the four distributions
    OUT/worst_<controller>.yaml  the worst variant (largest max |e|) as a complete bench file
                                 (plant_sim: ros__parameters:), replayed with
                                 ``python -m hydroservo_ros experiment --bench <file>``

Seeded sweeps are reproducible (same seed and specifications, same variants, same results,
whatever the number of threads). The metrics window starts, as in ``experiment``, after the
first sine period (t >= 6 s for the default sine) unless ``--t-start`` says otherwise.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
from dataclasses import dataclass
from datetime import datetime
import json
import math
from pathlib import Path
import shlex
import sys
import textwrap
from typing import Any, Callable, Mapping

from hydroservo_ros.claim import add_force_argument, claim, OutputExistsError
from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.registry import best, entries, make_controller
from hydroservo_ros.experiment.batch import BatchResult, run_batch
from hydroservo_ros.experiment.distributed import (add_cluster_arguments, ClusterError,
                                                   executor_from_args)
from hydroservo_ros.experiment.options import (add_profile_arguments, profile_from_args,
                                               profile_options, window_start)
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.uncertainty import (DEFAULT_UNCERTAINTY, DISTRIBUTIONS, generate,
                                                   GROUP_HELP, parse_specs, VariantSet)
from hydroservo_ros.model.parameters import BenchParams, load_bench, NODE_NAME
from hydroservo_ros.params import flatten, ParameterError, to_commented_yaml
from hydroservo_ros.progress import compile_note, Progress
import numpy as np

#: Metrics summarized by the table and the figure: key, label, display scale.
SUMMARY_METRICS: tuple[tuple[str, str, float], ...] = (
    ('max_abs_error_m', 'max |e| [mm]', 1e3),
    ('rms_error_m', 'RMS e [mm]', 1e3),
    ('chattering_tv_per_s', 'chattering TV(u) [1/s]', 1.0),
    ('steady_state_error_m', 'steady-state mean |e| [mm]', 1e3),
)
#: Statistics over the variants, in table order.
STATISTICS = ('nominal', 'median', 'p95', 'worst')


# --- shared options (sweep and tune) -------------------------------------------------------

def add_controller_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --linear-config and --smc-config (as ``compare``)."""
    parser.add_argument('--linear-config', type=Path, default=None, metavar='YAML',
                        help='linear controller file (default: config/linear_controller.yaml)')
    parser.add_argument('--smc-config', type=Path, default=None, metavar='YAML',
                        help='SMC file for smc, smc_ff, smc_ff_sigmoid (default: '
                             'config/smc_controller.yaml)')


def controller_config(args: argparse.Namespace, name: str) -> Path | None:
    """Return the parameter file given for controller ``name`` (None: the shipped one)."""
    if name.startswith('linear'):
        return args.linear_config
    if name.startswith('smc'):
        return args.smc_config
    return None


def build_controller(name: str, bench: BenchParams, axis: str, path: Path | None,
                     period: float) -> KernelController:
    """Build a compiled controller by catalog name.

    Raises:
        ValueError: unknown name, or a controller without a compiled law.
    """
    ctrl = make_controller(name, bench, axis, path, period)
    if not isinstance(ctrl, KernelController):
        raise ValueError(f'controller {name!r} has no compiled law; the batch simulator '
                         'needs one')
    ctrl.name = name
    return ctrl


# --- the sweep -----------------------------------------------------------------------------

@dataclass
class SweepResult:
    """A finished sweep.

    Attributes:
        variants: The bench variants.
        controllers: Controller names, in order.
        nominal: Controller -> metric -> value on the nominal bench.
        metrics: Controller -> metric -> (N,) values on the variants.
        profile: Reference profile.
        duration: Length of each run [s].
        control_period: Control period [s].
        t_start: Start of the metrics window [s].
        wall_s: Wall time of the simulations [s].
        threads: Worker threads.
        batch: The raw batch (nominal and variant rows of every controller).
    """

    variants: VariantSet
    controllers: list[str]
    nominal: dict[str, dict[str, float]]
    metrics: dict[str, dict[str, np.ndarray]]
    profile: ProfileParams
    duration: float
    control_period: float
    t_start: float
    wall_s: float
    threads: int
    batch: BatchResult

    @property
    def runs(self) -> int:
        """Return how many runs were simulated, the nominal ones included."""
        return len(self.batch)

    @property
    def real_time_factor(self) -> float:
        """Return the aggregate real-time factor: simulated seconds per wall second."""
        return self.batch.simulated_s / self.wall_s if self.wall_s > 0 else math.inf

    def worst_variant(self, controller: str, metric: str = 'max_abs_error_m') -> int:
        """Return the worst variant of ``controller`` (largest ``metric``, NaN worst)."""
        values = self.metrics[controller][metric]
        return int(np.argmax(np.where(np.isfinite(values), values, np.inf)))


def run_sweep(variants: VariantSet, controllers: Mapping[str, KernelController],
              profile: ProfileParams, duration: float, control_period: float = 1e-3,
              t_start: float = 0.0, threads: int | None = None,
              progress: Any = None, bounds: bool = False, settle: float = 0.5,
              executor: Any = None) -> SweepResult:
    """Run every controller on the nominal bench and on every variant.

    Args:
        variants: Bench variants (:func:`~hydroservo_ros.experiment.uncertainty.generate`).
        controllers: Compiled controllers by name.
        profile: Reference profile.
        duration: Length of each run [s].
        control_period: Control period [s].
        t_start: Start of the metrics window [s].
        threads: Worker threads (None: all cores).
        progress: Progress callback (rows done), or None.
        bounds: Also compute the sliding-mode bound statistics of every run.
        settle: Transient length after reference jumps for the bound statistics [s].
        executor: A :class:`~hydroservo_ros.experiment.distributed.DaskExecutor` (entered)
            to run the batch on a Dask cluster, or None for this machine's threads.
    """
    names = list(controllers)
    per = len(variants) + 1
    if executor is not None:
        from hydroservo_ros.experiment.distributed import BatchSpec, BenchSource

        spec = BatchSpec(profile, duration, control_period, variants.axis, t_start, bounds,
                         settle)
        batch = executor.run_batch(BenchSource.of(variants), [controllers[n] for n in names],
                                   spec, progress)
    else:
        # Load (or compile) the kernels first, so the wall time measures the simulations.
        run_batch(variants.base, list(controllers.values()), profile, 2 * control_period,
                  control_period, variants.axis, threads=threads)
        benches = [variants.base] + list(variants.benches)
        rows_bench = benches * len(names)
        rows_ctrl = [controllers[n] for n in names for _ in range(per)]
        batch = run_batch(rows_bench, rows_ctrl, profile, duration, control_period,
                          variants.axis, t_start, bounds=bounds, settle=settle,
                          threads=threads, progress=progress)
    nominal, metrics = {}, {}
    for j, name in enumerate(names):
        rows = slice(j * per, (j + 1) * per)
        block = {k: v[rows] for k, v in batch.metrics.items()}
        nominal[name] = {k: float(v[0]) for k, v in block.items()}
        metrics[name] = {k: v[1:].copy() for k, v in block.items()}
    return SweepResult(variants, names, nominal, metrics, profile, duration, control_period,
                       batch.t_start, batch.wall_s, batch.threads, batch)


def statistics(values: np.ndarray) -> dict[str, float]:
    """Return the median, 95th percentile and worst (largest) of ``values`` (NaN is worst)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {'median': math.nan, 'p95': math.nan, 'worst': math.nan, 'failed': values.size}
    failed = int(values.size - finite.size)
    return {'median': float(np.median(finite)), 'p95': float(np.percentile(finite, 95)),
            'worst': math.inf if failed else float(finite.max()), 'failed': failed}


def summary(result: SweepResult) -> dict[str, dict[str, dict[str, float]]]:
    """Return the statistics by controller and metric: nominal, median, p95, worst, failed."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in result.controllers:
        out[name] = {}
        for key, _, _ in SUMMARY_METRICS:
            stats = statistics(result.metrics[name][key])
            out[name][key] = {'nominal': result.nominal[name][key], **stats}
    return out


def _fmt(value: float, scale: float) -> str:
    if value is None or not math.isfinite(value):
        return '-' if value is None or math.isnan(value) else 'inf'
    return f'{value * scale:.4g}'


def md_cell(text: str) -> str:
    """Escape a Markdown table cell: a bare ``|`` (as in ``max |e|``) would split it."""
    return text.replace('|', '\\|')


def markdown_table(result: SweepResult) -> str:
    """Markdown table: one row per controller and metric, the statistics as columns."""
    stats = summary(result)
    lines = ['| controller | metric | ' + ' | '.join(STATISTICS) + ' |',
             '|---|---|' + '---:|' * len(STATISTICS)]
    for name in result.controllers:
        for key, label, scale in SUMMARY_METRICS:
            s = stats[name][key]
            lines.append(f'| {md_cell(name)} | {md_cell(label)} | '
                         + ' | '.join(_fmt(s[k], scale) for k in STATISTICS) + ' |')
    return '\n'.join(lines)


def _spec_lines(variants: VariantSet) -> list[str]:
    lines = []
    for s in variants.specs:
        lo, hi = s.factor_range()
        fields = ', '.join(s.fields)
        clipped = sum(variants.clipped.get(f, 0) for f in s.fields)
        extra = f'; {clipped} values clipped to the allowed range' if clipped else ''
        lines.append(f'* `{s.text}`: factor in [{lo:.4g}, {hi:.4g}] on {fields}{extra}')
    return lines or ['* none (zero variation: every variant is the nominal bench)']


def markdown_document(result: SweepResult, command: str = '') -> str:
    """Return the text of sweep.md."""
    v = result.variants
    lines = [
        '# Robustness sweep',
        '',
        f'{len(v)} bench variants (seed {v.seed}) of the {v.axis} axis, {result.profile.kind} '
        f'reference, {result.duration:g} s runs at a {result.control_period * 1e3:g} ms control '
        f'period, metrics from t = {result.t_start:g} s. Chattering is the total variation of '
        'the valve command per second, sum |u[k+1] - u[k]| / duration [1/s]. p95 is the 95th '
        'percentile over the variants, worst their maximum; nominal is the unperturbed bench.',
        '',
        'Uncertainty:',
        '',
        *_spec_lines(v),
        '',
        markdown_table(result),
        '',
        f'{result.runs} runs in {result.wall_s:.1f} s on {result.threads} thread(s): aggregate '
        f'real-time factor {result.real_time_factor:.0f}.',
        '',
        '## Worst variants (largest max |e|)',
        '',
    ]
    for name in result.controllers:
        i = result.worst_variant(name)
        m = result.metrics[name]
        desc = v.describe(i)
        factors = ', '.join(f'{k} x{f:.4g}' for k, f in desc['factors'].items()) or 'none'
        lines.append(f'* {name}: variant {i}, max |e| = '
                     f'{_fmt(m["max_abs_error_m"][i], 1e3)} mm, RMS e = '
                     f'{_fmt(m["rms_error_m"][i], 1e3)} mm (factors: {factors}); '
                     f'`worst_{name}.yaml`')
    faults = {n: int(np.nansum(result.metrics[n]['fault'])) for n in result.controllers}
    if any(faults.values()):
        lines += ['', 'Variants with a latched controller fault: '
                  + ', '.join(f'{n}: {c}' for n, c in faults.items())]
    if command:
        lines += ['', f'Command: `{command}`']
    return '\n'.join(lines) + '\n'


def json_document(result: SweepResult, command: str = '') -> dict[str, Any]:
    """Return the content of sweep.json (every variant's factors and metrics)."""
    v = result.variants
    return {
        'command': command,
        'axis': v.axis,
        'n': len(v),
        'seed': v.seed,
        'uncertainty': [{'spec': s.text, 'fields': list(s.fields),
                         'factor_range': list(s.factor_range())} for s in v.specs],
        'clipped': v.clipped,
        'profile': dataclasses.asdict(result.profile),
        'duration_s': result.duration,
        'control_period_s': result.control_period,
        't_start_s': result.t_start,
        'wall_s': result.wall_s,
        'threads': result.threads,
        'aggregate_real_time_factor': result.real_time_factor,
        'summary': summary(result),
        'nominal': result.nominal,
        'worst': {n: v.describe(result.worst_variant(n)) for n in result.controllers},
        'factors': {s.name: v.factors[:, j].tolist() for j, s in enumerate(v.specs)},
        'metrics': {n: {k: a.tolist() for k, a in m.items() if not np.isnan(a).all()}
                    for n, m in result.metrics.items()},
    }


def plot_distributions(result: SweepResult, path: str | Path, kind: str = 'box') -> Path:
    """Box (or violin) plot of each summary metric per controller; x marks the nominal bench."""
    from hydroservo_ros.analysis.plots import _new_figure, _save

    fig = _new_figure((3.2 * len(SUMMARY_METRICS), 4.2))
    names = result.controllers
    for col, (key, label, scale) in enumerate(SUMMARY_METRICS):
        ax = fig.add_subplot(1, len(SUMMARY_METRICS), col + 1)
        data = []
        for n in names:
            values = result.metrics[n][key] * scale
            values = values[np.isfinite(values)]
            data.append(values if values.size else np.array([np.nan]))
        pos = np.arange(1, len(names) + 1)
        if kind == 'violin' and all(d.size > 1 and np.ptp(d) > 0 for d in data):
            ax.violinplot(data, positions=pos, showmedians=True, showextrema=True)
        else:
            ax.boxplot(data, positions=pos, whis=(5, 95), showfliers=True,
                       flierprops={'markersize': 3})
        ax.plot(pos, [result.nominal[n][key] * scale for n in names], 'rx', ms=8,
                label='nominal bench')
        ax.set_xticks(pos)
        ax.set_xticklabels(names, rotation=20, fontsize=8)
        ax.set_title(label, fontsize=10)
        ax.grid(True, alpha=0.3)
        if col == 0:
            ax.legend(fontsize=8, loc='best')
    v = result.variants
    fig.suptitle(f'{len(v)} variants (seed {v.seed}), {result.profile.kind} reference; '
                 'whiskers 5-95 %', fontsize=10)
    return _save(fig, path)


def worst_yaml(result: SweepResult, controller: str, metric: str = 'max_abs_error_m') -> str:
    """Return the complete bench file of the worst variant of ``controller``, commented."""
    v = result.variants
    i = result.worst_variant(controller, metric)
    bench = v.benches[i]
    base = flatten(v.base)
    value = result.metrics[controller][metric][i]
    text = (f'Worst of {len(v)} bench variants for {controller}: {metric} = {value:.6g} '
            f'(nominal bench: {result.nominal[controller][metric]:.6g}), '
            f'{result.profile.kind} reference, metrics from t = {result.t_start:g} s. '
            f'Variant {i}, seed {v.seed}, uncertainty: '
            + (' '.join(s.text for s in v.specs) or 'none') + '. '
            'Generated by `python -m hydroservo_ros sweep`. Replay:')
    replay = (f'--controller {controller} --axes {v.axis} '
              + profile_options(result.profile, result.duration, result.control_period)
              + f' --t-start {result.t_start:g}')
    lines = textwrap.wrap(text, 94)
    lines.append(f'  python -m hydroservo_ros experiment --bench worst_{controller}.yaml \\')
    lines += [f'    {chunk} \\' for chunk in textwrap.wrap(replay, 88)]
    lines[-1] = lines[-1][:-2]
    lines.append('Varied parameters (nominal -> this variant):')
    lines += [f'  {f}: {base[f]:.12g} -> {float(vals[i]):.12g}' for f, vals in v.values.items()]
    return to_commented_yaml(bench, NODE_NAME, '\n'.join(lines))


#: What ``sweep`` writes into its output directory (:mod:`hydroservo_ros.claim`).
OUTPUTS = ('sweep.md', 'sweep.json', 'sweep.png', 'worst_*.yaml')


def write_outputs(result: SweepResult, out: Path, plot_kind: str = 'box',
                  command: str = '') -> dict[str, Path]:
    """Write sweep.md, sweep.json, sweep.png and worst_<controller>.yaml into ``out``."""
    from hydroservo_ros.analysis.metrics import jsonable

    out.mkdir(parents=True, exist_ok=True)
    paths = {'markdown': out / 'sweep.md', 'json': out / 'sweep.json',
             'figure': out / 'sweep.png'}
    paths['markdown'].write_text(markdown_document(result, command))
    paths['json'].write_text(json.dumps(jsonable(json_document(result, command)), indent=1,
                                        allow_nan=False) + '\n')
    plot_distributions(result, paths['figure'], plot_kind)
    for name in result.controllers:
        path = out / f'worst_{name}.yaml'
        path.write_text(worst_yaml(result, name))
        paths[f'worst:{name}'] = path
    return paths


# --- command line --------------------------------------------------------------------------

def variant_count(minimum: int = 1) -> Callable[[str], int]:
    """Return the argparse type of a variant count of at least ``minimum`` (checked first)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f'{value}: the number of variants must be at '
                                             f'least {minimum}')
        return value
    return parse


def add_uncertainty_arguments(parser: argparse.ArgumentParser, absent: str,
                              count: str = '--n', count_default: int = 100,
                              count_help: str = 'number of variants') -> None:
    """Add --vary, the variant count, --seed, --distribution and --threads.

    Args:
        parser: The command's parser.
        absent: What happens without --vary, for the help text.
        count: Name of the variant-count option.
        count_default: Its default.
        count_help: Its help text.
    """
    groups = '; '.join(f'{k}: {v}' for k, v in GROUP_HELP.items())
    parser.add_argument('--vary', nargs='*', default=None, metavar='SPEC',
                        help='uncertainty, NAME=P%% (uniform +-P %%) or NAME=xK (log-uniform '
                             'factor in [1/K, K]), optionally :normal or :uniform; NAME is a '
                             f'group ({groups}) or a dotted bench field (valve.k1_pos). '
                             '--vary without values: the default set '
                             f'{" ".join(DEFAULT_UNCERTAINTY).replace("%", "%%")}; without '
                             f'--vary: {absent}. NAME=0%% gives zero variation')
    parser.add_argument(count, type=variant_count(min(1, count_default)), default=count_default,
                        help=f'{count_help} (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the variants '
                        '(default: %(default)s)')
    parser.add_argument('--distribution', choices=DISTRIBUTIONS, default='uniform',
                        help='uniform: +-P %% uniform, log-uniform for xK; normal: sigma = '
                             'P/2 (ln K / 2 for xK), truncated at 2 sigma (default: '
                             '%(default)s)')
    parser.add_argument('--threads', type=int, default=0,
                        help='worker threads (default 0: all cores)')


def uncertainty_specs(args: argparse.Namespace) -> list:
    """Return the parsed --vary specifications (the default set for a bare --vary).

    Raises:
        ParameterError: a specification is invalid.
    """
    texts = args.vary if args.vary else DEFAULT_UNCERTAINTY
    return parse_specs(texts, args.axis, args.distribution)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``sweep``."""
    names = sorted(entries())
    parser.add_argument('--controller', nargs='+', choices=names, default=[best()],
                        help='controller(s) (default: %(default)s)')
    add_controller_config_arguments(parser)
    add_profile_arguments(parser, 'simulated time of each run [s]')
    add_uncertainty_arguments(parser, 'the default set')
    parser.add_argument('--axis', choices=('compression', 'traction'), default='compression')
    parser.add_argument('--bench', type=Path, default=None,
                        help='nominal bench file (default: the shipped config/bench.yaml)')
    parser.add_argument('--plot', choices=('box', 'violin'), default='box',
                        help='distribution plot (default: %(default)s)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory (default: runs/<time>_sweep)')
    add_force_argument(parser)
    add_cluster_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the sweep and write its outputs; returns the exit code."""
    command = ('python -m hydroservo_ros sweep ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
               if sys.argv[1:2] == ['sweep'] else '')
    try:
        bench = load_bench(args.bench)
        profile = profile_from_args(args)
        specs = uncertainty_specs(args)
        executor = executor_from_args(args)
        # On a cluster the workers build (and check) the variants: the client only draws.
        variants = generate(bench, specs, args.n, args.seed, args.axis,
                            build=executor is None)
        names = list(dict.fromkeys(args.controller))
        controllers = {n: build_controller(n, bench, args.axis, controller_config(args, n),
                                           args.period) for n in names}
        t_start = window_start(args, profile)
        with executor or contextlib.nullcontext():
            # After the checks of the inputs, before the runs: an error leaves earlier outputs.
            out = claim(args.out or Path('runs') / f'{datetime.now():%Y%m%d-%H%M%S}_sweep',
                        OUTPUTS, args.force)
            if executor is None:
                compile_note('batch_kernel', not args.no_progress)
            progress = Progress((args.n + 1) * len(names), 'sweep', not args.no_progress)
            try:
                result = run_sweep(variants, controllers, profile, args.duration, args.period,
                                   t_start, args.threads or None, progress,
                                   executor=executor)
            finally:
                progress.close()
        paths = write_outputs(result, out, args.plot, command)
    except (ClusterError, ParameterError, OutputExistsError, ValueError, OSError) as exc:
        print(f'sweep: {exc}', file=sys.stderr)
        return 2
    print(markdown_table(result))
    print(f'{result.runs} runs of {args.duration:g} s in {result.wall_s:.1f} s on '
          f'{result.threads} thread(s): aggregate real-time factor '
          f'{result.real_time_factor:.0f}')
    for kind, path in paths.items():
        print(f'{kind}: {path}')
    return 0
