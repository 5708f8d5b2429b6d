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

"""Bode-criterion tuning of the P-PI cascade (paper section 3.2) and the ``tune-linear`` CLI.

As the paper prescribes, the nonlinear blocks (dead-zone compensation, saturations) are
neglected and the Bode criterion is applied to both loops of the linearized model
(:mod:`hydroservo_ros.control.linearization`):

* inner velocity loop L_v(s) = kv (1 + 1/(Ti s)) F(s) H_v(s), with F(s) of eq (7) and
  H_v(s) = 1/(tau_v s + 1) the velocity-estimate filter of Figure 1 (its derivative part is
  the s of the velocity): kv and Ti are solved so that |L_v(j w_v)| = 1 and
  arg L_v(j w_v) = -180 deg + PM_v at the target crossover w_v. When the plant alone already
  has more phase than needed, the PI zero is placed a decade below the crossover instead
  (the margin is then larger than asked, and the report says so);
* outer position loop L_x(s) = kp T_v(s) / s, T_v the closed inner loop from velocity
  reference to velocity: a P controller has one degree of freedom, so kp sets the crossover
  w_x; if the phase margin there is below PM_x the crossover is lowered until it is met.

The sampling (backward Euler at T = 1 ms, a delay of about T/2) is neglected: the crossovers
are far below 1/T. python-control (the optional ``tuning`` extra) computes the loops and the
achieved margins; it is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import sys
from typing import Any

from hydroservo_ros.control.linear import LinearParams, NODE_NAME
from hydroservo_ros.control.linearization import (DEFAULT_VALVE, Linearization,
                                                  linearize, load_bench_or_default)
from hydroservo_ros.params import ParameterError, to_ros_yaml
import numpy as np

#: Defaults of the targets: what the paper's gains (eq 36) achieve on the nominal bench
#: linearized at x_v = 0.5 with the default velocity filter (inner crossover 5.55 rad/s with
#: 87.35 deg), so the defaults give back kv = 0.108, Ti = 0.002 s; the outer loop's 1 rad/s
#: gives back kp = 1 1/s (its margin is then about 80 deg, above the minimum asked).
DEFAULT_INNER_CROSSOVER = 5.553
DEFAULT_INNER_MARGIN = 87.35
DEFAULT_OUTER_CROSSOVER = 1.0
DEFAULT_OUTER_MARGIN = 60.0


def require_control() -> Any:
    """Import python-control, or exit with a message naming the ``tuning`` extra."""
    try:
        import control
    except ImportError as exc:
        raise SystemExit('tune-linear needs python-control: install the optional extra with '
                         "pip install 'hydroservo_ros[tuning]' (or pip install control)"
                         ) from exc
    return control


@dataclasses.dataclass(frozen=True)
class LoopMargins:
    """Achieved margins of one loop.

    Attributes:
        crossover: Gain crossover frequency [rad/s].
        phase_margin: Phase margin [deg].
        gain_margin: Gain margin [-] (inf if the phase never crosses -180 deg).
        phase_crossover: Phase crossover frequency [rad/s] (NaN if none).
    """

    crossover: float
    phase_margin: float
    gain_margin: float
    phase_crossover: float


@dataclasses.dataclass(frozen=True)
class TuningResult:
    """Gains found and the margins they achieve."""

    kp: float
    kv: float
    integral_time: float
    inner: LoopMargins
    outer: LoopMargins
    notes: tuple[str, ...]


def _plant(control: Any, lin: Linearization) -> Any:
    return control.tf(lin.f_num, lin.f_den)


def _velocity_filter(control: Any, tau_v: float) -> Any:
    return control.tf([1.0], [tau_v, 1.0]) if tau_v > 0.0 else control.tf([1.0], [1.0])


def _pi(control: Any, kv: float, ti: float) -> Any:
    if math.isinf(ti):
        return control.tf([kv], [1.0])
    return control.tf([kv * ti, kv], [ti, 0.0])


def _margins(control: Any, loop: Any) -> LoopMargins:
    gm, pm, wcg, wcp = control.margin(loop)
    return LoopMargins(float(wcp), float(pm), float(gm),
                       float(wcg) if np.isfinite(wcg) else math.nan)


def _freq(sys_: Any, w: float) -> complex:
    return complex(np.squeeze(sys_(1j * w)))


def inner_loop(control: Any, lin: Linearization, kv: float, ti: float, tau_v: float) -> Any:
    """Open inner loop L_v(s) = kv (1 + 1/(Ti s)) F(s) / (tau_v s + 1)."""
    return _pi(control, kv, ti) * _plant(control, lin) * _velocity_filter(control, tau_v)


def outer_loop(control: Any, lin: Linearization, kp: float, kv: float, ti: float,
               tau_v: float) -> Any:
    """Open outer loop L_x(s) = kp T_v(s) / s (position measured directly)."""
    forward = _pi(control, kv, ti) * _plant(control, lin)
    t_v = control.feedback(forward, _velocity_filter(control, tau_v))
    return kp * t_v * control.tf([1.0], [1.0, 0.0])


def tune(lin: Linearization, inner_crossover: float, inner_margin: float,
         outer_crossover: float, outer_margin: float, tau_v: float) -> TuningResult:
    """Bode-criterion gains of the P-PI cascade for the target crossovers and margins.

    Args:
        lin: Linearized model (F(s) of eq 7).
        inner_crossover: Target crossover of the velocity loop [rad/s].
        inner_margin: Target phase margin of the velocity loop [deg].
        outer_crossover: Target crossover of the position loop [rad/s].
        outer_margin: Minimum phase margin of the position loop [deg].
        tau_v: Time constant of the velocity-estimate filter [s].

    Raises:
        ValueError: if the inner target cannot be met by a PI (the plant lags too much).
    """
    control = require_control()
    notes: list[str] = []
    w = inner_crossover
    plant_f = _freq(_plant(control, lin) * _velocity_filter(control, tau_v), w)
    phase_needed = math.radians(-180.0 + inner_margin) - math.atan2(plant_f.imag, plant_f.real)
    phase_needed = math.atan2(math.sin(phase_needed), math.cos(phase_needed))
    if phase_needed <= -math.pi / 2 + 1e-6:
        low = 90.0 + math.degrees(math.atan2(plant_f.imag, plant_f.real))
        raise ValueError(f'inner phase margin {inner_margin:g} deg at {w:g} rad/s is out of '
                         f'reach: a PI (phase between -90 and 0 deg) gives margins of '
                         f'{low:.4g} to {low + 90.0:.4g} deg there; raise the margin or '
                         'change the crossover')
    if phase_needed >= 0.0:
        ti = 10.0 / w
        notes.append(f'the plant has more phase than needed at {w:g} rad/s: PI zero placed a '
                     'decade below the crossover, the margin is above the target')
    else:
        ti = 1.0 / (w * math.tan(-phase_needed))
    pi_gain = abs(complex(1.0, -1.0 / (w * ti)))
    kv = 1.0 / (abs(plant_f) * pi_gain)
    inner = _margins(control, inner_loop(control, lin, kv, ti, tau_v))

    def outer_at(wx: float) -> tuple[float, float]:
        loop1 = outer_loop(control, lin, 1.0, kv, ti, tau_v)
        value = _freq(loop1, wx)
        kp_w = 1.0 / abs(value)
        pm = 180.0 + math.degrees(math.atan2(value.imag, value.real))
        return kp_w, pm

    wx = outer_crossover
    kp, pm = outer_at(wx)
    if pm < outer_margin:
        lo, hi = 1e-4 * wx, wx
        for _ in range(80):
            mid = math.sqrt(lo * hi)
            if outer_at(mid)[1] >= outer_margin:
                lo = mid
            else:
                hi = mid
        wx = lo
        kp, pm = outer_at(wx)
        notes.append(f'outer crossover lowered to {wx:.4g} rad/s to keep the phase margin '
                     f'>= {outer_margin:g} deg')
    outer = _margins(control, outer_loop(control, lin, kp, kv, ti, tau_v))
    return TuningResult(kp, kv, ti, inner, outer, tuple(notes))


def margins_of(lin: Linearization, params: LinearParams) -> tuple[LoopMargins, LoopMargins]:
    """Margins that the gains of ``params`` achieve on ``lin`` (inner, outer)."""
    control = require_control()
    tau_v = params.velocity_filter_time
    return (_margins(control, inner_loop(control, lin, params.kv, params.integral_time, tau_v)),
            _margins(control, outer_loop(control, lin, params.kp, params.kv,
                                         params.integral_time, tau_v)))


def _fmt(m: LoopMargins) -> str:
    gm = 'inf' if not math.isfinite(m.gain_margin) else f'{20 * math.log10(m.gain_margin):.3g} dB'
    return (f'crossover {m.crossover:.4g} rad/s, phase margin {m.phase_margin:.4g} deg, '
            f'gain margin {gm}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``tune-linear``."""
    parser.add_argument('--axis', default='compression', choices=('compression', 'traction'))
    parser.add_argument('--bench', type=Path, default=None, metavar='YAML',
                        help='bench parameter file (default: config/bench.yaml)')
    parser.add_argument('--valve', type=float, default=DEFAULT_VALVE,
                        help='valve opening of the linearization point (default: '
                        f'{DEFAULT_VALVE})')
    parser.add_argument('--config', type=Path, default=None, metavar='YAML',
                        help='linear controller file whose other parameters are kept '
                        '(default: config/linear_controller.yaml)')
    parser.add_argument('--inner-crossover', type=float, default=DEFAULT_INNER_CROSSOVER,
                        metavar='RAD_S', help='velocity-loop crossover target [rad/s]')
    parser.add_argument('--inner-margin', type=float, default=DEFAULT_INNER_MARGIN,
                        metavar='DEG', help='velocity-loop phase margin target [deg]')
    parser.add_argument('--outer-crossover', type=float, default=DEFAULT_OUTER_CROSSOVER,
                        metavar='RAD_S', help='position-loop crossover target [rad/s]')
    parser.add_argument('--outer-margin', type=float, default=DEFAULT_OUTER_MARGIN,
                        metavar='DEG', help='position-loop minimum phase margin [deg]')
    parser.add_argument('--out', type=Path, default=Path('results/linear_tuned.yaml'),
                        help='YAML to write (default: results/linear_tuned.yaml)')
    from hydroservo_ros.claim import add_force_argument
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run ``tune-linear``; returns the exit code."""
    from hydroservo_ros.control.catalog import linear_params
    from hydroservo_ros.claim import claim_file, OutputExistsError

    require_control()
    try:
        claim_file(args.out, args.force)
        bench = load_bench_or_default(args.bench)
        base = linear_params(args.config)
        lin = linearize(bench, args.axis, args.valve)
        result = tune(lin, args.inner_crossover, args.inner_margin, args.outer_crossover,
                      args.outer_margin, base.velocity_filter_time)
        tuned = dataclasses.replace(base, kp=result.kp, kv=result.kv,
                                    integral_time=result.integral_time)
        paper_inner, paper_outer = margins_of(lin, LinearParams(
            velocity_filter_time=base.velocity_filter_time))
    except (ValueError, ParameterError, OutputExistsError) as exc:
        print(f'tune-linear: {exc}', file=sys.stderr)
        return 2
    print(f'Bode tuning of the P-PI cascade, {args.axis} axis linearized at x_v = '
          f'{args.valve:g} (k_f = {lin.k_f:.4g} m/s, omega = {lin.omega:.4g} rad/s, '
          f'damping = {lin.damping:.3g}), velocity filter {base.velocity_filter_time:g} s')
    print(f'  kp = {result.kp:.5g} 1/s, kv = {result.kv:.5g} s/m, '
          f'integral_time = {result.integral_time:.5g} s')
    print(f'  inner loop: {_fmt(result.inner)}')
    print(f'  outer loop: {_fmt(result.outer)}')
    for note in result.notes:
        print(f'  note: {note}')
    print('paper eq (36) (kp = 1, kv = 0.108, Ti = 0.002) on the same model:')
    print(f'  inner loop: {_fmt(paper_inner)}')
    print(f'  outer loop: {_fmt(paper_outer)}')
    args.out.parent.mkdir(parents=True, exist_ok=True)
    header = (f'# Written by python -m hydroservo_ros tune-linear: Bode criterion on the '
              f'{args.axis} axis linearized at x_v = {args.valve:g};\n'
              f'# inner {_fmt(result.inner)};\n# outer {_fmt(result.outer)}.\n')
    args.out.write_text(header + to_ros_yaml(tuned, NODE_NAME))
    print(f'wrote {args.out}')
    return 0
