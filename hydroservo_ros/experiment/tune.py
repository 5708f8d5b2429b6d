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

"""``python -m hydroservo_ros tune``: optimize a controller's gains by simulation.

Minimizes one metric of the closed loop (``--objective``) over the controller's gains
(``--gains``, defaults per controller below) subject to upper limits on others
(``--constraint chattering<=1.0``), on the nominal bench or, with ``--robust N``, on the worst
of the nominal bench and N variants of the uncertainty set (``--vary``, default set as
``sweep``). Every candidate is simulated by the batch simulator
(:mod:`hydroservo_ros.experiment.batch`): a candidate's rows (one per bench) run in parallel,
and ``--method de`` evaluates a whole population per batch.

Metrics (units of ``--objective`` and ``--constraint`` values), over the metrics window of
``experiment`` (after the first sine period):

* ``max_error``: max |e| [mm]; ``rms_error``: RMS e [mm]; ``steady_error``: steady-state mean
  |e| [mm];
* ``chattering``: total variation of the valve command per second [1/s];
  ``sign_changes``: sign changes of the command per second [1/s].

Search: over log(gain / initial gain), within a factor ``--span`` (default 10) of the
initial gains and inside each gain's allowed range. ``cobyla`` (default): scipy's COBYLA
from the configured gains, constraints handled natively, ``--maxiter`` simulations (x the
benches); ``de``: differential evolution (seeded, population evaluated in one batch) with
the constraints as a NonlinearConstraint. The result is the best feasible candidate seen
(the least infeasible if none is feasible); the command prints the metrics before and after
and writes ``OUT/tuned_<controller>.yaml`` (the controller node's parameter file: every law
parameter with its comment, and the node-level keys of the source file) and
``OUT/tune.json`` (settings, history, before/after).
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
import re
import sys
import textwrap
from typing import Any, Sequence

from hydroservo_ros.claim import add_force_argument, claim, OutputExistsError
from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.catalog import ROS_BUILTIN_KEYS
from hydroservo_ros.experiment.batch import run_batch
from hydroservo_ros.experiment.distributed import (add_cluster_arguments, BenchSource,
                                                   ClusterError, executor_from_args)
from hydroservo_ros.experiment.options import (add_profile_arguments, profile_from_args,
                                               window_start)
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.sweep import (add_controller_config_arguments,
                                             add_uncertainty_arguments, build_controller,
                                             controller_config, uncertainty_specs)
from hydroservo_ros.experiment.uncertainty import generate, round_yaml
from hydroservo_ros.model.parameters import BenchParams, default_config_path, load_bench
from hydroservo_ros.nodes.options import ControllerNodeOptions, SpinOptions
from hydroservo_ros.params import (format_number, ParameterError, read_ros_params, spec_of,
                                   to_commented_yaml)
from hydroservo_ros.progress import compile_note, Progress
import numpy as np

#: Objective / constraint name -> (batch metric, display scale, unit).
METRICS: dict[str, tuple[str, float, str]] = {
    'max_error': ('max_abs_error_m', 1e3, 'mm'),
    'rms_error': ('rms_error_m', 1e3, 'mm'),
    'steady_error': ('steady_state_error_m', 1e3, 'mm'),
    'chattering': ('chattering_tv_per_s', 1.0, '1/s'),
    'sign_changes': ('sign_changes_per_s', 1.0, '1/s'),
}

#: Gains tuned by default, per controller name.
DEFAULT_GAINS: dict[str, tuple[str, ...]] = {
    'smc': ('kp', 'ks'),
    'smc_ff': ('kp', 'ks'),
    'smc_ff_sigmoid': ('kp', 'ks', 'epsilon'),
    'smc_st': ('kp', 'st_k1', 'st_k2'),
    'linear': ('kp', 'kv', 'integral_time'),
    'linear_adaptive': ('kp', 'kv', 'integral_time', 'deadzone_adaptation_gain'),
    'proportional': ('kp',),
}

#: Node section of each controller family's parameter file.
NODE_NAMES = {'linear': 'linear_controller', 'linear_adaptive': 'linear_controller',
              'smc': 'smc_controller', 'smc_ff': 'smc_controller',
              'smc_ff_sigmoid': 'smc_controller', 'smc_st': 'smc_controller',
              'proportional': 'proportional'}
#: Shipped parameter file of each controller family.
CONFIG_FILES = {'linear': 'linear_controller.yaml',
                'linear_adaptive': 'linear_controller.yaml', 'smc': 'smc_controller.yaml',
                'smc_ff': 'smc_controller.yaml', 'smc_ff_sigmoid': 'smc_controller.yaml',
                'smc_st': 'smc_controller.yaml'}

_CONSTRAINT = re.compile(r'^\s*(\w+)\s*<=\s*([-+0-9.eE]+)\s*$')


@dataclass(frozen=True)
class Constraint:
    """An upper limit ``metric <= limit`` (display units of :data:`METRICS`)."""

    metric: str
    limit: float


def parse_constraint(text: str) -> Constraint:
    """Parse ``METRIC<=VALUE``.

    Raises:
        ValueError: bad syntax or unknown metric.
    """
    m = _CONSTRAINT.match(text)
    if m is None or m.group(1) not in METRICS:
        raise ValueError(f'bad constraint {text!r}: expected METRIC<=VALUE with METRIC one of '
                         f'{", ".join(METRICS)}')
    return Constraint(m.group(1), float(m.group(2)))


@dataclass
class Evaluation:
    """Metrics of one candidate, worst over the benches (display units)."""

    gains: dict[str, float]
    worst: dict[str, float]
    nominal: dict[str, float]


class Problem:
    """The tuning problem: gains -> worst-case metrics over the benches, memoized.

    Args:
        base: The controller with its configured gains.
        gains: Names of the tuned gains (fields of ``base.config``).
        benches: Benches of the worst case (the nominal bench first).
        profile: Reference profile.
        duration: Length of each run [s].
        period: Control period [s].
        axis: Simulated axis.
        t_start: Start of the metrics window [s].
        span: Search within a factor ``span`` of the initial gains.
        threads: Worker threads (None: all cores).
        executor: An entered :class:`~hydroservo_ros.experiment.distributed.DaskExecutor`
            to simulate on a Dask cluster, or None for this machine's threads.
        source: With an executor, the recipe of ``benches``
            (:class:`~hydroservo_ros.experiment.distributed.BenchSource`).
    """

    def __init__(self, base: KernelController, gains: Sequence[str],
                 benches: Sequence[BenchParams], profile: ProfileParams, duration: float,
                 period: float, axis: str, t_start: float, span: float = 10.0,
                 threads: int | None = None, executor: Any = None,
                 source: Any = None) -> None:
        self.base = base
        self.config = base.config
        self.names = list(gains)
        numeric = sorted(f.name for f in dataclasses.fields(self.config)
                         if isinstance(getattr(self.config, f.name), float))
        for g in self.names:
            if g not in numeric:
                raise ValueError(f'{g!r} is not a numeric parameter of '
                                 f'{type(self.config).__name__}; choose among '
                                 f'{", ".join(numeric)}')
        self.x0 = np.array([getattr(self.config, g) for g in self.names], dtype=float)
        if np.any(self.x0 <= 0.0):
            raise ValueError('tuned gains must start positive (the search is logarithmic)')
        self.benches = list(benches)
        self.profile, self.duration, self.period = profile, duration, period
        self.axis, self.t_start, self.threads = axis, t_start, threads
        if executor is not None and (source is None or len(source) != len(self.benches)):
            raise ValueError('a distributed Problem needs the BenchSource of its benches')
        self.executor, self.source = executor, source
        lo, hi = [], []
        for g, v in zip(self.names, self.x0):
            spec = spec_of(type(self.config), g)
            low = max(v / span, spec.low if spec.low and spec.low > 0.0 else v * 1e-6)
            high = min(v * span, spec.high if spec.high is not None else math.inf)
            lo.append(math.log(low / v))
            hi.append(math.log(high / v))
        self.lower, self.upper = np.array(lo), np.array(hi)
        self.cache: dict[bytes, Evaluation] = {}
        self.history: list[Evaluation] = []
        self.simulations = 0

    def gains(self, z: np.ndarray) -> dict[str, float]:
        """Return the gains at log-coordinates ``z`` (clipped to the box, rounded as YAML)."""
        z = np.clip(np.asarray(z, dtype=float), self.lower, self.upper)
        return {g: round_yaml(v * math.exp(c)) for g, v, c in zip(self.names, self.x0, z)}

    def controller(self, config: Any) -> KernelController:
        """Build the controller of law parameters ``config`` (validated)."""
        validate = getattr(config, 'validate', None)
        if validate is not None:
            validate('')
        cls = type(self.base)
        ctrl = (cls(config, self.base.control_period) if hasattr(self.base, 'control_period')
                else cls(config))
        ctrl.name = self.base.name
        return ctrl

    def simulate(self, configs: Sequence[Any]) -> list[tuple[dict[str, float], dict[str, float]]]:
        """Worst-case and nominal metrics (display units) of law parameter sets, one batch.

        A run whose controller latched a fault, or whose metric is not finite, counts as
        infinitely bad.
        """
        ctrls = [self.controller(c) for c in configs]
        nb = len(self.benches)
        if self.executor is not None:
            from hydroservo_ros.experiment.distributed import BatchSpec

            res = self.executor.run_batch(self.source, ctrls, BatchSpec(
                self.profile, self.duration, self.period, self.axis, self.t_start))
        else:
            res = run_batch(self.benches * len(ctrls), [c for c in ctrls for _ in range(nb)],
                            self.profile, self.duration, self.period, self.axis,
                            self.t_start, threads=self.threads)
        self.simulations += len(ctrls) * nb
        out = []
        for j in range(len(ctrls)):
            rows = slice(j * nb, (j + 1) * nb)
            bad = res.metrics['fault'][rows] != 0.0
            worst, nominal = {}, {}
            for name, (key, scale, _) in METRICS.items():
                v = res.metrics[key][rows] * scale
                v = np.where(np.isfinite(v) & ~bad, v, np.inf)
                worst[name] = float(np.max(v))
                nominal[name] = float(v[0])
            out.append((worst, nominal))
        return out

    def evaluate_many(self, zs: np.ndarray) -> list[Evaluation]:
        """Evaluate candidates (rows of ``zs``), simulating the new ones in one batch."""
        zs = np.atleast_2d(np.asarray(zs, dtype=float))
        keys = [np.clip(z, self.lower, self.upper).tobytes() for z in zs]
        todo = list(dict.fromkeys(k for k in keys if k not in self.cache))
        if todo:
            cands = [self.gains(np.frombuffer(k)) for k in todo]
            results = self.simulate([dataclasses.replace(self.config, **c) for c in cands])
            for k, c, (worst, nominal) in zip(todo, cands, results):
                ev = Evaluation(c, worst, nominal)
                self.cache[k] = ev
                self.history.append(ev)
        return [self.cache[k] for k in keys]

    def evaluate(self, z: np.ndarray) -> Evaluation:
        """Evaluate one candidate."""
        return self.evaluate_many(np.asarray(z)[None, :])[0]


def violation(ev: Evaluation, constraints: Sequence[Constraint]) -> float:
    """Return the sum of relative constraint violations (0 when feasible)."""
    return float(sum(max(0.0, ev.worst[c.metric] - c.limit) / max(abs(c.limit), 1e-12)
                     for c in constraints))


def candidate_limit(method: str, maxiter: int, dim: int) -> int:
    """Return the most candidates :func:`optimize` evaluates (the progress bar's total).

    The start (all gains nominal) is the optimizers' first point, evaluated once: COBYLA
    evaluates at most ``maxiter`` points, differential evolution its initial population and
    ``maxiter`` generations of ``popsize * dim`` each.
    """
    if method == 'de':
        return (int(maxiter) + 1) * max(5, 15 // dim) * dim
    return max(1, int(maxiter))


def best_candidate(history: Sequence[Evaluation], objective: str,
                   constraints: Sequence[Constraint]) -> Evaluation:
    """Return the feasible candidate with the lowest objective (least infeasible if none)."""
    feasible = [e for e in history if violation(e, constraints) == 0.0]
    if feasible:
        return min(feasible, key=lambda e: e.worst[objective])
    return min(history, key=lambda e: (violation(e, constraints), e.worst[objective]))


def optimize(problem: Problem, objective: str, constraints: Sequence[Constraint],
             method: str = 'cobyla', maxiter: int = 60, seed: int = 0,
             progress: Any = None) -> Evaluation:
    """Run the optimizer; return the best candidate (see :func:`best_candidate`).

    Args:
        problem: The tuning problem.
        objective: Name of the minimized metric (:data:`METRICS`).
        constraints: Upper limits.
        method: 'cobyla' or 'de'.
        maxiter: COBYLA: simulated candidates; DE: generations.
        seed: Seed of differential evolution.
        progress: Called with the number of candidates evaluated so far, or None.
    """
    from scipy import optimize as opt

    dim = len(problem.names)
    start = problem.evaluate(np.zeros(dim))

    def tick() -> None:
        if progress is not None:
            progress(min(len(problem.history), progress.total))

    tick()
    if method == 'cobyla':
        def fun(z: np.ndarray) -> float:
            value = problem.evaluate(z).worst[objective]
            tick()
            return value if math.isfinite(value) else 1e9

        cons = [{'type': 'ineq',
                 'fun': (lambda z, c=c: c.limit - min(problem.evaluate(z).worst[c.metric],
                                                      1e9))}
                for c in constraints]
        cons.append({'type': 'ineq', 'fun': lambda z: np.concatenate(
            [z - problem.lower, problem.upper - z])})
        opt.minimize(fun, np.zeros(dim), method='COBYLA', constraints=cons,
                     options={'maxiter': int(maxiter), 'rhobeg': 0.5, 'tol': 1e-3})
    elif method == 'de':
        def fun_v(zs: np.ndarray) -> np.ndarray:
            evs = problem.evaluate_many(zs.T)
            tick()
            return np.array([min(e.worst[objective], 1e9) for e in evs])

        kwargs: dict[str, Any] = {}
        if constraints:
            def con_v(zs: np.ndarray) -> np.ndarray:
                evs = problem.evaluate_many(np.atleast_2d(zs.T))
                return np.array([[min(e.worst[c.metric], 1e9) for e in evs]
                                 for c in constraints])

            kwargs['constraints'] = opt.NonlinearConstraint(
                con_v, -np.inf, np.array([c.limit for c in constraints]))
        opt.differential_evolution(fun_v, list(zip(problem.lower, problem.upper)),
                                   maxiter=int(maxiter), popsize=max(5, 15 // dim), seed=seed,
                                   polish=False, vectorized=True, updating='deferred',
                                   x0=np.zeros(dim), tol=1e-3, **kwargs)
    else:
        raise ValueError(f'unknown method {method!r}; allowed: cobyla, de')
    best = best_candidate(problem.history, objective, constraints)
    if violation(start, constraints) == 0.0 and violation(best, constraints) == 0.0 \
            and start.worst[objective] <= best.worst[objective]:
        return start
    return best


def node_keys_text(path: Path | None, node: str) -> list[str]:
    """Lines of the node-level keys (stale_timeout ...) of a controller file, indented."""
    if path is None or not Path(path).exists():
        return []
    try:
        data = read_ros_params(path, node)
    except ParameterError:
        return []
    node_keys = ({f.name for f in dataclasses.fields(ControllerNodeOptions)}
                 | {f.name for f in dataclasses.fields(SpinOptions)} | ROS_BUILTIN_KEYS)
    lines = []
    for key, value in data.items():
        if key not in node_keys:
            continue
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = format_number(value)
        else:
            text = str(value)
        lines.append(f'    {key}: {text}')
    if lines:
        lines.insert(0, '    # node-level keys, copied from ' + str(path))
    return lines


def tuned_yaml(problem: Problem, best: Evaluation, controller: str, source: Path | None,
               header: str) -> str:
    """Return the controller node's parameter file with the tuned gains."""
    params = dataclasses.replace(problem.config, **best.gains)
    node = NODE_NAMES.get(controller, controller)
    text = to_commented_yaml(params, node, header)
    extra = node_keys_text(source, node)
    return text + ('\n'.join(extra) + '\n' if extra else '')


def _metrics_table(before: Evaluation, after: Evaluation, robust: bool) -> str:
    scopes = [('nominal', 'nominal')] + ([('worst', 'worst case')] if robust else [])
    head = f'{"":8s} {"scope":11s} ' + ' '.join(
        f'{n + " [" + METRICS[n][2] + "]":>19s}' for n in METRICS)
    lines = [head]
    for label, ev in (('before', before), ('after', after)):
        for attr, scope in scopes:
            values = getattr(ev, attr)
            lines.append(f'{label:8s} {scope:11s} '
                         + ' '.join(f'{values[n]:19.4g}' for n in METRICS))
    gains = ', '.join(f'{g}: {before.gains[g]:.4g} -> {after.gains[g]:.4g}'
                      for g in before.gains)
    lines.append(f'gains: {gains}')
    return '\n'.join(lines)


#: What ``tune`` writes into its output directory (:mod:`hydroservo_ros.claim`).
OUTPUTS = ('tuned_*.yaml', 'tune.json')


def _tuned_and_written(args: argparse.Namespace, problem: Problem, best: Evaluation,
                       before: Evaluation, bench: BenchParams, profile: ProfileParams,
                       t_start: float, source: Path | None, gains: Sequence[str],
                       constraints: Sequence[Constraint]) -> tuple[Path, Evaluation, Path]:
    """Write tuned_<controller>.yaml and tune.json; return the YAML, its evaluation, OUT.

    The evaluation is of the file read back (what the node will run).
    """
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if source is None and args.controller in CONFIG_FILES:
        source = default_config_path(CONFIG_FILES[args.controller])
    scope = (f'the worst of the nominal bench and {args.robust} variants (seed {args.seed})'
             if args.robust else 'the nominal bench')
    unit = METRICS[args.objective][2]
    header = '\n'.join(textwrap.wrap(
        f'Gains of {args.controller} tuned by `python -m hydroservo_ros tune` for {scope}: '
        f'minimize {args.objective}'
        + (' subject to ' + ', '.join(args.constraint) if args.constraint else '')
        + f' on the {profile.kind} reference ({args.duration:g} s, metrics from '
        f't = {t_start:g} s, {args.method}). {args.objective}: '
        f'{before.worst[args.objective]:.4g} {unit} with the initial gains, '
        f'{best.worst[args.objective]:.4g} {unit} with these.', 94))
    changes = [f'{g}: {before.gains[g]:.6g} -> {best.gains[g]:.6g}' for g in gains]
    header += '\n' + '\n'.join(changes)
    header += ('\nUse: ros2 run hydroservo_ros ' + NODE_NAMES.get(args.controller, '')
               + f' --ros-args --params-file tuned_{args.controller}.yaml' if
               args.controller in CONFIG_FILES else '')
    path = out / f'tuned_{args.controller}.yaml'
    path.write_text(tuned_yaml(problem, best, args.controller, source, header))
    # What the node will run: the file read back (every parameter at YAML precision).
    written = build_controller(args.controller, bench, args.axis, path, args.period)
    worst, nominal = problem.simulate([written.config])[0]
    best = Evaluation(best.gains, worst, nominal)
    doc = {
        'controller': args.controller, 'objective': args.objective,
        'constraints': args.constraint, 'robust': args.robust, 'seed': args.seed,
        'method': args.method, 'gains': list(gains), 'simulations': problem.simulations,
        'before': dataclasses.asdict(before), 'after': dataclasses.asdict(best),
        'feasible': violation(best, constraints) == 0.0,
        'history': [dataclasses.asdict(e) for e in problem.history],
    }
    from hydroservo_ros.analysis.metrics import jsonable

    (out / 'tune.json').write_text(json.dumps(jsonable(doc), indent=1) + '\n')
    return path, best, out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``tune``."""
    parser.add_argument('--controller', choices=sorted(DEFAULT_GAINS), default='smc_ff_sigmoid',
                        help='controller (default: %(default)s)')
    add_controller_config_arguments(parser)
    parser.add_argument('--gains', nargs='+', default=None, metavar='NAME',
                        help='tuned parameters (default: smc, smc_ff: kp ks; smc_ff_sigmoid: '
                             'kp ks epsilon; linear: kp kv integral_time; proportional: kp)')
    parser.add_argument('--objective', choices=sorted(METRICS), default='max_error',
                        help='minimized metric (default: %(default)s)')
    parser.add_argument('--constraint', action='append', default=[], metavar='METRIC<=VALUE',
                        help='upper limit, repeatable, e.g. chattering<=1.0 (units: mm for '
                             'the errors, 1/s for chattering and sign_changes)')
    add_uncertainty_arguments(parser, 'the default set (used with --robust)', '--robust', 0,
                              'tune for the worst of the nominal bench and this many '
                              'variants (0: nominal bench only)')
    parser.add_argument('--method', choices=('cobyla', 'de'), default='cobyla',
                        help='cobyla: local, from the configured gains; de: differential '
                             'evolution, global (default: %(default)s)')
    parser.add_argument('--maxiter', type=int, default=60,
                        help='cobyla: candidates; de: generations (default: %(default)s)')
    parser.add_argument('--span', type=float, default=10.0,
                        help='search within this factor of the initial gains '
                             '(default: %(default)s)')
    add_profile_arguments(parser, 'simulated time of each run [s]')
    parser.add_argument('--axis', choices=('compression', 'traction'), default='compression')
    parser.add_argument('--bench', type=Path, default=None,
                        help='nominal bench file (default: the shipped config/bench.yaml)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory (default: runs/<time>_tune_<controller>)')
    add_force_argument(parser)
    add_cluster_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Tune, print before/after metrics and write the YAML; returns the exit code."""
    try:
        constraints = [parse_constraint(c) for c in args.constraint]
        if args.span <= 1.0:
            raise ValueError(f'--span = {args.span!r} must exceed 1')
        bench = load_bench(args.bench)
        profile = profile_from_args(args)
        t_start = window_start(args, profile)
        source = controller_config(args, args.controller)
        base = build_controller(args.controller, bench, args.axis, source, args.period)
        benches = [bench]
        variants = None
        if args.robust > 0:
            variants = generate(bench, uncertainty_specs(args), args.robust, args.seed,
                                args.axis)
            benches += variants.benches
        gains = args.gains or DEFAULT_GAINS[args.controller]
        executor = executor_from_args(args)
        with executor or contextlib.nullcontext():
            # After the checks of the inputs, before the runs: an error leaves earlier outputs.
            args.out = claim(args.out or Path('runs') / f'{datetime.now():%Y%m%d-%H%M%S}_tune_'
                             f'{args.controller}', OUTPUTS, args.force)
            problem = Problem(base, gains, benches, profile, args.duration, args.period,
                              args.axis, t_start, args.span, args.threads or None, executor,
                              BenchSource.of(variants, bench))
            total = candidate_limit(args.method, args.maxiter, len(gains))
            if executor is None:
                compile_note('batch_kernel', not args.no_progress)
            progress = Progress(total, 'tune', not args.no_progress, 'candidate')
            try:
                best = optimize(problem, args.objective, constraints, args.method,
                                args.maxiter, args.seed, progress)
            finally:
                progress.close()
            before = problem.evaluate(np.zeros(len(gains)))
            written = _tuned_and_written(args, problem, best, before, bench, profile, t_start,
                                         source, gains, constraints)
        path, best, out = written
    except (ClusterError, ParameterError, OutputExistsError, ValueError, OSError) as exc:
        print(f'tune: {exc}', file=sys.stderr)
        return 2
    print(_metrics_table(before, best, args.robust > 0))
    feasible = violation(best, constraints) == 0.0
    if not feasible:
        print('warning: no candidate satisfied every constraint; this is the least infeasible',
              file=sys.stderr)
    print(f'{problem.simulations} simulations; wrote {path} and {out / "tune.json"}')
    return 0 if feasible else 1
