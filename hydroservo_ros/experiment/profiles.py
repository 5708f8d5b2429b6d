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

"""Reference profiles: hold, step, sine, trapezoid and excite, clamped to the stroke.

Positions in metres, velocities in m/s (exact derivatives of the profile, zero where the
profile is clamped). Used by the lockstep runner and by the reference node.

``excite`` is the identification experiment of docs/identification.md: a closed-loop
reference, so the controller keeps the rig near its operating point while the valve command
sweeps the flow, dead-zone and friction regimes. Over ``excite_duration`` it runs three equal
phases: a multisine (Schroeder phases, flat spectrum up to ``excite_bandwidth``), small steps
of +-``excite_step`` and +-2 ``excite_step`` (the controller's integral action drives the valve
slowly through the dead zone in both directions), and a slow triangle of height
+-``amplitude`` (friction at low speed and at velocity reversal); then it holds ``offset``. The
reference never leaves [``position_min``, ``position_max``], whatever the other parameters,
and the measured position is guarded: once it leaves that band by more than ``guard_margin``
(:func:`guard_band`, :func:`guarded`), the reference turns NaN for good, every controller then
latches a fault and commands neutral (0), and the run has stopped safely.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

from hydroservo_ros.params import param
import numpy as np

PROFILE_KINDS = ('hold', 'step', 'sine', 'trapezoid', 'excite')


@dataclass(frozen=True)
class ProfileParams:
    """Parameters of a reference profile.

    * hold: x = offset.
    * step: x = offset, then offset + amplitude from start_delay on.
    * sine: x = offset + amplitude sin(2 pi frequency (t - start_delay)) from start_delay on.
    * trapezoid: from start_delay, repeat: ramp from offset to offset + amplitude in
      ramp_time, hold hold_time, ramp back in ramp_time, hold hold_time.
    * excite: from start_delay, the identification sequence of the module docstring
      (multisine of peak amplitude, steps of excite_step, triangle of height amplitude), each
      excite_duration / 3 long; then offset. Always within [position_min, position_max].
    """

    kind: str = param('sine', '-', 'paper Figs 4-9', 'profile shape', choices=PROFILE_KINDS)
    amplitude: float = param(0.05, 'm', 'assumed', 'step size, sine amplitude or trapezoid height',
                             low=-5.0, high=5.0)
    offset: float = param(0.2, 'm', 'assumed (mid-stroke)', 'start (and centre) position',
                          low=0.0, high=5.0)
    frequency: float = param(0.2, 'Hz', 'assumed', 'sine frequency', low=0.0, high=50.0)
    ramp_time: float = param(1.0, 's', 'assumed', 'trapezoid ramp duration', low=1.0e-3,
                             high=1.0e3)
    hold_time: float = param(2.0, 's', 'assumed', 'trapezoid hold duration', low=0.0,
                             high=1.0e3)
    start_delay: float = param(1.0, 's', 'assumed', 'time before the profile starts',
                               low=0.0, high=1.0e4)
    excite_duration: float = param(30.0, 's', 'assumed', 'excite: length of the whole sequence',
                                   low=0.3, high=1.0e4)
    excite_bandwidth: float = param(1.0, 'Hz', 'assumed',
                                    'excite: highest multisine frequency', low=0.01, high=50.0)
    excite_step: float = param(0.003, 'm', 'assumed', 'excite: size of the small steps',
                               low=0.0, high=1.0)
    position_min: float = param(0.02, 'm', 'assumed (guard)',
                                'excite: lowest reference position', low=0.0, high=5.0)
    position_max: float = param(0.38, 'm', 'assumed (guard)',
                                'excite: highest reference position', low=0.0, high=5.0)
    guard_margin: float = param(
        0.01, 'm', 'assumed (guard)',
        'excite: the experiment stops (reference NaN, so the controller latches a fault and '
        'holds the valve neutral) when the measured position leaves '
        '[position_min - guard_margin, position_max + guard_margin]', low=0.0, high=1.0)


def guard_band(profile: ProfileParams) -> tuple[float, float]:
    """Return the measured positions [m] outside which the profile stops (+-inf: no guard)."""
    if profile.kind != 'excite':
        return -np.inf, np.inf
    return (profile.position_min - profile.guard_margin,
            profile.position_max + profile.guard_margin)


def guarded(profile: ProfileParams, position: float) -> bool:
    """Return True when a measured ``position`` [m] trips the profile's guard."""
    lo, hi = guard_band(profile)
    return not lo <= position <= hi


def evaluate(profile: ProfileParams, t: np.ndarray | float,
             stroke: float) -> tuple[np.ndarray, np.ndarray]:
    """Return reference position [m] and velocity [m/s] at times ``t`` [s] within the stroke.

    The velocity is the exact derivative of the profile, zero where clamped.
    """
    pos, vel = unclamped(profile, t)
    clamped = (pos < 0.0) | (pos > stroke)
    return np.clip(pos, 0.0, stroke), np.where(clamped, 0.0, vel)


def evaluate_at(profile: ProfileParams, t: float, stroke: float) -> tuple[float, float]:
    """Return :func:`evaluate` at one time ``t`` [s]: position [m] and velocity [m/s] floats.

    The real-time reference node evaluates its profile once a sample (1 kHz); numpy's
    per-call overhead made :func:`evaluate` take 22 us for one time, this scalar arithmetic
    takes 0.2-0.6 us (issue 10). The same formulas (Python's ``math`` for numpy's ufuncs: the
    results may differ in the last bit); the excite profile goes through :func:`evaluate`.
    """
    kind = profile.kind
    if kind not in PROFILE_KINDS:
        raise ValueError(f'unknown profile kind {kind!r}; allowed: {PROFILE_KINDS}')
    if kind == 'excite':
        pos, vel = evaluate(profile, t, stroke)
        return float(pos), float(vel)
    tau = t - profile.start_delay
    on = tau >= 0.0
    a, x0 = profile.amplitude, profile.offset
    if kind == 'hold' or not on:
        pos, vel = x0, 0.0
    elif kind == 'step':
        pos, vel = x0 + a, 0.0
    elif kind == 'sine':
        w = 2.0 * math.pi * profile.frequency
        pos, vel = x0 + a * math.sin(w * tau), a * w * math.cos(w * tau)
    elif kind == 'trapezoid':
        r, h = profile.ramp_time, profile.hold_time
        phase = tau % (2.0 * (r + h))
        if phase < r:
            pos, vel = x0 + a * (phase / r), a / r
        elif phase < r + h:
            pos, vel = x0 + a, 0.0
        elif phase < 2.0 * r + h:
            pos, vel = x0 + a * (1.0 - (phase - r - h) / r), -a / r
        else:
            pos, vel = x0, 0.0
    if pos < 0.0 or pos > stroke:
        return min(max(pos, 0.0), stroke), 0.0
    return pos, vel


def unclamped(profile: ProfileParams, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Return the profile's position [m] and velocity [m/s] at ``t`` [s], not clamped."""
    t = np.asarray(t, dtype=float)
    tau = t - profile.start_delay
    on = tau >= 0.0
    a, x0 = profile.amplitude, profile.offset
    if profile.kind == 'hold':
        pos, vel = np.full_like(t, x0), np.zeros_like(t)
    elif profile.kind == 'step':
        pos, vel = np.where(on, x0 + a, x0), np.zeros_like(t)
    elif profile.kind == 'sine':
        w = 2.0 * np.pi * profile.frequency
        pos = np.where(on, x0 + a * np.sin(w * tau), x0)
        vel = np.where(on, a * w * np.cos(w * tau), 0.0)
    elif profile.kind == 'trapezoid':
        r, h = profile.ramp_time, profile.hold_time
        phase = np.mod(np.maximum(tau, 0.0), 2.0 * (r + h))
        up = phase < r
        high = (phase >= r) & (phase < r + h)
        down = (phase >= r + h) & (phase < 2.0 * r + h)
        frac = np.select([up, high, down], [phase / r, 1.0, 1.0 - (phase - r - h) / r], 0.0)
        slope = np.select([up, down], [a / r, -a / r], 0.0)
        pos = np.where(on, x0 + a * frac, x0)
        vel = np.where(on, slope, 0.0)
    elif profile.kind == 'excite':
        pos, vel = _excite(profile, tau)
        lo, hi = profile.position_min, profile.position_max
        guarded = (pos < lo) | (pos > hi)
        pos, vel = np.clip(pos, lo, hi), np.where(guarded, 0.0, vel)
    else:
        raise ValueError(f'unknown profile kind {profile.kind!r}; allowed: {PROFILE_KINDS}')
    return pos, vel


def check_within_stroke(profile: ProfileParams, duration: float, stroke: float) -> None:
    """Check that the profile stays in [0, stroke] over ``duration`` s (1 ms grid).

    Raises:
        ValueError: naming the range the profile reaches and its offset and amplitude
            (evaluate() would clamp it silently).
    """
    pos, _ = unclamped(profile, np.linspace(0.0, duration, int(duration * 1000) + 2))
    low, high = float(pos.min()), float(pos.max())
    if low < 0.0 or high > stroke:
        raise ValueError(f'the {profile.kind} reference leaves the stroke [0, {stroke:g}] m: '
                         f'it spans [{low:.4g}, {high:.4g}] m (--offset {profile.offset:g}, '
                         f'--amplitude {profile.amplitude:g})')


@functools.lru_cache(maxsize=64)
def _multisine(n: int) -> tuple[np.ndarray, float]:
    """Schroeder phases of an n-component multisine and its peak over one period."""
    k = np.arange(1, n + 1)
    phases = -np.pi * k * (k - 1) / n
    grid = np.linspace(0.0, 1.0, 64 * n + 256, endpoint=False)
    peak = np.abs(np.sin(2.0 * np.pi * np.outer(grid, k) + phases).sum(axis=1)).max()
    # The grid misses the true peak by at most its slope times half a grid step.
    peak += np.pi * n * (n + 1) / (64 * n + 256)
    return phases, float(peak)


def _excite(profile: ProfileParams, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Identification sequence at profile times ``tau`` (before the position guard)."""
    a, x0, s = profile.amplitude, profile.offset, profile.excite_step
    phase = profile.excite_duration / 3.0
    pos, vel = np.full_like(tau, x0), np.zeros_like(tau)
    # Phase 1: multisine, frequencies k / phase up to the bandwidth, peak |a|.
    one = (tau >= 0.0) & (tau < phase)
    n = max(1, int(profile.excite_bandwidth * phase))
    phases, peak = _multisine(n)
    w = 2.0 * np.pi * np.arange(1, n + 1) / phase
    arg = np.outer(tau[one], w) + phases
    pos[one] = x0 + a / peak * np.sin(arg).sum(axis=1)
    vel[one] = a / peak * (np.cos(arg) * w).sum(axis=1)
    # Phase 2: steps 0, +s, 0, -s, 0, +2s, 0, -2s, each phase / 8 long.
    two = (tau >= phase) & (tau < 2.0 * phase)
    levels = np.array([0.0, 1.0, 0.0, -1.0, 0.0, 2.0, 0.0, -2.0])
    idx = np.minimum(((tau[two] - phase) / phase * 8.0).astype(int), 7)
    pos[two] = x0 + s * levels[idx]
    # Phase 3: triangle 0 -> +a -> -a -> 0 at constant speed 4 |a| / phase.
    three = (tau >= 2.0 * phase) & (tau < 3.0 * phase)
    u = (tau[three] - 2.0 * phase) / phase  # 0 .. 1
    tri = np.where(u < 0.25, 4.0 * u, np.where(u < 0.75, 2.0 - 4.0 * u, 4.0 * u - 4.0))
    slope = np.where((u >= 0.25) & (u < 0.75), -4.0, 4.0)
    pos[three] = x0 + a * tri
    vel[three] = a * slope / phase
    return pos, vel
