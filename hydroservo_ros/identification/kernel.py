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

"""Compiled replay of recorded valve commands, re-initialised at every segment start."""

from __future__ import annotations

from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.integrator import rk4_period
from hydroservo_ros.model.supply import update_supply
import numpy as np


@njit
def replay_segments(p, dt, cmd, supply, init, starts, ends, max_step, out) -> None:
    """Simulate segments of a recording with the recorded commands held (ZOH).

    Segment j starts at sample ``starts[j]`` in state ``init[j]`` (x, v, P1, P2) and runs to
    sample ``ends[j] - 1``; command ``cmd[k]`` is held over ``dt[k]`` from sample k to k + 1,
    as the controller held it, and so is ``supply[k]`` when given. Rows of ``out`` outside
    every segment are left untouched.

    Args:
        p: Axis parameter vector (not modified).
        dt: Sample intervals [s], dt[k] = t[k + 1] - t[k].
        cmd: Recorded valve commands.
        supply: Supply pressure P_s per period [Pa]; empty for the bench's supply model.
        init: Initial states of the segments, shape (n_segments, 4).
        starts: First sample of each segment.
        ends: One past the last sample of each segment.
        max_step: Longest RK4 step [s].
        out: Simulated (x, P1, P2) per sample, shape (n, 3), written.
    """
    q = p.copy()
    recorded = supply.shape[0] > 0
    state = np.empty(4)
    for j in range(starts.shape[0]):
        state[:] = init[j]
        k0 = starts[j]
        q[L.P_SUPPLY] = q[L.P_SUPPLY_0]
        out[k0, 0], out[k0, 1], out[k0, 2] = state[0], state[2], state[3]
        for k in range(k0, ends[j] - 1):
            if recorded:
                q[L.P_SUPPLY] = supply[k]
            else:
                update_supply(q, state, cmd[k])
            rk4_period(q, state, cmd[k], dt[k], max_step)
            out[k + 1, 0], out[k + 1, 1], out[k + 1, 2] = state[0], state[2], state[3]
