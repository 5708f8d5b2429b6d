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

"""Worked examples of docs/identification.md: simulated rig -> identified bench -> replay.

Run from the repo root: ``python tools/identification_example.py [WORKDIR]``. For each example
it writes the "rig" bench (the default bench with known perturbations and realistic sensors),
records two excitation bags on it with ``experiment``, identifies a bench from the first with
``identify --validate`` on the second, and draws the figures of docs/figures/. The first rig
has the bench's constant supply and zeroed sensors; the second a sagging pump-and-relief
supply and unzeroed chamber pressure transducers.
"""

import dataclasses
import math
from pathlib import Path
import shutil
import sys

from hydroservo_ros.__main__ import main
from hydroservo_ros.analysis import plots
from hydroservo_ros.identification.cli import load_recordings, plot_fit
from hydroservo_ros.identification.fit import DEFAULT_FIT, score
from hydroservo_ros.model.parameters import (AxisSensors, BenchParams, load_bench,
                                             replace_axis, SensorChannel)
from hydroservo_ros.params import to_commented_yaml


def rig_bench() -> BenchParams:
    """Return the rig: flow -15 %, dead zone +20 %, Coulomb +50 %, beta -30 %, leakage x5."""
    b = BenchParams()
    va = b.compression.valve
    va = dataclasses.replace(
        va, k1_pos=0.85 * va.k1_pos, k1_neg=0.85 * va.k1_neg, k2_pos=0.85 * va.k2_pos,
        k2_neg=0.85 * va.k2_neg, deadzone_pos=1.2 * va.deadzone_pos,
        deadzone_neg=1.2 * va.deadzone_neg, c1=5 * va.c1, c2=5 * va.c2, c3=5 * va.c3,
        c4=5 * va.c4)
    fr = dataclasses.replace(b.compression.friction, coulomb=1.5 * b.compression.friction.coulomb)
    sensors = AxisSensors(position=SensorChannel(2e-5, 0.4 / 2 ** 16, 0.0),
                          pressure_bottom=SensorChannel(2e4, 2.5e7 / 2 ** 12, 0.0),
                          pressure_rod=SensorChannel(2e4, 2.5e7 / 2 ** 12, 0.0))
    b = replace_axis(b, 'compression', valve=va, friction=fr, sensors=sensors)
    return dataclasses.replace(
        b, fluid=dataclasses.replace(b.fluid, bulk_modulus=0.7 * b.fluid.bulk_modulus))


def sagging_rig_bench() -> BenchParams:
    """Return the first rig with a sagging supply and unzeroed chamber pressure sensors.

    A 12 L/min pump with a relief (16 bar override), a pump sensor (0.2 bar noise, 12 bits
    over 400 bar) and chamber sensor offsets of +0.3 bar (bottom) and -0.4 bar (rod).
    """
    b = rig_bench()
    s = b.compression.sensors
    sensors = dataclasses.replace(
        s, pressure_bottom=dataclasses.replace(s.pressure_bottom, offset=3.0e4),
        pressure_rod=dataclasses.replace(s.pressure_rod, offset=-4.0e4))
    b = replace_axis(b, 'compression', sensors=sensors)
    return dataclasses.replace(
        b, supply=dataclasses.replace(b.supply, model='pump_relief', pump_flow=2.0e-4,
                                      relief_conductance=1.25e-10),
        pump_sensor=SensorChannel(2e4, 4e7 / 2 ** 12, 0.0))


def run(*argv: str) -> None:
    print('$ python -m hydroservo_ros', ' '.join(argv), flush=True)
    if main(list(argv)) != 0:
        sys.exit(f'failed: {argv}')


def example(work: Path, bench: BenchParams, fit: str, figure: str) -> None:
    """Record, identify and replay on ``bench``; write docs/figures/identification_<figure>."""
    work.mkdir(parents=True)
    rig = work / 'rig.yaml'
    rig.write_text(to_commented_yaml(bench, 'plant_sim', 'the simulated "rig"'))
    run('experiment', '--bench', str(rig), '--profile', 'excite', '--excite-duration', '20',
        '--start-delay', '0.5', '--duration', '21', '--out', str(work / 'excite'))
    run('experiment', '--bench', str(rig), '--controller', 'linear', '--profile', 'excite',
        '--excite-duration', '20', '--offset', '0.15', '--start-delay', '0.5',
        '--duration', '21', '--out', str(work / 'held_out'))
    run('identify', str(work / 'excite' / 'bag'), '--validate', str(work / 'held_out' / 'bag'),
        '--fit', fit, '--out', str(work / 'identified.yaml'))
    run('experiment', '--bench', str(work / 'identified.yaml'), '--profile', 'excite',
        '--excite-duration', '20', '--start-delay', '0.5', '--duration', '21',
        '--out', str(work / 'replay'))
    # The figures of docs/identification.md, at a lower resolution than identify's own.
    plots.DPI = 80
    axis, fitted = load_recordings([work / 'excite' / 'bag'], None)
    _, held_out = load_recordings([work / 'held_out' / 'bag'], axis)
    bench = load_bench(work / 'identified.yaml')
    own = score(load_bench(rig), axis, held_out[0], math.inf)
    print('the true rig on the held-out bag, free-run NRMSE [%]:',
          ', '.join(f'{k} {100 * v:.3f}' for k, v in own.items()), flush=True)
    figures = Path('docs/figures')
    plot_fit(bench, BenchParams(), axis,
             [('fit: excitation bag (smc_ff_sigmoid, offset 0.2 m)', fitted[0])], 1.0,
             figures / f'identification_{figure}fit.png')
    plot_fit(bench, BenchParams(), axis,
             [('held-out bag (linear, offset 0.15 m), free run', held_out[0])], math.inf,
             figures / f'identification_{figure}validation.png')


if __name__ == '__main__':
    work = Path(sys.argv[1] if len(sys.argv) > 1 else 'runs/identification_example')
    if work.exists():
        shutil.rmtree(work)
    example(work / 'constant_supply', rig_bench(), ','.join(DEFAULT_FIT), '')
    example(work / 'sagging_supply', sagging_rig_bench(),
            ','.join((*DEFAULT_FIT, 'offsets', 'pump')), 'supply_')
