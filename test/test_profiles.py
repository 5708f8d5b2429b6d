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

"""Reference profiles: shapes, exact velocities, clamping to the stroke."""

from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
import numpy as np
from numpy.testing import assert_allclose
import pytest

T = np.arange(0.0, 12.0, 1e-3)


def test_sine_and_its_velocity():
    prof = ProfileParams(kind='sine', amplitude=0.05, offset=0.2, frequency=0.2,
                         start_delay=1.0)
    pos, vel = evaluate(prof, T, 0.4)
    before = T < 1.0
    assert np.all(pos[before] == 0.2) and np.all(vel[before] == 0.0)
    tau = T[~before] - 1.0
    assert_allclose(pos[~before], 0.2 + 0.05 * np.sin(2 * np.pi * 0.2 * tau), atol=1e-15)
    # Velocity is the derivative of the position (central differences away from the start).
    numeric = np.gradient(pos, T)
    assert_allclose(vel[1100:-10], numeric[1100:-10], atol=2e-6)
    assert_allclose(vel.max(), 2 * np.pi * 0.2 * 0.05, rtol=1e-6)


def test_step():
    pos, vel = evaluate(ProfileParams(kind='step', amplitude=-0.03, offset=0.25,
                                      start_delay=0.5), T, 0.4)
    assert np.all(pos[T < 0.5] == 0.25) and np.all(pos[T >= 0.5] == pytest.approx(0.22))
    assert np.all(vel == 0.0)


def test_trapezoid_shape():
    prof = ProfileParams(kind='trapezoid', amplitude=0.1, offset=0.1, ramp_time=1.0,
                         hold_time=2.0, start_delay=1.0)
    pos, vel = evaluate(prof, np.array([0.5, 1.5, 2.0, 3.0, 4.5, 5.0, 6.5, 7.5]), 0.4)
    assert_allclose(pos, [0.1, 0.15, 0.2, 0.2, 0.15, 0.1, 0.1, 0.15], atol=1e-12)
    assert_allclose(vel, [0.0, 0.1, 0.0, 0.0, -0.1, 0.0, 0.0, 0.1], atol=1e-12)


def test_hold():
    pos, vel = evaluate(ProfileParams(kind='hold', offset=0.3), T, 0.4)
    assert np.all(pos == 0.3) and np.all(vel == 0.0)


def test_clamped_to_stroke_with_zero_velocity_there():
    prof = ProfileParams(kind='sine', amplitude=0.3, offset=0.2, frequency=0.5, start_delay=0)
    pos, vel = evaluate(prof, T, 0.4)
    assert pos.min() == 0.0 and pos.max() == 0.4
    assert np.all(vel[(pos == 0.0) | (pos == 0.4)] == 0.0)
    inside = (pos > 0.0) & (pos < 0.4)
    assert_allclose(vel[inside], 0.3 * np.pi * np.cos(np.pi * T[inside]), atol=1e-12)


def test_unknown_kind_rejected():
    with pytest.raises(ValueError, match='unknown profile kind'):
        evaluate(ProfileParams(kind='zigzag'), T, 0.4)


@pytest.mark.parametrize('kind, offset, amplitude, inside', [
    ('sine', 0.2, 0.05, True), ('sine', 0.2, 0.25, False), ('sine', 0.03, 0.05, False),
    ('step', 0.36, 0.05, False), ('trapezoid', 0.3, 0.1, True), ('trapezoid', 0.35, 0.1, False),
    ('excite', 0.2, 0.05, True),
])
def test_check_within_stroke(kind, offset, amplitude, inside):
    from hydroservo_ros.experiment.profiles import check_within_stroke
    profile = ProfileParams(kind=kind, offset=offset, amplitude=amplitude)
    if inside:
        check_within_stroke(profile, 20.0, 0.4)
    else:
        with pytest.raises(ValueError, match=r'leaves the stroke \[0, 0.4\] m'):
            check_within_stroke(profile, 20.0, 0.4)


@pytest.mark.parametrize('profile', [
    ProfileParams(kind='hold', offset=0.3),
    ProfileParams(kind='step', amplitude=-0.03, offset=0.25, start_delay=0.5),
    ProfileParams(kind='sine', amplitude=0.05, offset=0.2, frequency=0.2, start_delay=1.0),
    ProfileParams(kind='sine', amplitude=0.3, offset=0.2, frequency=0.5, start_delay=0.0),
    ProfileParams(kind='trapezoid', amplitude=0.1, offset=0.1, ramp_time=1.0, hold_time=2.0,
                  start_delay=1.0),
    ProfileParams(kind='trapezoid', amplitude=-0.15, offset=0.1, ramp_time=0.3,
                  hold_time=0.0, start_delay=0.2),
    ProfileParams(kind='excite', excite_duration=3.0),
], ids=lambda p: p.kind)
def test_one_time_evaluation_equals_the_vectorized_one(profile):
    """evaluate_at (the reference node's, scalar math) against evaluate (numpy) on 12 s."""
    from hydroservo_ros.experiment.profiles import evaluate_at
    pos, vel = evaluate(profile, T, 0.4)
    one = np.array([evaluate_at(profile, float(t), 0.4) for t in T[::7]])
    assert_allclose(one[:, 0], pos[::7], rtol=0.0, atol=1e-15)
    assert_allclose(one[:, 1], vel[::7], rtol=0.0, atol=1e-14)
    assert len(set(one[:, 0])) >= {'hold': 1, 'step': 2}.get(profile.kind, 100)  # it moves
    assert all(type(v) is float for v in evaluate_at(profile, 2.5, 0.4))


def test_one_time_evaluation_refuses_an_unknown_kind():
    from hydroservo_ros.experiment.profiles import evaluate_at
    with pytest.raises(ValueError, match='unknown profile kind'):
        evaluate_at(ProfileParams(kind='zigzag'), 1.0, 0.4)
