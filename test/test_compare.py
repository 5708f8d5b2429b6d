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

"""The paper's findings (section 5), asserted on fresh simulations of the default configuration.

The paper measured on its rig: linear 13.4 mm max error on the sine, largest around the speed
reversals; SMC+FF 3.3 mm with chattering still visible; SMC+FF+sigmoid 6.4 mm and smooth; the
SMC of eq (37) reaching a step with zero static error and strong chattering; the linear step
without overshoot. docs/results.md compares the numbers.
"""

import argparse
import json
import re

from hydroservo_ros.experiment import compare
from hydroservo_ros.model.parameters import load_bench
import numpy as np
import pytest

MM = 1e3


@pytest.fixture(scope='module')
def results():
    runs = compare.run_comparison(load_bench())
    return {(r.profile, r.controller): r for r in runs}


def metric(results, profile, controller, key):
    return results[(profile, controller)].metrics[key]


def test_all_runs_present_and_fault_free(results):
    assert len(results) == 12
    for r in results.values():
        assert not r.axis.fault.any()
        assert r.axis.t[-1] == pytest.approx(compare.DEFAULT_DURATION - 1e-3)


def test_sine_ranking_smcff_le_sigmoid_lt_linear(results):
    ff = metric(results, 'sine', 'smc_ff', 'max_abs_error_m')
    sig = metric(results, 'sine', 'smc_ff_sigmoid', 'max_abs_error_m')
    lin = metric(results, 'sine', 'linear', 'max_abs_error_m')
    assert ff <= sig < lin


def test_sine_linear_error_between_8_and_20_mm(results):
    assert 8.0 <= metric(results, 'sine', 'linear', 'max_abs_error_m') * MM <= 20.0


def test_sine_smcff_error_between_1_5_and_6_mm(results):
    assert 1.5 <= metric(results, 'sine', 'smc_ff', 'max_abs_error_m') * MM <= 6.0


def test_sine_sigmoid_within_boundary_layer_of_sign(results):
    # Outside the sigmoid's boundary layer (|e| > about 1 mm at epsilon = 4000 1/m) the
    # sigmoid equals sign(e): the two laws differ by about a millimetre at most.
    ff = metric(results, 'sine', 'smc_ff', 'max_abs_error_m')
    sig = metric(results, 'sine', 'smc_ff_sigmoid', 'max_abs_error_m')
    assert (sig - ff) * MM <= 1.0


def test_sine_chattering_visible_with_sign_smooth_with_sigmoid(results):
    ff = results[('sine', 'smc_ff')].axis
    sig = results[('sine', 'smc_ff_sigmoid')].axis
    after = ff.t >= 6.0

    # Count command reversals (sign changes of the command's increments) per second.
    def reversals(u):
        du = np.diff(u[after])
        du = du[np.abs(du) > 1e-6]
        return np.count_nonzero(np.diff(np.sign(du))) / 14.0
    assert reversals(ff.command) > 20.0 * max(reversals(sig.command), 1.0)
    assert (metric(results, 'sine', 'smc_ff', 'chattering_tv_per_s')
            > 2.0 * metric(results, 'sine', 'smc_ff_sigmoid', 'chattering_tv_per_s'))


def test_smc_step_static_error_and_chattering(results):
    # "Zero static error": the position error averaged over the chattering (the final 10 %
    # of the run) is below 0.2 mm ...
    assert metric(results, 'step', 'smc', 'static_offset_m') * MM < 0.2
    # ... and the command chatters: at least 10x the total variation of the sigmoid variant.
    assert (metric(results, 'step', 'smc', 'chattering_tv_per_s')
            >= 10.0 * metric(results, 'step', 'smc_ff_sigmoid', 'chattering_tv_per_s'))
    assert metric(results, 'step', 'smc', 'sign_changes_per_s') > 20.0


def test_linear_step_without_overshoot_or_chattering(results):
    assert metric(results, 'step', 'linear', 'overshoot_percent') < 2.0
    assert metric(results, 'step', 'linear', 'steady_state_error_m') * MM < 0.1
    assert metric(results, 'step', 'linear', 'sign_changes_per_s') < 1.0


def test_trapezoid_sigmoid_tracks_smoothly(results):
    # Figure 8: good tracking and a smooth command on the trapezoid.
    assert metric(results, 'trapezoid', 'smc_ff_sigmoid', 'max_abs_error_m') < metric(
        results, 'trapezoid', 'linear', 'max_abs_error_m')
    assert metric(results, 'trapezoid', 'smc_ff_sigmoid', 'sign_changes_per_s') < 1.0


def test_markdown_and_json_tables(results):
    runs = list(results.values())
    md = compare.markdown_table(runs)
    assert md.count('\n') == len(runs) + 1
    assert '13.4' in md and '3.3' in md and '6.4' in md
    doc = compare.results_document(runs, 'defaults', 20.0, 1e-3)
    assert len(doc['runs']) == 12


@pytest.mark.slow
def test_cli_writes_results(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    compare.add_arguments(parser)
    out = tmp_path / 'results'
    args = parser.parse_args(['--out', str(out), '--duration', '2', '--profiles', 'step',
                              'sine', '--controllers', 'linear', 'smc'])
    assert compare.run(args) == 0
    captured = capsys.readouterr()
    assert 'linear' in captured.out
    # the writing has a bar of its own: 4 run folders and 2 summary figures
    assert re.search(r'compare: writing: .*6/6', captured.err), captured.err[-500:]
    doc = json.loads((out / 'compare.json').read_text())
    assert {(r['profile'], r['controller']) for r in doc['runs']} == {
        ('step', 'linear'), ('step', 'smc'), ('sine', 'linear'), ('sine', 'smc')}
    assert (out / 'compare.md').read_text().startswith('# Controller comparison')
    for name in ('step_linear', 'step_smc', 'sine_linear', 'sine_smc'):
        run_dir = out / 'runs' / name
        assert (run_dir / 'run.png').stat().st_size > 0
        assert (run_dir / 'metrics.json').exists()
        assert (run_dir / 'bag' / 'metadata.yaml').exists()
    assert (out / 'summary_step.png').exists() and (out / 'summary_sine.png').exists()
    # A second run into the same directory refuses to overwrite the bags.
    assert compare.run(args) == 2
