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

"""The laws step by the real interval between samples, not by the nominal period.

A ramp sampled at irregular instants has one slope: the laws' filtered derivatives (the P-PI
cascade's velocity estimate, the sliding-mode feed-forward's reference derivative) must find
it whatever the intervals, as a continuous-time filter would (the backward-Euler step of
s / (tau s + 1) on a ramp of slope v settles at v for any interval). With the nominal period
they would read 3 v from a sample that comes 3 periods after the previous one. Samples on
the nominal grid (the lockstep runs, t = k T) give exactly the nominal period.
"""

from hydroservo_ros.control import filters, linear, smc
from hydroservo_ros.control.linear import LinearController, LinearParams
from hydroservo_ros.control.smc import SmcController, SmcParams
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
import numpy as np
import pytest

PERIOD = 1e-3
SLOPE = 0.02          # m/s of the ramps
#: Sample intervals of the irregular stream [periods]: late, bunched, on time.
PATTERN = (1, 3, 1, 1, 0.5, 2, 1, 4)


def _irregular_times(count):
    steps = np.resize(np.array(PATTERN, dtype=float), count) * PERIOD
    return 10.0 + np.cumsum(steps)


def test_sample_interval_is_the_real_interval_and_nominal_on_the_grid():
    s = np.zeros(1)
    s[0] = 5.0 - PERIOD
    assert filters.sample_interval(s, 0, 5.0, PERIOD) == PERIOD
    assert filters.sample_interval(s, 0, 5.003, PERIOD) == pytest.approx(0.003, rel=1e-9)
    assert s[0] == 5.003
    # A repeated or earlier stamp: the nominal period, never zero or negative.
    assert filters.sample_interval(s, 0, 5.003, PERIOD) == PERIOD
    assert filters.sample_interval(s, 0, 5.0, PERIOD) == PERIOD
    # The lockstep grid t = k T: exactly T at every step, also late in a long run.
    for k in range(1_000_000, 1_000_050):
        s[0] = (k - 1) * PERIOD
        assert filters.sample_interval(s, 0, k * PERIOD, PERIOD) == PERIOD


def _measure(x):
    return AxisMeasurement(0.0, x, 5e6, 4e6, 1.01e7, 0.0)


def test_linear_velocity_estimate_follows_a_ramp_sampled_irregularly():
    law = LinearController(LinearParams(), PERIOD)
    times = _irregular_times(400)
    for t in times:
        law.update(float(t), _measure(0.2 + SLOPE * (t - times[0])), Reference(0.2, 0.0))
    # v_hat of the last sample (which came 4 periods late) is the ramp's slope.
    assert law.state[linear.S_V_HAT] == pytest.approx(SLOPE, rel=1e-6)


def test_smc_feedforward_derivative_follows_a_reference_ramp_sampled_irregularly():
    law = SmcController(SmcParams(variant='sigmoid'), PERIOD)
    times = _irregular_times(2000)
    for t in times:
        law.update(float(t), _measure(0.2), Reference(0.2 + SLOPE * (t - times[0]), SLOPE))
    assert law.state[smc.S_V_FF] == pytest.approx(SLOPE, rel=1e-6)


def test_a_nominal_grid_gives_the_fixed_period_law():
    """On t = k T the law is the fixed-period one: the same commands as a run restarted late."""
    first, second = (LinearController(LinearParams(), PERIOD) for _ in range(2))
    commands = []
    for law, t0 in ((first, 0.0), (second, 1234.5)):
        out = []
        for k in range(300):
            x = 0.2 + 0.01 * np.sin(7.0 * k * PERIOD)
            out.append(law.update(t0 + k * PERIOD, _measure(x), Reference(0.21, 0.0)))
        commands.append(out)
    # t0 = 1234.5 s puts rounding into every t - t_prev; the commands stay identical.
    assert commands[0] == commands[1]
