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

"""Parameters of the simulated bench: frozen dataclasses loaded from config/bench.yaml.

The file is the ROS parameter file of the ``plant_sim`` node (``plant_sim: ros__parameters:``);
nested groups become dotted ROS names (``compression.valve.k1_pos``). Every field carries its
unit, its source and its allowed range (see :mod:`hydroservo_ros.params`).

Defaults follow the paper where it gives numbers (eq 40: k1+ = 0.052, k1- = 0.045; 282 kg
compression load) and are otherwise assumed, consistent with a small bench: bore 50 mm, rod
30 mm, stroke 400 mm, 101 bar absolute supply. docs/model.md justifies each assumption.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from pathlib import Path
import sys

from hydroservo_ros.params import load_params, param, ParameterError

NODE_NAME = 'plant_sim'


@dataclass(frozen=True)
class FluidParams:
    """Hydraulic oil."""

    bulk_modulus: float = param(1.2e9, 'Pa', 'assumed (mineral oil with some air)',
                                'effective bulk modulus beta of eq (1)', low=1e7, high=3e9)
    density: float = param(860.0, 'kg/m^3', 'assumed (ISO VG 46 oil)',
                           'oil density rho of eqs (2)-(3)', low=500.0, high=1200.0)
    air_release_pressure: float = param(
        2.0e4, 'Pa', 'assumed (deviation: not in the paper)',
        'below about this absolute pressure the effective bulk modulus falls to zero '
        '(dissolved air), which keeps chamber pressures positive', low=1.0e2, high=1.0e5)


@dataclass(frozen=True)
class SupplyParams:
    """Pump and tank, shared by both axes.

    ``model: pump_relief`` is a fixed-displacement pump with a relief valve
    (:mod:`hydroservo_ros.model.supply`): P_s falls with the delivered flow from
    ``supply_pressure`` at no flow; the relief cracks at supply_pressure - pump_flow /
    relief_conductance.
    """

    supply_pressure: float = param(1.01e7, 'Pa', 'assumed (100 bar gauge)',
                                   'pump pressure P_p (pump_relief: at zero delivered flow)',
                                   low=2.0e5, high=3.5e7)
    tank_pressure: float = param(1.0e5, 'Pa', 'assumed (atmospheric)',
                                 'tank pressure P_t', low=0.0, high=1.0e6)
    model: str = param('constant', '-', 'assumed (deviation: the paper does not model it)',
                       'constant: P_s = supply_pressure; pump_relief: fixed-displacement pump '
                       'and relief valve, P_s falling with the delivered flow',
                       choices=('constant', 'pump_relief'))
    pump_flow: float = param(4.0e-4, 'm^3/s', 'assumed (24 L/min)',
                             'pump_relief: pump delivery Q_p', low=1.0e-6, high=1.0e-1)
    relief_conductance: float = param(
        4.0e-10, 'm^3/(s Pa)', 'assumed (10 bar override at full pump flow)',
        'pump_relief: relief flow per Pa above its cracking pressure K_r', low=1.0e-13,
        high=1.0e-6)
    pump_leakage: float = param(
        1.0e-11, 'm^3/(s Pa)', 'assumed',
        'pump_relief: pressure falls by 1/pump_leakage per m^3/s demanded beyond pump_flow',
        low=1.0e-14, high=1.0e-6)

    @property
    def cracking_pressure(self) -> float:
        """Relief cracking pressure P_c = supply_pressure - pump_flow / relief_conductance [Pa]."""
        return self.supply_pressure - self.pump_flow / self.relief_conductance

    def validate(self, prefix: str) -> None:
        """Check that the pump relief cracks above tank pressure (pump_relief only)."""
        if self.model == 'pump_relief' and self.cracking_pressure <= self.tank_pressure:
            raise ParameterError(
                f'parameters {prefix}pump_flow / {prefix}relief_conductance = '
                f'{self.pump_flow!r} / {self.relief_conductance!r} put the relief cracking '
                f'pressure {self.cracking_pressure:.6g} Pa below {prefix}tank_pressure = '
                f'{self.tank_pressure!r}: the override pump_flow / relief_conductance must be '
                f'smaller than supply_pressure - tank_pressure')


@dataclass(frozen=True)
class LoadParams:
    """The mass moved by one cylinder and how gravity acts on it."""

    kind: str = param('compression', '-', 'paper section 5.1',
                      'compression: load on a plate above the cylinder, gravity retracts; '
                      'traction: load hanging below the cylinder, gravity extends',
                      choices=('compression', 'traction'))
    mass: float = param(282.0, 'kg', 'paper section 5.2 (compression axis)',
                        'moving mass M (load, plate and rod)', low=1.0, high=5000.0)
    gravity: float = param(9.81, 'm/s^2', 'standard gravity', 'gravitational acceleration g',
                           low=0.0, high=20.0)


@dataclass(frozen=True)
class CylinderParams:
    """Asymmetric (single-rod) cylinder geometry and end stops."""

    bore: float = param(0.05, 'm', 'assumed', 'piston diameter', low=0.005, high=0.5)
    rod: float = param(0.03, 'm', 'assumed', 'rod diameter (must be smaller than the bore)',
                       low=0.001, high=0.5)
    stroke: float = param(0.4, 'm', 'assumed', 'stroke; x_p runs from 0 (retracted) to stroke',
                          low=0.01, high=5.0)
    dead_volume_bottom: float = param(5.0e-5, 'm^3', 'assumed (deviation from eq 4)',
                                      'V1_0: bottom chamber and line volume at x_p = 0',
                                      low=1.0e-7, high=1.0e-2)
    dead_volume_rod: float = param(5.0e-5, 'm^3', 'assumed (deviation from eq 4)',
                                   'V2_0: rod chamber and line volume at x_p = stroke',
                                   low=1.0e-7, high=1.0e-2)
    end_stop_stiffness: float = param(1.0e8, 'N/m', 'assumed',
                                      'contact stiffness of the end stops',
                                      low=1.0e5, high=1.0e10)
    end_stop_damping: float = param(1.0e5, 'N s/m', 'assumed', 'contact damping of the end stops',
                                    low=0.0, high=1.0e7)

    @property
    def area_bottom(self) -> float:
        """Bottom-side piston area A1 [m^2]."""
        return math.pi / 4.0 * self.bore ** 2

    @property
    def area_rod(self) -> float:
        """Rod-side annulus area A2 [m^2]."""
        return math.pi / 4.0 * (self.bore ** 2 - self.rod ** 2)

    def validate(self, prefix: str) -> None:
        """Check the cross-field constraint rod < bore."""
        if self.rod >= self.bore:
            raise ParameterError(f'parameter {prefix}rod = {self.rod!r} must be smaller than '
                                 f'{prefix}bore = {self.bore!r}')


@dataclass(frozen=True)
class FrictionParams:
    """Friction of eq (1): Coulomb f_r, viscous D and dynamic pressure loss zeta."""

    coulomb: float = param(250.0, 'N', 'assumed', 'Coulomb friction level of f_r',
                           low=0.0, high=1.0e5)
    coulomb_velocity: float = param(
        1.0e-3, 'm/s', 'assumed (deviation: smoothing)',
        'f_r = coulomb tanh(v / coulomb_velocity), a smooth sign for integration',
        low=1.0e-6, high=1.0)
    viscous: float = param(2000.0, 'N s/m', 'assumed', 'viscous coefficient D',
                           low=0.0, high=1.0e7)
    zeta: float = param(1000.0, 'N s^2/m^2', 'assumed', 'dynamic loss zeta (force zeta v|v|)',
                        low=0.0, high=1.0e7)


@dataclass(frozen=True)
class ValveParams:
    """4/3 proportional valve of eqs (2)-(3), with relief and anti-cavitation valves."""

    orifice_diameter: float = param(6.0e-3, 'm', 'assumed', 'orifice diameter d',
                                    low=1.0e-4, high=0.05)
    k1_pos: float = param(0.052, '', 'paper eq (40)', 'k1+: P->A opening coefficient',
                          low=1.0e-4, high=1.0)
    k1_neg: float = param(0.045, '', 'paper eq (40)', 'k1-: A->T opening coefficient',
                          low=1.0e-4, high=1.0)
    k2_pos: float = param(0.052, '', 'assumed equal to k1+', 'k2+: B->T opening coefficient',
                          low=1.0e-4, high=1.0)
    k2_neg: float = param(0.045, '', 'assumed equal to k1-', 'k2-: P->B opening coefficient',
                          low=1.0e-4, high=1.0)
    deadzone_pos: float = param(0.23, '', 'assumed', 'd_z+: positive dead-zone edge of x_v',
                                low=0.0, high=0.9)
    deadzone_neg: float = param(-0.25, '', 'assumed', 'd_z-: negative dead-zone edge of x_v',
                                low=-0.9, high=0.0)
    c1: float = param(3.0e-13, 'm^3/(s Pa)', 'assumed', 'leakage P->A in the dead zone',
                      low=0.0, high=1.0e-9)
    c2: float = param(3.0e-13, 'm^3/(s Pa)', 'assumed', 'leakage A->T in the dead zone',
                      low=0.0, high=1.0e-9)
    c3: float = param(3.0e-13, 'm^3/(s Pa)', 'assumed', 'leakage P->B in the dead zone',
                      low=0.0, high=1.0e-9)
    c4: float = param(3.0e-13, 'm^3/(s Pa)', 'assumed', 'leakage B->T in the dead zone',
                      low=0.0, high=1.0e-9)
    xv_max: float = param(0.95, '', 'assumed (deviation: eq 2 is unbounded at |x_v| = 1)',
                          'commands beyond +-xv_max are clipped', low=0.5, high=0.995)
    laminar_dp: float = param(5.0e4, 'Pa', 'assumed (deviation: regularized root)',
                              'pressure drop below which orifice flow turns laminar',
                              low=1.0e2, high=1.0e6)
    relief_pressure: float = param(1.2e7, 'Pa', 'assumed (relief valves, paper section 5.1)',
                                   'cracking pressure of the chamber relief valves',
                                   low=1.0e6, high=5.0e7)
    relief_conductance: float = param(5.0e-9, 'm^3/(s Pa)', 'assumed',
                                      'relief flow per Pa above the cracking pressure',
                                      low=1.0e-12, high=1.0e-8)
    anticavitation_conductance: float = param(
        5.0e-10, 'm^3/(s Pa)', 'assumed', 'check-valve flow from tank per Pa below tank pressure',
        low=0.0, high=1.0e-8)

    def validate(self, prefix: str) -> None:
        """Check that the dead zone lies inside the valve's range."""
        if self.deadzone_pos >= self.xv_max or -self.deadzone_neg >= self.xv_max:
            raise ParameterError(f'parameters {prefix}deadzone_pos/deadzone_neg = '
                                 f'{self.deadzone_pos!r}/{self.deadzone_neg!r} must lie inside '
                                 f'+-{prefix}xv_max = {self.xv_max!r}')


@dataclass(frozen=True)
class SensorChannel:
    """One transducer: reading = quantize(true + offset + noise)."""

    noise_std: float = param(0.0, 'SI unit of the channel', 'assumed',
                             'standard deviation of white Gaussian noise (0 = off)',
                             low=0.0, high=1.0e7)
    resolution: float = param(0.0, 'SI unit of the channel', 'assumed',
                              'quantization step (0 = none)', low=0.0, high=1.0e7)
    offset: float = param(0.0, 'SI unit of the channel', 'assumed', 'constant bias',
                          low=-1.0e7, high=1.0e7)


@dataclass(frozen=True)
class AxisSensors:
    """The sensors of one axis."""

    position: SensorChannel = field(default_factory=SensorChannel)
    pressure_bottom: SensorChannel = field(default_factory=SensorChannel)
    pressure_rod: SensorChannel = field(default_factory=SensorChannel)
    load_cell: SensorChannel = field(default_factory=SensorChannel)


@dataclass(frozen=True)
class AxisParams:
    """One valve-cylinder-load axis of eqs (1)-(3)."""

    load: LoadParams = field(default_factory=LoadParams)
    cylinder: CylinderParams = field(default_factory=CylinderParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    valve: ValveParams = field(default_factory=ValveParams)
    sensors: AxisSensors = field(default_factory=AxisSensors)
    initial_position: float = param(0.2, 'm', 'assumed (mid-stroke)',
                                    'start position, at rest in static equilibrium',
                                    low=0.0, high=5.0)

    def validate(self, prefix: str) -> None:
        """Check that the start position lies on the stroke."""
        if self.initial_position > self.cylinder.stroke:
            raise ParameterError(f'parameter {prefix}initial_position = '
                                 f'{self.initial_position!r} outside allowed range '
                                 f'[0, {self.cylinder.stroke:g}] m (the stroke)')


def _traction_axis() -> AxisParams:
    return AxisParams(load=LoadParams(kind='traction', mass=150.0))


@dataclass(frozen=True)
class SimulationParams:
    """Numerical settings."""

    max_step: float = param(5.0e-4, 's', 'accuracy against Radau (test_integrator.py)',
                            'longest RK4 step; stiff states take shorter steps chosen from '
                            'their stability limit', low=1.0e-6, high=1.0e-3)
    sensor_rate: float = param(1000.0, 'Hz', 'assumed', 'sensor sampling and publishing rate',
                               low=1.0, high=10000.0)
    seed: int = param(0, '-', 'assumed', 'seed of the sensor noise generator', low=0,
                      high=2 ** 31 - 1)


@dataclass(frozen=True)
class BenchParams:
    """The whole bench: fluid, supply, both axes, the pump sensor and numerics."""

    fluid: FluidParams = field(default_factory=FluidParams)
    supply: SupplyParams = field(default_factory=SupplyParams)
    compression: AxisParams = field(default_factory=AxisParams)
    traction: AxisParams = field(default_factory=_traction_axis)
    pump_sensor: SensorChannel = field(default_factory=SensorChannel)
    simulation: SimulationParams = field(default_factory=SimulationParams)

    def axis(self, name: str) -> AxisParams:
        """Return the parameters of axis ``name`` ('compression' or 'traction')."""
        if name not in ('compression', 'traction'):
            raise ParameterError(f'unknown axis {name!r}; allowed: compression, traction')
        return getattr(self, name)

    def validate(self, prefix: str) -> None:
        """Check supply above tank and relief above supply."""
        s = self.supply
        if s.supply_pressure <= s.tank_pressure:
            raise ParameterError(f'parameter {prefix}supply.supply_pressure = '
                                 f'{s.supply_pressure!r} must exceed supply.tank_pressure = '
                                 f'{s.tank_pressure!r}')
        for name in ('compression', 'traction'):
            relief = self.axis(name).valve.relief_pressure
            if relief <= s.supply_pressure:
                raise ParameterError(f'parameter {prefix}{name}.valve.relief_pressure = '
                                     f'{relief!r} must exceed supply.supply_pressure = '
                                     f'{s.supply_pressure!r}')


def default_config_path(name: str = 'bench.yaml') -> Path:
    """Return the path of a config file shipped with the package.

    Looks in the source tree (``config/`` next to the package) first, then in the installed
    ROS share directory, then in ``<prefix>/share/hydroservo_ros/config`` where pip installs
    the data files.
    """
    here = Path(__file__).resolve().parents[2] / 'config' / name
    if here.exists():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        shared = Path(get_package_share_directory('hydroservo_ros')) / 'config' / name
        if shared.exists():
            return shared
    except Exception:  # noqa: BLE001 - ament is optional; fall through to package data
        pass
    return Path(sys.prefix) / 'share' / 'hydroservo_ros' / 'config' / name


def load_bench(path: str | Path | None = None) -> BenchParams:
    """Load and validate bench parameters from a ROS parameter file.

    Args:
        path: YAML file with a ``plant_sim: ros__parameters:`` section; None for the
            shipped config/bench.yaml.

    Raises:
        ParameterError: naming the file, the parameter, its value and the allowed range.
    """
    return load_params(BenchParams, path or default_config_path(), NODE_NAME)


def replace_axis(bench: BenchParams, name: str, **changes: object) -> BenchParams:
    """Return ``bench`` with fields of axis ``name`` replaced (``changes`` are AxisParams)."""
    return dataclasses.replace(bench, **{name: dataclasses.replace(bench.axis(name), **changes)})
