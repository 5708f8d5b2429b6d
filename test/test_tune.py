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

"""Tests of gain tuning by simulation (``python -m hydroservo_ros tune``)."""

import dataclasses
import json
import re

from hydroservo_ros.__main__ import main
from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.control.catalog import smc_params
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.control.simple import ProportionalParams
from hydroservo_ros.control.smc import SmcController
from hydroservo_ros.experiment import tune
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.experiment.uncertainty import DEFAULT_UNCERTAINTY, generate, parse_specs
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.params import load_params
import numpy as np
import pytest

BENCH = BenchParams()
SINE = ProfileParams(kind='sine', start_delay=0.2, frequency=0.5)


def test_parse_constraint():
    assert tune.parse_constraint('chattering<=1.0') == tune.Constraint('chattering', 1.0)
    assert tune.parse_constraint(' max_error <= 2e0 ') == tune.Constraint('max_error', 2.0)
    for bad in ('chattering<1', 'noise<=1', 'chattering<=x'):
        with pytest.raises(ValueError, match='bad constraint'):
            tune.parse_constraint(bad)


def test_worst_case_metrics_are_those_of_independent_runs():
    variants = generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 2, seed=4)
    benches = [BENCH] + variants.benches
    base = make_controller('smc_ff_sigmoid', BENCH, 'compression')
    problem = tune.Problem(base, ['kp', 'ks'], benches, SINE, 4.0, 1e-3, 'compression', 2.2)
    z = np.array([np.log(1.5), np.log(0.8)])
    ev = problem.evaluate(z)
    assert ev.gains == pytest.approx({'kp': 4.5 * 1.5, 'ks': 0.067 * 0.8}, rel=1e-11)
    runs = []
    for b in benches:
        ctrl = SmcController(dataclasses.replace(smc_params(variant='sigmoid'), **ev.gains))
        runs.append(axis_metrics(run_axis(b, 'compression', ctrl, SINE, 4.0), 2.2))
    assert ev.worst['max_error'] == max(m['max_abs_error_m'] for m in runs) * 1e3
    assert ev.nominal['max_error'] == runs[0]['max_abs_error_m'] * 1e3
    assert ev.worst['chattering'] == pytest.approx(
        max(m['chattering_tv_per_s'] for m in runs), rel=1e-12)
    assert problem.evaluate(z) is ev  # memoized
    assert problem.simulations == 3


def test_search_box_respects_span_and_ranges():
    base = make_controller('smc_ff_sigmoid', BENCH, 'compression')
    problem = tune.Problem(base, ['kp', 'ks', 'epsilon'], [BENCH], SINE, 1.0, 1e-3,
                           'compression', 0.0, span=10.0)
    far = problem.gains(np.array([50.0, 50.0, -50.0]))
    assert far['kp'] == pytest.approx(45.0) and far['ks'] == pytest.approx(0.67)
    assert far['epsilon'] == pytest.approx(400.0)
    with pytest.raises(ValueError, match='not a numeric parameter'):
        tune.Problem(base, ['variant'], [BENCH], SINE, 1.0, 1e-3, 'compression', 0.0)


@pytest.mark.parametrize('method', ['cobyla', 'de'])
def test_tuning_improves_the_objective_within_the_constraint(method):
    # The proportional loop u = kp e: a larger kp tracks better until the chattering limit.
    base = make_controller('proportional', BENCH, 'compression')
    problem = tune.Problem(base, ['kp'], [BENCH], SINE, 3.0, 1e-3, 'compression', 1.0)
    limit = [tune.Constraint('chattering', 2.5)]
    before = problem.evaluate(np.zeros(1))
    best = tune.optimize(problem, 'max_error', limit, method, maxiter=12 if method == 'cobyla'
                         else 3, seed=1)
    assert best.worst['chattering'] <= 2.5
    assert best.worst['max_error'] < 0.8 * before.worst['max_error']
    feasible = [e for e in problem.history if e.worst['chattering'] <= 2.5]
    assert best.worst['max_error'] == min(e.worst['max_error'] for e in feasible)


def test_tune_cli_writes_a_node_parameter_file(tmp_path, capsys):
    out = tmp_path / 'tuned'
    rc = main(['tune', '--controller', 'smc_ff_sigmoid', '--objective', 'max_error',
               '--constraint', 'chattering<=1.0', '--robust', '2', '--seed', '3',
               '--duration', '7', '--maxiter', '6', '--no-progress', '--out', str(out)])
    printed = capsys.readouterr().out
    assert rc == 0
    assert 'before' in printed and 'after' in printed and 'worst case' in printed
    doc = json.loads((out / 'tune.json').read_text())
    assert doc['feasible'] and doc['after']['worst']['chattering'] <= 1.0
    assert doc['after']['worst']['max_error'] <= doc['before']['worst']['max_error']
    path = out / 'tuned_smc_ff_sigmoid.yaml'
    text = path.read_text()
    assert text.splitlines()[0].startswith('# Gains of smc_ff_sigmoid tuned')
    assert 'smc_controller:\n  ros__parameters:' in text and 'stale_timeout:' in text
    params = smc_params(path)  # what the catalog (and the node) reads
    assert params.variant == 'sigmoid'
    for gain in ('kp', 'ks', 'epsilon'):
        assert getattr(params, gain) == pytest.approx(doc['after']['gains'][gain], rel=1e-11)
    # the file, run through the lockstep runner on the nominal bench, gives the reported
    # nominal metrics
    ctrl = make_controller('smc_ff_sigmoid', BENCH, 'compression', path)
    m = axis_metrics(run_axis(BENCH, 'compression', ctrl, ProfileParams(kind='sine'), 7.0),
                     6.0)
    assert m['max_abs_error_m'] * 1e3 == pytest.approx(doc['after']['nominal']['max_error'],
                                                       rel=1e-12)


def test_tune_cli_proportional_file_loads(tmp_path, capsys):
    out = tmp_path / 'p'
    rc = main(['tune', '--controller', 'proportional', '--duration', '3', '--start-delay',
               '0.2', '--frequency', '0.5', '--maxiter', '4', '--no-progress', '--out',
               str(out)])
    assert rc == 0
    params = load_params(ProportionalParams, out / 'tuned_proportional.yaml', 'proportional')
    doc = json.loads((out / 'tune.json').read_text())
    assert params.kp == pytest.approx(doc['after']['gains']['kp'], rel=1e-11)


def test_tune_cli_reports_errors(tmp_path, capsys):
    assert main(['tune', '--constraint', 'chattering<1', '--out', str(tmp_path)]) == 2
    assert 'bad constraint' in capsys.readouterr().err


@pytest.mark.slow
def test_the_progress_total_is_the_candidates_evaluated(tmp_path, capsys):
    # COBYLA with a small maxiter uses every evaluation: the bar's total never changes.
    rc = main(['tune', '--controller', 'proportional', '--duration', '2', '--start-delay',
               '0.2', '--frequency', '0.5', '--maxiter', '4', '--out', str(tmp_path / 'o')])
    assert rc == 0
    totals = {int(t) for t in re.findall(r'\d+/(\d+) \[', capsys.readouterr().err)}
    assert totals == {4}, totals
    assert tune.candidate_limit('cobyla', 4, 2) == 4
    assert tune.candidate_limit('de', 3, 2) == 4 * 7 * 2      # popsize max(5, 15 // 2) = 7
