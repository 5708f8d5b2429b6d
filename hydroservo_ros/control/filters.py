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

"""Backward-Euler (backward-difference) discretization of the controllers' transfer functions.

The paper discretizes every transfer function of the controllers with the backward Euler
method (section 5.2): s is replaced by (1 - z^-1) / T, T being the control period [s]. This
module gives, for each block, the coefficients of the discrete filter (used by the tests to
compare with ``scipy.signal.cont2discrete(..., method='backward_diff')``) and the compiled
one-step updates the control laws call.

Blocks:

* first-order low-pass 1 / (tau s + 1):
  y_k = (tau y_{k-1} + T x_k) / (tau + T);
* filtered derivative s / (tau s + 1) (the derivative blocks of Figure 1):
  y_k = (tau y_{k-1} + (x_k - x_{k-1})) / (tau + T); tau = 0 gives the plain backward
  difference (x_k - x_{k-1}) / T;
* PI kv (1 + 1 / (Ti s)) (the inner velocity loop of Figure 1):
  I_k = I_{k-1} + kv T / Ti e_k, u_k = kv e_k + I_k.

The updates allocate nothing and take scalars, so numba compiles them into the laws.
"""

from __future__ import annotations

import math

from hydroservo_ros.model._jit import njit


def lowpass_coefficients(tau: float, period: float) -> tuple[list[float], list[float]]:
    """Backward-Euler coefficients of 1 / (tau s + 1).

    Args:
        tau: Time constant [s], >= 0.
        period: Control period T [s], > 0.

    Returns:
        (b, a): numerator and denominator in powers of z^-1, a[0] = 1.
    """
    _check(tau, period)
    return [period / (tau + period), 0.0], [1.0, -tau / (tau + period)]


def derivative_coefficients(tau: float, period: float) -> tuple[list[float], list[float]]:
    """Backward-Euler coefficients of the filtered derivative s / (tau s + 1).

    Args:
        tau: Filter time constant [s], >= 0.
        period: Control period T [s], > 0.

    Returns:
        (b, a): numerator and denominator in powers of z^-1, a[0] = 1 (gain in 1/s).
    """
    _check(tau, period)
    g = 1.0 / (tau + period)
    return [g, -g], [1.0, -tau * g]


def pi_coefficients(kv: float, integral_time: float,
                    period: float) -> tuple[list[float], list[float]]:
    """Backward-Euler coefficients of the PI kv (1 + 1 / (Ti s)).

    Args:
        kv: Proportional gain (command per unit error).
        integral_time: Integral time Ti [s], > 0.
        period: Control period T [s], > 0.

    Returns:
        (b, a): numerator and denominator in powers of z^-1, a[0] = 1.
    """
    _check(integral_time, period)
    if integral_time <= 0.0:
        raise ValueError(f'integral time {integral_time!r} must be positive [s]')
    ki = kv * period / integral_time
    return [kv + ki, -kv], [1.0, -1.0]


def _check(tau: float, period: float) -> None:
    if not (period > 0.0 and math.isfinite(period)):
        raise ValueError(f'control period {period!r} must be a positive number [s]')
    if not (tau >= 0.0 and math.isfinite(tau)):
        raise ValueError(f'time constant {tau!r} must be a non-negative number [s]')


@njit
def lowpass_step(y_prev: float, x: float, tau: float, period: float) -> float:
    """One backward-Euler step of 1 / (tau s + 1): returns y_k."""
    return (tau * y_prev + period * x) / (tau + period)


#: Relative difference from the nominal period below which a sample interval counts as the
#: nominal period itself: the lockstep runs' t = k T differ from k T by rounding only, so their
#: laws see exactly T (bit-identical to a fixed-period law); a real graph's jitter is larger.
NOMINAL_INTERVAL_TOLERANCE = 1e-6


@njit
def sample_interval(s, slot: int, t: float, nominal: float) -> float:
    """Return the interval [s] since the previous sample, whose time s[slot] holds; store ``t``.

    The laws discretize with this interval, not with the nominal control period: a graph
    whose samples come late or in bursts gets its filters, integrators and derivatives right.
    The nominal period is returned when the interval is within
    :data:`NOMINAL_INTERVAL_TOLERANCE` of it, and when ``t`` is not after the previous time
    (a repeated or reordered stamp), so that no step ever has a zero or negative interval.

    Args:
        s: The law's state vector.
        slot: Index of the previous sample's time [s] in ``s``.
        t: Time of this sample [s] (the measurement's stamp).
        nominal: The control period T [s].
    """
    prev = s[slot]
    s[slot] = t
    dt = t - prev
    if not dt > 0.0 or abs(dt - nominal) <= NOMINAL_INTERVAL_TOLERANCE * nominal:
        return nominal
    return dt


@njit
def derivative_step(y_prev: float, x_prev: float, x: float, tau: float,
                    period: float) -> float:
    """One backward-Euler step of s / (tau s + 1): returns y_k [unit of x per second]."""
    return (tau * y_prev + (x - x_prev)) / (tau + period)


@njit
def logistic(z: float) -> float:
    """1 / (1 + exp(-z)), evaluated without overflow for any finite z."""
    return 0.5 * (1.0 + math.tanh(0.5 * z))
