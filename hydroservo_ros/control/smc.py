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

"""Sliding-mode position controllers of paper section 4 (eqs 29, 34, 35, 37, 39, 40).

With e = x^0 - x_p (eq 20), the law computes the "flow command" nu and maps it to the valve
through the exact inverse of the valve characteristic, x_v = Psi(nu) (eq 35), then saturates:

* ``classic``, eq (37): nu = kp e + ks sign(e);
* ``feedforward``, eqs (39)-(40): nu = kp e + ks sign(e) + (H0/H1) v_ff;
* ``sigmoid``, eq (29) with eq (34): nu = kp e + ks sig(e) + (H0/H1) v_ff, with
  sig(e) = -1 + 2 / (1 + exp(-epsilon e)) = tanh(epsilon e / 2).

The feed-forward velocity v_ff is the filtered derivative s / (tau_ff s + 1) of the
reference position, discretized by backward Euler like every block of the paper (it is the
rig's implementation of dx^0/dt; its lag is the feed-forward's deliberate imperfection, see
docs/results.md). The ratio H0/H1 is either

* ``approx`` (eq 40): A1 / Phi1, with Phi1 of eq (15) from the measured P1 and pump pressure,
* ``exact`` (eq 21): (A1^2/V1 + A2^2/V2) / (A1 Phi1/V1 + A2 Phi2/V2), with the volumes
  V1 = V1_0 + A1 x_p, V2 = V2_0 + A2 (stroke - x_p) of the controller's plant knowledge.

Phi1 and Phi2 (eqs 15-18) take the branch of the feed-forward's direction (S(nu) with the
sign of v_ff). Their pressure drops are floored at ``min_pressure_drop`` so the ratio never
divides by zero. All plant constants are the controller's own parameters (its knowledge of
the bench), not read from the bench.

With ``deadzone: adaptive`` (beyond the paper, its section 6) the law tracks the valve's
dead-zone edges on line (:mod:`hydroservo_ros.control.deadzone`) and uses the switching gain
max(ks, (1 + deadzone_margin) max(|f(dz+^)|, |f(dz-^)|)): condition (33) on the estimates.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from hydroservo_ros.control import deadzone as dz
from hydroservo_ros.control import kinds as K
from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.deadzone import track_edges
from hydroservo_ros.control.filters import derivative_step, sample_interval
from hydroservo_ros.model._jit import njit
from hydroservo_ros.model.layout import orifice_gain
from hydroservo_ros.model.valve import opening, psi
from hydroservo_ros.params import param, ParameterError
import numpy as np

NODE_NAME = 'smc_controller'

VARIANTS = ('classic', 'feedforward', 'sigmoid', 'super_twisting')
H_RATIOS = ('approx', 'exact')
ST_DISCRETIZATIONS = ('explicit', 'implicit', 'semi_implicit')

# Parameter vector of the law.
(P_VARIANT, P_H_EXACT, P_KP, P_KS, P_EPS, P_TAU_FF, P_A1, P_A2, P_L1P, P_L1N, P_L2P, P_L2N,
 P_TANK, P_DP_MIN, P_STROKE, P_V10, P_V20, P_U_MAX, P_PERIOD, P_ST_K1, P_ST_K2, P_ST_VMAX,
 P_ST_SCHEME, P_ST_BAND, P_DZ_POS, P_DZ_NEG, P_DZ_ADAPT, P_DZ_RATE, P_DZ_HOLD, P_DZ_STILL,
 P_DZ_MOVE, P_DZ_MAX, P_DZ_MARGIN, P_TAU_V) = range(34)
PARAM_SIZE = 34

#: Values of p[P_VARIANT].
CLASSIC, FEEDFORWARD, SIGMOID, SUPER_TWISTING = 0, 1, 2, 3

# State vector of the law (S_FAULT is kinds.FAULT). S_ST_V: the super-twisting integrator v
# [nu]; S_ST_DIR: sign of the last flow command (branch of H0/H1 for the implicit step);
# S_X_PREV, S_V_HAT: the velocity estimate of the adaptive dead zone; S_DZ_*: its estimates.
# S_T_PREV: time of the previous sample [s] (filters.sample_interval).
(S_FAULT, S_INIT, S_R_PREV, S_V_FF, S_ST_V, S_ST_DIR, S_X_PREV, S_V_HAT, S_DZ_POS, S_DZ_NEG,
 S_DZ_TIMER, S_DZ_KNOWN, S_T_PREV) = range(13)
STATE_SIZE = 13

#: Catalog name of each variant.
CATALOG_NAMES = {'classic': 'smc', 'feedforward': 'smc_ff', 'sigmoid': 'smc_ff_sigmoid',
                 'super_twisting': 'smc_st'}
#: Suffix of the catalog name with ``deadzone: adaptive``.
ADAPTIVE_SUFFIX = '_adaptive'


@dataclass(frozen=True)
class SmcParams:
    """Gains, variant and plant knowledge of the sliding-mode controllers (paper section 4)."""

    variant: str = param('sigmoid', '-', 'paper eqs (37), (39), (29); section 6 (ref. [22])',
                         'classic: eq (37); feedforward: eq (39); sigmoid: eq (29) with the '
                         'sigmoid of eq (34); super_twisting: second-order SMC with the '
                         'feed-forward of eqs (39)-(40)', choices=VARIANTS)
    h_ratio: str = param('approx', '-', 'paper eqs (40), (21)',
                         'feed-forward ratio H0/H1: approx = A1/Phi1 (eq 40), exact = eq (21)',
                         choices=H_RATIOS)
    kp: float = param(4.5, '1/m', 'paper eq (38)', 'proportional gain on the position error',
                      low=0.0, high=1.0e4)
    ks: float = param(0.067, '', 'paper eq (38)', 'switching gain (units of nu = f(x_v))',
                      low=0.0, high=10.0)
    epsilon: float = param(4000.0, '1/m', 'paper section 5.3',
                           'slope of the sigmoid of eq (34)', low=1.0, high=1.0e7)
    feedforward_filter_time: float = param(
        0.12, 's', 'assumed (open constant: the feed-forward imperfection, docs/results.md)',
        'time constant of the filtered derivative of the reference that gives dx^0/dt',
        low=0.0, high=10.0)
    area_bottom: float = param(1.9634954084936207e-3, 'm^2', 'nominal bench (bore 50 mm)',
                               'A1 known by the controller', low=1.0e-6, high=1.0)
    area_rod: float = param(1.2566370614359172e-3, 'm^2', 'nominal bench (rod 30 mm)',
                            'A2 known by the controller', low=1.0e-6, high=1.0)
    orifice_diameter: float = param(6.0e-3, 'm', 'nominal bench', 'valve orifice diameter d',
                                    low=1.0e-4, high=0.05)
    density: float = param(860.0, 'kg/m^3', 'nominal bench', 'oil density rho',
                           low=500.0, high=1200.0)
    k1_pos: float = param(0.052, '', 'paper eq (40)', 'k1+ of eq (17)', low=1.0e-4, high=1.0)
    k1_neg: float = param(0.045, '', 'paper eq (40)', 'k1- of eq (17)', low=1.0e-4, high=1.0)
    k2_pos: float = param(0.052, '', 'nominal bench (assumed equal to k1+)', 'k2+ of eq (18)',
                          low=1.0e-4, high=1.0)
    k2_neg: float = param(0.045, '', 'nominal bench (assumed equal to k1-)', 'k2- of eq (18)',
                          low=1.0e-4, high=1.0)
    tank_pressure: float = param(1.0e5, 'Pa', 'nominal bench', 'tank pressure P_t',
                                 low=0.0, high=1.0e6)
    min_pressure_drop: float = param(
        1.0e5, 'Pa', 'assumed', 'floor of the pressure drops inside Phi1 and Phi2',
        low=1.0, high=1.0e7)
    stroke: float = param(0.4, 'm', 'nominal bench', 'stroke (exact H0/H1 only)',
                          low=0.01, high=5.0)
    dead_volume_bottom: float = param(5.0e-5, 'm^3', 'nominal bench',
                                      'V1_0 (exact H0/H1 only)', low=1.0e-7, high=1.0e-2)
    dead_volume_rod: float = param(5.0e-5, 'm^3', 'nominal bench', 'V2_0 (exact H0/H1 only)',
                                   low=1.0e-7, high=1.0e-2)
    deadzone_pos: float = param(0.23, '', 'nominal bench',
                                'd_z+ known by the controller (condition 33, smc-bounds)',
                                low=0.0, high=0.9)
    deadzone_neg: float = param(-0.25, '', 'nominal bench',
                                'd_z- known by the controller (condition 33, smc-bounds)',
                                low=-0.9, high=0.0)
    command_limit: float = param(1.0, '', 'paper section 4 (admissible range [-1, 1])',
                                 'saturation of the valve command after Psi', low=0.1,
                                 high=1.0)
    st_k1: float = param(1.0, 'nu/m^0.5', 'tuned (docs/controllers.md, super-twisting)',
                         'super-twisting gain k1 of k1 |e|^(1/2) sign(e)', low=0.0,
                         high=1.0e4)
    st_k2: float = param(0.7, 'nu/s', 'tuned (docs/controllers.md, super-twisting)',
                         'super-twisting integral gain k2 of dv/dt = k2 sign(e)', low=0.0,
                         high=1.0e6)
    st_integrator_limit: float = param(
        0.5, '', 'assumed (a few times f(d_z) and the feed-forward error)',
        'bound of |v|, the super-twisting integrator (units of nu)', low=0.0, high=10.0)
    st_error_band: float = param(
        1.5e-4, 'm', 'assumed (dead-zone handling, docs/controllers.md)',
        'the super-twisting integrator holds while |e| <= this band: the dead zone makes the '
        'valve unable to produce flows below f(d_z), so exact convergence would be a limit '
        'cycle across the dead zone', low=0.0, high=0.01)
    st_discretization: str = param(
        'implicit', '-', 'Brogliato, Polyakov, Efimov, IEEE TAC 65(8), 2020',
        'implicit: implicit Euler step (finite-time convergence of the discrete nominal '
        'loop); semi_implicit: implicit square-root term, explicit integrator; explicit: '
        'forward Euler (for comparison)',
        choices=ST_DISCRETIZATIONS)
    deadzone: str = dz.mode_param('keep condition (33) with')
    deadzone_margin: float = param(
        0.1, '', 'assumed (docs/controllers.md, adaptive dead zone)',
        'adaptive: the switching gain in use is max(ks, (1 + margin) max(|f(dz+^)|, '
        '|f(dz-^)|)), condition (33) on the estimates', low=0.0, high=10.0)
    velocity_filter_time: float = param(
        0.01, 's', 'assumed (as the linear cascade)',
        'adaptive: time constant of the filtered derivative of the position that tells the '
        'estimator whether the load moves', low=0.0, high=10.0)
    deadzone_adaptation_rate: float = dz.rate_param()
    deadzone_hold_time: float = dz.hold_param()
    deadzone_still_speed: float = dz.still_param()
    deadzone_move_speed: float = dz.move_param()
    deadzone_max: float = dz.max_param()

    def validate(self, prefix: str) -> None:
        """Check the areas and, with ``deadzone: adaptive``, the estimator's bounds."""
        if self.area_rod >= self.area_bottom:
            raise ParameterError(f'parameter {prefix}area_rod = {self.area_rod!r} must be '
                                 f'smaller than {prefix}area_bottom = {self.area_bottom!r}')
        if self.deadzone == 'adaptive' and self.variant == 'super_twisting':
            raise ParameterError(f'parameter {prefix}deadzone = adaptive applies to the '
                                 'variants with a switching gain ks (classic, feedforward, '
                                 f'sigmoid), not {prefix}variant = super_twisting')
        dz.check_bounds(prefix, self.deadzone, self.deadzone_pos, self.deadzone_neg,
                        self.deadzone_max, self.command_limit)

    def orifice_gains(self) -> tuple[float, float, float, float]:
        """lambda1+, lambda1-, lambda2+, lambda2- of eqs (17)-(18) [m^3/s per sqrt(Pa)]."""
        return tuple(orifice_gain(k, self.orifice_diameter, self.density)
                     for k in (self.k1_pos, self.k1_neg, self.k2_pos, self.k2_neg))


def pack(params: SmcParams, control_period: float) -> np.ndarray:
    """Parameter vector of :func:`smc_law` for control period ``control_period`` [s]."""
    if not control_period > 0.0:
        raise ValueError(f'control period {control_period!r} must be positive [s]')
    p = np.zeros(PARAM_SIZE)
    p[P_VARIANT] = VARIANTS.index(params.variant)
    p[P_H_EXACT] = 1.0 if params.h_ratio == 'exact' else 0.0
    p[P_KP] = params.kp
    p[P_KS] = params.ks
    p[P_EPS] = params.epsilon
    p[P_TAU_FF] = params.feedforward_filter_time
    p[P_A1] = params.area_bottom
    p[P_A2] = params.area_rod
    p[P_L1P], p[P_L1N], p[P_L2P], p[P_L2N] = params.orifice_gains()
    p[P_TANK] = params.tank_pressure
    p[P_DP_MIN] = params.min_pressure_drop
    p[P_STROKE] = params.stroke
    p[P_V10] = params.dead_volume_bottom
    p[P_V20] = params.dead_volume_rod
    p[P_U_MAX] = params.command_limit
    p[P_PERIOD] = control_period
    p[P_ST_K1] = params.st_k1
    p[P_ST_K2] = params.st_k2
    p[P_ST_VMAX] = params.st_integrator_limit
    p[P_ST_SCHEME] = ST_DISCRETIZATIONS.index(params.st_discretization)
    p[P_ST_BAND] = params.st_error_band
    p[P_DZ_POS] = params.deadzone_pos
    p[P_DZ_NEG] = params.deadzone_neg
    p[P_DZ_ADAPT] = 1.0 if params.deadzone == 'adaptive' else 0.0
    p[P_DZ_RATE] = params.deadzone_adaptation_rate
    p[P_DZ_HOLD] = params.deadzone_hold_time
    p[P_DZ_STILL] = params.deadzone_still_speed
    p[P_DZ_MOVE] = params.deadzone_move_speed
    p[P_DZ_MAX] = params.deadzone_max
    p[P_DZ_MARGIN] = params.deadzone_margin
    p[P_TAU_V] = params.velocity_filter_time
    return p


@njit
def sigmoid(x: float, epsilon: float) -> float:
    """sig(x) = -1 + 2 / (1 + exp(-epsilon x)) of eq (34), computed as tanh(epsilon x / 2)."""
    return math.tanh(0.5 * epsilon * x)


@njit
def sign(x: float) -> float:
    """Return the sign of ``x``: 1, -1, or 0 at x = 0."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit
def phi_terms(p, direction: float, p1: float, p2: float, pump: float):
    """Phi1 and Phi2 of eqs (15)-(16) for the branch S(direction) [m^3/s per unit nu].

    Pressure drops are floored at p[P_DP_MIN] (never zero, never negative).
    """
    pt = p[P_TANK]
    dmin = p[P_DP_MIN]
    if direction >= 0.0:
        phi1 = p[P_L1P] * math.sqrt(max(pump - p1, dmin))
        phi2 = p[P_L2P] * math.sqrt(max(p2 - pt, dmin))
    else:
        phi1 = p[P_L1N] * math.sqrt(max(p1 - pt, dmin))
        phi2 = p[P_L2N] * math.sqrt(max(pump - p2, dmin))
    return phi1, phi2


@njit
def h_ratio(p, x: float, direction: float, p1: float, p2: float, pump: float) -> float:
    """Feed-forward ratio H0/H1 [s/m]: A1/Phi1 (eq 40) or the exact eq (21)."""
    phi1, phi2 = phi_terms(p, direction, p1, p2, pump)
    a1 = p[P_A1]
    if p[P_H_EXACT] == 0.0:
        return a1 / phi1
    a2 = p[P_A2]
    v1 = max(p[P_V10] + a1 * x, 0.01 * p[P_V10])
    v2 = max(p[P_V20] + a2 * (p[P_STROKE] - x), 0.01 * p[P_V20])
    h0 = a1 * a1 / v1 + a2 * a2 / v2
    h1 = a1 * phi1 / v1 + a2 * phi2 / v2
    return h0 / h1


@njit
def super_twisting_step(sigma: float, v: float, k1: float, k2: float, h: float,
                        scheme: int):
    """One step of the super-twisting law u = k1 |sigma|^(1/2) sign(sigma) + v, v' = k2 sign.

    For the nominal loop sigma' = -u (u reduces sigma), sampled with period h.

    * implicit (Brogliato, Polyakov, Efimov, IEEE TAC 65(8), 2020): u_k is the value at the
      *next* state, u_k = k1 |sigma_{k+1}|^(1/2) sign(sigma_{k+1}) + v_{k+1},
      v_{k+1} = v_k + h k2 Sign(sigma_{k+1}), sigma_{k+1} = sigma_k - h u_k, with Sign the
      set-valued sign. In closed form, with w = sigma_k - h v_k: if |w| <= h^2 k2 then
      sigma_{k+1} = 0 and u_k = v_{k+1} = sigma_k / h; else sigma_{k+1} = sign(w) r^2 with
      r = (-h k1 + sqrt(h^2 k1^2 + 4 (|w| - h^2 k2))) / 2. The nominal discrete loop reaches
      sigma = 0 in finite time and stays there (no numerical chattering), for any h > 0.
      Under a disturbance d (sigma' = -u + d) the fixed point is sigma = h d: the prediction
      sigma_k - h u_k ignores d.
    * semi_implicit: the square-root term implicit with v_k as the disturbance estimate,
      sigma^ = sigma_k - h k1 |sigma^|^(1/2) sign(sigma^), u_k = k1 |sigma^|^(1/2)
      sign(sigma^) + v_k, and the integrator explicit on sigma^, v_{k+1} = v_k + h k2
      sign(sigma^). No bias under a constant d (v -> d), v chatters by h k2 per sample, and
      the infinite gain of |sigma|^(1/2) at 0 is gone (the forward-Euler chattering of the
      square-root term is what makes explicit super-twisting chatter at large k1).
    * explicit: forward Euler, u_k = k1 |sigma_k|^(1/2) sign(sigma_k) + v_k,
      v_{k+1} = v_k + h k2 sign(sigma_k) (chatters at the sampling rate on the surface).

    Args:
        sigma: Sliding variable sigma_k.
        v: Integrator v_k.
        k1: Gain of the square-root term (units of u per sigma^(1/2)).
        k2: Gain of the integrator (units of u per second).
        h: Sampling period [s].
        scheme: Index in ST_DISCRETIZATIONS: 0 explicit, 1 implicit, 2 semi-implicit.

    Returns:
        (u_k, v_{k+1}).
    """
    if scheme == 0:
        sg = sign(sigma)
        return k1 * math.sqrt(abs(sigma)) * sg + v, v + h * k2 * sg
    if scheme == 2:
        sg = sign(sigma)
        r = 0.5 * (-h * k1 + math.sqrt(h * h * k1 * k1 + 4.0 * abs(sigma)))
        return k1 * r * sg + v, v + h * k2 * sg
    w = sigma - h * v
    band = h * h * k2
    if abs(w) <= band:
        u = sigma / h
        return u, u
    sg = sign(w)
    a = abs(w) - band
    r = 0.5 * (-h * k1 + math.sqrt(h * h * k1 * k1 + 4.0 * a))
    v_next = v + h * k2 * sg
    return k1 * r * sg + v_next, v_next


@njit
def smc_law(p, s, t, meas, ref_pos, ref_vel):
    """Sliding-mode law (37), (39), (29)+(34) or super-twisting, mapped to the valve by Psi.

    Args:
        p: Parameter vector (see :func:`pack`).
        s: State vector (fault, init, r_prev, v_ff, st_v, st_dir).
        t: Time of the sample [s]: the feed-forward's derivative, the dead-zone estimator
            and the super-twisting step use the interval since the previous sample
            (:func:`~hydroservo_ros.control.filters.sample_interval`).
        meas: (position [m], P1, P2, pump [Pa], load force [N]).
        ref_pos: Reference position x^0 [m].
        ref_vel: Reference velocity [m/s] (unused: the feed-forward differentiates x^0).

    Returns:
        Valve command x_v in [-u_max, u_max].
    """
    x = meas[0]
    if s[S_INIT] == 0.0:
        s[S_T_PREV] = t - p[P_PERIOD]
        s[S_R_PREV] = ref_pos
        s[S_V_FF] = 0.0
        s[S_ST_V] = 0.0
        s[S_ST_DIR] = 1.0
        s[S_X_PREV] = x
        s[S_V_HAT] = 0.0
        if s[S_DZ_KNOWN] == 0.0:   # else: estimates kept across a reset (keep_deadzone)
            s[S_DZ_POS] = p[P_DZ_POS]
            s[S_DZ_NEG] = p[P_DZ_NEG]
            s[S_DZ_KNOWN] = 1.0
        s[S_DZ_TIMER] = 0.0
        s[S_INIT] = 1.0
    period = sample_interval(s, S_T_PREV, t, p[P_PERIOD])
    v_ff = derivative_step(s[S_V_FF], s[S_R_PREV], ref_pos, p[P_TAU_FF], period)
    s[S_V_FF] = v_ff
    s[S_R_PREV] = ref_pos
    e = ref_pos - x
    variant = p[P_VARIANT]
    u_max = p[P_U_MAX]
    if variant == SUPER_TWISTING:
        return _super_twisting(p, s, x, e, v_ff, meas, u_max, period)
    if variant == SIGMOID:
        switch = sigmoid(e, p[P_EPS])
    else:
        switch = sign(e)
    adaptive = p[P_DZ_ADAPT] != 0.0
    ks = p[P_KS]
    if adaptive:
        # Condition (33) on the estimates: ks > max |f(dz^)|, with a margin.
        edge = max(opening(s[S_DZ_POS]), opening(s[S_DZ_NEG]))
        ks = max(ks, (1.0 + p[P_DZ_MARGIN]) * edge)
    nu = p[P_KP] * e + ks * switch
    if variant != CLASSIC:
        nu += h_ratio(p, x, v_ff, meas[1], meas[2], meas[3]) * v_ff
    cmd = min(max(psi(nu), -u_max), u_max)
    if adaptive:
        v_hat = derivative_step(s[S_V_HAT], s[S_X_PREV], x, p[P_TAU_V], period)
        s[S_V_HAT] = v_hat
        s[S_X_PREV] = x
        track_edges(s, S_DZ_POS, S_DZ_NEG, S_DZ_TIMER, cmd, v_hat, p[P_DZ_RATE], p[P_DZ_HOLD],
                    p[P_DZ_STILL], p[P_DZ_MOVE], p[P_DZ_MAX], period)
    return cmd


@njit
def _super_twisting(p, s, x, e, v_ff, meas, u_max, period):
    """Super-twisting law: nu = kp e + u_st + (H0/H1) v_ff, u_st on sigma = (H0/H1) e.

    With the feed-forward, e' = -(H1/H0) (kp e + u_st) + (H1/H0) w (eq 26), so in
    sigma = (H0/H1) e the loop is sigma' = -u_st + w - kp e as the super-twisting step
    assumes; k1 |e|^(1/2) = k1 (H1/H0)^(1/2) |sigma|^(1/2). Anti-windup: v is held when the
    command is saturated and the step would push it further, and clamped to the limit.
    ``period`` is the interval since the previous sample [s].
    """
    ff_ratio = h_ratio(p, x, v_ff, meas[1], meas[2], meas[3])
    st_ratio = h_ratio(p, x, s[S_ST_DIR], meas[1], meas[2], meas[3])
    sigma = st_ratio * e
    v = s[S_ST_V]
    # Dead-zone handling: the integrator holds inside the error band (no limit cycle).
    k2 = p[P_ST_K2] if abs(e) > p[P_ST_BAND] else 0.0
    u_st, v_next = super_twisting_step(sigma, v, p[P_ST_K1] / math.sqrt(st_ratio), k2,
                                       period, int(p[P_ST_SCHEME]))
    nu = p[P_KP] * e + u_st + ff_ratio * v_ff
    cmd = psi(nu)
    if (cmd >= u_max and v_next > v) or (cmd <= -u_max and v_next < v):
        u_st -= v_next - v   # conditional integration: v frozen at saturation
        nu -= v_next - v
        v_next = v
    vmax = p[P_ST_VMAX]
    s[S_ST_V] = min(max(v_next, -vmax), vmax)
    s[S_ST_DIR] = 1.0 if nu >= 0.0 else -1.0
    return min(max(psi(nu), -u_max), u_max)


class SmcController(KernelController):
    """Sliding-mode controller of paper section 4 as a compiled controller.

    Args:
        params: Variant, gains and plant knowledge.
        control_period: Control period T [s] of the feed-forward's backward-Euler derivative.
    """

    kind = K.SMC
    name = 'smc'
    keep_deadzone = False

    def __init__(self, params: SmcParams = SmcParams(), control_period: float = 1e-3) -> None:
        self.config = params
        self.control_period = control_period
        self.name = CATALOG_NAMES[params.variant]
        if params.deadzone == 'adaptive':
            self.name += ADAPTIVE_SUFFIX
        super().__init__(pack(params, control_period), STATE_SIZE)

    def reset(self) -> None:
        """Clear filters, integrator and the fault (the estimates too unless keep_deadzone)."""
        known = self.state[[S_DZ_POS, S_DZ_NEG, S_DZ_KNOWN]].copy()
        super().reset()
        if self.keep_deadzone and self.config.deadzone == 'adaptive':
            self.state[[S_DZ_POS, S_DZ_NEG, S_DZ_KNOWN]] = known

    def switching_gain(self) -> float:
        """Return the ks in use: the configured one, or (adaptive) the (33) bound if larger."""
        if self.config.deadzone != 'adaptive':
            return self.config.ks
        pos, neg = self.deadzone_estimates()
        return max(self.config.ks, (1.0 + self.config.deadzone_margin)
                   * max(opening(pos), opening(neg)))

    def deadzone_estimates(self) -> tuple[float, float]:
        """Return (dz+^, dz-^) in use (the configured ones until the first sample)."""
        if self.config.deadzone != 'adaptive' or self.state[S_DZ_KNOWN] == 0.0:
            return self.config.deadzone_pos, self.config.deadzone_neg
        return float(self.state[S_DZ_POS]), float(self.state[S_DZ_NEG])

    def diagnostic_values(self) -> dict[str, str]:
        """Dead-zone estimates and the switching gain in use (for /diagnostics)."""
        pos, neg = self.deadzone_estimates()
        return {'deadzone_mode': self.config.deadzone, 'deadzone_pos_estimate': f'{pos:.6g}',
                'deadzone_neg_estimate': f'{neg:.6g}',
                'switching_gain': f'{self.switching_gain():.6g}'}
