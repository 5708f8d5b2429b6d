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

"""``python -m hydroservo_ros smc-bounds``: the gain conditions (28), (31), (33) by simulation.

UB_dFp is estimated, as the paper suggests, by simulating the validated model over the
reference set (the step, sine and trapezoid of the comparison, 20 s each) in closed loop with
the configured sliding-mode controller (``variant`` of config/smc_controller.yaml, the smooth
final law by default: with a discontinuous law the estimate measures the law's own
chattering). The formulas (dF_p/dt and H0, H1 of eq (21) at every sample, the required gains)
are :mod:`hydroservo_ros.control.bounds`; this module runs the simulations, reports and
provides the command.

With ``--vary`` (``smc-bounds --vary mass=20% beta=30% ... --n 200``, a bare ``--vary`` for
the default uncertainty set) the same estimates are also made on N bench variants with the
batch simulator (:func:`evaluate_sweep`), and the report states the minimum ks,
max((31) sustained, (33)), for the nominal and for the uncertain bench (the worst variant),
whether (33) holds on both, and (28) with UB_xdot0 from the reference set and from the
load's achievable speed (valve wide open, per variant).
"""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path
import sys

from hydroservo_ros.control.bounds import (deadzone_bound, DEFAULT_SETTLE, ks28_bound,
                                           profile_bound, required_gains,
                                           super_twisting_gains, super_twisting_profile)
from hydroservo_ros.control.catalog import smc_params
from hydroservo_ros.control.simple import OpenLoop, OpenLoopParams
from hydroservo_ros.control.smc import SmcController
from hydroservo_ros.experiment.batch import run_batch
from hydroservo_ros.experiment.compare import paper_profiles
from hydroservo_ros.experiment.distributed import (add_cluster_arguments, BatchSpec,
                                                   BenchSource, ClusterError,
                                                   executor_from_args)
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.experiment.sweep import add_uncertainty_arguments, uncertainty_specs
from hydroservo_ros.experiment.uncertainty import generate
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.progress import compile_note, Progress
import numpy as np


def evaluate(bench: BenchParams, axis: str = 'compression', config: Path | None = None,
             variant: str | None = None, settle: float = DEFAULT_SETTLE,
             duration: float = 20.0) -> dict:
    """Simulate the reference set and evaluate conditions (28), (31) and (33).

    Args:
        bench: Bench parameters.
        axis: Axis name.
        config: SMC parameter file (None: config/smc_controller.yaml).
        variant: Variant simulated (None: the file's).
        settle: Transient window after a reference jump [s].
        duration: Length of each simulated reference [s].

    Returns:
        A dict with 'params' (SmcParams), 'profiles' (list of ProfileBound), and the
        required gains 'ks31_all', 'ks31_sustained', 'ks31_coarse', 'ks28', 'ks33_bench',
        'ks33_controller'.
    """
    params = smc_params(config, variant)
    bounds = []
    for name, case in paper_profiles(bench, axis).items():
        rec = run_axis(bench, axis, SmcController(params), case.profile, duration)
        bounds.append(profile_bound(bench, axis, name, rec, settle))
    return {'params': params, 'profiles': bounds,
            **required_gains(bounds, bench, axis, params.deadzone_pos, params.deadzone_neg)}


def _verdict(ks: float, need: float) -> str:
    return 'satisfied' if ks > need else 'NOT satisfied'


def format_report(result: dict, axis: str, settle: float) -> str:
    """Text report of :func:`evaluate`."""
    prm = result['params']
    ks = prm.ks
    lines = [f'Sliding-mode gain conditions, {axis} axis, configured ks = {ks:g} '
             f'(variant {prm.variant}, simulated over the reference set)',
             f'{"reference":10s} {"UB|dFp/dt| [N/s]":>17s} {"at t [s]":>9s} '
             f'{"sustained [N/s]":>16s} {"min beta H1 [N/s]":>18s} {"ks(31) all":>11s} '
             f'{"ks(31) sustained":>17s} {"UB|dx0/dt| [m/s]":>17s}']
    for b in result['profiles']:
        lines.append(f'{b.profile:10s} {b.ub_force_rate:17.4g} {b.t_at_max:9.3f} '
                     f'{b.ub_force_rate_sustained:16.4g} {b.beta_h1_min:18.4g} '
                     f'{b.ks31_all:11.4g} {b.ks31_sustained:17.4g} {b.ub_ref_velocity:17.4g}')
    lines += [
        f'UB_dFp = {result["ub_force_rate"]:.4g} N/s, UB_xdot0 = '
        f'{result["ub_ref_velocity"]:.4g} m/s, beta = {result["beta"]:.4g} Pa',
        '(31) ks > max |dFp/dt| / (beta H1):',
        f'    sustained tracking (> {settle:g} s after reference jumps): '
        f'{result["ks31_sustained"]:.4g} -> {_verdict(ks, result["ks31_sustained"])}',
        f'    all samples, reaching transients included: {result["ks31_all"]:.4g} -> '
        f'{_verdict(ks, result["ks31_all"])}',
        f'    coarse UB_dFp / (beta min H1): {result["ks31_coarse"]:.4g} -> '
        f'{_verdict(ks, result["ks31_coarse"])}',
        f'(33) ks > max(|f(dz+)|, |f(dz-)|): bench dead zone {result["ks33_bench"]:.4g} -> '
        f'{_verdict(ks, result["ks33_bench"])}; controller estimate '
        f'{result["ks33_controller"]:.4g} -> {_verdict(ks, result["ks33_controller"])}',
        f'(28) law (27) without feed-forward, ks > H0/H1 (UB_dFp/(beta H0) + UB_xdot0): '
        f'{result["ks28"]:.4g} -> {_verdict(ks, result["ks28"])} (why (29) adds the '
        'feed-forward)',
    ]
    return '\n'.join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``smc-bounds``."""
    parser.add_argument('--axis', default='compression', choices=('compression', 'traction'))
    parser.add_argument('--bench', type=Path, default=None, metavar='YAML',
                        help='bench parameter file (default: config/bench.yaml)')
    parser.add_argument('--config', type=Path, default=None, metavar='YAML',
                        help='SMC parameter file (default: config/smc_controller.yaml)')
    parser.add_argument('--variant', default=None, choices=('classic', 'feedforward',
                                                            'sigmoid', 'super_twisting'),
                        help="controller simulated for UB_dFp (default: the file's)")
    parser.add_argument('--settle', type=float, default=DEFAULT_SETTLE, metavar='S',
                        help='samples this long after a reference jump count as transient '
                        f'[s] (default: {DEFAULT_SETTLE:g})')
    parser.add_argument('--super-twisting', action='store_true',
                        help="also report Levant's gain conditions of the super-twisting law "
                             '(st_k1, st_k2 of the file)')
    add_sweep_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``smc-bounds``; returns 0 if (31) (sustained) and (33) hold, 1 if not.

    With ``--vary`` the verdict is the sweep's: 0 if ks exceeds the uncertain bench's minimum
    ks (:func:`run_sweep`).
    """
    from hydroservo_ros.control.linearization import load_bench_or_default

    try:
        bench = load_bench_or_default(args.bench)
        result = evaluate(bench, args.axis, args.config, args.variant, args.settle)
    except ValueError as exc:
        print(f'smc-bounds: {exc}', file=sys.stderr)
        return 2
    print(format_report(result, args.axis, args.settle))
    if getattr(args, 'super_twisting', False):
        print(format_super_twisting_report(evaluate_super_twisting(
            bench, args.axis, args.config, args.settle)))
    if getattr(args, 'vary', None) is not None:
        return run_sweep(args, bench)
    ks = result['params'].ks
    return 0 if ks > result['ks31_sustained'] and ks > result['ks33_bench'] else 1


# --- Super-twisting gain conditions (``smc-bounds --super-twisting``): the formulas are in
# hydroservo_ros.control.bounds (super_twisting_gains, super_twisting_profile); the
# simulations of the reference set are here.

def evaluate_super_twisting(bench: BenchParams, axis: str = 'compression',
                            config: Path | None = None, settle: float = DEFAULT_SETTLE,
                            duration: float = 20.0) -> dict:
    """Simulate the reference set with the super-twisting law; Levant's gain conditions.

    Returns:
        A dict with 'params', 'profiles' (name -> :func:`super_twisting_profile`), 'L_smooth',
        'L_sustained', 'gamma_min', 'gamma_max', and the required gains 'k2_min',
        'k1_min' (in e units, nu per m^(1/2), at the configured k2) for L_smooth, and
        'k2_min_jumps', 'k1_min_jumps' for L_sustained (dead-zone jumps included).
    """
    params = smc_params(config, 'super_twisting')
    profiles = {}
    for name, case in paper_profiles(bench, axis).items():
        rec = run_axis(bench, axis, SmcController(params), case.profile, duration)
        profiles[name] = super_twisting_profile(bench, axis, rec, params, settle)
    gm = min(v['gamma_min'] for v in profiles.values())
    gmax = max(v['gamma_max'] for v in profiles.values())
    ratio = max(v['h_ratio_max'] for v in profiles.values())
    out = {'params': params, 'profiles': profiles, 'gamma_min': gm, 'gamma_max': gmax}
    for key, suffix in (('lipschitz_smooth', ''), ('lipschitz_sustained', '_jumps')):
        lip = max(v[key] for v in profiles.values())
        k2_min, k1_sigma = super_twisting_gains(lip, gm, gmax, params.st_k2)
        out['L' + ('_smooth' if not suffix else '_sustained')] = lip
        out['k2_min' + suffix] = k2_min
        # k1 |e|^(1/2) = k1 (H1/H0)^(1/2) |sigma|^(1/2): the largest H0/H1 is the worst case.
        out['k1_min' + suffix] = k1_sigma * math.sqrt(ratio)
    return out


def format_super_twisting_report(result: dict) -> str:
    """Text report of :func:`evaluate_super_twisting`."""
    prm = result['params']
    lines = [f'Super-twisting gain conditions (Levant), configured k1 = {prm.st_k1:g} '
             f'nu/m^0.5, k2 = {prm.st_k2:g} nu/s',
             f'{"reference":10s} {"L sustained [1/s]":>18s} {"L w/o dead-zone [1/s]":>22s} '
             f'{"Gamma min":>10s} {"Gamma max":>10s}']
    for name, v in result['profiles'].items():
        lines.append(f'{name:10s} {v["lipschitz_sustained"]:18.4g} '
                     f'{v["lipschitz_smooth"]:22.4g} {v["gamma_min"]:10.4g} '
                     f'{v["gamma_max"]:10.4g}')
    lines += [
        'w = dFp/dt / (beta H1) (units of nu); L = max |dw/dt| in sustained tracking; Gamma = '
        "bench H1/H0 over the controller's",
        f'  without dead-zone crossings: L = {result["L_smooth"]:.4g} -> k2 > '
        f'{result["k2_min"]:.4g} ({_verdict(prm.st_k2, result["k2_min"])}), k1 >= '
        f'{result["k1_min"]:.4g} at the configured k2 '
        f'({_verdict(prm.st_k1, result["k1_min"])})',
        f'  dead-zone jumps included: L = {result["L_sustained"]:.4g} -> k2 > '
        f'{result["k2_min_jumps"]:.4g} ({_verdict(prm.st_k2, result["k2_min_jumps"])}), '
        f'k1 >= {result["k1_min_jumps"]:.4g}',
        '  (the dead zone makes w jump: no finite L covers it; the integrator error band '
        'handles it, docs/controllers.md)',
    ]
    return '\n'.join(lines)


# --- Bounds from a sweep over bench variants (``smc-bounds --vary ...``) ---------------------
#
# The paper estimates UB_dFp and UB_xdot0 "by several simulations of the validated model". With
# --vary the reference set is simulated on the nominal bench and on N variants drawn from an
# uncertainty set (hydroservo_ros.experiment.uncertainty) with the batch simulator, and every
# requirement is evaluated per variant, with that variant's own beta, valve gains and dead
# zone. "Uncertain bench" is the worst over the nominal bench and the variants (the nominal
# bench is a member of the set). UB_xdot0 is given two ways: the reference set's largest speed
# (as above), and, the paper's choice, the sustained speed of the load with the valve wide
# open (an open-loop run each way from 10 % and 90 % of the stroke, per variant).

#: Open-loop runs that measure the achievable load speed [s] (settled within 0.2 s).
SPEED_RUN = 0.5


def achievable_speed(benches, axis: str, threads: int | None = None, executor=None,
                     source=None) -> np.ndarray:
    """Sustained load speed [m/s] with the valve wide open, the faster way, for each bench.

    Each bench runs SPEED_RUN seconds open loop at command +1 from 10 % of the stroke and at
    -1 from 90 % (clipped to +-xv_max by the valve); the speed at the end of the run, when
    the start transient (an overshoot of the hydraulic resonance) has died out, is the
    achievable speed of that direction. Returns the larger of the two. With an entered
    ``executor`` (:class:`~hydroservo_ros.experiment.distributed.DaskExecutor`) the runs go
    to its cluster, the benches given by ``source`` (their BenchSource).
    """
    stroke = benches[0].axis(axis).cylinder.stroke
    speeds = []
    for command, start in ((1.0, 0.1), (-1.0, 0.9)):
        ctrl = OpenLoop(OpenLoopParams(command=command))
        profile = ProfileParams(kind='hold', offset=start * stroke)
        if executor is not None:
            res = executor.run_batch(source, [ctrl], BatchSpec(
                profile, SPEED_RUN, 1e-3, axis, initial_position=start * stroke))
        else:
            res = run_batch(benches, ctrl, profile, SPEED_RUN, 1e-3, axis, threads=threads,
                            initial_position=start * stroke)
        speeds.append(np.abs(res.final_state[:, L.V]))
    return np.maximum(speeds[0], speeds[1])


def evaluate_sweep(bench: BenchParams, variants, axis: str = 'compression',
                   config: Path | None = None, variant: str | None = None,
                   settle: float = DEFAULT_SETTLE, duration: float = 20.0,
                   threads: int | None = None, progress=None, executor=None) -> dict:
    """Evaluate (28), (31) and (33) on the nominal bench and on every variant.

    Args:
        bench: Nominal bench.
        variants: A :class:`~hydroservo_ros.experiment.uncertainty.VariantSet` of ``bench``.
        axis: Axis name.
        config: SMC parameter file (None: config/smc_controller.yaml).
        variant: SMC variant simulated (None: the file's).
        settle: Transient window after a reference jump [s].
        duration: Length of each simulated reference [s].
        threads: Worker threads (None: all cores).
        progress: Called with the runs done so far (reference set and speed runs), or None.
        executor: An entered :class:`~hydroservo_ros.experiment.distributed.DaskExecutor`
            to simulate on a Dask cluster, or None for this machine's threads.

    Returns:
        A dict: 'params', 'n', 'specs', 'ub_ref_velocity' [m/s], and per requirement (keys
        'ks31_sustained', 'ks31_all', 'ks28', 'ks28_speed', 'ks33_bench', 'ks_min',
        'ub_force_rate', 'ub_force_rate_sustained', 'speed') an array over
        [nominal, variant 0, ...] under 'rows', with 'nominal', 'uncertain' (max over all
        rows; min for nothing) and 'p95' (over the variants) summaries.
    """
    params = smc_params(config, variant)
    benches = [bench] + list(variants.benches)
    cases = paper_profiles(bench, axis)
    runs, done = (len(cases) + 2) * len(benches), 0

    def report(rows: int) -> None:
        if progress is not None:
            progress(done + rows)

    per_profile = []
    ub_v = 0.0
    source = BenchSource.of(variants)
    for case in cases.values():
        if executor is not None:
            res = executor.run_batch(source, [SmcController(params)], BatchSpec(
                case.profile, duration, 1e-3, axis, bounds=True, settle=settle), report)
        else:
            res = run_batch(benches, SmcController(params), case.profile, duration, 1e-3,
                            axis, bounds=True, settle=settle, threads=threads,
                            progress=report)
        done += len(benches)
        per_profile.append(res.metrics)
        ub_v = max(ub_v, float(np.abs(res.reference_velocity).max()))
    speed = achievable_speed(benches, axis, threads, executor, source)
    done = runs
    report(0)

    def worst(key: str, fn=np.maximum) -> np.ndarray:
        out = per_profile[0][key]
        for m in per_profile[1:]:
            out = fn(out, m[key])
        return out

    ub = worst('ub_force_rate_n_per_s')
    bh1 = worst('beta_h1_min_n_per_s', np.minimum)
    ratio = worst('h0_over_h1_max_s_per_m')
    rows = {
        'ks31_sustained': worst('ks31_sustained'),
        'ks31_all': worst('ks31_all'),
        'ks28': ks28_bound(ratio, ub_v, ub, bh1),
        'ks28_speed': ks28_bound(ratio, speed, ub, bh1),
        'ks33_bench': np.array([deadzone_bound(b.axis(axis).valve.deadzone_pos,
                                               b.axis(axis).valve.deadzone_neg)
                                for b in benches]),
        'ub_force_rate': ub,
        'ub_force_rate_sustained': worst('ub_force_rate_sustained_n_per_s'),
        'speed': speed,
    }
    rows['ks_min'] = np.maximum(rows['ks31_sustained'], rows['ks33_bench'])
    return {
        'params': params, 'n': len(variants), 'seed': variants.seed,
        'specs': [s.text for s in variants.specs], 'ub_ref_velocity': ub_v, 'rows': rows,
        'nominal': {k: float(v[0]) for k, v in rows.items()},
        'uncertain': {k: float(np.max(v)) for k, v in rows.items()},
        'p95': {k: float(np.percentile(v[1:], 95)) for k, v in rows.items()},
        'ks33_controller': deadzone_bound(params.deadzone_pos, params.deadzone_neg),
    }


#: Rows of the sweep report: key, label.
_SWEEP_ROWS = (
    ('ks31_sustained', '(31) sustained tracking'),
    ('ks31_all', '(31) all samples (reaching transients)'),
    ('ks33_bench', '(33) dead zone of the bench'),
    ('ks_min', 'minimum ks = max((31) sustained, (33))'),
    ('ks28', '(28) UB_xdot0 = reference speed'),
    ('ks28_speed', '(28) UB_xdot0 = achievable load speed'),
)


def format_sweep_report(result: dict, axis: str, settle: float) -> str:
    """Text report of :func:`evaluate_sweep`."""
    ks = result['params'].ks
    nom, unc, p95 = result['nominal'], result['uncertain'], result['p95']
    lines = [
        '',
        f'Bounds from a sweep: {result["n"]} bench variants of the {axis} axis (seed '
        f'{result["seed"]}; {" ".join(result["specs"]) or "no variation"}); '
        f'uncertain = worst of the nominal bench and the variants',
        f'{"required ks":42s} {"nominal":>10s} {"p95":>10s} {"uncertain":>10s}  '
        f'configured ks = {ks:g} on the uncertain bench',
    ]
    for key, label in _SWEEP_ROWS:
        lines.append(f'{label:42s} {nom[key]:10.4g} {p95[key]:10.4g} {unc[key]:10.4g}  '
                     f'{_verdict(ks, unc[key])}')
    lines += [
        f'{"UB_dFp [N/s], all samples":42s} {nom["ub_force_rate"]:10.4g} '
        f'{p95["ub_force_rate"]:10.4g} {unc["ub_force_rate"]:10.4g}',
        f'{"UB_dFp [N/s], sustained tracking":42s} {nom["ub_force_rate_sustained"]:10.4g} '
        f'{p95["ub_force_rate_sustained"]:10.4g} {unc["ub_force_rate_sustained"]:10.4g}',
        f'{"achievable load speed [m/s]":42s} {nom["speed"]:10.4g} {p95["speed"]:10.4g} '
        f'{unc["speed"]:10.4g}',
        f'UB_xdot0 of the reference set: {result["ub_ref_velocity"]:.4g} m/s; sustained: more '
        f'than {settle:g} s after a reference jump',
        f'Minimum ks: {nom["ks_min"]:.4g} for the nominal bench, {unc["ks_min"]:.4g} for the '
        f'uncertain bench; configured ks = {ks:g} -> '
        + ('enough' if ks > unc['ks_min'] else 'NOT enough') + ' for the uncertain bench.',
        f'Dead-zone condition (33): nominal bench {_verdict(ks, nom["ks33_bench"])}, '
        f'uncertain bench {_verdict(ks, unc["ks33_bench"])} (largest |f(d_z)| '
        f'{unc["ks33_bench"]:.4g}); controller estimate {result["ks33_controller"]:.4g}.',
    ]
    return '\n'.join(lines)


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the sweep options of ``smc-bounds`` (--vary, --n, --seed, --distribution ...)."""
    add_uncertainty_arguments(parser, 'the nominal bench only')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    add_cluster_arguments(parser)


def run_sweep(args: argparse.Namespace, bench: BenchParams) -> int:
    """Run the sweep part of ``smc-bounds``; 0 if ks > the uncertain bench's minimum ks."""
    try:
        variants = generate(bench, uncertainty_specs(args), args.n, args.seed, args.axis)
        executor = executor_from_args(args)
        with executor or contextlib.nullcontext():
            if executor is None:
                compile_note('batch_kernel', not args.no_progress)
            progress = Progress(5 * (args.n + 1), 'smc-bounds', not args.no_progress)
            try:
                result = evaluate_sweep(bench, variants, args.axis, args.config, args.variant,
                                        args.settle, threads=args.threads or None,
                                        progress=progress, executor=executor)
            finally:
                progress.close()
    except (ClusterError, ValueError) as exc:
        print(f'smc-bounds: {exc}', file=sys.stderr)
        return 2
    print(format_sweep_report(result, args.axis, args.settle))
    return 0 if result['params'].ks > result['uncertain']['ks_min'] else 1
