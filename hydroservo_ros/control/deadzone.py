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

"""On-line estimate of the valve's dead zone (d_z+, d_z-): the edge-tracking law.

The paper's section 6 proposes "linear control with adaptive compensation of the dead-zone"
(its ref. [23], not identified in the text available here). The valve of this bench has no
flow for d_z- < x_v < d_z+ and the full flow f(x_v) outside (eqs 2-3): the load moves, in the
command's direction, if and only if the command is beyond the edge (up to leakage creep and
the lag of the pressure build-up). That makes each edge observable whenever the command is
near it, and gives this estimator, per edge (written for d_z+; d_z- is its mirror image):

    d(dz+^)/dt = rate (x_v - dz+^)  while, for at least ``hold`` seconds,
        (i)  x_v > dz+^ and |v^| <= v_still   (a command above the estimate that does not
             move the load: the edge is higher, dz+^ < x_v <= d_z+), or
        (ii) 0 < x_v < dz+^ and v^ >= v_move   (the load moves with a command below the
             estimate: the edge is lower, d_z+ <= x_v < dz+^);
    dz+^ frozen otherwise (poor excitation: the command away from the edge, or the evidence
    not persistent, e.g. the pressure transient right after the valve opens),

with the estimate projected on [0, dz_max]. In both cases x_v lies between dz+^ and d_z+, so
the step towards x_v (rate T <= 1) never increases |dz+^ - d_z+|: V = (dz+^ - d_z+)^2 is
non-increasing, and it decreases at every sample with evidence. The estimate converges to the
edge from either side as long as the loop brings the command near it (which it does at every
reversal and at rest). v^ is the controller's filtered-derivative velocity estimate.

Both laws use it: the P-PI cascade compensates its current estimate (eq 9), the sliding-mode
laws raise ks to keep condition (33) with a margin over the estimate.
"""

from __future__ import annotations

from typing import Any

from hydroservo_ros.model._jit import njit
from hydroservo_ros.params import param

#: Values of a law's ``deadzone`` parameter.
DEADZONE_MODES = ('fixed', 'adaptive')


# The parameters of the estimator, declared once for every law that uses it (a dataclass
# field must be a new object in each class: these return one).
def mode_param(use: str) -> Any:
    """Return the ``deadzone`` field: fixed, or adaptive (this module); ``use``: its effect."""
    return param('fixed', '-', 'paper section 6 (ref. [23]); control/deadzone.py',
                 f'fixed: {use} the configured deadzone_pos/neg; adaptive: start there and '
                 'track the edges on line (control/deadzone.py)', choices=DEADZONE_MODES)


def rate_param() -> Any:
    """Return the ``deadzone_adaptation_rate`` field."""
    return param(20.0, '1/s', 'assumed (docs/controllers.md, adaptive dead zone)',
                 'rate at which an estimate moves towards the command when the evidence holds',
                 low=0.0, high=1.0e3)


def hold_param() -> Any:
    """Return the ``deadzone_hold_time`` field."""
    return param(0.03, 's', 'assumed (a few pressure-transient times 1/omega, '
                 'docs/controllers.md)',
                 'the evidence on an edge must persist this long before the estimate moves',
                 low=0.0, high=1.0)


def still_param() -> Any:
    """Return the ``deadzone_still_speed`` field."""
    return param(1.0e-3, 'm/s', 'assumed (above the leakage creep of the nominal bench)',
                 'the load counts as at rest below this speed', low=0.0, high=0.1)


def move_param() -> Any:
    """Return the ``deadzone_move_speed`` field."""
    return param(3.0e-3, 'm/s', 'assumed (below the slowest valve-driven speed, about 5 mm/s)',
                 'the load counts as moving above this speed', low=0.0, high=0.1)


def max_param() -> Any:
    """Return the ``deadzone_max`` field."""
    return param(0.5, '', 'assumed (bound of the projection)',
                 'the estimates stay in [0, deadzone_max] and [-deadzone_max, 0]',
                 low=0.0, high=0.9)


def check_bounds(prefix: str, mode: str, pos: float, neg: float, dz_max: float,
                 command_limit: float) -> None:
    """Check that ``deadzone_max`` bounds the initial estimates, below the command limit.

    Raises:
        ParameterError: naming the parameters and their values.
    """
    from hydroservo_ros.params import ParameterError
    if mode == 'adaptive' and (dz_max >= command_limit or pos > dz_max or -neg > dz_max):
        raise ParameterError(f'parameter {prefix}deadzone_max = {dz_max!r} must bound the '
                             f'initial estimates {pos!r}/{neg!r} and lie below '
                             f'{prefix}command_limit')


@njit
def track_edges(s, i_pos: int, i_neg: int, i_timer: int, cmd: float, v_hat: float,
                rate: float, hold: float, v_still: float, v_move: float, dz_max: float,
                period: float) -> None:
    """One sample of the edge-tracking estimator (module docstring).

    Args:
        s: Controller state vector; s[i_pos], s[i_neg] are the estimates, s[i_timer] the time
            the current evidence has lasted (signed: + for d_z+, - for d_z-) [s].
        i_pos: Index of dz+^.
        i_neg: Index of dz-^.
        i_timer: Index of the evidence timer.
        cmd: Valve command x_v of this sample (after saturation).
        v_hat: Velocity estimate [m/s].
        rate: Adaptation rate [1/s].
        hold: Persistence required before adapting [s].
        v_still: Speed below which the load is at rest [m/s].
        v_move: Speed above which the load is moving [m/s].
        dz_max: Bound of the estimates' magnitude.
        period: Control period [s].
    """
    pos = s[i_pos]
    neg = s[i_neg]
    side = 0.0
    if cmd > 0.0:
        if (cmd > pos and abs(v_hat) <= v_still) or (cmd < pos and v_hat >= v_move):
            side = 1.0
    elif cmd < 0.0:
        if (cmd < neg and abs(v_hat) <= v_still) or (cmd > neg and v_hat <= -v_move):
            side = -1.0
    timer = s[i_timer]
    if side == 0.0 or side * timer < 0.0:
        timer = 0.0
    timer += side * period
    s[i_timer] = timer
    if abs(timer) < hold:
        return
    gain = min(rate * period, 1.0)
    if side > 0.0:
        s[i_pos] = min(max(pos + gain * (cmd - pos), 0.0), dz_max)
    else:
        s[i_neg] = min(max(neg + gain * (cmd - neg), -dz_max), 0.0)
