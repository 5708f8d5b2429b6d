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

"""Identification against known truth: bags recorded on a bench with perturbed parameters.

The "rig" is the default bench with known factors (flow -15 %, dead zone +20 %, Coulomb
+50 %, beta -30 %, leakage x5) and realistic sensors (noise and quantisation of a 16-bit
potentiometer and 12-bit 250 bar transducers). Its excitation bags are recorded in closed loop
by controllers designed on the nominal bench, written and read back as rosbag2 files.
"""

import dataclasses
import json
import math

from hydroservo_ros.__main__ import main
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import read_bag, write_bag
from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
from hydroservo_ros.experiment.runner import run_experiment
from hydroservo_ros.identification.fit import (format_report, identify, Recording,
                                               resolve_fit, score)
from hydroservo_ros.model.parameters import (AxisSensors, BenchParams, load_bench,
                                             replace_axis, SensorChannel)
from hydroservo_ros.params import flatten, to_commented_yaml
import numpy as np
import pytest

AXIS = 'compression'
#: Perturbation factors of the rig, per fitted parameter (leakage scales c1..c4).
TRUTH = {'k1_pos': 0.85, 'k1_neg': 0.85, 'k2_pos': 0.85, 'k2_neg': 0.85,
         'deadzone_pos': 1.2, 'deadzone_neg': 1.2, 'coulomb': 1.5, 'viscous': 1.0,
         'leakage': 5.0, 'bulk_modulus': 0.7, 'mass': 1.0}
DURATION = 8.0


def rig_bench(seed: int) -> BenchParams:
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
    b = replace_axis(b, AXIS, valve=va, friction=fr, sensors=sensors)
    return dataclasses.replace(
        b, fluid=dataclasses.replace(b.fluid, bulk_modulus=0.7 * b.fluid.bulk_modulus),
        simulation=dataclasses.replace(b.simulation, seed=seed))


def true_value(name: str) -> float:
    """Return the rig's value of a fitted parameter (the leakage as its factor)."""
    nominal = BenchParams()
    ax = nominal.compression
    base = {'k1_pos': ax.valve.k1_pos, 'k1_neg': ax.valve.k1_neg, 'k2_pos': ax.valve.k2_pos,
            'k2_neg': ax.valve.k2_neg, 'deadzone_pos': ax.valve.deadzone_pos,
            'deadzone_neg': ax.valve.deadzone_neg, 'coulomb': ax.friction.coulomb,
            'viscous': ax.friction.viscous, 'leakage': 1.0,
            'bulk_modulus': nominal.fluid.bulk_modulus, 'mass': ax.load.mass}
    return TRUTH[name] * base[name]


def record_bag(path, seed: int, controller: str, offset: float):
    profile = ProfileParams(kind='excite', excite_duration=DURATION - 1.0, start_delay=0.5,
                            offset=offset)
    ctrl = make_controller(controller, BenchParams(), AXIS)  # designed on the nominal bench
    write_bag(run_experiment(rig_bench(seed), {AXIS: ctrl}, profile, DURATION), path)
    return path


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('identify')
    return {'fit': record_bag(root / 'fit', 1, 'smc_ff_sigmoid', 0.2),
            'validate': record_bag(root / 'validate', 2, 'linear', 0.15)}


def recording(path) -> Recording:
    return Recording.from_axis_record(read_bag(path).axes[AXIS], str(path))


def test_resolve_fit_groups_and_names():
    assert resolve_fit('flow,coulomb') == ('k1_pos', 'k1_neg', 'k2_pos', 'k2_neg', 'coulomb')
    assert resolve_fit(['friction', 'coulomb']) == ('coulomb', 'viscous')
    with pytest.raises(ValueError, match='unknown --fit item'):
        resolve_fit('flow,stiction')


def test_excitation_crosses_the_dead_zone_both_ways(bags):
    """The closed-loop excitation drives the valve through both dead-zone edges, both ways."""
    cmd = read_bag(bags['fit']).axes[AXIS].command
    rig = rig_bench(1).compression.valve
    above, below = cmd > rig.deadzone_pos, cmd < rig.deadzone_neg
    inside = ~above & ~below
    entries = {'pos_up': np.sum(inside[:-1] & above[1:]),
               'pos_down': np.sum(above[:-1] & inside[1:]),
               'neg_down': np.sum(inside[:-1] & below[1:]),
               'neg_up': np.sum(below[:-1] & inside[1:])}
    assert min(entries.values()) >= 2, entries


@pytest.mark.slow
def test_recovers_the_rig_and_reproduces_a_held_out_bag(bags):
    fit, held_out = recording(bags['fit']), recording(bags['validate'])
    result = identify(BenchParams(), AXIS, [fit])
    print(format_report(result))
    for name in TRUTH:
        est = result.estimate(name)
        assert est.identified, format_report(result)
        truth = true_value(name)
        if name == 'leakage':
            assert 1 / 1.5 < est.value / truth < 1.5, (name, est.value, truth)
        else:
            assert abs(est.value / truth - 1.0) < 0.05, (name, est.value, truth)
    # The bench file values are the estimates.
    assert result.bench.compression.valve.k1_pos == result.estimate('k1_pos').value
    assert result.bench.compression.valve.c3 == pytest.approx(
        BenchParams().compression.valve.c3 * result.estimate('leakage').value)
    # Free-run replay of a bag the fit did not see (another controller and operating point).
    identified = score(result.bench, AXIS, held_out, np.inf)
    start = score(BenchParams(), AXIS, held_out, np.inf)
    print(f'held-out free run, identified: {identified}, start: {start}')
    assert identified['position'] < 0.02, identified
    assert start['position'] > 0.1, start  # the nominal bench does not reproduce the rig


def test_report_gives_the_unit_a_column_of_its_own():
    from hydroservo_ros.identification.fit import Estimate, Result
    estimates = [Estimate('viscous', 2000.0, 2100.0, 2000.0, 2200.0, True, False, 'N s/m'),
                 Estimate('zeta', 1000.0, 1000.0, math.nan, math.nan, False, False, 'N s^2/m^2'),
                 Estimate('leakage', 1.0, 1.2, 1.1, 1.3, True, True, '-')]
    result = Result(AXIS, BenchParams(), BenchParams(), estimates, [], {}, {}, 2.0, 1.0, 1, '')
    lines = format_report(result).splitlines()
    header = next(line for line in lines if line.startswith('parameter'))
    unit_at, status_at = header.index('unit'), header.index('status')
    rows = {line.split()[0]: line for line in lines if line.split()[:1] in (
        ['viscous'], ['zeta'], ['leakage'])}
    assert rows['viscous'][unit_at:status_at].strip() == 'N s/m'
    assert rows['viscous'][status_at:] == 'identified'
    assert rows['zeta'][unit_at:status_at].strip() == 'N s^2/m^2'
    assert rows['zeta'][status_at:].startswith('NOT IDENTIFIABLE')
    assert rows['leakage'][unit_at:status_at].strip() == ''
    assert rows['leakage'][status_at:] == 'identified, at a bound'


def test_unidentifiable_parameter_is_reported_not_guessed(bags):
    """The dynamic loss zeta v|v| (a few N at these speeds) cannot be seen; Coulomb can."""
    rig = rig_bench(1)
    start = replace_axis(rig, AXIS, friction=dataclasses.replace(
        rig.compression.friction, coulomb=250.0, zeta=3000.0),
        sensors=AxisSensors())
    result = identify(start, AXIS, [recording(bags['fit'])], 'coulomb,zeta')
    zeta, coulomb = result.estimate('zeta'), result.estimate('coulomb')
    assert not zeta.identified and zeta.value == 3000.0
    assert result.bench.compression.friction.zeta == 3000.0
    assert 'NOT IDENTIFIABLE' in format_report(result)
    assert coulomb.identified and abs(coulomb.value / 375.0 - 1.0) < 0.05
    assert coulomb.ci_low < coulomb.value < coulomb.ci_high


def test_a_bag_without_motion_identifies_no_flow_gain(tmp_path):
    """Holding still (valve in the dead zone) says nothing about the open-valve flow gains."""
    rig = rig_bench(3)
    ctrl = make_controller('linear', BenchParams(), AXIS)
    rec = run_experiment(rig, {AXIS: ctrl}, ProfileParams(kind='hold'), 1.5)
    write_bag(rec, tmp_path / 'hold')
    result = identify(BenchParams(), AXIS, [recording(tmp_path / 'hold')], 'k1_pos,k2_neg',
                      max_nfev=10)
    assert not any(e.identified for e in result.estimates), format_report(result)
    assert result.bench.compression.valve.k1_pos == BenchParams().compression.valve.k1_pos


@pytest.mark.slow
def test_cli_writes_a_bench_that_experiment_and_plant_sim_accept(bags, tmp_path, capsys, ros):
    start_file = tmp_path / 'start.yaml'
    rig = rig_bench(1)
    start = replace_axis(rig, AXIS, friction=dataclasses.replace(
        rig.compression.friction, coulomb=250.0, viscous=3000.0), sensors=AxisSensors())
    start_file.write_text(to_commented_yaml(start, 'plant_sim'))
    out = tmp_path / 'id' / 'identified.yaml'
    code = main(['identify', str(bags['fit']), '--bench', str(start_file), '--fit', 'friction',
                 '--validate', str(bags['validate']), '--out', str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert 'coulomb' in text and 'validation NRMSE' in text and 'free run' in text
    bench = load_bench(out)
    assert abs(bench.compression.friction.coulomb / 375.0 - 1.0) < 0.05
    unchanged = flatten(start.compression.valve)  # not fitted: as in the start bench
    assert flatten(bench.compression.valve) == pytest.approx(unchanged, rel=1e-11)
    report = json.loads(out.with_suffix('.json').read_text())
    assert {e['name'] for e in report['estimates']} == {'coulomb', 'viscous'}
    free = report['validation']['free run']['identified'][str(bags['validate'])]
    assert free['position'] < 0.02
    assert out.with_suffix('.png').stat().st_size > 10_000
    # The identified bench drives an experiment, and the excitation runs from the CLI.
    code = main(['experiment', '--bench', str(out), '--profile', 'excite', '--duration', '0.5',
                 '--excite-duration', '3', '--out', str(tmp_path / 'run')])
    assert code == 0
    assert (tmp_path / 'run' / 'bag').is_dir()
    # plant_sim takes it as its --params-file (real rclpy node, as ros2 run builds it).
    from hydroservo_ros.nodes.plant_sim import PlantSimNode
    node = ros.start(PlantSimNode, out)
    assert node.bench == bench
    assert node.get_parameter('compression.friction.coulomb').value == \
        bench.compression.friction.coulomb


def test_cli_rejects_unknown_fit_item(bags, tmp_path, capsys):
    code = main(['identify', str(bags['fit']), '--fit', 'flow,stiction',
                 '--out', str(tmp_path / 'x.yaml')])
    assert code == 2
    assert 'unknown --fit item' in capsys.readouterr().err


# -- the excitation profile ----------------------------------------------------------------
def test_excite_profile_stays_inside_its_guards_and_ends_at_the_offset():
    t = np.arange(0.0, 14.0, 1e-3)
    prof = ProfileParams(kind='excite', amplitude=0.3, offset=0.2, excite_duration=12.0,
                         start_delay=0.5, position_min=0.1, position_max=0.28,
                         excite_step=0.004)
    pos, vel = evaluate(prof, t, 0.4)
    assert pos.min() >= 0.1 and pos.max() <= 0.28
    assert pos.min() == 0.1 and pos.max() == 0.28  # the guard clamps a too large amplitude
    assert np.all(vel[(pos == 0.1) | (pos == 0.28)] == 0.0)
    assert np.all(pos[t >= 12.5] == 0.2) and np.all(vel[t >= 12.5] == 0.0)
    assert np.all(pos[t < 0.5] == 0.2)
    # The step phase holds 0, +s, 0, -s, 0, +2s, 0, -2s.
    steps = pos[(t >= 4.5) & (t < 8.5)]
    assert sorted(set(np.round((steps - 0.2) / 0.004, 9))) == [-2, -1, 0, 1, 2]


def test_excite_profile_velocity_is_its_derivative():
    t = np.arange(0.0, 10.0, 1e-4)
    prof = ProfileParams(kind='excite', amplitude=0.02, excite_duration=9.0, start_delay=0.5)
    pos, vel = evaluate(prof, t, 0.4)
    smooth = np.ones(t.size, dtype=bool)
    for edge in 0.5 + np.arange(0.0, 9.01, 9.0 / 24.0):  # phase and step boundaries
        smooth &= np.abs(t - edge) > 2e-3
    for edge in 0.5 + 6.0 + 3.0 * np.array([0.25, 0.75]):  # triangle corners
        smooth &= np.abs(t - edge) > 2e-3
    numeric = np.gradient(pos, t)
    assert np.abs(numeric - vel)[smooth].max() < 1e-4
    assert np.abs(vel).max() > 0.01  # it does move


def test_reference_node_gets_the_excitation_through_its_parameters():
    from hydroservo_ros.nodes.options import ReferenceNodeParams
    from hydroservo_ros.params import iter_specs
    names = {name for name, *_ in iter_specs(ReferenceNodeParams)}
    assert {'profile.kind', 'profile.excite_duration', 'profile.excite_bandwidth',
            'profile.excite_step', 'profile.position_min', 'profile.position_max'} <= names
    spec = {n: s for n, _, s, _ in iter_specs(ReferenceNodeParams)}['profile.kind']
    assert 'excite' in spec.choices


def test_excite_guard_stops_the_run_with_the_valve_neutral():
    """A rig with 8x the flow the controller expects overshoots the guard: neutral from then."""
    from hydroservo_ros.experiment.runner import run_axis
    va = BenchParams().compression.valve
    fast = replace_axis(BenchParams(), AXIS, valve=dataclasses.replace(
        va, k1_pos=8 * va.k1_pos, k1_neg=8 * va.k1_neg, k2_pos=8 * va.k2_pos,
        k2_neg=8 * va.k2_neg))
    profile = ProfileParams(kind='excite', amplitude=0.05, offset=0.2, excite_duration=6.0,
                            start_delay=0.2, position_min=0.17, position_max=0.23,
                            guard_margin=0.005)
    for force_python in (False, True):
        ctrl = make_controller('smc_ff_sigmoid', BenchParams(), AXIS)
        rec = run_axis(fast, AXIS, ctrl, profile, 2.0, force_python=force_python)
        outside = (rec.position < 0.165) | (rec.position > 0.235)
        assert outside.any()
        k = int(np.argmax(outside))
        assert k > 100  # it ran before the guard tripped
        assert np.all(rec.command[k:] == 0.0) and rec.fault[k:].all()
        assert not rec.fault[:k].any() and np.any(rec.command[:k] != 0.0)
