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

"""P-PI cascade position controller with dead-zone compensation (paper section 3.2, Figure 1).

Block scheme, one control period T (every transfer function discretized by backward Euler,
see :mod:`hydroservo_ros.control.filters`):

1. Velocity feed-forward: filtered derivative of the reference position,
   v_ff = s / (tau_ff s + 1) x^0 (the derivative block at the top left of Figure 1).
2. Velocity estimate: filtered derivative of the measured position,
   v_hat = s / (tau_v s + 1) x_p (there is no velocity sensor).
3. Outer P position loop: v^0 = kp e + ff_gain v_ff, with e = x^0 - x_p (eq 20).
4. Inner PI velocity loop, kv (1 + 1 / (Ti s)) on e_v = v^0 - v_hat, with anti-windup by
   conditional integration (clamping): the integrator is frozen while the PI output is
   saturated and the error would drive it further into saturation: it stops growing (after
   at most the one step that reaches the limit) and the output leaves saturation as soon as
   the error reverses.
5. First saturation (the PI's, the one anti-windup acts on): u in [u_lo, u_hi] with
   u_hi = u_max - d_z+^ and u_lo = -u_max - d_z-^, so that after the compensation the
   command still lies in [-u_max, u_max]. Saturating u at +-1 instead would let the
   integrator wind up in the band where only the second saturation is active.
6. Dead-zone compensation, eq (9): command = u + sig(u),
   sig(u) = d_z-^ + (d_z+^ - d_z-^) / (1 + exp(-eta u)), with the controller's estimates
   d_z+^, d_z-^ of the valve's dead zone: the configured ones, or (``deadzone: adaptive``)
   estimates tracked on line from the command and the velocity estimate
   (:mod:`hydroservo_ros.control.deadzone`), used from the next sample on.
7. Second saturation: the command is clipped to [-u_max, u_max] (u_max = 1, the admissible
   PWM range; only rounding can reach it after step 5).

Gains of eq (36): kp = 1 1/s, kv = 0.108 per m/s, T = 0.002 s read as the integral time Ti of
the PI kv (1 + 1/(Ti s)), eta = 50. Filters are initialised from the first sample, so a run
starts without a derivative kick.
"""

from __future__ import annotations

from dataclasses import dataclass

from hydroservo_ros.control import deadzone as dz
from hydroservo_ros.control import kinds as K
from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.deadzone import track_edges
from hydroservo_ros.control.filters import derivative_step, logistic, sample_interval
from hydroservo_ros.model._jit import njit
from hydroservo_ros.params import param, ParameterError
import numpy as np

NODE_NAME = 'linear_controller'


# Parameter vector of the law.
(P_KP, P_KV, P_TI, P_ETA, P_TAU_V, P_TAU_FF, P_FF_GAIN, P_DZ_POS, P_DZ_NEG, P_U_MAX,
 P_PERIOD, P_DZ_ADAPT, P_DZ_RATE, P_DZ_HOLD, P_DZ_STILL, P_DZ_MOVE, P_DZ_MAX) = range(17)
PARAM_SIZE = 17

# State vector of the law (S_FAULT is kinds.FAULT). S_DZ_POS/S_DZ_NEG: the dead-zone
# estimates the compensation uses (the configured ones unless deadzone = adaptive).
# S_T_PREV: time of the previous sample [s] (filters.sample_interval).
(S_FAULT, S_INIT, S_X_PREV, S_V_HAT, S_R_PREV, S_V_FF, S_INTEGRATOR, S_DZ_POS,
 S_DZ_NEG, S_DZ_TIMER, S_DZ_KNOWN, S_T_PREV) = range(12)
STATE_SIZE = 12


@dataclass(frozen=True)
class LinearParams:
    """Gains and open constants of the P-PI cascade (paper eq 36, Figure 1)."""

    kp: float = param(1.0, '1/s', 'paper eq (36)',
                      'outer P gain: velocity reference per metre of position error',
                      low=0.0, high=1.0e3)
    kv: float = param(0.108, 's/m', 'paper eq (36)',
                      'inner PI proportional gain: valve command per m/s of velocity error',
                      low=0.0, high=1.0e3)
    integral_time: float = param(
        0.002, 's', 'paper eq (36), T read as the integral time',
        'integral time Ti of the inner PI kv (1 + 1/(Ti s))', low=1.0e-5, high=1.0e3)
    eta: float = param(50.0, '', 'paper eqs (9), (36)',
                       'slope of the dead-zone compensation sig(u) of eq (9)',
                       low=0.0, high=1.0e5)
    velocity_filter_time: float = param(
        0.01, 's', 'assumed (open constant of Figure 1)',
        'time constant of the filtered derivative that estimates the velocity from the '
        'measured position', low=0.0, high=10.0)
    feedforward_filter_time: float = param(
        0.05, 's', 'assumed (open constant of Figure 1)',
        'time constant of the filtered derivative of the reference (velocity feed-forward)',
        low=0.0, high=10.0)
    feedforward_gain: float = param(1.0, '', 'assumed (1 = Figure 1)',
                                    'gain of the velocity feed-forward (0 switches it off)',
                                    low=0.0, high=2.0)
    deadzone_pos: float = param(0.23, '', 'nominal bench (config/bench.yaml)',
                                "compensator's estimate of the positive dead-zone edge d_z+",
                                low=0.0, high=0.9)
    deadzone_neg: float = param(-0.25, '', 'nominal bench (config/bench.yaml)',
                                "compensator's estimate of the negative dead-zone edge d_z-",
                                low=-0.9, high=0.0)
    command_limit: float = param(1.0, '', 'paper section 3.2 (admissible range [-1, 1])',
                                 'saturation of the valve command', low=0.1, high=1.0)
    deadzone: str = dz.mode_param('compensate')
    deadzone_adaptation_rate: float = dz.rate_param()
    deadzone_hold_time: float = dz.hold_param()
    deadzone_still_speed: float = dz.still_param()
    deadzone_move_speed: float = dz.move_param()
    deadzone_max: float = dz.max_param()

    def validate(self, prefix: str) -> None:
        """Check that the dead-zone estimate leaves room for the PI inside the limit."""
        if (self.deadzone_pos >= self.command_limit
                or -self.deadzone_neg >= self.command_limit):
            raise ParameterError(f'parameters {prefix}deadzone_pos/deadzone_neg = '
                                 f'{self.deadzone_pos!r}/{self.deadzone_neg!r} must lie inside '
                                 f'+-{prefix}command_limit = {self.command_limit!r}')
        dz.check_bounds(prefix, self.deadzone, self.deadzone_pos, self.deadzone_neg,
                        self.deadzone_max, self.command_limit)


def pack(params: LinearParams, control_period: float) -> np.ndarray:
    """Parameter vector of :func:`linear_law` for control period ``control_period`` [s]."""
    if not control_period > 0.0:
        raise ValueError(f'control period {control_period!r} must be positive [s]')
    p = np.zeros(PARAM_SIZE)
    p[P_KP] = params.kp
    p[P_KV] = params.kv
    p[P_TI] = params.integral_time
    p[P_ETA] = params.eta
    p[P_TAU_V] = params.velocity_filter_time
    p[P_TAU_FF] = params.feedforward_filter_time
    p[P_FF_GAIN] = params.feedforward_gain
    p[P_DZ_POS] = params.deadzone_pos
    p[P_DZ_NEG] = params.deadzone_neg
    p[P_U_MAX] = params.command_limit
    p[P_PERIOD] = control_period
    p[P_DZ_ADAPT] = 1.0 if params.deadzone == 'adaptive' else 0.0
    p[P_DZ_RATE] = params.deadzone_adaptation_rate
    p[P_DZ_HOLD] = params.deadzone_hold_time
    p[P_DZ_STILL] = params.deadzone_still_speed
    p[P_DZ_MOVE] = params.deadzone_move_speed
    p[P_DZ_MAX] = params.deadzone_max
    return p


@njit
def deadzone_compensation(u: float, dz_pos: float, dz_neg: float, eta: float) -> float:
    """sig(u) of eq (9): d_z- + (d_z+ - d_z-) / (1 + exp(-eta u)) (valve command units)."""
    return dz_neg + (dz_pos - dz_neg) * logistic(eta * u)


@njit
def pi_step(s, ev: float, kv: float, ki: float, lo: float, hi: float) -> float:
    """Return the PI output kv e + I with conditional-integration anti-windup.

    The integrator s[S_INTEGRATOR] integrates ki e unless the output, before this step's
    increment, is already saturated with e pushing it further out (then it is frozen).

    Args:
        s: Controller state vector (the integrator is s[S_INTEGRATOR]).
        ev: Velocity error e_v [m/s].
        kv: Proportional gain [s/m].
        ki: Integral gain per sample kv T / Ti [s/m].
        lo: Lower saturation of the output.
        hi: Upper saturation of the output.

    Returns:
        The saturated PI output u in [lo, hi].
    """
    integ = s[S_INTEGRATOR]
    u = kv * ev + integ
    # Integrate unless already saturated with the error pushing further out (frozen).
    if not ((u >= hi and ev > 0.0) or (u <= lo and ev < 0.0)):
        integ += ki * ev
        u = kv * ev + integ
        s[S_INTEGRATOR] = integ
    return min(max(u, lo), hi)


@njit
def linear_law(p, s, t, meas, ref_pos, ref_vel):
    """P-PI cascade of Figure 1 with feed-forward and dead-zone compensation eq (9).

    Args:
        p: Parameter vector (see :func:`pack`).
        s: State vector (fault, init, x_prev, v_hat, r_prev, v_ff, integrator, dz+^, dz-^,
            evidence timer).
        t: Time of the sample [s]: the law discretizes with the interval since the previous
            sample (:func:`~hydroservo_ros.control.filters.sample_interval`), the nominal
            period p[P_PERIOD] where it is that within rounding.
        meas: (position [m], P1, P2, pump [Pa], load force [N]).
        ref_pos: Reference position x^0 [m].
        ref_vel: Reference velocity [m/s] (unused: Figure 1 differentiates x^0).

    Returns:
        Valve command in [-u_max, u_max].
    """
    x = meas[0]
    if s[S_INIT] == 0.0:
        s[S_T_PREV] = t - p[P_PERIOD]
        s[S_X_PREV] = x
        s[S_R_PREV] = ref_pos
        s[S_V_HAT] = 0.0
        s[S_V_FF] = 0.0
        s[S_INTEGRATOR] = 0.0
        if s[S_DZ_KNOWN] == 0.0:   # else: estimates kept across a reset (keep_deadzone)
            s[S_DZ_POS] = p[P_DZ_POS]
            s[S_DZ_NEG] = p[P_DZ_NEG]
            s[S_DZ_KNOWN] = 1.0
        s[S_DZ_TIMER] = 0.0
        s[S_INIT] = 1.0
    period = sample_interval(s, S_T_PREV, t, p[P_PERIOD])
    v_hat = derivative_step(s[S_V_HAT], s[S_X_PREV], x, p[P_TAU_V], period)
    v_ff = derivative_step(s[S_V_FF], s[S_R_PREV], ref_pos, p[P_TAU_FF], period)
    s[S_V_HAT] = v_hat
    s[S_X_PREV] = x
    s[S_V_FF] = v_ff
    s[S_R_PREV] = ref_pos
    e = ref_pos - x
    ev = p[P_KP] * e + p[P_FF_GAIN] * v_ff - v_hat
    u_max = p[P_U_MAX]
    if p[P_DZ_ADAPT] == 0.0:   # fixed: the configured values (a runtime update applies now)
        s[S_DZ_POS] = p[P_DZ_POS]
        s[S_DZ_NEG] = p[P_DZ_NEG]
    dz_pos = s[S_DZ_POS]
    dz_neg = s[S_DZ_NEG]
    hi = u_max - dz_pos
    lo = -u_max - dz_neg
    ki = p[P_KV] * period / p[P_TI]
    u = pi_step(s, ev, p[P_KV], ki, lo, hi)
    cmd = min(max(u + deadzone_compensation(u, dz_pos, dz_neg, p[P_ETA]), -u_max), u_max)
    if p[P_DZ_ADAPT] != 0.0:
        track_edges(s, S_DZ_POS, S_DZ_NEG, S_DZ_TIMER, cmd, v_hat, p[P_DZ_RATE], p[P_DZ_HOLD],
                    p[P_DZ_STILL], p[P_DZ_MOVE], p[P_DZ_MAX], period)
    return cmd


class LinearController(KernelController):
    """P-PI cascade of paper section 3.2 as a compiled controller (dead zone fixed or adaptive).

    Args:
        params: Gains and open constants.
        control_period: Control period T [s] used by the backward-Euler discretization.

    Attributes:
        keep_deadzone: If true, ``reset()`` keeps the adapted dead-zone estimates (they describe
            the valve, not the loop's transient state); the nodes set it, so that a sensor
            glitch does not forget them. False by default: a reset run is reproducible.
    """

    keep_deadzone = False

    kind = K.LINEAR
    name = 'linear'

    def __init__(self, params: LinearParams = LinearParams(),
                 control_period: float = 1e-3) -> None:
        self.config = params
        self.control_period = control_period
        if params.deadzone == 'adaptive':
            self.name = 'linear_adaptive'
        super().__init__(pack(params, control_period), STATE_SIZE)

    def reset(self) -> None:
        """Clear integrators, filters and the fault (the estimates too unless keep_deadzone)."""
        known = self.state[[S_DZ_POS, S_DZ_NEG, S_DZ_KNOWN]].copy()
        super().reset()
        if self.keep_deadzone and self.config.deadzone == 'adaptive':
            self.state[[S_DZ_POS, S_DZ_NEG, S_DZ_KNOWN]] = known

    def diagnostic_values(self) -> dict[str, str]:
        """Dead-zone estimates in use (the configured ones until the first sample)."""
        if self.state[S_DZ_KNOWN] == 0.0:
            pos, neg = self.config.deadzone_pos, self.config.deadzone_neg
        else:
            pos, neg = self.state[S_DZ_POS], self.state[S_DZ_NEG]
        return {'deadzone_mode': self.config.deadzone, 'deadzone_pos_estimate': f'{pos:.6g}',
                'deadzone_neg_estimate': f'{neg:.6g}'}
