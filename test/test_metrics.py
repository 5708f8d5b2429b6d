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

"""Tests of the run metrics against hand-computed values."""

import json
import math

from hydroservo_ros.analysis.metrics import axis_metrics, format_table, jsonable, run_metrics
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
import numpy as np
from numpy.testing import assert_allclose

DT = 1e-3


def axis(t, reference, position, command=None, name='compression'):
    """Build an AxisRecord with the given reference, measured position and command."""
    n = t.size
    command = np.zeros(n) if command is None else command
    meas = np.column_stack([position, np.full(n, 5e6), np.full(n, 4e6), np.full(n, 1.5e7),
                            np.zeros(n)])
    state = np.column_stack([position + 1.0, np.zeros(n), meas[:, 1], meas[:, 2]])
    return AxisRecord(name=name, controller='test', t=t, state=state, measurement=meas,
                      reference_position=np.asarray(reference, dtype=float),
                      reference_velocity=np.zeros(n), command=np.asarray(command, float),
                      fault=np.zeros(n, dtype=bool))


def test_sine_error():
    # e = A sin(2 pi t) over 10 whole periods: max A, rms A / sqrt(2); the last 10 % of the
    # run covers one period, where mean |e| = 2 A / pi.
    a = 1e-3
    t = np.arange(10_000) * DT
    ref = 0.2 + 0.05 * np.sin(0.3 * t)
    m = axis_metrics(axis(t, ref, ref - a * np.sin(2 * np.pi * t)))
    assert_allclose(m['max_abs_error_m'], a, rtol=1e-12)
    assert_allclose(m['rms_error_m'], a / math.sqrt(2), rtol=1e-9)
    assert_allclose(m['steady_state_error_m'], 2 * a / math.pi, rtol=2e-3)
    assert_allclose(m['steady_window_start_s'], 9.999 - 0.9999)
    assert math.isnan(m['overshoot_percent']) and math.isnan(m['settling_time_s'])
    assert math.isnan(m['step_time_s'])
    assert m['samples'] == 10_000.0 and m['t_end_s'] == 9.999
    assert_allclose(m['duration_s'], 9.999)


def test_error_uses_measured_position_not_state():
    t = np.arange(100) * DT
    m = axis_metrics(axis(t, np.full(100, 0.1), np.full(100, 0.1)))
    assert m['max_abs_error_m'] == 0.0  # state[:, 0] is off by 1 m and must be ignored


def test_square_wave_command():
    # u = +-1, switching every 50 samples: 199 switches of |du| = 2 over 9.999 s.
    t = np.arange(10_000) * DT
    u = np.where((np.arange(10_000) // 50) % 2 == 0, 1.0, -1.0)
    m = axis_metrics(axis(t, np.zeros_like(t), np.zeros_like(t), u))
    assert_allclose(m['chattering_tv_per_s'], 199 * 2 / 9.999, rtol=1e-12)
    assert_allclose(m['sign_changes_per_s'], 199 / 9.999, rtol=1e-12)


def test_sign_changes_ignore_zeros():
    t = np.arange(6) * 0.2  # duration 1 s
    u = np.array([1.0, 0.0, 0.0, -0.5, 0.0, 0.25])
    m = axis_metrics(axis(t, np.zeros(6), np.zeros(6), u))
    assert_allclose(m['sign_changes_per_s'], 2.0)
    assert_allclose(m['chattering_tv_per_s'], 1 + 0 + 0.5 + 0.5 + 0.25)


def step_response(step=0.1, r0=0.2, t_step=1.0):
    """Step at t_step: linear rise to 105 % in 0.2 s, then 5 % exp(-t/0.1) decay."""
    t = np.arange(3000) * DT
    ref = np.where(t >= t_step - 1e-9, r0 + step, r0)
    tau = t - t_step
    x = np.full_like(t, r0)
    rise = (tau >= 0) & (tau <= 0.2)
    x[rise] = r0 + 1.05 * step * tau[rise] / 0.2
    decay = tau > 0.2
    x[decay] = r0 + step * (1 + 0.05 * np.exp(-(tau[decay] - 0.2) / 0.1))
    return t, ref, x


def test_step_overshoot_and_settling():
    t, ref, x = step_response()
    m = axis_metrics(axis(t, ref, x), settle_band=0.002)
    assert_allclose(m['overshoot_percent'], 5.0, rtol=1e-9)
    assert_allclose(m['step_time_s'], 1.0)
    assert_allclose(m['step_size_m'], 0.1)
    # |e| = 5 mm exp(-(tau - 0.2) / 0.1) <= 2 mm from tau = 0.2 + 0.1 ln 2.5 = 0.29163 s,
    # i.e. from the sample at tau = 0.292 s on.
    assert_allclose(m['settling_time_s'], 0.292, atol=1e-9)
    # the last 10 % lies in the final hold, where the decay has died out
    assert m['steady_state_error_m'] < 1e-8


def test_negative_step_overshoot():
    t, ref, x = step_response(step=-0.1, r0=0.3)
    m = axis_metrics(axis(t, ref, x))
    assert_allclose(m['overshoot_percent'], 5.0, rtol=1e-9)
    assert_allclose(m['step_size_m'], -0.1)


def test_step_without_overshoot_and_never_settling():
    t = np.arange(2000) * DT
    ref = np.where(t >= 0.5, 0.1, 0.0)
    x = np.where(t >= 0.5, 0.1 * (1 - np.exp(-(t - 0.5) / 0.1)), 0.0)
    m = axis_metrics(axis(t, ref, x), settle_band=0.002)
    assert m['overshoot_percent'] == 0.0
    # |e| = 0.1 exp(-tau / 0.1) <= 2 mm from tau = 0.1 ln 50 = 0.3912 s -> sample 0.392 s
    assert_allclose(m['settling_time_s'], 0.392, atol=1e-9)
    stuck = axis_metrics(axis(t, ref, np.zeros_like(t)))
    assert math.isnan(stuck['settling_time_s']) and stuck['overshoot_percent'] == 0.0


def test_staircase_uses_last_step_and_ramp_is_no_step():
    t = np.arange(3000) * DT
    ref = np.select([t < 1.0, t < 2.0], [0.0, 0.05], 0.02)
    m = axis_metrics(axis(t, ref, ref))
    assert_allclose(m['step_time_s'], 2.0)
    assert_allclose(m['step_size_m'], -0.03)
    assert m['overshoot_percent'] == 0.0 and m['settling_time_s'] == 0.0
    ramp = axis_metrics(axis(t, 0.01 * t, 0.01 * t))
    assert math.isnan(ramp['overshoot_percent']) and math.isnan(ramp['settling_time_s'])


def test_steady_state_over_final_hold_when_shorter():
    # ramp until 9.5 s, then hold: the steady window starts at the hold (9.5 s), not at 9 s.
    t = np.arange(10_000) * DT
    ref = np.minimum(t, 9.5) * 0.01
    e = np.where(t >= 9.5, 1e-4, 1e-3)
    m = axis_metrics(axis(t, ref, ref - e))
    assert_allclose(m['steady_window_start_s'], 9.5)
    assert_allclose(m['steady_state_error_m'], 1e-4, rtol=1e-12)


def test_t_start_window_and_missing_reference():
    t = np.arange(2000) * DT
    ref = np.full(2000, 0.1)
    ref[:100] = np.nan  # reference not yet received
    x = np.where(t < 1.0, 0.0, 0.1 - 1e-4)
    u = np.where(t < 1.0, 1.0, 0.0)
    full = axis_metrics(axis(t, ref, x, u))
    assert_allclose(full['max_abs_error_m'], 0.1)  # NaN samples left out
    late = axis_metrics(axis(t, ref, x, u), t_start=1.0)
    assert_allclose(late['max_abs_error_m'], 1e-4)
    assert late['samples'] == 1000.0 and late['t_start_s'] == 1.0
    assert late['chattering_tv_per_s'] == 0.0
    none = axis_metrics(axis(t, np.full(2000, np.nan), x, u))
    assert math.isnan(none['rms_error_m']) and math.isnan(none['steady_state_error_m'])
    assert_allclose(none['chattering_tv_per_s'], 1.0 / 1.999)
    empty = axis_metrics(axis(t, ref, x, u), t_start=100.0)
    assert empty['samples'] == 0.0 and math.isnan(empty['rms_error_m'])


def test_run_metrics_are_json_ready():
    t = np.arange(1000) * DT
    rec = RunRecord(axes={n: axis(t, np.zeros(1000), np.zeros(1000), name=n)
                          for n in ('compression', 'traction')}, control_period=DT)
    metrics = run_metrics(rec, t_start=0.1)
    assert list(metrics) == ['compression', 'traction']
    assert all(type(v) is float for m in metrics.values() for v in m.values())
    text = json.dumps(jsonable(metrics), allow_nan=False)
    assert json.loads(text)['traction']['overshoot_percent'] is None
    assert jsonable({'a': np.float32(1.5), 'b': [float('inf')]}) == {'a': 1.5, 'b': [None]}
    table = format_table(metrics)
    assert table.splitlines()[0].startswith('axis') and 'traction' in table


def test_t_end_closes_the_window():
    t = np.arange(3000) * DT
    ref = np.full(3000, 0.1)
    x = np.where(t < 2.0, 0.1 - 1e-4, 0.0)   # the tail: controller off, 0.1 m error
    m = axis_metrics(axis(t, ref, x), t_start=0.5, t_end=1.5)
    assert_allclose(m['max_abs_error_m'], 1e-4)
    assert m['samples'] == 1001.0 and m['t_end_s'] == 1.5
    assert_allclose(axis_metrics(axis(t, ref, x), t_start=0.5)['max_abs_error_m'], 0.1)
    assert run_metrics(RunRecord(axes={'compression': axis(t, ref, x)}, control_period=DT),
                       0.5, t_end=1.5)['compression'] == m
