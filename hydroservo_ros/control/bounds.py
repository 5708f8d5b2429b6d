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

"""Sliding-mode gain conditions (28), (31) and (33) for the configured bench: ``smc-bounds``.

The paper bounds the switching gain ks by the largest time derivative of the hydraulic force
F_p = A1 P1 - A2 P2 and by the dead zone:

* (31), law (29) with feed-forward, worst case z1 = 0: ks > UB_dFp / (beta H1);
* (28), law (27) without feed-forward: ks > (H0/H1) (UB_dFp / (beta H0) + UB_xdot0);
* (33), dead zone: ks > max(|f(d_z+)|, |f(d_z-)|), f of eq (19).

UB_dFp is estimated, as the paper suggests, by simulating the validated model over the
reference set (the step, sine and trapezoid of the comparison, 20 s each) in closed loop with
the configured sliding-mode controller (``variant`` of config/smc_controller.yaml, the smooth
final law by default: with a discontinuous law the estimate measures the law's own
chattering). At every sample dF_p/dt = A1 dP1/dt - A2 dP2/dt is evaluated exactly from the
model's right-hand side, and H0, H1 of eq (21) from the bench's valve gains, volumes and the
measured pressures on the branch S(x_v) of the command. Two estimates are reported:

* all samples: includes the reaching transients right after a reference discontinuity
  (the step, the velocity jumps at the start of the sine and at the corners of the
  trapezoid), where the state is far from the sliding surface and kp z1 dominates;
* sustained tracking: samples more than ``--settle`` seconds (0.5 s) after such a
  discontinuity, where the state is expected on the surface and (31) must hold.

The required gain for (31) is taken pointwise, max over t of |dF_p/dt| / (beta H1(t)) (a
coarser bound, UB_dFp / (beta min H1), is printed too). beta is the bench's bulk modulus;
(33) uses the bench's dead zone and the controller's estimate.

With ``--vary`` (``smc-bounds --vary mass=20% beta=30% ... --n 200``, a bare ``--vary`` for
the default uncertainty set) the same estimates are also made on N bench variants with the
batch simulator (:func:`evaluate_sweep`), and the report states the minimum ks,
max((31) sustained, (33)), for the nominal and for the uncertain bench (the worst variant),
whether (33) holds on both, and (28) with UB_xdot0 from the reference set and from the
load's achievable speed (valve wide open, per variant).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import sys

from hydroservo_ros.experiment.record import AxisRecord
from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.cylinder import chamber_volumes, derivatives
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.valve import clip_command, f_valve, opening
import numpy as np

#: Samples closer than this to a reference discontinuity are "transient" [s].
DEFAULT_SETTLE = 0.5
#: Floor of the pressure drops in Phi1, Phi2 [Pa] (as the controller's min_pressure_drop).
MIN_DROP = 1.0e5


@njit
def force_rate_and_h(p, states, commands, out_rate, out_h0, out_h1) -> None:
    """Compute dF_p/dt [N/s], H0 [m] and H1 [m^2/s] of eq (21) along a trajectory.

    Args:
        p: Axis parameter vector of the bench.
        states: (n, 4) true states (x, v, P1, P2).
        commands: (n,) valve commands held after each sample.
        out_rate: (n,) written with A1 dP1/dt - A2 dP2/dt.
        out_h0: (n,) written with A1^2/V1 + A2^2/V2.
        out_h1: (n,) written with A1 Phi1/V1 + A2 Phi2/V2 on the branch S(x_v).
    """
    ps, pt = p[L.P_SUPPLY], p[L.P_TANK]
    for k in range(states.shape[0]):
        x, v, p1, p2 = states[k, 0], states[k, 1], states[k, 2], states[k, 3]
        xv = clip_command(p, commands[k])
        d = derivatives(p, x, v, p1, p2, xv, opening(xv))
        out_rate[k] = p[L.A1] * d[2] - p[L.A2] * d[3]
        v1, v2 = chamber_volumes(p, x)
        if xv >= 0.0:
            phi1 = p[L.KQ1P] * math.sqrt(max(ps - p1, MIN_DROP))
            phi2 = p[L.KQ2P] * math.sqrt(max(p2 - pt, MIN_DROP))
        else:
            phi1 = p[L.KQ1N] * math.sqrt(max(p1 - pt, MIN_DROP))
            phi2 = p[L.KQ2N] * math.sqrt(max(ps - p2, MIN_DROP))
        out_h0[k] = p[L.A1] ** 2 / v1 + p[L.A2] ** 2 / v2
        out_h1[k] = p[L.A1] * phi1 / v1 + p[L.A2] * phi2 / v2


def transient_mask(t: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray,
                   settle: float) -> np.ndarray:
    """Mark the samples within ``settle`` s after a jump of the reference or its velocity."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    jump = np.zeros(t.size, dtype=bool)
    speed = np.maximum(np.abs(ref_vel[1:]), np.abs(ref_vel[:-1]))
    jump[1:] = ((np.abs(np.diff(ref_pos)) > 1e-6 + 2.0 * dt * speed)
                | (np.abs(np.diff(ref_vel)) > 1e-3))
    mask = np.zeros(t.size, dtype=bool)
    for k in np.flatnonzero(jump):
        mask |= (t >= t[k]) & (t < t[k] + settle)
    return mask


@dataclasses.dataclass(frozen=True)
class ProfileBound:
    """Bounds estimated from one simulated reference.

    Attributes:
        profile: Reference name.
        ub_force_rate: max |dF_p/dt| over all samples [N/s].
        t_at_max: Time of that maximum [s].
        ks31_all: max |dF_p/dt| / (beta H1) over all samples [-].
        ub_force_rate_sustained: max |dF_p/dt| away from reference discontinuities [N/s].
        ks31_sustained: max |dF_p/dt| / (beta H1) away from discontinuities [-].
        beta_h1_min: min beta H1 [N/s].
        ub_ref_velocity: max |dx^0/dt| [m/s].
        h0_over_h1_max: max H0/H1 [s/m].
    """

    profile: str
    ub_force_rate: float
    t_at_max: float
    ks31_all: float
    ub_force_rate_sustained: float
    ks31_sustained: float
    beta_h1_min: float
    ub_ref_velocity: float
    h0_over_h1_max: float


def profile_bound(bench: BenchParams, axis: str, name: str, record: AxisRecord,
                  settle: float) -> ProfileBound:
    """Evaluate the force-rate bound on one simulated run.

    Args:
        bench: Bench parameters (the true plant: valve gains, volumes, beta).
        axis: Axis name.
        name: Reference name for the report.
        record: The simulated run.
        settle: Samples this long after a reference jump are transient [s].
    """
    p = L.pack_axis(bench, axis)
    n = record.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    force_rate_and_h(p, np.ascontiguousarray(record.state), np.ascontiguousarray(
        record.command), rate, h0, h1)
    beta = p[L.BETA]
    need = np.abs(rate) / (beta * h1)
    steady = ~transient_mask(record.t, record.reference_position, record.reference_velocity,
                             settle)
    k = int(np.argmax(np.abs(rate)))
    return ProfileBound(
        name, float(np.abs(rate).max()), float(record.t[k]), float(need.max()),
        float(np.abs(rate[steady]).max()) if steady.any() else math.nan,
        float(need[steady].max()) if steady.any() else math.nan,
        float((beta * h1).min()), float(np.abs(record.reference_velocity).max()),
        float((h0 / h1).max()))


def deadzone_bound(dz_pos: float, dz_neg: float) -> float:
    """Return the right-hand side of (33), max(|f(d_z+)|, |f(d_z-)|)."""
    return max(abs(f_valve(dz_pos)), abs(f_valve(dz_neg)))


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
    from hydroservo_ros.control.catalog import smc_params
    from hydroservo_ros.control.smc import SmcController
    from hydroservo_ros.experiment.compare import paper_profiles
    from hydroservo_ros.experiment.runner import run_axis

    params = smc_params(config, variant)
    bounds = []
    for name, case in paper_profiles(bench, axis).items():
        rec = run_axis(bench, axis, SmcController(params), case.profile, duration)
        bounds.append(profile_bound(bench, axis, name, rec, settle))
    beta_h1_min = min(b.beta_h1_min for b in bounds)
    ub = max(b.ub_force_rate for b in bounds)
    ub_v = max(b.ub_ref_velocity for b in bounds)
    h_ratio = max(b.h0_over_h1_max for b in bounds)
    va = bench.axis(axis).valve
    p = L.pack_axis(bench, axis)
    # (28): H0/H1 (UB_dFp / (beta H0) + UB_v) <= max(H0/H1) UB_v + UB_dFp / (beta min H1)
    ks28 = h_ratio * ub_v + ub / (beta_h1_min)
    return {
        'params': params, 'profiles': bounds, 'beta': float(p[L.BETA]),
        'ub_force_rate': ub, 'ub_ref_velocity': ub_v,
        'ks31_all': max(b.ks31_all for b in bounds),
        'ks31_sustained': max(b.ks31_sustained for b in bounds),
        'ks31_coarse': ub / beta_h1_min,
        'ks28': ks28,
        'ks33_bench': deadzone_bound(va.deadzone_pos, va.deadzone_neg),
        'ks33_controller': deadzone_bound(params.deadzone_pos, params.deadzone_neg),
    }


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


def achievable_speed(benches, axis: str, threads: int | None = None) -> np.ndarray:
    """Sustained load speed [m/s] with the valve wide open, the faster way, for each bench.

    Each bench runs SPEED_RUN seconds open loop at command +1 from 10 % of the stroke and at
    -1 from 90 % (clipped to +-xv_max by the valve); the speed at the end of the run, when
    the start transient (an overshoot of the hydraulic resonance) has died out, is the
    achievable speed of that direction. Returns the larger of the two.
    """
    from hydroservo_ros.control.simple import OpenLoop, OpenLoopParams
    from hydroservo_ros.experiment.batch import run_batch
    from hydroservo_ros.experiment.profiles import ProfileParams

    stroke = benches[0].axis(axis).cylinder.stroke
    speeds = []
    for command, start in ((1.0, 0.1), (-1.0, 0.9)):
        res = run_batch(benches, OpenLoop(OpenLoopParams(command=command)),
                        ProfileParams(kind='hold', offset=start * stroke), SPEED_RUN, 1e-3,
                        axis, threads=threads, initial_position=start * stroke)
        speeds.append(np.abs(res.final_state[:, L.V]))
    return np.maximum(speeds[0], speeds[1])


def evaluate_sweep(bench: BenchParams, variants, axis: str = 'compression',
                   config: Path | None = None, variant: str | None = None,
                   settle: float = DEFAULT_SETTLE, duration: float = 20.0,
                   threads: int | None = None, progress=None) -> dict:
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

    Returns:
        A dict: 'params', 'n', 'specs', 'ub_ref_velocity' [m/s], and per requirement (keys
        'ks31_sustained', 'ks31_all', 'ks28', 'ks28_speed', 'ks33_bench', 'ks_min',
        'ub_force_rate', 'ub_force_rate_sustained', 'speed') an array over
        [nominal, variant 0, ...] under 'rows', with 'nominal', 'uncertain' (max over all
        rows; min for nothing) and 'p95' (over the variants) summaries.
    """
    from hydroservo_ros.control.catalog import smc_params
    from hydroservo_ros.control.smc import SmcController
    from hydroservo_ros.experiment.batch import run_batch
    from hydroservo_ros.experiment.compare import paper_profiles

    params = smc_params(config, variant)
    benches = [bench] + list(variants.benches)
    cases = paper_profiles(bench, axis)
    runs, done = (len(cases) + 2) * len(benches), 0

    def report(rows: int) -> None:
        if progress is not None:
            progress(done + rows)

    per_profile = []
    ub_v = 0.0
    for case in cases.values():
        res = run_batch(benches, SmcController(params), case.profile, duration, 1e-3, axis,
                        bounds=True, settle=settle, threads=threads, progress=report)
        done += len(benches)
        per_profile.append(res.metrics)
        ub_v = max(ub_v, float(np.abs(res.reference_velocity).max()))
    speed = achievable_speed(benches, axis, threads)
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
        'ks28': ratio * ub_v + ub / bh1,
        'ks28_speed': ratio * speed + ub / bh1,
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
    from hydroservo_ros.experiment.sweep import add_uncertainty_arguments

    add_uncertainty_arguments(parser, 'the nominal bench only')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run_sweep(args: argparse.Namespace, bench: BenchParams) -> int:
    """Run the sweep part of ``smc-bounds``; 0 if ks > the uncertain bench's minimum ks."""
    from hydroservo_ros.experiment.sweep import Progress, uncertainty_specs
    from hydroservo_ros.experiment.uncertainty import generate

    try:
        variants = generate(bench, uncertainty_specs(args), args.n, args.seed, args.axis)
        progress = Progress(5 * (args.n + 1), 'smc-bounds', not args.no_progress)
        try:
            result = evaluate_sweep(bench, variants, args.axis, args.config, args.variant,
                                    args.settle, threads=args.threads or None,
                                    progress=progress)
        finally:
            progress.close()
    except ValueError as exc:
        print(f'smc-bounds: {exc}', file=sys.stderr)
        return 2
    print(format_sweep_report(result, args.axis, args.settle))
    return 0 if result['params'].ks > result['uncertain']['ks_min'] else 1


# --- Super-twisting gain conditions (``smc-bounds --super-twisting``) ------------------------
#
# Law (variant super_twisting): nu = kp e + u_st + (H0/H1)^ v_ff, u_st = k1 |e|^(1/2) sign(e)
# + v, v' = k2 sign(e). By eq (26), with the feed-forward, e' = -(H1/H0) (kp e + u_st) +
# (H1/H0) w, w = dF_p/dt / (beta H1) + (H0/H1) (dx^0/dt - v_ff) (the quantity of (31), in
# units of nu). In the controller's coordinate sigma = (H0/H1)^ e this is
# sigma' = -Gamma u_st + Gamma w, Gamma = (H1/H0) / (H1/H0)^ the ratio of the bench's input
# gain to the controller's, and k1 |e|^(1/2) = k1 ((H1/H0)^)^(1/2) |sigma|^(1/2). With
# |d(Gamma w)/dt| <= L and Gamma in [Gm, GM], Levant's sufficient conditions (A. Levant,
# "Sliding order and sliding accuracy in sliding mode control", Int. J. Control 58(6), 1993;
# in the form of Levant, Int. J. Control 76(9/10), 2003) for the super-twisting algorithm are
#     k2 > L / Gm,   k1_sigma^2 >= 4 L GM (k2 + L) / (Gm^2 (Gm k2 - L)),
# which for Gm = GM = 1 is the familiar k2 > L, k1^2 >= 4 L (k2 + L) / (k2 - L). L is estimated
# the way (31) is: by simulating the bench in closed loop with the configured super-twisting
# law over the reference set and differentiating w = dF_p/dt / (beta H1) sample to sample.
# The dead zone makes w jump (the flow switches on at f(d_z)), so L is reported twice: over
# the sustained samples, and with the samples near a dead-zone crossing of the command
# excluded (the Lipschitz part the super-twisting algorithm can reject; the jumps are what the
# integrator's error band handles, docs/controllers.md).

#: Samples this close to a dead-zone crossing of the command are excluded from L [s].
DEADZONE_GUARD = 0.02


def super_twisting_gains(lipschitz: float, gamma_min: float = 1.0,
                         gamma_max: float = 1.0, k2: float | None = None
                         ) -> tuple[float, float]:
    """Levant's sufficient super-twisting gains for a disturbance of slope ``lipschitz``.

    Args:
        lipschitz: L, bound of |d/dt (Gamma w)| (units of u per second).
        gamma_min: Lower bound Gm > 0 of the input-gain ratio.
        gamma_max: Upper bound GM >= Gm.
        k2: The integral gain to evaluate the k1 condition at (None: 1.5 L / Gm).

    Returns:
        (k2_min, k1_min): k2 must exceed k2_min; k1 (in sigma units) must be at least k1_min
        for the given k2 (inf when k2 <= k2_min).
    """
    if not (lipschitz >= 0.0 and 0.0 < gamma_min <= gamma_max):
        raise ValueError(f'need L >= 0 and 0 < Gm <= GM, got {lipschitz!r}, {gamma_min!r}, '
                         f'{gamma_max!r}')
    k2_min = lipschitz / gamma_min
    if k2 is None:
        k2 = 1.5 * k2_min
    if k2 <= k2_min:
        return k2_min, math.inf
    k1_sq = 4.0 * lipschitz * gamma_max * (k2 + lipschitz) / (
        gamma_min ** 2 * (gamma_min * k2 - lipschitz))
    return k2_min, math.sqrt(k1_sq)


def deadzone_crossing_mask(t: np.ndarray, command: np.ndarray, dz_pos: float, dz_neg: float,
                           guard: float = DEADZONE_GUARD) -> np.ndarray:
    """Mark the samples within ``guard`` s of the command entering or leaving the dead zone."""
    region = np.where(command >= dz_pos, 1, np.where(command <= dz_neg, -1, 0))
    change = np.flatnonzero(np.diff(region) != 0) + 1
    mask = np.zeros(t.size, dtype=bool)
    for k in change:
        mask |= np.abs(t - t[k]) <= guard
    return mask


def super_twisting_profile(bench: BenchParams, axis: str, record: AxisRecord, params,
                           settle: float) -> dict:
    """Slope of w = dF_p/dt / (beta H1) and the input-gain ratio on one simulated run."""
    from hydroservo_ros.control import smc

    p = L.pack_axis(bench, axis)
    n = record.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    force_rate_and_h(p, np.ascontiguousarray(record.state),
                     np.ascontiguousarray(record.command), rate, h0, h1)
    w = rate / (p[L.BETA] * h1)
    dt = float(record.t[1] - record.t[0])
    slope = np.zeros(n)
    slope[1:] = np.abs(np.diff(w)) / dt
    cp = smc.pack(params, dt)
    meas = record.measurement
    ratio = np.array([smc.h_ratio(cp, meas[k, 0], record.command[k], meas[k, 1], meas[k, 2],
                                  meas[k, 3]) for k in range(n)])
    gamma = (h1 / h0) * ratio          # bench H1/H0 over the controller's (H1/H0)^
    steady = ~transient_mask(record.t, record.reference_position, record.reference_velocity,
                             settle)
    va = bench.axis(axis).valve
    smooth = steady & ~deadzone_crossing_mask(record.t, record.command, va.deadzone_pos,
                                              va.deadzone_neg)
    open_ = np.abs(record.command) > 0.0

    def peak(values, mask):
        return float(values[mask].max()) if mask.any() else math.nan

    return {'lipschitz_sustained': peak(slope, steady),
            'lipschitz_smooth': peak(slope, smooth),
            'gamma_min': float(gamma[steady & open_].min()),
            'gamma_max': float(gamma[steady & open_].max()),
            'h_ratio_max': float(ratio.max())}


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
    from hydroservo_ros.control.catalog import smc_params
    from hydroservo_ros.control.smc import SmcController
    from hydroservo_ros.experiment.compare import paper_profiles
    from hydroservo_ros.experiment.runner import run_axis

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
