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

"""Tests of the sliding-mode controllers (paper section 4): Psi, sigmoid, feed-forward, faults."""

import dataclasses
import math
from pathlib import Path
import re

from hydroservo_ros.control import smc
from hydroservo_ros.control.catalog import smc_params
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.control.smc import SmcController, SmcParams
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.valve import f_valve, psi
from hydroservo_ros.params import from_mapping, ParameterError
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.optimize import brentq
from scipy.signal import cont2discrete, lfilter

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 1e-3
PUMP = 1.01e7


def meas(x, p1=4.0e6, p2=3.0e6, pump=PUMP):
    return AxisMeasurement(0.0, x, p1, p2, pump, 0.0)


def f_numpy(x):
    """Return nu = f(x_v) of eq (19), written independently of the package."""
    return np.sign(x) * x ** 2 / np.sqrt(1.0 - x ** 4)


def test_psi_inverts_f_over_the_range():
    x = np.linspace(-0.999, 0.999, 2001)
    assert_allclose([psi(f_valve(v)) for v in x], x, rtol=1e-12, atol=1e-14)
    # ... and agrees with a numerical inverse of eq (19) (scipy's brentq).
    for nu in (-30.0, -1.0, -0.067, -1e-4, 0.0, 1e-6, 0.052, 0.5, 2.0, 100.0):
        ref = 0.0 if nu == 0.0 else brentq(lambda v: f_numpy(v) - nu, -1 + 1e-15, 1 - 1e-15,
                                           xtol=1e-15)
        assert_allclose(psi(nu), ref, rtol=1e-10, atol=1e-12)
        assert_allclose(f_numpy(psi(nu)), nu, rtol=1e-9, atol=1e-15)


def test_sigmoid_is_eq_34_and_tends_to_sign():
    x = np.linspace(-0.01, 0.01, 2001)
    eq34 = -1.0 + 2.0 / (1.0 + np.exp(-4000.0 * x))
    assert_allclose([smc.sigmoid(v, 4000.0) for v in x], eq34, rtol=1e-12, atol=1e-15)
    away = np.abs(x) >= 1e-4
    gaps = []
    for eps in (1e2, 1e3, 1e4, 1e5, 1e6):
        sig = np.array([smc.sigmoid(v, eps) for v in x[away]])
        gaps.append(np.max(np.abs(sig - np.sign(x[away]))))
    assert np.all(np.diff(gaps) < 0.0)
    assert gaps[-1] < 1e-12
    assert smc.sigmoid(0.0, 1e6) == 0.0
    assert smc.sigmoid(1.0, 1e7) == 1.0 and smc.sigmoid(-1.0, 1e7) == -1.0  # no overflow


def run_law(params, x, r, p1=4.0e6, p2=3.0e6, pump=PUMP):
    ctrl = SmcController(params, PERIOD)
    return np.array([ctrl.update(k * PERIOD, meas(x[k], p1, p2, pump), Reference(r[k], 0.0))
                     for k in range(len(x))]), ctrl


def test_classic_law_is_eq_37_through_psi():
    params = SmcParams(variant='classic')
    e = np.array([0.02, 1e-4, 0.0, -1e-4, -0.02, -0.3])
    x = np.full(e.size, 0.2)
    u, _ = run_law(params, x, x + e)
    nu = 4.5 * e + 0.067 * np.sign(e)
    expected = np.sign(nu) * np.sqrt(np.abs(nu)) / (1.0 + nu ** 2) ** 0.25
    assert_allclose(u, expected, rtol=1e-12)
    # No feed-forward: the pressures do not matter.
    u2, _ = run_law(params, x, x + e, p1=9.0e6, p2=1.0e6)
    assert_allclose(u, u2, rtol=0, atol=0)


def _ff_velocity(r, tau):
    b, a, _ = cont2discrete(([1.0, 0.0], [tau, 1.0]), PERIOD, method='backward_diff')
    b, a = np.squeeze(b), np.squeeze(a)
    return lfilter(b / a[0], a / a[0], r - r[0])


def _lambdas(params):
    c = math.pi / 4.0 * params.orifice_diameter ** 2 * math.sqrt(2.0 / params.density)
    return (params.k1_pos * c, params.k1_neg * c, params.k2_pos * c, params.k2_neg * c)


@pytest.mark.parametrize('variant', ['feedforward', 'sigmoid'])
def test_feedforward_law_eqs_39_40(variant):
    params = SmcParams(variant=variant, feedforward_filter_time=0.05)
    t = np.arange(600) * PERIOD
    r = 0.2 + 0.05 * np.sin(2 * np.pi * 0.5 * t + 1.0)
    x = r - 0.002 * np.cos(3.0 * t)
    p1, p2 = 4.0e6, 3.0e6
    u, _ = run_law(params, x, r, p1, p2)
    v = _ff_velocity(r, 0.05)
    l1p, l1n, _, _ = _lambdas(params)
    phi1 = np.where(v >= 0, l1p * np.sqrt(PUMP - p1), l1n * np.sqrt(p1 - 1.0e5))
    e = r - x
    switch = np.sign(e) if variant == 'feedforward' else np.tanh(2000.0 * e)
    nu = 4.5 * e + 0.067 * switch + params.area_bottom / phi1 * v
    assert_allclose(u, [psi(n) for n in nu], rtol=1e-9, atol=1e-12)


def test_exact_h_ratio_is_eq_21():
    params = SmcParams(variant='sigmoid', h_ratio='exact', feedforward_filter_time=0.0)
    x, p1, p2 = 0.12, 5.5e6, 6.5e6
    for direction in (1.0, -1.0):
        got = smc.h_ratio(smc.pack(params, PERIOD), x, direction, p1, p2, PUMP)
        a1, a2 = params.area_bottom, params.area_rod
        v1 = params.dead_volume_bottom + a1 * x
        v2 = params.dead_volume_rod + a2 * (params.stroke - x)
        l1p, l1n, l2p, l2n = _lambdas(params)
        if direction > 0:
            phi1, phi2 = l1p * math.sqrt(PUMP - p1), l2p * math.sqrt(p2 - 1.0e5)
        else:
            phi1, phi2 = l1n * math.sqrt(p1 - 1.0e5), l2n * math.sqrt(PUMP - p2)
        h0 = a1 ** 2 / v1 + a2 ** 2 / v2
        h1 = a1 * phi1 / v1 + a2 * phi2 / v2
        assert_allclose(got, h0 / h1, rtol=1e-12)
    approx = dataclasses.replace(params, h_ratio='approx')
    got = smc.h_ratio(smc.pack(approx, PERIOD), x, 1.0, p1, p2, PUMP)
    assert_allclose(got, params.area_bottom / (_lambdas(params)[0] * math.sqrt(PUMP - p1)))


def test_pressure_drop_is_floored():
    params = SmcParams(variant='feedforward', min_pressure_drop=1.0e5)
    p = smc.pack(params, PERIOD)
    # P1 at (or above) pump pressure: Phi1 uses the floor, never 0 or a NaN.
    for p1 in (PUMP, PUMP + 1e6):
        ratio = smc.h_ratio(p, 0.2, 1.0, p1, 3e6, PUMP)
        assert_allclose(ratio, params.area_bottom / (_lambdas(params)[0] * math.sqrt(1.0e5)))
    # The law stays finite with a dead pump sensor (0 Pa) and a moving reference.
    r = 0.2 + 1e-4 * np.arange(20)
    u, ctrl = run_law(params, np.full(20, 0.2), r, p1=4e6, pump=0.0)
    assert np.all(np.isfinite(u)) and not ctrl.fault


@pytest.mark.parametrize('variant', smc.VARIANTS)
@pytest.mark.parametrize('bad', ['position', 'pressure', 'pump', 'reference', 'velocity'])
def test_neutral_on_non_finite_input_until_reset(variant, bad):
    ctrl = SmcController(SmcParams(variant=variant), PERIOD)
    assert ctrl.update(0.0, meas(0.2), Reference(0.21, 0.0)) != 0.0
    nan = math.nan
    m = meas(nan if bad == 'position' else 0.2, p1=nan if bad == 'pressure' else 4e6,
             pump=nan if bad == 'pump' else PUMP)
    ref = Reference(nan if bad == 'reference' else 0.21, nan if bad == 'velocity' else 0.0)
    assert ctrl.update(PERIOD, m, ref) == 0.0
    assert ctrl.fault
    assert ctrl.update(2 * PERIOD, meas(0.2), Reference(0.21, 0.0)) == 0.0
    ctrl.reset()
    assert not ctrl.fault and ctrl.update(0.0, meas(0.2), Reference(0.21, 0.0)) != 0.0


def test_command_saturated_to_limit():
    ctrl = SmcController(SmcParams(variant='classic', command_limit=0.6), PERIOD)
    assert ctrl.update(0.0, meas(0.0), Reference(0.4, 0.0)) == pytest.approx(0.6)
    assert ctrl.update(0.0, meas(0.4), Reference(0.0, 0.0)) == pytest.approx(-0.6)


def test_catalog_sets_variant_and_loads_file():
    bench = BenchParams()
    for name, variant in (('smc', 'classic'), ('smc_ff', 'feedforward'),
                          ('smc_ff_sigmoid', 'sigmoid')):
        ctrl = make_controller(name, bench, 'compression')
        assert isinstance(ctrl, SmcController)
        assert ctrl.config.variant == variant and ctrl.name == name
        assert ctrl.params[smc.P_VARIANT] == smc.VARIANTS.index(variant)
    params = smc_params()
    assert (params.kp, params.ks, params.epsilon, params.k1_pos, params.k1_neg) == (
        4.5, 0.067, 4000.0, 0.052, 0.045)
    text = (ROOT / 'config' / 'smc_controller.yaml').read_text()
    values = '\n'.join(line.split('#')[0] for line in text.splitlines())
    assert not re.search(r'\d[eE]\d', values), 'write exponents with a sign (1.0e+5)'


def test_parameters_validated():
    with pytest.raises(ParameterError, match='variant'):
        from_mapping(SmcParams, {'variant': 'twisting'})  # super_twisting is valid now
    with pytest.raises(ParameterError, match='area_rod'):
        from_mapping(SmcParams, {'area_rod': 0.01, 'area_bottom': 0.005})
    with pytest.raises(ParameterError, match='tank_pressure.*quoted number'):
        from_mapping(SmcParams, {'tank_pressure': '1.0e5'})


def test_compiled_loop_equals_python_update():
    bench = BenchParams()
    prof = ProfileParams(kind='sine', start_delay=0.2)
    for variant in smc.VARIANTS:
        params = smc_params(variant=variant)
        a = run_axis(bench, 'compression', SmcController(params), prof, 1.0)
        b = run_axis(bench, 'compression', SmcController(params), prof, 1.0, force_python=True)
        assert_allclose(a.command, b.command, rtol=0, atol=0)


def test_catalog_skips_node_keys_but_rejects_typos(tmp_path):
    path = tmp_path / 'smc.yaml'
    path.write_text('smc_controller:\n  ros__parameters:\n    axis: traction\n'
                    '    stale_timeout: 5.0e-2\n    ks: 8.0e-2\n')
    assert smc_params(path).ks == 0.08
    path.write_text('smc_controller:\n  ros__parameters:\n    kss: 8.0e-2\n')
    with pytest.raises(ParameterError, match='kss'):
        smc_params(path)
