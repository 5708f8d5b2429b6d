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

"""Lockstep experiments on the simulated bench, much faster than real time.

Each simulated axis runs its own loop (the axes share only the constant supply pressure): at
every control period the sensors are sampled, the controller computes the command, and the
valve holds it (zero-order hold) while the plant is integrated over the period. Controllers
with a compiled law (:class:`KernelController`) run entirely inside one compiled function;
any other object with the :class:`Controller` protocol runs the same loop in Python, with
identical results for the same law.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import hydroservo_ros
from hydroservo_ros.control.base import Controller, KernelController
from hydroservo_ros.experiment.kernel import closed_loop, guarded_closed_loop
from hydroservo_ros.experiment.profiles import evaluate, guard_band, ProfileParams
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import backend
from hydroservo_ros.model.measurement import AXES, AxisMeasurement, Reference
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import AxisPlant
from hydroservo_ros.model.sensors import noise_draws
import numpy as np


def tick_count(duration: float, control_period: float) -> int:
    """Return the number of control ticks in ``duration`` seconds (at 0, T, 2T, ...)."""
    if not (control_period > 0.0 and math.isfinite(control_period)):
        raise ValueError(f'control_period = {control_period!r} must be a positive number [s]')
    if not (duration > 0.0 and math.isfinite(duration)):
        raise ValueError(f'duration = {duration!r} must be a positive number [s]')
    return max(1, int(round(duration / control_period)))


def run_axis(bench: BenchParams, name: str, controller: Controller, profile: ProfileParams,
             duration: float, control_period: float = 1e-3,
             noise: np.ndarray | None = None, force_python: bool = False) -> AxisRecord:
    """Simulate one axis in closed loop.

    Args:
        bench: Bench parameters.
        name: Axis name.
        controller: Anything with the :class:`Controller` protocol; reset before the run.
        profile: Reference profile.
        duration: Simulated time [s].
        control_period: Control period [s].
        noise: Standard normal draws (n, 5) for the sensors; None draws them from the bench
            seed (axis index selects the column of a two-axis draw, so the result does not
            depend on which other axes run).
        force_python: Run a compiled controller through its Python ``update`` (for tests).
    """
    n = tick_count(duration, control_period)
    t = np.arange(n) * control_period
    plant = AxisPlant(bench, name)
    ref_pos, ref_vel = evaluate(profile, t, bench.axis(name).cylinder.stroke)
    if noise is None:
        rng = np.random.default_rng(bench.simulation.seed)
        noise = noise_draws(rng, n, len(AXES))[:, AXES.index(name), :]
    noise = np.ascontiguousarray(noise, dtype=float)
    state = np.empty((n, L.STATE_SIZE))
    meas = np.empty((n, L.MEAS_SIZE))
    cmd = np.empty(n)
    fault = np.zeros(n, dtype=np.bool_)
    controller.reset()
    guard_lo, guard_hi = guard_band(profile)
    guard = math.isfinite(guard_lo) or math.isfinite(guard_hi)
    if isinstance(controller, KernelController) and not force_python and guard:
        guarded_closed_loop(plant.params, plant.sensor_params, plant.state, control_period,
                            plant.max_step, ref_pos, ref_vel, noise, controller.kind,
                            controller.params, controller.state, guard_lo, guard_hi, state,
                            meas, cmd, fault)
    elif isinstance(controller, KernelController) and not force_python:
        closed_loop(plant.params, plant.sensor_params, plant.state, control_period, plant.max_step,
                    ref_pos, ref_vel, noise, controller.kind, controller.params,
                    controller.state, state, meas, cmd, fault)
    else:
        tripped = False
        for k in range(n):
            state[k] = plant.state
            m = plant.measure(noise[k])
            meas[k] = m
            reading = AxisMeasurement(t[k], *(float(v) for v in m))
            # The excite profile's guard: a NaN reference makes the controller go neutral.
            tripped = tripped or not guard_lo <= m[L.M_POSITION] <= guard_hi
            ref = Reference(math.nan, math.nan) if tripped else Reference(ref_pos[k], ref_vel[k])
            u = float(controller.update(t[k], reading, ref))
            if tripped or not math.isfinite(u):
                u = 0.0
            u = min(max(u, -1.0), 1.0)
            cmd[k] = u
            fault[k] = bool(getattr(controller, 'fault', False))
            plant.advance(control_period, u)
    return AxisRecord(name, getattr(controller, 'name', type(controller).__name__), t, state,
                      meas, ref_pos, ref_vel, cmd, fault)


def run_experiment(bench: BenchParams, controllers: Mapping[str, Controller],
                   profiles: ProfileParams | Mapping[str, ProfileParams], duration: float,
                   control_period: float = 1e-3) -> RunRecord:
    """Simulate every axis named in ``controllers`` and collect a :class:`RunRecord`.

    Args:
        bench: Bench parameters.
        controllers: Controller per axis name.
        profiles: One profile for every axis, or one per axis name.
        duration: Simulated time [s].
        control_period: Control period [s].
    """
    if isinstance(profiles, ProfileParams):
        profiles = {name: profiles for name in controllers}
    rng = np.random.default_rng(bench.simulation.seed)
    z = noise_draws(rng, tick_count(duration, control_period), len(AXES))
    axes = {}
    for name, controller in controllers.items():
        bench.axis(name)
        axes[name] = run_axis(bench, name, controller, profiles[name], duration,
                              control_period, noise=z[:, AXES.index(name), :])
    config = {
        'package_version': hydroservo_ros.__version__,
        'kernel_backend': backend(),
        'duration': duration,
        'control_period': control_period,
        'bench': dataclasses.asdict(bench),
        'profiles': {k: dataclasses.asdict(v) for k, v in profiles.items()},
        'controllers': {k: _controller_config(c) for k, c in controllers.items()},
    }
    return RunRecord(axes, control_period, config)


def _controller_config(controller: Controller) -> dict:
    config = getattr(controller, 'config', None)
    params = dataclasses.asdict(config) if dataclasses.is_dataclass(config) else {}
    return {'name': getattr(controller, 'name', type(controller).__name__), 'params': params}
