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

"""Independent reference solutions for the numerical tests (scipy's stiff Radau solver).

The long Radau runs (20 s of a recorded input at rtol 1e-9, and the violent inputs) take about
25 s, so their solutions are kept as a reference table, ``test/data/radau_reference.npz``,
written by this module (``python test/reference_solutions.py``) with scipy's Radau, as
python-control keeps its reference tables. Each entry holds its inputs (axis parameter vector,
initial state, commands, period) beside the states: :func:`stored_radau_zoh` returns the stored
states only where the inputs are exactly those of the test, and otherwise solves again (with a
warning saying to rewrite the table), so a changed model can never be checked against an old
solution.
"""

from pathlib import Path
import sys
import warnings

from hydroservo_ros.model.cylinder import derivatives
from hydroservo_ros.model.valve import clip_command, opening
import numpy as np
from scipy.integrate import solve_ivp

TABLE = Path(__file__).resolve().parent / 'data' / 'radau_reference.npz'
#: The inputs of an entry, compared exactly with the test's before its states are used.
INPUTS = ('p', 'state0', 'commands', 'period')


def radau_zoh(p, state0, commands, period, rtol=1e-9, atol=None):
    """Integrate one axis with Radau over zero-order-hold command segments.

    Args:
        p: Axis parameter vector.
        state0: Initial (x, v, P1, P2).
        commands: Valve command held over each period.
        period: Segment length [s].
        rtol: Relative tolerance.
        atol: Absolute tolerances per state (default 1e-12 m, 1e-10 m/s, 1e-3 Pa).

    Returns:
        States at the end of every segment, shape (len(commands), 4).
    """
    atol = np.array([1e-12, 1e-10, 1e-3, 1e-3]) if atol is None else atol
    y = np.array(state0, dtype=float)
    out = np.empty((len(commands), 4))
    for k, u in enumerate(commands):
        xv = clip_command(p, float(u))
        g = opening(xv)

        def rhs(t, s, xv=xv, g=g):
            return np.array(derivatives(p, s[0], s[1], s[2], s[3], xv, g))

        sol = solve_ivp(rhs, (0.0, period), y, method='Radau', rtol=rtol, atol=atol)
        assert sol.success, sol.message
        y = sol.y[:, -1]
        out[k] = y
    return out


def stored_inputs(name: str) -> dict[str, np.ndarray] | None:
    """Return the stored inputs of entry ``name`` (see :data:`INPUTS`), None if there is none."""
    if not TABLE.exists():
        return None
    with np.load(TABLE) as table:
        if not all(f'{name}.{field}' in table for field in INPUTS + ('states',)):
            return None
        return {field: table[f'{name}.{field}'] for field in INPUTS}


def stored_radau_zoh(name, p, state0, commands, period):
    """Return :func:`radau_zoh` of these inputs: from the table where entry ``name`` has them.

    Where the entry is missing or its inputs differ in any bit, the solution is computed
    (slow) and a warning says to rewrite the table.
    """
    want = {'p': np.asarray(p, dtype=float), 'state0': np.asarray(state0, dtype=float),
            'commands': np.asarray(commands, dtype=float),
            'period': np.asarray(period, dtype=float)}
    stored = stored_inputs(name)
    if stored is not None and all(np.array_equal(stored[f], want[f]) for f in INPUTS):
        with np.load(TABLE) as table:
            return table[f'{name}.states']
    warnings.warn(f'{TABLE.name}: no Radau solution of these inputs for {name!r}; solving '
                  f'(rewrite the table: python test/reference_solutions.py)', stacklevel=2)
    return radau_zoh(p, state0, commands, period)


def table_cases() -> dict[str, tuple]:
    """Return the entries of the table: name -> (p, state0, commands, period).

    ``recorded_sine``: a 20 s closed-loop sine run of the compression axis (P law, kp 30),
    its valve input kept at 10 ms. ``violent_<axis>``: bang-bang commands through cavitation
    and valve reversals, held 25 ms each, at 1 ms.
    """
    from hydroservo_ros.control.simple import Proportional, ProportionalParams
    from hydroservo_ros.experiment.profiles import ProfileParams
    from hydroservo_ros.experiment.runner import run_axis
    from hydroservo_ros.model.parameters import BenchParams
    from hydroservo_ros.model.plant import AxisPlant
    bench = BenchParams()
    record = run_axis(bench, 'compression', Proportional(ProportionalParams(kp=30.0)),
                      ProfileParams(kind='sine'), 20.0)
    plant = AxisPlant(bench, 'compression')
    cases = {'recorded_sine': (plant.params, plant.initial_state,
                               np.asarray(record.command[::10], dtype=float), 0.01)}
    for axis in ('compression', 'traction'):
        plant = AxisPlant(bench, axis)
        cases[f'violent_{axis}'] = (plant.params, plant.initial_state, violent_commands(), 1e-3)
    return cases


def violent_commands() -> np.ndarray:
    """Return the bang-bang command sequence of the violent-input entries (1000 at 1 ms)."""
    rng = np.random.default_rng(3)
    return np.repeat(rng.choice([-1.0, 1.0, 0.0, 0.5, -0.6], size=40), 25)


def write_table(path: Path = TABLE) -> None:
    """Solve every entry of :func:`table_cases` with Radau and write the table to ``path``."""
    arrays = {}
    for name, (p, state0, commands, period) in table_cases().items():
        arrays.update({f'{name}.p': np.asarray(p, dtype=float),
                       f'{name}.state0': np.asarray(state0, dtype=float),
                       f'{name}.commands': np.asarray(commands, dtype=float),
                       f'{name}.period': np.asarray(period, dtype=float),
                       f'{name}.states': radau_zoh(p, state0, commands, period)})
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


if __name__ == '__main__':
    write_table(Path(sys.argv[1]) if len(sys.argv) > 1 else TABLE)
    print(f'wrote {sys.argv[1] if len(sys.argv) > 1 else TABLE}')
