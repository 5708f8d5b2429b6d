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

"""The simulated bench: two valve-cylinder axes on one pump (constant pressure by default).

:class:`AxisPlant` integrates one axis over control periods; :class:`BenchPlant` holds both
axes, the shared pump sensor and the noise generator, and is what the plant_sim node, the rig
emulator and the generic (Python-controller) lockstep path drive.
"""

from __future__ import annotations

import math

from hydroservo_ros.model import layout as L
from hydroservo_ros.model.integrator import rk4_period
from hydroservo_ros.model.measurement import AXES, AxisMeasurement
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.sensors import measure, noise_draws
from hydroservo_ros.model.supply import solve_supply, update_supply
import numpy as np


def equilibrium_state(p: np.ndarray, x0: float) -> np.ndarray:
    """Return the static equilibrium at position ``x0`` with the valve closed.

    The rod chamber sits at the pressure where its dead-zone leakages balance,
    (c3 P_p + c4 P_t) / (c3 + c4) (mid-pressure when there is no leakage), and the bottom
    pressure balances gravity: A1 P1 - A2 P2 + F_gravity = 0, so the load starts at rest
    with zero acceleration. (With leakage the closed valve still lets the load creep slowly;
    test_model.py checks the creep speed against its analytic value.)
    """
    c3, c4 = p[L.C3], p[L.C4]
    ps, pt = p[L.P_SUPPLY], p[L.P_TANK]
    p2 = (c3 * ps + c4 * pt) / (c3 + c4) if c3 + c4 > 0.0 else 0.5 * (ps + pt)
    p1 = (p[L.A2] * p2 - p[L.F_GRAVITY]) / p[L.A1]
    return np.array([x0, 0.0, p1, p2])


class AxisPlant:
    """One axis of eqs (1)-(3), integrated with RK4 over zero-order-hold periods.

    Args:
        bench: Bench parameters.
        name: 'compression' or 'traction'.
    """

    def __init__(self, bench: BenchParams, name: str) -> None:
        self.name = name
        self.params = L.pack_axis(bench, name)
        self.sensor_params = L.pack_sensors(bench, name)
        self.max_step = bench.simulation.max_step
        self.initial_state = equilibrium_state(self.params, bench.axis(name).initial_position)
        self.state = self.initial_state.copy()

    def reset(self) -> None:
        """Return to the initial static equilibrium (and the supply to its no-flow pressure)."""
        self.state[:] = self.initial_state
        self.params[L.P_SUPPLY] = self.params[L.P_SUPPLY_0]

    def advance(self, dt: float, command: float, supply: bool = True) -> None:
        """Advance by ``dt`` seconds with the valve command held (ZOH).

        ``supply``: solve a pump-and-relief supply for this axis alone first (False when the
        caller has set P_s for both axes).
        """
        if dt <= 0.0:
            return
        if supply:
            update_supply(self.params, self.state, float(command))
        rk4_period(self.params, self.state, float(command), dt, self.max_step)

    def measure(self, z: np.ndarray) -> np.ndarray:
        """Sensor readings (position, P1, P2, pump, force) for standard normal draws ``z``."""
        out = np.empty(L.MEAS_SIZE)
        measure(self.params, self.sensor_params, self.state, z, out)
        return out


class BenchPlant:
    """Both axes of the bench, stepped together.

    Args:
        bench: Bench parameters (both axes, supply, sensors, seed).
    """

    def __init__(self, bench: BenchParams) -> None:
        self.bench = bench
        self.axes = {name: AxisPlant(bench, name) for name in AXES}
        self.time = 0.0
        self._rng = np.random.default_rng(bench.simulation.seed)

    def reset(self) -> None:
        """Return both axes to equilibrium, time to zero, and restart the noise sequence."""
        for axis in self.axes.values():
            axis.reset()
        self.time = 0.0
        self._rng = np.random.default_rng(self.bench.simulation.seed)

    def step(self, dt: float, commands: dict[str, float]) -> None:
        """Advance both axes by ``dt`` seconds, commands held; a missing axis gets 0.

        A pump-and-relief supply is solved for the demand of both axes together.
        """
        u = {}
        for name in self.axes:
            c = commands.get(name, 0.0)
            u[name] = c if math.isfinite(c) else 0.0
        coupled = self.bench.supply.model != 'constant' and dt > 0.0
        if coupled:
            a, b = (self.axes[n] for n in AXES)
            ps = solve_supply(a.params, a.state, u[a.name], b.params, b.state, u[b.name], 1.0)
            a.params[L.P_SUPPLY] = b.params[L.P_SUPPLY] = ps
        for name, axis in self.axes.items():
            axis.advance(dt, u[name], supply=not coupled)
        self.time += dt

    def state(self, name: str) -> np.ndarray:
        """Return a copy of the true state [x, v, P1, P2] of an axis."""
        return self.axes[name].state.copy()

    def measure(self) -> dict[str, AxisMeasurement]:
        """Sample every sensor now (draws the next noise sample when noise is on)."""
        z = noise_draws(self._rng, 1, len(self.axes))[0]
        out = {}
        for i, (name, axis) in enumerate(self.axes.items()):
            m = axis.measure(z[i])
            out[name] = AxisMeasurement(self.time, float(m[L.M_POSITION]), float(m[L.M_P1]),
                                        float(m[L.M_P2]), float(m[L.M_PUMP]),
                                        float(m[L.M_FORCE]))
        return out
