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

"""Accuracy and stability of the RK4 integrator against scipy's Radau and the Jacobian."""

import itertools
import json
import os
import subprocess
import sys

from hydroservo_ros.control.simple import Proportional, ProportionalParams
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.cylinder import derivatives, stiffness
from hydroservo_ros.model.integrator import rk4_period, RK4_REAL_LIMIT, SAFETY
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import AxisPlant
from hydroservo_ros.model.valve import clip_command, opening
import numpy as np
from numpy.testing import assert_allclose
import pytest
from reference_solutions import (radau_zoh, stored_inputs, stored_radau_zoh, TABLE,
                                 violent_commands)

BENCH = BenchParams()


def _replay(plant, commands, period):
    out = np.empty((len(commands), 4))
    for k, u in enumerate(commands):
        rk4_period(plant.params, plant.state, float(u), period, plant.max_step)
        out[k] = plant.state
    return out


def test_20s_recorded_input_matches_radau():
    """A 20 s closed-loop sine run, its valve input replayed at 10 ms, against Radau 1e-9.

    The input is the table's (recorded once, test/reference_solutions.py) where the table
    fits the bench, else a new run's; Radau's solution comes from the table only for exactly
    that input, plant and initial state.
    """
    plant = AxisPlant(BENCH, 'compression')
    stored = stored_inputs('recorded_sine')
    if stored is not None and np.array_equal(stored['p'], plant.params):
        commands = stored['commands']
    else:
        record = run_axis(BENCH, 'compression', Proportional(ProportionalParams(kp=30.0)),
                          ProfileParams(kind='sine'), 20.0)
        commands = np.asarray(record.command[::10], dtype=float)
    assert commands.size == 2000 and np.abs(commands).max() > 0.5  # the valve really opens
    reference = stored_radau_zoh('recorded_sine', plant.params, plant.initial_state, commands,
                                 0.01)
    ours = _replay(plant, commands, 0.01)
    assert np.abs(ours[:, 0] - reference[:, 0]).max() < 1e-6
    assert np.abs(ours[:, 2:] - reference[:, 2:]).max() < 100.0


@pytest.mark.parametrize('axis', ['compression', 'traction'])
def test_violent_input_matches_radau(axis):
    """Bang-bang commands through cavitation and valve reversals, against Radau.

    Cavitated chambers refilling are the hardest states (beta_eff turns steeply near zero
    pressure); the bound here is looser than for the recorded run: 2 kPa, 0.02 % of supply.
    """
    commands = violent_commands()
    plant = AxisPlant(BENCH, axis)
    reference = stored_radau_zoh(f'violent_{axis}', plant.params, plant.initial_state,
                                 commands, 1e-3)
    ours = _replay(plant, commands, 1e-3)
    assert reference[:, 2:].min() < 0.2 * plant.params[L.P_TANK]  # it does cavitate
    assert np.abs(ours[:, 0] - reference[:, 0]).max() < 1e-6
    assert np.abs(ours[:, 2:] - reference[:, 2:]).max() < 2e3


def _jacobian(p, s, xv):
    g = opening(xv)
    jac = np.empty((4, 4))
    for j in range(4):
        step = 1e-7 * max(abs(s[j]), 1.0) if j >= 2 else 1e-9
        up, down = s.copy(), s.copy()
        up[j] += step
        down[j] -= step
        jac[:, j] = (np.array(derivatives(p, *up, xv, g))
                     - np.array(derivatives(p, *down, xv, g))) / (2 * step)
    return jac


def _extreme_states(p):
    stroke = p[L.STROKE]
    xs = (-1e-4, 0.0, 1e-3, 0.5 * stroke, stroke - 1e-3, stroke, stroke + 1e-4)
    vs = (-0.2, -1e-3, 0.0, 1e-3, 0.2)
    ps = (3e3, 1.2e4, 5e4, p[L.P_TANK], 5e6, p[L.P_SUPPLY] - 1e3, p[L.P_SUPPLY],
          p[L.P_RELIEF] + 1e4)
    xvs = (-0.95, -0.25, 0.0, 0.23, 0.6, 0.95)
    return itertools.product(xs, vs, ps, ps, xvs)


@pytest.mark.parametrize('axis', ['compression', 'traction'])
def test_chosen_step_is_stable_at_every_extreme_state(axis):
    """Decaying modes stay damped, |R(h lambda)| <= 1, with h as the integrator picks it.

    Growing modes (a cavitated chamber refilling: beta_eff(P) rises with P) are physical;
    for them RK4's growth factor must be within 10 % of exp(h lambda).
    """
    plant = AxisPlant(BENCH, axis)
    p = plant.params
    worst = 0.0
    for x, v, p1, p2, xv in _extreme_states(p):
        s = np.array([x, v, p1, p2])
        xv = clip_command(p, xv)
        lam_hat = stiffness(p, x, v, p1, p2, xv, opening(xv))
        h = min(plant.max_step, SAFETY * RK4_REAL_LIMIT / lam_hat)
        z = h * np.linalg.eigvals(_jacobian(p, s, xv))
        amplification = np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)
        decaying = z.real <= 0.0
        worst = max(worst, amplification[decaying].max(initial=0.0))
        assert np.all(amplification[decaying] <= 1.0 + 1e-6), (x, v, p1, p2, xv, z)
        exact = np.abs(np.exp(z[~decaying]))
        assert np.all(np.abs(amplification[~decaying] - exact) <= 0.1 * exact), (s, xv, z)
    assert worst > 0.9  # the grid does reach the stiff corners


def test_stiffest_state_eigenvalue_near_issue_estimate():
    """Valve wide open, chamber at dead volume and supply pressure: lambda near -1.7e4 1/s."""
    plant = AxisPlant(BENCH, 'compression')
    p = plant.params
    s = np.array([0.0, 0.0, p[L.P_SUPPLY], p[L.P_TANK] + 1e3])
    eig = np.linalg.eigvals(_jacobian(p, s, 0.95))
    assert 1.2e4 < np.abs(eig).max() < 2.5e4


def test_deterministic():
    a = run_axis(BENCH, 'compression', Proportional(), ProfileParams(), 2.0)
    b = run_axis(BENCH, 'compression', Proportional(), ProfileParams(), 2.0)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.command, b.command)


def test_compiled_and_python_loops_identical():
    compiled = run_axis(BENCH, 'traction', Proportional(), ProfileParams(), 1.0)
    python = run_axis(BENCH, 'traction', Proportional(), ProfileParams(), 1.0, force_python=True)
    assert np.array_equal(compiled.state, python.state)
    assert np.array_equal(compiled.command, python.command)


_SCRIPT = """
import json
from hydroservo_ros.control.simple import Proportional
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model._jit import COMPILED
from hydroservo_ros.model.parameters import BenchParams
r = run_axis(BenchParams(), 'compression', Proportional(), ProfileParams(), 0.3)
print(json.dumps({'compiled': COMPILED, 'state': r.state[-1].tolist(),
                  'command': r.command.tolist()}))
"""


def test_pure_python_fallback_gives_the_same_results():
    pytest.importorskip('numba')
    runs = {}
    for flag in ('0', '1'):
        env = dict(os.environ, HYDROSERVO_NO_NUMBA=flag)
        out = subprocess.run([sys.executable, '-c', _SCRIPT], env=env, capture_output=True,
                             text=True, check=True)
        runs[flag] = json.loads(out.stdout)
    assert runs['0']['compiled'] and not runs['1']['compiled']
    assert_allclose(runs['1']['state'], runs['0']['state'], rtol=1e-12, atol=1e-9)
    assert_allclose(runs['1']['command'], runs['0']['command'], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('name', ['recorded_sine', 'violent_compression', 'violent_traction'])
def test_reference_table_is_radau_of_its_inputs(name):
    """The table's first 40 segments of each entry, solved again with Radau, agree."""
    stored = stored_inputs(name)
    assert stored is not None, f'{TABLE} lacks {name}: python test/reference_solutions.py'
    with np.load(TABLE) as table:
        states = table[f'{name}.states']
    again = radau_zoh(stored['p'], stored['state0'], stored['commands'][:40],
                      float(stored['period']))
    assert_allclose(again, states[:40], rtol=1e-9, atol=1e-6)
