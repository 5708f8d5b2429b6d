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

"""Identification of rigs that are not the start bench's model: supply, offsets, verdict.

Every rig is test_identify.py's (flow -15 %, dead zone +20 %, Coulomb +50 %, beta -30 %,
leakage x5, realistic position and chamber pressure sensors) with one more difference the fit
is not told about: a constant supply a few percent off, a sagging pump-and-relief supply,
unzeroed pressure transducers, or a valve with a first-order lag (which the model cannot
represent). Each is fitted from one excitation bag (SMC at 0.2 m) and judged on a held-out bag
(P-PI at 0.15 m), both written and read back as rosbag2 files.
"""

import dataclasses
import math

from hydroservo_ros.__main__ import main
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import read_bag, write_bag
from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
from hydroservo_ros.experiment.runner import run_experiment
from hydroservo_ros.identification.fit import (DEFAULT_FIT, format_report, identify, judge,
                                               Recording, score, simulate, supply_signal)
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.model.parameters import BenchParams, replace_axis, SensorChannel
from hydroservo_ros.model.plant import AxisPlant
from hydroservo_ros.model.sensors import noise_draws
from hydroservo_ros.params import to_commented_yaml
import numpy as np
from numpy.testing import assert_allclose
import pytest
from test_identify import AXIS, DURATION, rig_bench, true_value

#: A pump transducer like the chamber ones: 0.2 bar noise, 12 bits over 400 bar.
PUMP_SENSOR = SensorChannel(2e4, 4e7 / 2 ** 12, 0.0)
#: The fitted parameters with the issue's tolerances (relative error).
TOLERANCES = {'k1_pos': 0.05, 'k1_neg': 0.05, 'k2_pos': 0.05, 'k2_neg': 0.05,
              'deadzone_pos': 0.05, 'deadzone_neg': 0.05, 'coulomb': 0.15}


def with_supply(bench: BenchParams, **supply) -> BenchParams:
    return dataclasses.replace(bench, supply=dataclasses.replace(bench.supply, **supply),
                               pump_sensor=PUMP_SENSOR)


def with_offsets(bench: BenchParams, bottom: float, rod: float) -> BenchParams:
    s = bench.compression.sensors
    return replace_axis(bench, AXIS, sensors=dataclasses.replace(
        s, pressure_bottom=dataclasses.replace(s.pressure_bottom, offset=bottom),
        pressure_rod=dataclasses.replace(s.pressure_rod, offset=rod)))


def lagged_run(bench: BenchParams, controller: str, profile: ProfileParams, duration: float,
               tau: float) -> RunRecord:
    """Run the closed loop on a rig whose spool follows the command with a lag tau."""
    ctrl = make_controller(controller, BenchParams(), AXIS)
    ctrl.reset()
    dt = 1e-3
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    ref_pos, ref_vel = evaluate(profile, t, bench.axis(AXIS).cylinder.stroke)
    z = noise_draws(np.random.default_rng(bench.simulation.seed), n, 2)[:, 0, :]
    plant = AxisPlant(bench, AXIS)
    state, meas, cmd = np.empty((n, 4)), np.empty((n, L.MEAS_SIZE)), np.empty(n)
    spool, decay = 0.0, math.exp(-dt / tau)
    for k in range(n):
        state[k], meas[k] = plant.state, plant.measure(z[k])
        reading = AxisMeasurement(t[k], *(float(v) for v in meas[k]))
        cmd[k] = min(max(float(ctrl.update(t[k], reading, Reference(ref_pos[k], ref_vel[k]))),
                         -1.0), 1.0)
        spool = decay * spool + (1.0 - decay) * cmd[k]
        plant.advance(dt, spool)
    record = AxisRecord(AXIS, controller, t, state, meas, ref_pos, ref_vel, cmd,
                        np.zeros(n, dtype=bool))
    return RunRecord({AXIS: record}, dt)


def bag_pair(tmp_path, rig, lag: float = 0.0) -> tuple[Recording, Recording]:
    """Record the excitation (fitted) and the held-out bag on ``rig(seed)``; read them back."""
    out = []
    for seed, controller, offset in ((1, 'smc_ff_sigmoid', 0.2), (2, 'linear', 0.15)):
        profile = ProfileParams(kind='excite', excite_duration=DURATION - 1.0, start_delay=0.5,
                                offset=offset)
        if lag:
            run = lagged_run(rig(seed), controller, profile, DURATION, lag)
        else:
            run = run_experiment(rig(seed), {AXIS: make_controller(
                controller, BenchParams(), AXIS)}, profile, DURATION)
        path = write_bag(run, tmp_path / f'{controller}_{seed}')
        out.append(Recording.from_axis_record(read_bag(path).axes[AXIS], str(path)))
    return out[0], out[1]


def check_rig(result, held_out: Recording, true_rig: BenchParams) -> None:
    """Check parameters, the held-out free run against the rig's own, and a PASS."""
    report = format_report(result)
    errors = {n: result.estimate(n).value / true_value(n) - 1.0 for n in TOLERANCES}
    print('errors [%]:', ', '.join(f'{n} {100 * e:+.2f}' for n, e in errors.items()))
    for name, tol in TOLERANCES.items():
        est = result.estimate(name)
        assert est.identified, report
        assert abs(est.value / true_value(name) - 1.0) < tol, (name, est.value, report)
    result.verdict = judge(result, [held_out])
    own = score(true_rig, AXIS, held_out, math.inf)['position']
    ident = result.verdict.identified[held_out.name]['position']
    print(f'{report}\n{result.verdict.line()}\ntrue rig: {100 * own:.3f} %')
    assert ident <= 1.5 * own, (ident, own)
    assert result.verdict.passed, result.verdict.line()


@pytest.mark.slow
@pytest.mark.parametrize('factor', [0.93, 1.05])
def test_constant_supply_off_by_a_few_percent(tmp_path, factor):
    p_s = factor * BenchParams().supply.supply_pressure
    fit, held_out = bag_pair(
        tmp_path, lambda seed: with_supply(rig_bench(seed), supply_pressure=p_s))
    assert fit.supply is not None and held_out.supply is not None  # /pump/pressure read back
    result = identify(BenchParams(), AXIS, [fit])
    # The bench file gets the measured mean: the truth within the sensor's quantisation.
    assert_allclose(result.bench.supply.supply_pressure, p_s, rtol=1e-3)
    assert_allclose(result.supply['relative'], factor - 1.0, atol=1e-3)
    assert 'measured on /pump/pressure' in format_report(result)
    check_rig(result, held_out, with_supply(rig_bench(2), supply_pressure=p_s))


@pytest.mark.slow
def test_sagging_supply_and_its_pump_curve(tmp_path):
    """A pump of 9 L/min that the excitation overdraws: the curve's four values are seen."""
    pump = {'model': 'pump_relief', 'pump_flow': 1.5e-4, 'relief_conductance': 1e-10,
            'pump_leakage': 1e-11}
    fit, held_out = bag_pair(tmp_path, lambda seed: with_supply(rig_bench(seed), **pump))
    assert np.ptp(fit.supply) > 2e6  # it does sag, by more than 20 bar
    result = identify(BenchParams(), AXIS, [fit], DEFAULT_FIT + ('pump',))
    s = result.bench.supply
    assert s.model == 'pump_relief'
    assert_allclose(s.supply_pressure, BenchParams().supply.supply_pressure, rtol=5e-3)
    for name in ('pump_flow', 'relief_conductance', 'pump_leakage'):
        assert result.estimate(name).identified
        assert_allclose(getattr(s, name), pump[name], rtol=0.05, err_msg=name)
    check_rig(result, held_out, with_supply(rig_bench(2), **pump))


@pytest.mark.slow
def test_unzeroed_pressure_sensors(tmp_path):
    fit, held_out = bag_pair(tmp_path, lambda seed: with_offsets(rig_bench(seed), 3e4, -4e4))
    result = identify(BenchParams(), AXIS, [fit], DEFAULT_FIT + ('offsets',))
    sensors = result.bench.compression.sensors
    for name, truth in (('offset_bottom', 3e4), ('offset_rod', -4e4)):
        est = result.estimate(name)
        assert est.identified and est.ci_low < truth < est.ci_high, est
    assert_allclose([sensors.pressure_bottom.offset, sensors.pressure_rod.offset],
                    [3e4, -4e4], atol=3e3)  # 0.03 bar, against 0.2 bar of noise
    check_rig(result, held_out, with_offsets(rig_bench(2), 3e4, -4e4))


def test_offsets_at_rest_are_undetermined_next_to_the_mass():
    """Holding still, a force offset A1 o1 - A2 o2 and the weight M g are the same force."""
    rig = with_offsets(rig_bench(3), 3e4, -4e4)
    start = with_offsets(rig, 0.0, 0.0)
    run = run_experiment(rig, {AXIS: make_controller('linear', BenchParams(), AXIS)},
                         ProfileParams(kind='hold'), 1.5)
    hold = Recording.from_axis_record(run.axes[AXIS], 'hold')
    result = identify(start, AXIS, [hold], 'offsets,mass', max_nfev=20)
    for name in ('offset_bottom', 'offset_rod'):
        assert not result.estimate(name).identified, format_report(result)
    assert result.bench.compression.sensors.pressure_bottom.offset == 0.0
    assert 'NOT IDENTIFIABLE' in format_report(result)


@pytest.mark.slow
def test_without_a_pump_sensor_fit_supply_estimates_the_constant(tmp_path):
    p_s = 0.92 * BenchParams().supply.supply_pressure
    fit, held_out = bag_pair(
        tmp_path, lambda seed: with_supply(rig_bench(seed), supply_pressure=p_s))
    fit, held_out = fit.without_supply(), held_out.without_supply()
    result = identify(BenchParams(), AXIS, [fit], DEFAULT_FIT + ('supply',))
    assert not result.supply
    est = result.estimate('supply_pressure')
    assert est.identified and abs(est.value / p_s - 1.0) < 0.01, format_report(result)
    check_rig(result, held_out, with_supply(rig_bench(2), supply_pressure=p_s))


@pytest.mark.slow
def test_a_valve_with_its_own_lag_fails_the_verdict(tmp_path):
    """A 10 ms spool lag is not in the model: the fit compensates what it can, and FAILs."""
    fit, held_out = bag_pair(tmp_path, rig_bench, lag=0.01)
    result = identify(BenchParams(), AXIS, [fit])
    verdict = judge(result, [held_out])
    print(format_report(result), verdict.line(), sep='\n')
    assert not verdict.passed
    assert max(verdict.identified[held_out.name].values()) > verdict.threshold
    assert 'likely cause' in verdict.line() and 'valve dynamics' in verdict.cause


# -- cheap checks of the parts --------------------------------------------------------------
def test_the_replay_follows_the_recorded_supply():
    """A noise-free sagging rig replays on its own bench from its recorded pump pressure."""
    rig = with_supply(BenchParams(), model='pump_relief', pump_flow=2e-4,
                      relief_conductance=1.5e-10)
    rig = dataclasses.replace(rig, pump_sensor=SensorChannel())
    profile = ProfileParams(kind='excite', excite_duration=2.0, start_delay=0.2, offset=0.2)
    run = run_experiment(rig, {AXIS: make_controller('linear', BenchParams(), AXIS)},
                         profile, 2.0)
    rec = Recording.from_axis_record(run.axes[AXIS])
    truth = run.axes[AXIS].measurement[:, L.M_PUMP]
    # The supply of period k is the mean of its two ends' readings.
    assert_allclose(supply_signal(rec, rig)[:-1], 0.5 * (truth[:-1] + truth[1:]))
    assert np.ptp(truth) > 1e6
    constant = dataclasses.replace(rig, supply=BenchParams().supply)
    follows = score(constant, AXIS, rec, math.inf)
    ignored = score(constant, AXIS, rec.without_supply(), math.inf)
    assert follows['position'] < 0.01 < ignored['position'], (follows, ignored)
    assert follows['pressure_bottom'] < 0.1 * ignored['pressure_bottom']


def test_the_replay_removes_and_adds_the_sensor_offsets():
    rig = with_offsets(BenchParams(), 3e4, -4e4)
    profile = ProfileParams(kind='excite', excite_duration=1.0, start_delay=0.2, offset=0.2)
    run = run_experiment(rig, {AXIS: make_controller('linear', BenchParams(), AXIS)},
                         profile, 1.0)
    rec = Recording.from_axis_record(run.axes[AXIS])
    sim, mask = simulate(rig, AXIS, rec, math.inf)
    assert_allclose(sim[mask, 0], rec.y[mask, 0], rtol=0, atol=1e-7)
    assert_allclose(sim[mask, 1:], rec.y[mask, 1:], rtol=0, atol=100.0)  # 1 mbar
    unaware, _ = simulate(BenchParams(), AXIS, rec, math.inf)
    assert np.all(np.abs(unaware[mask, 1:] - rec.y[mask, 1:]).max(axis=0) > [2.5e4, 3.5e4])


def test_recording_without_pump_topic_has_no_supply():
    run = run_experiment(BenchParams(), {AXIS: make_controller('linear', BenchParams(), AXIS)},
                         ProfileParams(kind='hold'), 0.2)
    axis = run.axes[AXIS]
    assert Recording.from_axis_record(axis).supply is not None
    axis.measurement[:, L.M_PUMP] = np.nan  # what read_bag gives without /pump/pressure
    assert Recording.from_axis_record(axis).supply is None


@pytest.mark.slow
def test_cli_verdict_line_and_exit_code(tmp_path, capsys):
    """PASS exits 0 with the verdict as the last line; a FAIL warns and exits 1."""
    def rig(seed):
        return with_supply(rig_bench(seed), supply_pressure=9.6e6)

    fit, held_out = bag_pair(tmp_path, rig)
    rig_start = dataclasses.replace(rig(1), compression=dataclasses.replace(
        rig(1).compression, friction=dataclasses.replace(rig(1).compression.friction,
                                                         coulomb=250.0)))
    start = tmp_path / 'start.yaml'
    start.write_text(to_commented_yaml(dataclasses.replace(rig_start, supply=BenchParams(
    ).supply), 'plant_sim'))
    args = ['identify', fit.name, '--bench', str(start), '--fit', 'friction', '--validate',
            held_out.name]
    assert main([*args, '--out', str(tmp_path / 'a.yaml')]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith('PASS: held-out free-run NRMSE'), out[-1]
    assert any('supply from the recorded /pump/pressure (mean -4.95%' in line
               for line in (tmp_path / 'a.yaml').read_text().splitlines())
    assert main([*args, '--out', str(tmp_path / 'b.yaml'), '--pass-nrmse', '1e-5']) == 1
    text = capsys.readouterr()
    assert text.out.strip().splitlines()[-1].startswith('FAIL:')
    assert 'warning:' in text.err and 'likely cause' in text.err
