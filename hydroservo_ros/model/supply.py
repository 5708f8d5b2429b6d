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

"""Supply pressure of the optional pump-and-relief model (``supply.model: pump_relief``).

A fixed-displacement pump delivering ``pump_flow`` Q_p, with a relief valve to tank that
passes what the axes do not take: Merritt, *Hydraulic Control Systems* (Wiley, 1967), the
constant-pressure supply of a fixed-displacement pump with a relief valve. Steady state of
the supply line for a delivered flow Q (into the chambers, both axes):

* Q <= Q_p: the relief passes Q_p - Q, and its override gives
  P_s = P_c + (Q_p - Q) / K_r, falling with the flow from ``supply_pressure`` at Q = 0;
* Q > Q_p: the relief is shut, the pump's internal leakage C_l sets
  P_s = P_c - (Q - Q_p) / C_l, a steep fall (the pump cannot deliver more).

P_c = supply_pressure - Q_p / K_r is the relief's cracking pressure. Deviation (docs/model.md):
the supply line has no volume of its own; the static P_s is solved at the start of every
control period, from the state and the held command, and held over it like the command.
The default (``constant``) never calls this module, so it stays bit for bit the constant
supply.
"""

from __future__ import annotations

from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.valve import clip_command, opening, reg_root

#: Bisection steps of :func:`solve_supply` (resolution 1e-12 of the bracket).
_ITERATIONS = 40


@njit
def pump_curve(p, q: float) -> float:
    """Return the supply pressure P_s [Pa] at delivered flow ``q`` [m^3/s] (module docstring)."""
    qp = p[L.Q_PUMP]
    crack = p[L.P_SUPPLY_0] - qp / p[L.K_PUMP_RELIEF]
    if q <= qp:
        return crack + (qp - q) / p[L.K_PUMP_RELIEF]
    return crack - (q - qp) / p[L.C_PUMP_LEAK]


@njit
def delivered_flow(p, state, xv: float, g: float, ps: float) -> float:
    """Return the flow from the pump into one axis at supply ``ps`` [m^3/s], eqs (2)-(3).

    P->A for x_v >= d_z+, P->B for x_v <= d_z-, the leakages c1 and c3 in the dead zone.
    """
    delta = p[L.LAMINAR_DP]
    if xv >= p[L.DZ_POS]:
        return p[L.KQ1P] * g * reg_root(ps - state[2], delta)
    if xv <= p[L.DZ_NEG]:
        return p[L.KQ2N] * g * reg_root(ps - state[3], delta)
    return p[L.C1] * (ps - state[2]) + p[L.C3] * (ps - state[3])


@njit
def solve_supply(pa, sa, ua: float, pb, sb, ub: float, weight_b: float) -> float:
    """Return the P_s [Pa] where the pump curve meets the axes' demand (bisection).

    P - pump_curve(Q_a(P) + weight_b Q_b(P)) increases with P, from below zero at tank
    pressure to above zero at max(supply_pressure, chamber pressures).

    Args:
        pa: Parameter vector of the first axis.
        sa: State [x, v, P1, P2] of the first axis.
        ua: Valve command of the first axis, in [-1, 1].
        pb: Parameter vector of the second axis.
        sb: State of the second axis.
        ub: Valve command of the second axis.
        weight_b: 1 when the second axis draws from the pump too, 0 for one axis alone.
    """
    xa = clip_command(pa, ua)
    ga = opening(xa)
    xb = clip_command(pb, ub)
    gb = opening(xb)
    lo = pa[L.P_TANK]
    hi = max(pa[L.P_SUPPLY_0], sa[2], sa[3])
    if weight_b != 0.0:
        hi = max(hi, sb[2], sb[3])
    q = delivered_flow(pa, sa, xa, ga, lo) + weight_b * delivered_flow(pb, sb, xb, gb, lo)
    if lo - pump_curve(pa, q) >= 0.0:
        return lo
    for _ in range(_ITERATIONS):
        mid = 0.5 * (lo + hi)
        q = (delivered_flow(pa, sa, xa, ga, mid)
             + weight_b * delivered_flow(pb, sb, xb, gb, mid))
        if mid - pump_curve(pa, q) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit
def update_supply(p, state, u: float) -> None:
    """Set p[P_SUPPLY] for the coming period of one axis alone (pump-and-relief model only)."""
    if p[L.SUPPLY_MODEL] != 0.0:
        p[L.P_SUPPLY] = solve_supply(p, state, u, p, state, u, 0.0)
