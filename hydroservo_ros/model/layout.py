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

"""Packing of the bench parameters into the flat float64 vectors the kernels read.

Kernels take one vector per axis, indexed by the constants below, so they compile once for any
parameter set. :func:`pack_axis` is the only place that derives kernel constants (areas,
orifice gains, signed gravity force) from the dataclasses.
"""

from __future__ import annotations

import math

from hydroservo_ros.model.parameters import BenchParams
import numpy as np

# State vector of one axis.
X, V, P1, P2 = 0, 1, 2, 3
STATE_SIZE = 4

# Measurement vector of one axis.
M_POSITION, M_P1, M_P2, M_PUMP, M_FORCE = 0, 1, 2, 3, 4
MEAS_SIZE = 5

# Axis parameter vector.
(A1, A2, STROKE, V10, V20, K_STOP, C_STOP, MASS, F_GRAVITY, F_COULOMB, V_COULOMB, VISCOUS,
 ZETA, KQ1P, KQ1N, KQ2P, KQ2N, DZ_POS, DZ_NEG, C1, C2, C3, C4, XV_MAX, LAMINAR_DP,
 P_RELIEF, K_RELIEF, K_ANTICAV, BETA, P_AIR, P_SUPPLY, P_TANK) = range(32)
#: The supply model (:mod:`hydroservo_ros.model.supply`): 0 constant, 1 pump and relief;
#: P_SUPPLY_0 is supply.supply_pressure (P_SUPPLY holds the pressure of the current period).
SUPPLY_MODEL, P_SUPPLY_0, Q_PUMP, K_PUMP_RELIEF, C_PUMP_LEAK = range(32, 37)
AXIS_SIZE = 37
#: Codes of supply.model in p[SUPPLY_MODEL].
SUPPLY_MODELS = ('constant', 'pump_relief')


def orifice_gain(k: float, diameter: float, density: float) -> float:
    """Return k pi/4 d^2 sqrt(2/rho) of eqs (17)-(18) [m^3/s per sqrt(Pa)]."""
    return k * math.pi / 4.0 * diameter ** 2 * math.sqrt(2.0 / density)


def pack_axis(bench: BenchParams, name: str) -> np.ndarray:
    """Return the kernel parameter vector of axis ``name``."""
    ax = bench.axis(name)
    cyl, fr, va, ld = ax.cylinder, ax.friction, ax.valve, ax.load
    sign = -1.0 if ld.kind == 'compression' else 1.0
    rho = bench.fluid.density
    d = va.orifice_diameter
    p = np.zeros(AXIS_SIZE)
    p[A1] = cyl.area_bottom
    p[A2] = cyl.area_rod
    p[STROKE] = cyl.stroke
    p[V10] = cyl.dead_volume_bottom
    p[V20] = cyl.dead_volume_rod
    p[K_STOP] = cyl.end_stop_stiffness
    p[C_STOP] = cyl.end_stop_damping
    p[MASS] = ld.mass
    p[F_GRAVITY] = sign * ld.mass * ld.gravity
    p[F_COULOMB] = fr.coulomb
    p[V_COULOMB] = fr.coulomb_velocity
    p[VISCOUS] = fr.viscous
    p[ZETA] = fr.zeta
    p[KQ1P] = orifice_gain(va.k1_pos, d, rho)
    p[KQ1N] = orifice_gain(va.k1_neg, d, rho)
    p[KQ2P] = orifice_gain(va.k2_pos, d, rho)
    p[KQ2N] = orifice_gain(va.k2_neg, d, rho)
    p[DZ_POS] = va.deadzone_pos
    p[DZ_NEG] = va.deadzone_neg
    p[C1], p[C2], p[C3], p[C4] = va.c1, va.c2, va.c3, va.c4
    p[XV_MAX] = va.xv_max
    p[LAMINAR_DP] = va.laminar_dp
    p[P_RELIEF] = va.relief_pressure
    p[K_RELIEF] = va.relief_conductance
    p[K_ANTICAV] = va.anticavitation_conductance
    p[BETA] = bench.fluid.bulk_modulus
    p[P_AIR] = bench.fluid.air_release_pressure
    p[P_SUPPLY] = bench.supply.supply_pressure
    p[P_TANK] = bench.supply.tank_pressure
    s = bench.supply
    p[SUPPLY_MODEL] = SUPPLY_MODELS.index(s.model)
    p[P_SUPPLY_0] = s.supply_pressure
    p[Q_PUMP] = s.pump_flow
    p[K_PUMP_RELIEF] = s.relief_conductance
    p[C_PUMP_LEAK] = s.pump_leakage
    return p


# Sensor parameter vector of one axis: (noise_std, resolution, offset) per measurement channel.
SENSOR_SIZE = 3 * MEAS_SIZE


def pack_sensors(bench: BenchParams, name: str) -> np.ndarray:
    """Return the sensor vector of axis ``name`` (channels in measurement order)."""
    s = bench.axis(name).sensors
    channels = (s.position, s.pressure_bottom, s.pressure_rod, bench.pump_sensor, s.load_cell)
    return np.array([v for c in channels for v in (c.noise_std, c.resolution, c.offset)],
                    dtype=float)
