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

"""Tests of the uncertainty grammar, the sweep command and the sweep-based SMC bounds."""

import argparse
import json
import math
import re

from hydroservo_ros.__main__ import main
from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment import smc_bounds, sweep
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.experiment.uncertainty import (DEFAULT_UNCERTAINTY, draw_units, generate,
                                                   parse_spec, parse_specs)
from hydroservo_ros.model.parameters import BenchParams, load_bench
from hydroservo_ros.params import ParameterError
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy import stats

BENCH = BenchParams()


def test_grammar_maps_names_to_fields():
    s = parse_spec('mass=20%')
    assert (s.mode, s.amount, s.distribution) == ('percent', 0.2, 'uniform')
    assert s.fields == ('compression.load.mass',)
    assert parse_spec('mass=20%', axis='traction').fields == ('traction.load.mass',)
    assert parse_spec('beta=30%').fields == ('fluid.bulk_modulus',)
    assert parse_spec('supply=10%').fields == ('supply.supply_pressure',)
    assert parse_spec('deadzone=20%').fields == ('compression.valve.deadzone_pos',
                                                 'compression.valve.deadzone_neg')
    leak = parse_spec('leakage=x10')
    assert (leak.mode, leak.amount) == ('factor', 10.0)
    assert leak.fields == tuple(f'compression.valve.c{i}' for i in range(1, 5))
    assert parse_spec('friction=50%').fields == ('compression.friction.coulomb',
                                                 'compression.friction.viscous',
                                                 'compression.friction.zeta')
    assert parse_spec('valve.k1_pos=5%:normal').fields == ('compression.valve.k1_pos',)
    assert parse_spec('valve.k1_pos=5%:normal').distribution == 'normal'
    assert parse_spec('mass=5%', distribution='normal').distribution == 'normal'
    assert parse_spec('mass=5%:uniform', distribution='normal').distribution == 'uniform'
    assert parse_spec('traction.load.mass=5%').fields == ('traction.load.mass',)


@pytest.mark.parametrize('text, message', [
    ('mass', 'bad uncertainty'), ('mass=20', 'bad uncertainty'), ('mass=100%', r'\[0, 100\)'),
    ('leakage=x0.5', 'K >= 1'), ('weight=20%', 'unknown uncertainty'),
    ('load.kind=20%', 'not a numeric'), ('mass=20%:gauss', 'unknown distribution'),
])
def test_grammar_rejects_bad_specifications(text, message):
    with pytest.raises(ParameterError, match=message):
        parse_spec(text)


def test_a_field_may_be_varied_once():
    with pytest.raises(ParameterError, match='varied by both'):
        parse_specs(['deadzone=10%', 'valve.deadzone_pos=5%'])


def test_uniform_percent_and_log_uniform_factor_distributions():
    n = 4000
    v = generate(BENCH, parse_specs(['mass=20%', 'leakage=x10']), n, seed=3)
    mass = v.values['compression.load.mass'] / 282.0
    assert mass.min() >= 0.8 and mass.max() <= 1.2
    assert stats.kstest(mass, stats.uniform(0.8, 0.4).cdf).pvalue > 1e-3
    leak = np.log10(v.values['compression.valve.c1'] / 3e-13)
    assert leak.min() >= -1.0 - 1e-9 and leak.max() <= 1.0 + 1e-9
    assert stats.kstest(leak, stats.uniform(-1.0, 2.0).cdf).pvalue > 1e-3
    # one factor for the whole group
    assert np.array_equal(v.values['compression.valve.c1'], v.values['compression.valve.c4'])


def test_normal_distribution_is_truncated_at_two_sigma():
    n = 4000
    v = generate(BENCH, parse_specs(['beta=30%:normal']), n, seed=9)
    w = (v.values['fluid.bulk_modulus'] / 1.2e9 - 1.0) / 0.3  # = z / 2
    assert np.abs(w).max() <= 1.0 + 1e-9
    z = 2.0 * w
    assert stats.kstest(z, stats.truncnorm(-2.0, 2.0).cdf).pvalue > 1e-3
    assert_allclose(np.std(z), stats.truncnorm(-2.0, 2.0).std(), rtol=0.05)


def test_seeds_are_reproducible_and_specs_independent():
    specs = parse_specs(DEFAULT_UNCERTAINTY)
    a = generate(BENCH, specs, 20, seed=5)
    b = generate(BENCH, specs, 20, seed=5)
    c = generate(BENCH, specs, 20, seed=6)
    assert a.benches == b.benches and np.array_equal(a.factors, b.factors)
    assert a.benches != c.benches
    # a specification's draws depend on its name and the seed only
    alone = generate(BENCH, parse_specs(['mass=20%']), 20, seed=5)
    assert np.array_equal(alone.values['compression.load.mass'],
                          a.values['compression.load.mass'])
    # the first variants of a larger sweep are the variants of a smaller one
    assert generate(BENCH, specs, 7, seed=5).benches == a.benches[:7]
    assert_allclose(draw_units('mass', 5, 3), draw_units('mass', 5, 10)[:3], rtol=0)


def test_variants_change_only_the_varied_fields():
    v = generate(BENCH, parse_specs(['mass=20%', 'deadzone=20%']), 5, seed=1)
    for i, b in enumerate(v.benches):
        assert b.compression.load.mass == v.values['compression.load.mass'][i]
        f = v.factors[i, 1]
        assert_allclose(b.compression.valve.deadzone_pos, 0.23 * f, rtol=1e-11)
        assert_allclose(b.compression.valve.deadzone_neg, -0.25 * f, rtol=1e-11)
        assert b.traction == BENCH.traction and b.fluid == BENCH.fluid
        assert b.compression.cylinder == BENCH.compression.cylinder


def test_out_of_range_values_are_clipped_and_broken_constraints_rejected():
    v = generate(BENCH, parse_specs(['valve.deadzone_pos=x5']), 200, seed=1)
    dz = v.values['compression.valve.deadzone_pos']
    assert dz.max() == 0.9  # the field's upper limit
    assert v.clipped['compression.valve.deadzone_pos'] == np.count_nonzero(dz == 0.9) > 0
    with pytest.raises(ParameterError, match='rejected.*relief_pressure'):
        generate(BENCH, parse_specs(['supply=30%']), 50, seed=1)


@pytest.fixture(scope='module')
def cli_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp('sweep')
    rc = main(['sweep', '--controller', 'smc_ff_sigmoid', 'linear', '--n', '6', '--seed', '2',
               '--duration', '7', '--no-progress', '--out', str(out)])
    return rc, out


def test_sweep_writes_its_outputs(cli_sweep, capsys):
    rc, out = cli_sweep
    assert rc == 0
    for name in ('sweep.md', 'sweep.json', 'sweep.png', 'worst_smc_ff_sigmoid.yaml',
                 'worst_linear.yaml'):
        assert (out / name).stat().st_size > 500
    doc = json.loads((out / 'sweep.json').read_text())
    assert doc['n'] == 6 and doc['seed'] == 2 and doc['t_start_s'] == 6.0
    for name in ('smc_ff_sigmoid', 'linear'):
        for key in ('max_abs_error_m', 'rms_error_m', 'chattering_tv_per_s'):
            values = np.array(doc['metrics'][name][key])
            s = doc['summary'][name][key]
            assert s['median'] == pytest.approx(np.median(values), rel=1e-12)
            assert s['p95'] == pytest.approx(np.percentile(values, 95), rel=1e-12)
            assert s['worst'] == pytest.approx(values.max(), rel=1e-12)
    md = (out / 'sweep.md').read_text()
    assert '| smc_ff_sigmoid | max \\|e\\| [mm] |' in md and 'median' in md and 'p95' in md


def _markdown_tables(text):
    """Return the tables of a Markdown text, each a list of rows of cells (GFM rules)."""
    tables, rows = [], []
    for line in text.splitlines() + ['']:
        if line.startswith('|'):
            # A cell ends at a pipe that is not escaped; the outer pipes open and close the row.
            rows.append([c.strip() for c in re.split(r'(?<!\\)\|', line)[1:-1]])
        elif rows:
            tables.append(rows)
            rows = []
    return tables


def test_sweep_md_tables_parse_with_one_cell_per_column(cli_sweep):
    _, out = cli_sweep
    tables = _markdown_tables((out / 'sweep.md').read_text())
    assert tables, 'sweep.md has no table'
    for rows in tables:
        header, rule, *body = rows
        assert all(re.fullmatch(r':?-+:?', c) for c in rule), rule
        assert body and all(len(r) == len(header) == len(rule) for r in body), rows
    labels = {r[1] for r in tables[0][2:]}
    assert r'max \|e\| [mm]' in labels, labels


def test_sweep_metrics_match_independent_lockstep_runs(cli_sweep):
    # Each variant rebuilt from the documented draws and run by the lockstep runner.
    _, out = cli_sweep
    doc = json.loads((out / 'sweep.json').read_text())
    variants = generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 6, seed=2)
    prof = ProfileParams(kind='sine')
    for i in (0, 5):
        for name in ('smc_ff_sigmoid', 'linear'):
            rec = run_axis(variants.benches[i], 'compression',
                           make_controller(name, BENCH, 'compression'), prof, 7.0)
            m = axis_metrics(rec, 6.0)
            assert doc['metrics'][name]['max_abs_error_m'][i] == m['max_abs_error_m']
            assert doc['metrics'][name]['rms_error_m'][i] == pytest.approx(
                m['rms_error_m'], rel=1e-12)


def test_worst_variant_yaml_replays_with_experiment(cli_sweep, tmp_path, capsys):
    _, out = cli_sweep
    doc = json.loads((out / 'sweep.json').read_text())
    i = doc['worst']['linear']['variant']
    worst = doc['metrics']['linear']['max_abs_error_m'][i]
    assert worst == max(doc['metrics']['linear']['max_abs_error_m'])
    bench = load_bench(out / 'worst_linear.yaml')
    assert bench == generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 6, seed=2).benches[i]
    run_dir = tmp_path / 'replay'
    assert main(['experiment', '--bench', str(out / 'worst_linear.yaml'), '--controller',
                 'linear', '--duration', '7', '--t-start', '6', '--out', str(run_dir)]) == 0
    metrics = json.loads((run_dir / 'metrics.json').read_text())['metrics']['compression']
    assert metrics['max_abs_error_m'] == worst


@pytest.mark.parametrize('command', ['sweep', 'tune', 'smc-bounds', 'bench'])
def test_help_renders(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, '--help'])
    assert exc.value.code == 0
    assert '--vary' in capsys.readouterr().out or command == 'bench'


def test_sweep_reports_bad_uncertainty(capsys, tmp_path):
    assert main(['sweep', '--vary', 'mass=200%', '--n', '2', '--out', str(tmp_path)]) == 2
    assert 'P must lie' in capsys.readouterr().err


def test_smc_family_worst_case_beats_linear_on_the_default_uncertainty_set():
    # The paper's robustness claim on the simulated bench, for sine tracking: the worst max |e|
    # over the default uncertainty set of the SMC laws with feed-forward stays below the
    # linear controller's. Classic SMC (eq 37, no feed-forward) does not track the sine as
    # well as the linear cascade at the paper's gains, nominal or not (docs/robustness.md).
    variants = generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 16, seed=1)
    names = ('linear', 'smc', 'smc_ff', 'smc_ff_sigmoid')
    ctrls = {n: make_controller(n, BENCH, 'compression') for n in names}
    res = sweep.run_sweep(variants, ctrls, ProfileParams(kind='sine'), 20.0, t_start=6.0)
    worst = {n: res.metrics[n]['max_abs_error_m'].max() for n in names}
    best_linear = res.metrics['linear']['max_abs_error_m'].min()
    for name in ('smc_ff', 'smc_ff_sigmoid'):
        assert worst[name] < 0.5 * best_linear, worst
        assert worst[name] < res.nominal['linear']['max_abs_error_m']
    assert worst['smc'] > worst['linear']  # stated in docs/robustness.md


def test_smc_bounds_sweep_agrees_with_the_nominal_evaluation():
    variants = generate(BENCH, parse_specs(DEFAULT_UNCERTAINTY), 3, seed=1)
    result = smc_bounds.evaluate_sweep(BENCH, variants, duration=8.0)
    nominal = smc_bounds.evaluate(BENCH, 'compression', duration=8.0)
    for key in ('ks31_sustained', 'ks31_all', 'ks28'):
        assert result['nominal'][key] == pytest.approx(nominal[key], rel=1e-12)
    assert result['nominal']['ks33_bench'] == nominal['ks33_bench']
    assert result['nominal']['ub_force_rate'] == pytest.approx(nominal['ub_force_rate'],
                                                               rel=1e-12)
    for key, rows in result['rows'].items():
        assert result['uncertain'][key] == rows.max() >= result['nominal'][key]

    def f(x):
        return x * x / math.sqrt(1.0 - x ** 4)  # eq (19)

    dz = [max(f(b.compression.valve.deadzone_pos), f(-b.compression.valve.deadzone_neg))
          for b in [BENCH] + variants.benches]
    assert result['uncertain']['ks33_bench'] == pytest.approx(max(dz), rel=1e-12)
    assert np.array_equal(result['rows']['ks_min'], np.maximum(
        result['rows']['ks31_sustained'], result['rows']['ks33_bench']))


def test_achievable_speed_is_the_open_loop_full_opening_speed():
    # Steady speed with the valve at +-xv_max, turbulent orifices (dp >> laminar_dp), force
    # balance A1 P1 - A2 P2 - friction(v) - M g = 0:
    # extending, A1 v = Kq1+ g sqrt(Ps - P1) and A2 v = Kq2+ g sqrt(P2 - Pt);
    # retracting, A1 |v| = Kq1- g sqrt(P1 - Pt) and A2 |v| = Kq2- g sqrt(Ps - P2).
    from scipy.optimize import brentq

    def speeds(b):
        a1, a2 = b.compression.cylinder.area_bottom, b.compression.cylinder.area_rod
        va, fr = b.compression.valve, b.compression.friction
        c = math.pi / 4 * va.orifice_diameter ** 2 * math.sqrt(2 / b.fluid.density)
        g = va.xv_max ** 2 / math.sqrt(1 - va.xv_max ** 4)
        ps, pt = b.supply.supply_pressure, b.supply.tank_pressure
        mg = b.compression.load.mass * b.compression.load.gravity

        def extend(v):
            p1 = ps - (a1 * v / (va.k1_pos * c * g)) ** 2
            p2 = pt + (a2 * v / (va.k2_pos * c * g)) ** 2
            return a1 * p1 - a2 * p2 - mg - fr.coulomb - fr.viscous * v - fr.zeta * v * v

        def retract(v):
            p1 = pt + (a1 * v / (va.k1_neg * c * g)) ** 2
            p2 = ps - (a2 * v / (va.k2_neg * c * g)) ** 2
            return a1 * p1 - a2 * p2 - mg + fr.coulomb + fr.viscous * v + fr.zeta * v * v

        return brentq(extend, 1e-4, 2.0), brentq(retract, 1e-4, 2.0)

    variants = generate(BENCH, parse_specs(['supply=10%', 'mass=20%', 'flow=10%']), 3, seed=1)
    benches = [BENCH] + variants.benches
    simulated = smc_bounds.achievable_speed(benches, 'compression')
    for b, v in zip(benches, simulated):
        assert v == pytest.approx(max(speeds(b)), rel=1e-3)


def test_smc_bounds_cli_states_nominal_and_uncertain_minimum_ks(capsys):
    parser = argparse.ArgumentParser()
    smc_bounds.add_arguments(parser)
    rc = smc_bounds.run(parser.parse_args(['--vary', '--n', '3', '--seed', '1', '--no-progress']))
    out = capsys.readouterr().out
    assert 'Minimum ks:' in out and 'for the nominal bench' in out
    assert 'for the uncertain bench' in out and 'Dead-zone condition (33)' in out
    assert rc in (0, 1)
    # without --vary the command behaves as before (nominal report only)
    rc = smc_bounds.run(parser.parse_args([]))
    out = capsys.readouterr().out
    assert 'Bounds from a sweep' not in out and rc == 0
