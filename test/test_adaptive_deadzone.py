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

"""Adaptive dead zone (control/deadzone.py) and the beyond-the-paper laws on a sweep."""

import dataclasses

from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.control import linear, smc
from hydroservo_ros.control.catalog import linear_params, smc_params
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment import sweep
from hydroservo_ros.experiment.compare import paper_profiles
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.experiment.uncertainty import DEFAULT_UNCERTAINTY, generate, parse_specs
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.valve import opening
from hydroservo_ros.params import ParameterError
import pytest

BENCH = BenchParams()


def bench_with_deadzone(pos, neg):
    valve = dataclasses.replace(BENCH.compression.valve, deadzone_pos=pos, deadzone_neg=neg)
    return dataclasses.replace(BENCH, compression=dataclasses.replace(BENCH.compression,
                                                                      valve=valve))


@pytest.mark.slow
@pytest.mark.parametrize('true_pos, true_neg', [(0.23, -0.25), (0.27, -0.20)])
@pytest.mark.parametrize('start', ['below', 'above'])
def test_estimate_converges_to_the_bench_dead_zone_from_both_sides(true_pos, true_neg, start):
    bench = bench_with_deadzone(true_pos, true_neg)
    guess = (0.10, -0.10) if start == 'below' else (0.38, -0.38)
    params = dataclasses.replace(linear_params(None), deadzone='adaptive',
                                 deadzone_pos=guess[0], deadzone_neg=guess[1])
    ctrl = linear.LinearController(params)
    case = paper_profiles(bench)['trapezoid']   # up, hold, down, hold: both edges excited
    run_axis(bench, 'compression', ctrl, case.profile, 20.0)
    pos, neg = ctrl.state[linear.S_DZ_POS], ctrl.state[linear.S_DZ_NEG]
    if start == 'below':
        assert abs(pos - true_pos) < 0.025 and abs(neg - true_neg) < 0.025, (pos, neg)
    else:
        # From above the evidence is rarer (the command must dwell between the edge and the
        # estimate while the load moves): in one 20 s trapezoid the error at least halves.
        assert abs(pos - true_pos) < 0.5 * abs(guess[0] - true_pos), (pos, neg)
        assert abs(neg - true_neg) < 0.5 * abs(guess[1] - true_neg), (pos, neg)
    # Approached from the starting side, never beyond (control/deadzone.py: V non-increasing).
    if start == 'below':
        assert pos <= true_pos + 0.005 and neg >= true_neg - 0.005
    else:
        assert pos >= true_pos - 0.005 and neg <= true_neg + 0.005
    # A fixed estimate stays where it was configured.
    fixed = linear.LinearController(dataclasses.replace(params, deadzone='fixed'))
    run_axis(bench, 'compression', fixed, case.profile, 20.0)
    assert fixed.state[linear.S_DZ_POS] == guess[0]


def test_adaptive_parameters_validated_and_reset_semantics():
    with pytest.raises(ParameterError, match='deadzone_max'):
        dataclasses.replace(linear_params(None), deadzone='adaptive',
                            deadzone_max=0.1).validate('')
    params = dataclasses.replace(linear_params(None), deadzone='adaptive')
    ctrl = linear.LinearController(params)
    assert ctrl.name == 'linear_adaptive'
    case = paper_profiles(BENCH)['step']
    run_axis(BENCH, 'compression', ctrl, case.profile, 5.0)
    learned = ctrl.state[linear.S_DZ_POS]
    assert learned > 0.21   # moved from 0.2 towards the bench's 0.23
    ctrl.reset()            # default: forget (a reset run is reproducible)
    assert ctrl.diagnostic_values()['deadzone_pos_estimate'] == '0.2'
    run_axis(BENCH, 'compression', ctrl, case.profile, 5.0)
    ctrl.keep_deadzone = True     # the nodes: keep what was learned
    ctrl.reset()
    assert float(ctrl.diagnostic_values()['deadzone_pos_estimate']) == pytest.approx(
        learned, rel=1e-5)


@pytest.mark.slow
def test_super_twisting_meets_all_three_columns_where_the_paper_laws_do_not():
    # docs/robustness.md on 16 variants of the default uncertainty set: smc_st beats every
    # row of the table at once (sine worst max |e| <= 3.2 mm, step worst steady |e| <= 0.3 mm,
    # TV(u) worst <= 1.0 /s), where each paper law fails at least one column.
    variants = generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 16, seed=1)
    names = ('linear', 'smc_ff', 'smc_ff_sigmoid', 'smc_st')
    ctrls = {n: make_controller(n, BENCH, 'compression') for n in names}
    sine = sweep.run_sweep(variants, ctrls, ProfileParams(kind='sine'), 20.0, t_start=6.0)
    step = sweep.run_sweep(variants, ctrls,
                           paper_profiles(BENCH)['step'].profile, 20.0, t_start=0.0)

    def worst(res, name, metric):
        return max(res.metrics[name][metric].max(), res.nominal[name][metric])

    ok = {}
    for n in names:
        ok[n] = (worst(sine, n, 'max_abs_error_m') <= 3.2e-3,
                 worst(step, n, 'steady_state_error_m') <= 0.3e-3,
                 max(worst(sine, n, 'chattering_tv_per_s'),
                     worst(step, n, 'chattering_tv_per_s')) <= 1.0)
    assert all(ok['smc_st']), ok
    for n in ('linear', 'smc_ff', 'smc_ff_sigmoid'):
        assert not all(ok[n]), (n, ok)
    st_sine = worst(sine, 'smc_st', 'max_abs_error_m')
    assert st_sine < 0.5 * worst(sine, 'smc_ff', 'max_abs_error_m')


@pytest.mark.parametrize('true_pos, true_neg', [(0.23, -0.25), (0.27, -0.20)])
@pytest.mark.parametrize('start', ['below', 'above'])
def test_smc_estimate_converges_and_ks_follows_it(true_pos, true_neg, start):
    # The sliding-mode law with deadzone: adaptive (smc_ff_sigmoid_adaptive): the same
    # estimator, fed by the SMC's command and its own velocity estimate.
    bench = bench_with_deadzone(true_pos, true_neg)
    guess = (0.10, -0.10) if start == 'below' else (0.38, -0.38)
    params = dataclasses.replace(smc_params(None, 'sigmoid'), deadzone='adaptive',
                                 deadzone_pos=guess[0], deadzone_neg=guess[1])
    ctrl = smc.SmcController(params)
    assert ctrl.name == 'smc_ff_sigmoid_adaptive'
    run_axis(bench, 'compression', ctrl, paper_profiles(bench)['trapezoid'].profile, 20.0)
    pos, neg = ctrl.deadzone_estimates()
    if start == 'below':
        assert abs(pos - true_pos) < 0.025 and abs(neg - true_neg) < 0.03, (pos, neg)
        assert pos <= true_pos + 0.005 and neg >= true_neg - 0.005
    else:
        assert abs(pos - true_pos) < 0.5 * abs(guess[0] - true_pos), (pos, neg)
        assert abs(neg - true_neg) < 0.5 * abs(guess[1] - true_neg), (pos, neg)
        assert pos >= true_pos - 0.005 and neg <= true_neg + 0.005
    # (33) on the estimates, with the margin: ks in use = max(ks, 1.1 max |f(dz^)|).
    expected = max(params.ks, (1.0 + params.deadzone_margin) * max(opening(pos), opening(neg)))
    assert ctrl.switching_gain() == pytest.approx(expected, rel=1e-12)


def test_smc_adaptive_holds_a_step_where_condition_33_fails_for_the_fixed_gain():
    # Dead zone +-0.30: f(0.30) = 0.0903 > ks = 0.067, so (33) fails and the fixed-gain law
    # stops short (steady |e| 1.3 mm); the adaptive one raises ks past f(dz^) and halves it.
    bench = bench_with_deadzone(0.30, -0.30)
    step = paper_profiles(bench)['step'].profile
    steady = {}
    for mode in ('fixed', 'adaptive'):
        ctrl = smc.SmcController(dataclasses.replace(smc_params(None, 'sigmoid'),
                                                     deadzone=mode))
        # One trapezoid first: the estimator learns the edges, then the step is judged.
        run_axis(bench, 'compression', ctrl, paper_profiles(bench)['trapezoid'].profile, 20.0)
        ctrl.keep_deadzone = True
        ctrl.reset()
        rec = run_axis(bench, 'compression', ctrl, step, 20.0)
        steady[mode] = axis_metrics(rec, 0.0)['steady_state_error_m']
    assert opening(0.30) > smc_params(None).ks
    assert steady['adaptive'] < 0.6 * steady['fixed'], steady


def test_smc_adaptive_validation_and_catalog():
    with pytest.raises(ParameterError, match='super_twisting'):
        dataclasses.replace(smc_params(None), variant='super_twisting',
                            deadzone='adaptive').validate('')
    with pytest.raises(ParameterError, match='deadzone_max'):
        dataclasses.replace(smc_params(None), deadzone='adaptive',
                            deadzone_max=0.2).validate('')
    for name in ('smc_adaptive', 'smc_ff_adaptive', 'smc_ff_sigmoid_adaptive'):
        ctrl = make_controller(name, BENCH, 'compression')
        assert ctrl.name == name and ctrl.config.deadzone == 'adaptive'
    # The fixed names stay fixed whatever the file says, and their ks is the configured one.
    fixed = make_controller('smc_ff_sigmoid', BENCH, 'compression')
    assert fixed.config.deadzone == 'fixed' and fixed.switching_gain() == fixed.config.ks
    # A fixed law's state carries no estimate: the same commands as before the feature.
    assert fixed.diagnostic_values()['deadzone_mode'] == 'fixed'
