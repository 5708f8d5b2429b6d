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

"""Tests of the super-twisting law (variant super_twisting, catalog smc_st).

The continuous law is checked against scipy's solve_ivp on a double integrator with a bounded
Lipschitz disturbance, the implicit discretization against its defining equations and against
the continuous solution, and the law on the simulated bench.
"""

import dataclasses
import math

from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.control import smc
from hydroservo_ros.control.catalog import smc_params
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.control.smc import SmcController, super_twisting_step
from hydroservo_ros.experiment.compare import paper_profiles
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.params import from_mapping, ParameterError
import numpy as np
import pytest
from scipy.integrate import solve_ivp

BENCH = BenchParams()
# Double integrator x'' = u + d(t), sliding variable s = x' + C x, disturbance
# d = D0 sin(W t): |d'| <= L = D0 W. Gains from Levant's sufficient condition (Levant 1993,
# bounds.super_twisting_gains): k2 > L, k1^2 >= 4 L (k2 + L) / (k2 - L).
C, D0, W = 2.0, 1.0, 3.0
L = D0 * W
K2 = 1.5 * L
K1 = 1.05 * math.sqrt(4.0 * L * (K2 + L) / (K2 - L))
X0 = (1.0, 0.0, 0.0)   # x, x', v
EXPLICIT, IMPLICIT, SEMI_IMPLICIT = (smc.ST_DISCRETIZATIONS.index(n)
                                     for n in ('explicit', 'implicit', 'semi_implicit'))


def disturbance(t):
    return D0 * math.sin(W * t)


def segment_rhs(sg):
    """Continuous super-twisting with sign(s) = sg fixed (smooth between zero crossings)."""
    def rhs(t, y):
        x, xd, v = y
        s = xd + C * x
        u = -C * xd - K1 * math.sqrt(abs(s)) * sg + v
        return [xd, u + disturbance(t), -K2 * sg]
    return rhs


def crossing(sg):
    def event(t, y):
        return y[1] + C * y[0]
    event.terminal = True
    event.direction = -sg   # s returns to zero from the side sg
    return event


class Continuous:
    """The continuous law by solve_ivp, segment by segment between the zero crossings of s.

    sign(s) is constant on each segment, so the right-hand side is smooth there and RK45
    integrates it accurately; each crossing is located by an event. When s reaches zero with
    s' = v + d = 0 too (the origin of the super-twisting plane), a segment leaving zero returns
    at once: the trajectory has converged, and from then on s = 0 (x' = -C x) and v = -d.
    """

    def __init__(self, t_end=6.0, max_crossings=200):
        self.segments, self.crossings = [], []
        self.t_converged = math.inf
        t, y = 0.0, np.array(X0, dtype=float)
        sg = math.copysign(1.0, y[1] + C * y[0])
        while t < t_end and len(self.crossings) < max_crossings:
            sol = solve_ivp(segment_rhs(sg), (t, t_end), y, method='RK45', rtol=1e-11,
                            atol=1e-13, dense_output=True, events=crossing(sg))
            if sol.status != 1:
                self.segments.append((t, sol.t[-1], sol.sol))
                break
            t_next = sol.t_events[0][0]
            if t_next - t < 1e-9:
                self.t_converged, self.y_converged = t, y
                break
            self.segments.append((t, t_next, sol.sol))
            t, y = t_next, sol.y_events[0][0]
            self.crossings.append(t)
            # The direction after the crossing: s' = v + d at s = 0.
            sg = math.copysign(1.0, y[2] + disturbance(t))

    def __call__(self, t):
        out = np.empty((3, t.size))
        for a, b, f in self.segments:
            sel = (t >= a) & (t <= b)
            if sel.any():
                out[:, sel] = f(t[sel])
        late = t > self.t_converged
        if late.any():
            x = self.y_converged[0] * np.exp(-C * (t[late] - self.t_converged))
            out[:, late] = x, -C * x, -D0 * np.sin(W * t[late])
        return out


@pytest.fixture(scope='module')
def continuous():
    return Continuous()


def test_continuous_super_twisting_reaches_the_surface_in_finite_time(continuous):
    # s and s' = v + d reach zero together at a finite time, while the disturbance keeps
    # acting (a linear law would only approach zero exponentially, and a first-order sliding
    # mode would leave v + d != 0); from then on the integrator v cancels d exactly.
    t_conv = continuous.t_converged
    assert len(continuous.crossings) >= 1
    assert t_conv < 3.0
    x, xd, v = continuous.y_converged
    assert abs(xd + C * x) < 1e-9
    assert abs(v + disturbance(t_conv)) < 1e-3 * D0
    # Before that, s is away from zero: the convergence is not a coincidence of the grid.
    t = np.linspace(0.0, continuous.crossings[0] * 0.99, 500)
    y = continuous(t)
    assert np.all(np.abs(y[1] + C * y[0]) > 0.0)


def simulate_discrete(h, scheme, t_end):
    """Run the package's step every h on the double integrator, integrated exactly (ZOH + d)."""
    x, xd, v = X0
    n = int(round(t_end / h))
    out = np.empty((n + 1, 3))
    out[0] = x, xd, v
    for k in range(n):
        t = k * h
        s = xd + C * x
        # The package's law is for sigma' = -u; here s' = u_plant + C x' + d, so
        # u_plant = -C x' - u_st.
        u_st, v = super_twisting_step(s, v, K1, K2, h, scheme)
        u = -C * xd - u_st
        c0, c1 = math.cos(W * t), math.cos(W * (t + h))
        s0, s1 = math.sin(W * t), math.sin(W * (t + h))
        x += xd * h + 0.5 * u * h * h + D0 / W * (h * c0 - (s1 - s0) / W)
        xd += u * h + D0 / W * (c0 - c1)
        out[k + 1] = x, xd, v
    return out


@pytest.mark.parametrize('h', [1e-3, 1e-2])
def test_discretizations_follow_the_continuous_law(continuous, h):
    t_end = 3.0
    t = np.arange(int(round(t_end / h)) + 1) * h
    ref = continuous(t)
    s_c = ref[1] + C * ref[0]
    late = {}
    for scheme in (EXPLICIT, IMPLICIT, SEMI_IMPLICIT):
        traj = simulate_discrete(h, scheme, t_end)
        s_d = traj[:, 1] + C * traj[:, 0]
        assert np.max(np.abs(s_d - s_c)) < 5.0 * h * abs(s_c[0]), scheme
        late[scheme] = np.max(np.abs(s_d[t > 2.5]))   # the continuous s is 0 there
    # Implicit (Brogliato et al. 2020) as a controller: its prediction sigma_k - h u_k ignores
    # the disturbance, so s sits at h d (here |d| <= D0): an O(h) offset.
    assert 0.8 * h * D0 < late[IMPLICIT] <= 1.01 * h * D0
    # Semi-implicit: O(h^2) accuracy (the sampled super-twisting's best order), better than
    # forward Euler's, whose square-root term chatters.
    assert late[SEMI_IMPLICIT] < 3.0 * h * h * (L + K2)
    assert late[SEMI_IMPLICIT] < 0.7 * late[EXPLICIT]


def test_implicit_discrete_loop_converges_exactly_where_explicit_chatters():
    # Nominal discrete loop sigma_{k+1} = sigma_k - h u_k: implicit reaches 0 exactly in
    # finite time for any h, explicit forward Euler ends in a limit cycle.
    for h in (1e-3, 1e-2, 0.1):
        results = {}
        for scheme in (IMPLICIT, EXPLICIT, SEMI_IMPLICIT):
            sigma, v = 1.0, 0.0
            hist = []
            for _ in range(int(20.0 / h)):
                u, v = super_twisting_step(sigma, v, K1, K2, h, scheme)
                sigma -= h * u
                hist.append(sigma)
            results[scheme] = np.abs(np.array(hist[-100:]))
        assert np.all(results[IMPLICIT] == 0.0), h
        assert results[EXPLICIT].max() > 1e-3 * h * h * K2, h
        assert results[SEMI_IMPLICIT].max() > 1e-3 * h * h * K2, h


def test_implicit_step_solves_its_defining_equations():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        sigma, v = rng.normal(scale=rng.choice([1e-8, 1e-4, 1.0])), rng.normal()
        k1, k2, h = rng.uniform(0.1, 10.0), rng.uniform(0.0, 100.0), rng.choice([1e-3, 0.05])
        u, v_next = super_twisting_step(sigma, v, k1, k2, h, IMPLICIT)
        s_next = sigma - h * u
        if s_next == 0.0 or abs(s_next) < 1e-14 * max(1.0, abs(sigma)):
            # xi in [-1, 1]: v_{k+1} = v_k + h k2 xi
            assert abs(v_next - v) <= h * k2 * (1 + 1e-9) + 1e-15
            assert u == pytest.approx(v_next, rel=1e-9, abs=1e-12)
        else:
            sg = math.copysign(1.0, s_next)
            assert v_next == pytest.approx(v + h * k2 * sg, rel=1e-12, abs=1e-15)
            assert u == pytest.approx(k1 * math.sqrt(abs(s_next)) * sg + v_next, rel=1e-9,
                                      abs=1e-9 * max(1.0, abs(u)))


def run_case(params, name):
    case = paper_profiles(BENCH)[name]
    rec = run_axis(BENCH, 'compression', SmcController(params), case.profile, 20.0)
    return axis_metrics(rec, case.t_start), rec


def test_super_twisting_on_the_nominal_bench_is_accurate_and_smooth():
    params = smc_params(None, 'super_twisting')
    sine, _ = run_case(params, 'sine')
    step, rec = run_case(params, 'step')
    # docs/results.md: far better tracking than the paper's laws, the static accuracy of
    # the linear cascade, a command as smooth as the sigmoid's.
    assert sine['max_abs_error_m'] < 1.0e-3
    assert step['steady_state_error_m'] < 0.1e-3
    assert sine['chattering_tv_per_s'] < 1.0 and step['chattering_tv_per_s'] < 1.0
    assert not np.any(np.isnan(rec.command))
    # Without the error band (dead-zone handling) the loop limit-cycles across the dead zone.
    free = dataclasses.replace(params, st_error_band=0.0)
    step_free, _ = run_case(free, 'step')
    assert step_free['chattering_tv_per_s'] > 3.0 * step['chattering_tv_per_s']


def test_integrator_anti_windup_at_saturation():
    # A position the valve cannot reach: the command saturates, and v must not wind up.
    params = dataclasses.replace(smc_params(None, 'super_twisting'), command_limit=0.5,
                                 st_integrator_limit=5.0, st_k2=1.0)
    ctrl = SmcController(params, 1e-3)
    m = AxisMeasurement(0.0, 0.1, 4.0e6, 3.0e6, 1.01e7, 0.0)
    for k in range(2000):
        assert ctrl.update(k * 1e-3, m, Reference(0.3, 0.0)) == 0.5
    v_held = ctrl.state[smc.S_ST_V]
    assert v_held < 0.5 * 2.0 * 1.0   # far below k2 t = 2 after 2 s
    # The error reverses: the command leaves saturation within a few samples.
    cmds = [ctrl.update(2.0 + k * 1e-3, m, Reference(0.0995, 0.0)) for k in range(20)]
    assert cmds[-1] < 0.5
    # Without the clamp and the freeze v would have grown to k2 t = 2.
    free = SmcController(dataclasses.replace(params, command_limit=1.0), 1e-3)
    for k in range(2000):
        free.update(k * 1e-3, m, Reference(0.3, 0.0))
    assert free.state[smc.S_ST_V] > 1.9


def test_neutral_on_non_finite_input_and_catalog_name():
    ctrl = make_controller('smc_st', BENCH, 'compression')
    assert ctrl.name == 'smc_st' and ctrl.config.variant == 'super_twisting'
    good = AxisMeasurement(0.0, 0.1, 4.0e6, 3.0e6, 1.01e7, 0.0)
    assert ctrl.update(0.0, good, Reference(0.11, 0.0)) != 0.0
    bad = dataclasses.replace(good, pressure_bottom=math.nan)
    assert ctrl.update(1e-3, bad, Reference(0.11, 0.0)) == 0.0
    assert ctrl.fault
    assert ctrl.update(2e-3, good, Reference(0.11, 0.0)) == 0.0
    ctrl.reset()
    assert not ctrl.fault and ctrl.update(0.0, good, Reference(0.11, 0.0)) != 0.0


def test_compiled_loop_equals_python_update():
    params = smc_params(None, 'super_twisting')
    case = paper_profiles(BENCH)['sine']
    a = run_axis(BENCH, 'compression', SmcController(params), case.profile, 2.0)
    b = run_axis(BENCH, 'compression', SmcController(params), case.profile, 2.0,
                 force_python=True)
    np.testing.assert_array_equal(a.command, b.command)


@pytest.mark.parametrize('key, value', [('st_k1', -1.0), ('st_k2', -0.1),
                                        ('st_error_band', 0.5),
                                        ('st_discretization', 'tustin')])
def test_parameters_validated(key, value):
    with pytest.raises(ParameterError, match=key):
        from_mapping(smc.SmcParams, {'variant': 'super_twisting', key: value})
