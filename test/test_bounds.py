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

"""Tests of the sliding-mode gain conditions (31), (33) and (28) (``smc-bounds``)."""

import argparse
import math

from hydroservo_ros.control import bounds
from hydroservo_ros.control.catalog import smc_params
from hydroservo_ros.control.smc import SmcController
from hydroservo_ros.experiment import smc_bounds
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.cylinder import derivatives
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.valve import clip_command, opening
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.integrate import solve_ivp

BENCH = BenchParams()


@pytest.fixture(scope='module')
def sine_run():
    prof = ProfileParams(kind='sine', start_delay=0.2)
    return run_axis(BENCH, 'compression', SmcController(smc_params()), prof, 3.0)


def test_force_rate_is_the_time_derivative_of_the_force(sine_run):
    # dF_p/dt at a sample against (F(t + h) - F(t - h)) / 2h, the state integrated by scipy's
    # Radau for h = 1 us both ways from the sample with the command held at that sample.
    rec = sine_run
    p = L.pack_axis(BENCH, 'compression')
    n = rec.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    bounds.force_rate_and_h(p, rec.state, rec.command, rate, h0, h1)
    h = 1e-6
    for k in np.linspace(0, n - 1, 40).astype(int):
        xv = clip_command(p, rec.command[k])
        g = opening(xv)

        def rhs(t, s, xv=xv, g=g):
            return np.array(derivatives(p, s[0], s[1], s[2], s[3], xv, g))

        ends = []
        for span in (h, -h):
            sol = solve_ivp(rhs, (0.0, span), rec.state[k], method='Radau', rtol=1e-12,
                            atol=[1e-15, 1e-13, 1e-6, 1e-6])
            ends.append(p[L.A1] * sol.y[2, -1] - p[L.A2] * sol.y[3, -1])
        assert_allclose(rate[k], (ends[0] - ends[1]) / (2 * h), rtol=1e-4,
                        atol=1e-6 * np.abs(rate).max())


def test_h0_h1_are_eq_21(sine_run):
    rec = sine_run
    p = L.pack_axis(BENCH, 'compression')
    n = rec.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    bounds.force_rate_and_h(p, rec.state, rec.command, rate, h0, h1)
    cyl, va = BENCH.compression.cylinder, BENCH.compression.valve
    c = math.pi / 4 * va.orifice_diameter ** 2 * math.sqrt(2 / BENCH.fluid.density)
    x, p1, p2 = rec.state[:, 0], rec.state[:, 2], rec.state[:, 3]
    ps, pt = BENCH.supply.supply_pressure, BENCH.supply.tank_pressure
    v1 = cyl.dead_volume_bottom + cyl.area_bottom * x
    v2 = cyl.dead_volume_rod + cyl.area_rod * (cyl.stroke - x)
    pos = rec.command >= 0
    phi1 = np.where(pos, va.k1_pos * c * np.sqrt(np.maximum(ps - p1, 1e5)),
                    va.k1_neg * c * np.sqrt(np.maximum(p1 - pt, 1e5)))
    phi2 = np.where(pos, va.k2_pos * c * np.sqrt(np.maximum(p2 - pt, 1e5)),
                    va.k2_neg * c * np.sqrt(np.maximum(ps - p2, 1e5)))
    assert_allclose(h0, cyl.area_bottom ** 2 / v1 + cyl.area_rod ** 2 / v2, rtol=1e-12)
    assert_allclose(h1, cyl.area_bottom * phi1 / v1 + cyl.area_rod * phi2 / v2, rtol=1e-12)


def test_deadzone_condition_33():
    expected = max(0.23 ** 2 / math.sqrt(1 - 0.23 ** 4), 0.25 ** 2 / math.sqrt(1 - 0.25 ** 4))
    assert_allclose(bounds.deadzone_bound(0.23, -0.25), expected, rtol=1e-12)
    assert 0.067 > expected  # the paper's ks clears the bench's dead zone ...
    assert expected > 0.06  # ... with little room (f(0.25) = 0.0626)


def test_transient_mask_marks_time_after_reference_jumps():
    t = np.arange(3000) * 1e-3
    step = np.where(t >= 1.0, 0.25, 0.2)
    mask = bounds.transient_mask(t, step, np.zeros_like(t), 0.5)
    assert not mask[t < 1.0].any()
    assert mask[(t >= 1.0) & (t < 1.5)].all()
    assert not mask[t >= 1.5 + 1e-9].any()
    # A smooth sine has no jump except where its velocity starts (t = 1 s).
    w = 2 * np.pi * 0.2
    on = t >= 1.0
    pos = np.where(on, 0.2 + 0.05 * np.sin(w * (t - 1.0)), 0.2)
    vel = np.where(on, 0.05 * w * np.cos(w * (t - 1.0)), 0.0)
    mask = bounds.transient_mask(t, pos, vel, 0.5)
    assert mask[(t >= 1.0) & (t < 1.5)].all() and not mask[t >= 1.5 + 1e-9].any()


def test_evaluate_reference_set():
    result = smc_bounds.evaluate(BENCH, 'compression')
    assert result['params'].variant == 'sigmoid'
    names = [b.profile for b in result['profiles']]
    assert names == ['sine', 'step', 'trapezoid']
    sine = result['profiles'][0]
    assert_allclose(sine.ub_ref_velocity, 0.05 * 2 * math.pi * 0.2, rtol=1e-6)
    # Reaching transients (the step) need a far larger gain than sustained tracking.
    assert result['ks31_all'] > 10 * result['ks31_sustained']
    # The pointwise requirement never exceeds the coarse bound UB / (beta min H1).
    assert result['ks31_all'] <= result['ks31_coarse'] * (1 + 1e-12)
    # Law (27) needs far more gain than (29): that is why the paper adds the feed-forward.
    assert result['ks28'] > result['ks31_sustained']
    # On this bench the sustained force-rate bound is set by the valve crossing its dead zone
    # (the flow jumps by f(d_z) in units of nu), so (31) lands next to (33).
    assert result['ks31_sustained'] == pytest.approx(result['ks33_bench'], rel=0.1)


def test_cli_reports_conditions(capsys):
    parser = argparse.ArgumentParser()
    smc_bounds.add_arguments(parser)
    rc = smc_bounds.run(parser.parse_args([]))
    out = capsys.readouterr().out
    assert '(31)' in out and '(33)' in out and '(28)' in out
    assert 'bench dead zone 0.06262 -> satisfied' in out
    assert rc == 0  # ks = 0.067 satisfies (33) and the sustained (31)


def test_cli_super_twisting_report(capsys):
    # python -m hydroservo_ros smc-bounds --super-twisting: the (31)/(33) report, then
    # Levant's conditions for the file's st_k1, st_k2 over the three references.
    from hydroservo_ros.__main__ import main
    from hydroservo_ros.model.parameters import load_bench
    rc = main(['smc-bounds', '--super-twisting'])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert '(33)' in out
    assert 'Super-twisting gain conditions (Levant), configured k1 = 1 nu/m^0.5, k2 = 0.7 nu/s' \
        in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines()
            if line.split()[:1] and line.split()[0] in ('sine', 'step', 'trapezoid')}
    assert set(rows) == {'sine', 'step', 'trapezoid'}
    expected = smc_bounds.evaluate_super_twisting(load_bench(), 'compression')
    for name, values in rows.items():
        profile = expected['profiles'][name]
        assert float(values[0]) == pytest.approx(profile['lipschitz_sustained'], rel=1e-3)
        assert float(values[1]) == pytest.approx(profile['lipschitz_smooth'], rel=1e-3)
    assert f'k2 > {expected["k2_min"]:.4g}' in out and 'dead-zone jumps included' in out
