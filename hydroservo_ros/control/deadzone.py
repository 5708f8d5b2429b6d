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

from hydroservo_ros.model._jit import njit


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
