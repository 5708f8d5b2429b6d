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

"""Sliding-mode gain conditions (28), (31) and (33): the model-based bound formulas.

The paper bounds the switching gain ks by the largest time derivative of the hydraulic force
F_p = A1 P1 - A2 P2 and by the dead zone:

* (31), law (29) with feed-forward, worst case z1 = 0: ks > UB_dFp / (beta H1);
* (28), law (27) without feed-forward: ks > (H0/H1) (UB_dFp / (beta H0) + UB_xdot0);
* (33), dead zone: ks > max(|f(d_z+)|, |f(d_z-)|), f of eq (19).

This module holds the formulas only: dF_p/dt, H0 and H1 of eq (21) evaluated exactly from
the model's right-hand side along a trajectory (:func:`force_rate_and_h`), the per-run
statistics (:func:`profile_bound`), and the required gains (:func:`deadzone_bound`,
:func:`ks28_bound`, :func:`required_gains`). Two estimates of (31) are kept:

* all samples: includes the reaching transients right after a reference discontinuity
  (the step, the velocity jumps at the start of the sine and at the corners of the
  trapezoid), where the state is far from the sliding surface and kp z1 dominates;
* sustained tracking: samples more than ``settle`` seconds (0.5 s) after such a
  discontinuity, where the state is expected on the surface and (31) must hold.

The required gain for (31) is taken pointwise, max over t of |dF_p/dt| / (beta H1(t)) (a
coarser bound, UB_dFp / (beta min H1), is given too). beta is the bench's bulk modulus;
(33) uses the bench's dead zone and the controller's estimate.

The simulations that feed these formulas (the reference set, bench variants, the
``smc-bounds`` command) live in :mod:`hydroservo_ros.experiment.smc_bounds`: control does
not depend on experiment.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

from hydroservo_ros.model import layout as L
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.cylinder import chamber_volumes, derivatives
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.valve import clip_command, f_valve, opening
import numpy as np

#: Samples closer than this to a reference discontinuity are "transient" [s].
DEFAULT_SETTLE = 0.5
#: Floor of the pressure drops in Phi1, Phi2 [Pa] (as the controller's min_pressure_drop).
MIN_DROP = 1.0e5


@njit
def force_rate_and_h(p, states, commands, out_rate, out_h0, out_h1) -> None:
    """Compute dF_p/dt [N/s], H0 [m] and H1 [m^2/s] of eq (21) along a trajectory.

    Args:
        p: Axis parameter vector of the bench.
        states: (n, 4) true states (x, v, P1, P2).
        commands: (n,) valve commands held after each sample.
        out_rate: (n,) written with A1 dP1/dt - A2 dP2/dt.
        out_h0: (n,) written with A1^2/V1 + A2^2/V2.
        out_h1: (n,) written with A1 Phi1/V1 + A2 Phi2/V2 on the branch S(x_v).
    """
    ps, pt = p[L.P_SUPPLY], p[L.P_TANK]
    for k in range(states.shape[0]):
        x, v, p1, p2 = states[k, 0], states[k, 1], states[k, 2], states[k, 3]
        xv = clip_command(p, commands[k])
        d = derivatives(p, x, v, p1, p2, xv, opening(xv))
        out_rate[k] = p[L.A1] * d[2] - p[L.A2] * d[3]
        v1, v2 = chamber_volumes(p, x)
        if xv >= 0.0:
            phi1 = p[L.KQ1P] * math.sqrt(max(ps - p1, MIN_DROP))
            phi2 = p[L.KQ2P] * math.sqrt(max(p2 - pt, MIN_DROP))
        else:
            phi1 = p[L.KQ1N] * math.sqrt(max(p1 - pt, MIN_DROP))
            phi2 = p[L.KQ2N] * math.sqrt(max(ps - p2, MIN_DROP))
        out_h0[k] = p[L.A1] ** 2 / v1 + p[L.A2] ** 2 / v2
        out_h1[k] = p[L.A1] * phi1 / v1 + p[L.A2] * phi2 / v2


def transient_mask(t: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray,
                   settle: float) -> np.ndarray:
    """Mark the samples within ``settle`` s after a jump of the reference or its velocity."""
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    jump = np.zeros(t.size, dtype=bool)
    speed = np.maximum(np.abs(ref_vel[1:]), np.abs(ref_vel[:-1]))
    jump[1:] = ((np.abs(np.diff(ref_pos)) > 1e-6 + 2.0 * dt * speed)
                | (np.abs(np.diff(ref_vel)) > 1e-3))
    mask = np.zeros(t.size, dtype=bool)
    for k in np.flatnonzero(jump):
        mask |= (t >= t[k]) & (t < t[k] + settle)
    return mask


@dataclasses.dataclass(frozen=True)
class ProfileBound:
    """Bounds estimated from one simulated reference.

    Attributes:
        profile: Reference name.
        ub_force_rate: max |dF_p/dt| over all samples [N/s].
        t_at_max: Time of that maximum [s].
        ks31_all: max |dF_p/dt| / (beta H1) over all samples [-].
        ub_force_rate_sustained: max |dF_p/dt| away from reference discontinuities [N/s].
        ks31_sustained: max |dF_p/dt| / (beta H1) away from discontinuities [-].
        beta_h1_min: min beta H1 [N/s].
        ub_ref_velocity: max |dx^0/dt| [m/s].
        h0_over_h1_max: max H0/H1 [s/m].
    """

    profile: str
    ub_force_rate: float
    t_at_max: float
    ks31_all: float
    ub_force_rate_sustained: float
    ks31_sustained: float
    beta_h1_min: float
    ub_ref_velocity: float
    h0_over_h1_max: float


def profile_bound(bench: BenchParams, axis: str, name: str, record: Any,
                  settle: float) -> ProfileBound:
    """Evaluate the force-rate bound on one simulated run.

    Args:
        bench: Bench parameters (the true plant: valve gains, volumes, beta).
        axis: Axis name.
        name: Reference name for the report.
        record: The simulated run: an AxisRecord or any object with its ``t``, ``state``,
            ``command``, ``reference_position`` and ``reference_velocity`` arrays.
        settle: Samples this long after a reference jump are transient [s].
    """
    p = L.pack_axis(bench, axis)
    n = record.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    force_rate_and_h(p, np.ascontiguousarray(record.state), np.ascontiguousarray(
        record.command), rate, h0, h1)
    beta = p[L.BETA]
    need = np.abs(rate) / (beta * h1)
    steady = ~transient_mask(record.t, record.reference_position, record.reference_velocity,
                             settle)
    k = int(np.argmax(np.abs(rate)))
    return ProfileBound(
        name, float(np.abs(rate).max()), float(record.t[k]), float(need.max()),
        float(np.abs(rate[steady]).max()) if steady.any() else math.nan,
        float(need[steady].max()) if steady.any() else math.nan,
        float((beta * h1).min()), float(np.abs(record.reference_velocity).max()),
        float((h0 / h1).max()))


def deadzone_bound(dz_pos: float, dz_neg: float) -> float:
    """Return the right-hand side of (33), max(|f(d_z+)|, |f(d_z-)|)."""
    return max(abs(f_valve(dz_pos)), abs(f_valve(dz_neg)))


def ks28_bound(h0_over_h1_max, ub_ref_velocity, ub_force_rate, beta_h1_min):
    """Return the right-hand side of (28), bounded from above by the run statistics.

    H0/H1 (UB_dFp / (beta H0) + UB_xdot0) <= max(H0/H1) UB_xdot0 + UB_dFp / (beta min H1).
    Works on floats and, element-wise, on arrays (one entry per bench).
    """
    return h0_over_h1_max * ub_ref_velocity + ub_force_rate / beta_h1_min


def required_gains(bounds: Sequence[ProfileBound], bench: BenchParams, axis: str,
                   deadzone_pos: float, deadzone_neg: float) -> dict[str, float]:
    """Return the required ks of (28), (31) and (33) from the statistics of a reference set.

    Args:
        bounds: One :class:`ProfileBound` per simulated reference.
        bench: The simulated bench (beta, dead zone).
        axis: Axis name.
        deadzone_pos: The controller's estimate of d_z+.
        deadzone_neg: The controller's estimate of d_z-.

    Returns:
        A dict: 'beta', 'ub_force_rate', 'ub_ref_velocity', 'ks31_all', 'ks31_sustained',
        'ks31_coarse', 'ks28', 'ks33_bench', 'ks33_controller'.
    """
    beta_h1_min = min(b.beta_h1_min for b in bounds)
    ub = max(b.ub_force_rate for b in bounds)
    ub_v = max(b.ub_ref_velocity for b in bounds)
    h_ratio = max(b.h0_over_h1_max for b in bounds)
    va = bench.axis(axis).valve
    p = L.pack_axis(bench, axis)
    return {
        'beta': float(p[L.BETA]),
        'ub_force_rate': ub, 'ub_ref_velocity': ub_v,
        'ks31_all': max(b.ks31_all for b in bounds),
        'ks31_sustained': max(b.ks31_sustained for b in bounds),
        'ks31_coarse': ub / beta_h1_min,
        'ks28': ks28_bound(h_ratio, ub_v, ub, beta_h1_min),
        'ks33_bench': deadzone_bound(va.deadzone_pos, va.deadzone_neg),
        'ks33_controller': deadzone_bound(deadzone_pos, deadzone_neg),
    }


# --- Super-twisting gain conditions (``smc-bounds --super-twisting``) ------------------------
#
# Law (variant super_twisting): nu = kp e + u_st + (H0/H1)^ v_ff, u_st = k1 |e|^(1/2) sign(e)
# + v, v' = k2 sign(e). By eq (26), with the feed-forward, e' = -(H1/H0) (kp e + u_st) +
# (H1/H0) w, w = dF_p/dt / (beta H1) + (H0/H1) (dx^0/dt - v_ff) (the quantity of (31), in
# units of nu). In the controller's coordinate sigma = (H0/H1)^ e this is
# sigma' = -Gamma u_st + Gamma w, Gamma = (H1/H0) / (H1/H0)^ the ratio of the bench's input
# gain to the controller's, and k1 |e|^(1/2) = k1 ((H1/H0)^)^(1/2) |sigma|^(1/2). With
# |d(Gamma w)/dt| <= L and Gamma in [Gm, GM], Levant's sufficient conditions (A. Levant,
# "Sliding order and sliding accuracy in sliding mode control", Int. J. Control 58(6), 1993;
# in the form of Levant, Int. J. Control 76(9/10), 2003) for the super-twisting algorithm are
#     k2 > L / Gm,   k1_sigma^2 >= 4 L GM (k2 + L) / (Gm^2 (Gm k2 - L)),
# which for Gm = GM = 1 is the familiar k2 > L, k1^2 >= 4 L (k2 + L) / (k2 - L). L is estimated
# the way (31) is: by simulating the bench in closed loop with the configured super-twisting
# law over the reference set and differentiating w = dF_p/dt / (beta H1) sample to sample.
# The dead zone makes w jump (the flow switches on at f(d_z)), so L is reported twice: over
# the sustained samples, and with the samples near a dead-zone crossing of the command
# excluded (the Lipschitz part the super-twisting algorithm can reject; the jumps are what the
# integrator's error band handles, docs/controllers.md).

#: Samples this close to a dead-zone crossing of the command are excluded from L [s].
DEADZONE_GUARD = 0.02


def super_twisting_gains(lipschitz: float, gamma_min: float = 1.0,
                         gamma_max: float = 1.0, k2: float | None = None
                         ) -> tuple[float, float]:
    """Levant's sufficient super-twisting gains for a disturbance of slope ``lipschitz``.

    Args:
        lipschitz: L, bound of |d/dt (Gamma w)| (units of u per second).
        gamma_min: Lower bound Gm > 0 of the input-gain ratio.
        gamma_max: Upper bound GM >= Gm.
        k2: The integral gain to evaluate the k1 condition at (None: 1.5 L / Gm).

    Returns:
        (k2_min, k1_min): k2 must exceed k2_min; k1 (in sigma units) must be at least k1_min
        for the given k2 (inf when k2 <= k2_min).
    """
    if not (lipschitz >= 0.0 and 0.0 < gamma_min <= gamma_max):
        raise ValueError(f'need L >= 0 and 0 < Gm <= GM, got {lipschitz!r}, {gamma_min!r}, '
                         f'{gamma_max!r}')
    k2_min = lipschitz / gamma_min
    if k2 is None:
        k2 = 1.5 * k2_min
    if k2 <= k2_min:
        return k2_min, math.inf
    k1_sq = 4.0 * lipschitz * gamma_max * (k2 + lipschitz) / (
        gamma_min ** 2 * (gamma_min * k2 - lipschitz))
    return k2_min, math.sqrt(k1_sq)


def deadzone_crossing_mask(t: np.ndarray, command: np.ndarray, dz_pos: float, dz_neg: float,
                           guard: float = DEADZONE_GUARD) -> np.ndarray:
    """Mark the samples within ``guard`` s of the command entering or leaving the dead zone."""
    region = np.where(command >= dz_pos, 1, np.where(command <= dz_neg, -1, 0))
    change = np.flatnonzero(np.diff(region) != 0) + 1
    mask = np.zeros(t.size, dtype=bool)
    for k in change:
        mask |= np.abs(t - t[k]) <= guard
    return mask


def super_twisting_profile(bench: BenchParams, axis: str, record: Any, params: Any,
                           settle: float) -> dict:
    """Slope of w = dF_p/dt / (beta H1) and the input-gain ratio on one simulated run."""
    from hydroservo_ros.control import smc

    p = L.pack_axis(bench, axis)
    n = record.t.size
    rate, h0, h1 = np.empty(n), np.empty(n), np.empty(n)
    force_rate_and_h(p, np.ascontiguousarray(record.state),
                     np.ascontiguousarray(record.command), rate, h0, h1)
    w = rate / (p[L.BETA] * h1)
    dt = float(record.t[1] - record.t[0])
    slope = np.zeros(n)
    slope[1:] = np.abs(np.diff(w)) / dt
    cp = smc.pack(params, dt)
    meas = record.measurement
    ratio = np.array([smc.h_ratio(cp, meas[k, 0], record.command[k], meas[k, 1], meas[k, 2],
                                  meas[k, 3]) for k in range(n)])
    gamma = (h1 / h0) * ratio          # bench H1/H0 over the controller's (H1/H0)^
    steady = ~transient_mask(record.t, record.reference_position, record.reference_velocity,
                             settle)
    va = bench.axis(axis).valve
    smooth = steady & ~deadzone_crossing_mask(record.t, record.command, va.deadzone_pos,
                                              va.deadzone_neg)
    open_ = np.abs(record.command) > 0.0

    def peak(values, mask):
        return float(values[mask].max()) if mask.any() else math.nan

    return {'lipschitz_sustained': peak(slope, steady),
            'lipschitz_smooth': peak(slope, smooth),
            'gamma_min': float(gamma[steady & open_].min()),
            'gamma_max': float(gamma[steady & open_].max()),
            'h_ratio_max': float(ratio.max())}
