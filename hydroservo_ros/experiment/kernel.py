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

"""The compiled closed loop of one axis: sample sensors, run the law, hold, integrate."""

from __future__ import annotations

from hydroservo_ros.control.kernel import controller_step
from hydroservo_ros.control.kinds import FAULT
from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.integrator import rk4_period
from hydroservo_ros.model.sensors import measure
from hydroservo_ros.model.supply import update_supply
import numpy as np


@njit
def closed_loop(p, sp, state, period, max_step, ref_pos, ref_vel, z, kind, cp, cs,
                out_state, out_meas, out_cmd, out_fault) -> None:
    """Run ``ref_pos.shape[0]`` control periods of one axis.

    Row k of the outputs: state and readings at t_k = k period, the command computed from them
    (held over [t_k, t_k+1)), and the controller's fault flag after the update. ``state`` and
    the controller state ``cs`` are advanced in place. A pump-and-relief supply sets P_s for
    each period on a copy of ``p`` (:func:`~hydroservo_ros.model.supply.update_supply`).
    """
    if p[L.SUPPLY_MODEL] != 0.0:
        p = p.copy()
    meas = np.empty(out_meas.shape[1])
    for k in range(ref_pos.shape[0]):
        t = k * period
        out_state[k, :] = state
        measure(p, sp, state, z[k], meas)
        out_meas[k, :] = meas
        u = controller_step(kind, cp, cs, t, meas, ref_pos[k], ref_vel[k])
        out_cmd[k] = u
        out_fault[k] = cs[FAULT] != 0.0
        update_supply(p, state, u)
        rk4_period(p, state, u, period, max_step)


@njit
def guarded_closed_loop(p, sp, state, period, max_step, ref_pos, ref_vel, z, kind, cp, cs,
                        guard_lo, guard_hi, out_state, out_meas, out_cmd, out_fault) -> None:
    """:func:`closed_loop` with a position guard (the excite profile's).

    From the first reading outside [guard_lo, guard_hi] on, the reference is NaN: the
    controller latches a fault and commands neutral for the rest of the run.
    """
    if p[L.SUPPLY_MODEL] != 0.0:
        p = p.copy()
    meas = np.empty(out_meas.shape[1])
    tripped = False
    for k in range(ref_pos.shape[0]):
        t = k * period
        out_state[k, :] = state
        measure(p, sp, state, z[k], meas)
        out_meas[k, :] = meas
        tripped = tripped or not (guard_lo <= meas[0] <= guard_hi)
        r, rv = (np.nan, np.nan) if tripped else (ref_pos[k], ref_vel[k])
        u = controller_step(kind, cp, cs, t, meas, r, rv)
        out_cmd[k] = u
        out_fault[k] = cs[FAULT] != 0.0
        update_supply(p, state, u)
        rk4_period(p, state, u, period, max_step)
