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

"""Fit the bench model to recorded bags: segment-wise output error with scipy least squares.

The model (eqs (1)-(3), :mod:`hydroservo_ros.model`) is simulated along the recorded valve
commands and compared with the recorded position and chamber pressures. An open-loop replay of
a whole recording drifts (the position integrates every flow error, and the recording was made
in closed loop, where the controller corrected what the replay cannot), so the recording is cut
into segments of ``horizon`` seconds and every segment starts from the measured state: position
and velocity from a local quadratic fit of the position, pressures from a local linear fit.
This is an output-error formulation with re-initialisation, chosen over multiple shooting
because three of the four states are measured: multiple shooting would add four unknown
initial states per segment (hundreds of unknowns for a minute of data) and continuity
constraints, to estimate states that are already known up to sensor noise; the one unmeasured
state (velocity) is fixed by the position within a few milliseconds. docs/identification.md
discusses the choice.

Parameters are fitted in normalised coordinates (value / start value, log factor for the
leakage), bounded by the allowed ranges of :mod:`hydroservo_ros.model.parameters`. The
covariance comes from the Jacobian at the optimum, inflated for the correlation of the
residuals in time; a parameter whose 95 % interval is too wide is reported as not identifiable,
kept at its start value, and the others are fitted again without it.

A recorded pump pressure is the replay's supply (:func:`supply_signal`), and the pump curve
of ``supply.model: pump_relief`` is fitted to it (:class:`PumpProblem`); the chamber pressure
sensor offsets are part of the replay (:func:`_replay`). :func:`judge` gives the verdict on
held-out recordings.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Any, Sequence

from hydroservo_ros.experiment.record import AxisRecord
from hydroservo_ros.identification.kernel import replay_segments
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.supply import delivered_flow, pump_curve
from hydroservo_ros.model.valve import clip_command, opening
from hydroservo_ros.params import spec_of
import numpy as np

#: The fitted output channels, in the column order of the simulated outputs.
CHANNELS = ('position', 'pressure_bottom', 'pressure_rod')
#: Their columns in an AxisRecord's measurement.
_MEAS_COLUMNS = (L.M_POSITION, L.M_P1, L.M_P2)
#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.959963984540054


@dataclass(frozen=True)
class FitParameter:
    """One parameter that ``identify`` can fit.

    Attributes:
        name: Name used by ``--fit``.
        paths: Dotted bench paths it sets ('{axis}' is the identified axis).
        log: Fitted as a log factor on the start values (all ``paths`` scale together).
        diff_step: Relative finite-difference step of the Jacobian.
        edge: The outputs jump where the parameter passes a recorded command (a dead-zone
            edge): the cost is a staircase, so the gradient fit is polished by a direct
            search (:func:`_polish`).
        abs_ci: Identified when the 95 % half-width is at most this (in the parameter's
            unit), for parameters whose true value may be zero (sensor offsets); 0: relative.
        unit: Unit shown in the report (default: the parameter spec's).
    """

    name: str
    paths: tuple[str, ...]
    log: bool = False
    diff_step: float = 1e-3
    edge: bool = False
    abs_ci: float = 0.0
    unit: str = ''


def _p(name: str, path: str, **kw: Any) -> FitParameter:
    return FitParameter(name, (path,), **kw)


#: Every parameter that can be fitted.
PARAMETERS: dict[str, FitParameter] = {p.name: p for p in (
    _p('k1_pos', '{axis}.valve.k1_pos'),
    _p('k1_neg', '{axis}.valve.k1_neg'),
    _p('k2_pos', '{axis}.valve.k2_pos'),
    _p('k2_neg', '{axis}.valve.k2_neg'),
    # The flows jump at the dead-zone edges: a step that moves the edge past a few recorded
    # commands sees the slope, a tiny one sees nothing.
    _p('deadzone_pos', '{axis}.valve.deadzone_pos', diff_step=1e-2, edge=True),
    _p('deadzone_neg', '{axis}.valve.deadzone_neg', diff_step=1e-2, edge=True),
    _p('coulomb', '{axis}.friction.coulomb'),
    _p('viscous', '{axis}.friction.viscous'),
    _p('zeta', '{axis}.friction.zeta'),
    FitParameter('leakage', tuple(f'{{axis}}.valve.c{i}' for i in range(1, 5)), log=True,
                 diff_step=1e-2),
    _p('bulk_modulus', 'fluid.bulk_modulus'),
    _p('mass', '{axis}.load.mass'),
    _p('dead_volume_bottom', '{axis}.cylinder.dead_volume_bottom'),
    _p('dead_volume_rod', '{axis}.cylinder.dead_volume_rod'),
    _p('supply_pressure', 'supply.supply_pressure'),
    _p('pump_flow', 'supply.pump_flow'),
    _p('relief_conductance', 'supply.relief_conductance'),
    _p('pump_leakage', 'supply.pump_leakage'),
    # Sensor offsets: determined when the 95 % interval is within +-5 kPa (0.05 bar), an
    # absolute limit, because their truth may well be zero.
    _p('offset_bottom', '{axis}.sensors.pressure_bottom.offset', diff_step=1e-2,
       abs_ci=5.0e3, unit='Pa'),
    _p('offset_rod', '{axis}.sensors.pressure_rod.offset', diff_step=1e-2, abs_ci=5.0e3,
       unit='Pa'),
)}

#: Groups of ``--fit`` (a group name expands to its parameters).
GROUPS: dict[str, tuple[str, ...]] = {
    'flow': ('k1_pos', 'k1_neg', 'k2_pos', 'k2_neg'),
    'deadzone': ('deadzone_pos', 'deadzone_neg'),
    'friction': ('coulomb', 'viscous'),
    'leakage': ('leakage',),
    'beta': ('bulk_modulus',),
    'mass': ('mass',),
    'zeta': ('zeta',),
    'volumes': ('dead_volume_bottom', 'dead_volume_rod'),
    'supply': ('supply_pressure',),
    'pump': ('pump_flow', 'relief_conductance', 'pump_leakage'),
    'offsets': ('offset_bottom', 'offset_rod'),
}
#: Parameters of the supply, which a recorded /pump/pressure replaces in the replay.
SUPPLY_PARAMETERS = ('supply_pressure', *GROUPS['pump'])

#: What ``identify`` fits unless told otherwise.
DEFAULT_FIT = ('flow', 'deadzone', 'friction', 'leakage', 'beta', 'mass')


def resolve_fit(items: str | Sequence[str]) -> tuple[str, ...]:
    """Expand a ``--fit`` list (groups and parameter names, comma separated) to parameters.

    Raises:
        ValueError: for an unknown name (the message lists the known ones).
    """
    if isinstance(items, str):
        items = [s.strip() for s in items.split(',') if s.strip()]
    out: list[str] = []
    for item in items:
        names = GROUPS.get(item, (item,))
        for name in names:
            if name not in PARAMETERS:
                raise ValueError(f'unknown --fit item {item!r}; groups: {", ".join(GROUPS)}; '
                                 f'parameters: {", ".join(PARAMETERS)}')
            if name not in out:
                out.append(name)
    if not out:
        raise ValueError('--fit names no parameter')
    return tuple(out)


def _get(obj: Any, path: str) -> Any:
    for part in path.split('.'):
        obj = getattr(obj, part)
    return obj


def _set(obj: Any, parts: Sequence[str], value: Any) -> Any:
    if len(parts) == 1:
        return dataclasses.replace(obj, **{parts[0]: value})
    return dataclasses.replace(obj, **{parts[0]: _set(getattr(obj, parts[0]), parts[1:], value)})


def _spec(bench: BenchParams, path: str):
    parent, _, leaf = path.rpartition('.')
    return spec_of(type(_get(bench, parent)), leaf)


@dataclass
class _Coordinate:
    """Map between a parameter's normalised coordinate z and its bench values."""

    param: FitParameter
    paths: tuple[str, ...]
    start: np.ndarray  # start values per path
    scale: float
    z0: float
    lower: float
    upper: float
    unit: str

    @classmethod
    def build(cls, param: FitParameter, bench: BenchParams, axis: str) -> '_Coordinate':
        paths = tuple(p.format(axis=axis) for p in param.paths)
        start = np.array([float(_get(bench, p)) for p in paths])
        specs = [_spec(bench, p) for p in paths]
        if param.log:
            base = np.where(start > 0.0, start, 1e-13)
            highs = [s.high / b for s, b in zip(specs, base) if s.high is not None]
            lower, upper = math.log(1e-3), math.log(min(highs) if highs else 1e3)
            return cls(param, paths, base, 1.0, math.log(start[0] / base[0])
                       if start[0] > 0.0 else 0.0, lower, upper, 'x start')
        spec = specs[0]
        value = start[0]
        span = (spec.high - spec.low) if spec.high is not None and spec.low is not None else 1.0
        scale = value if value != 0.0 else 1e-3 * span
        low = -math.inf if spec.low is None else spec.low
        high = math.inf if spec.high is None else spec.high
        if paths[0].rpartition('.')[2].startswith('deadzone_'):
            # ValveParams.validate: the dead zone lies inside +-xv_max.
            edge = float(_get(bench, paths[0].rpartition('.')[0]).xv_max) - 1e-3
            low, high = max(low, -edge), min(high, edge)
        lo, hi = low / scale, high / scale
        lower, upper = min(lo, hi), max(lo, hi)
        return cls(param, paths, start, scale, value / scale, lower, upper,
                   param.unit or spec.unit)

    def values(self, z: float) -> np.ndarray:
        """Return the bench value of every path at coordinate ``z``."""
        if self.param.log:
            return self.start * math.exp(z)
        return np.array([self.scale * z])

    def report_value(self, z: float) -> float:
        """Return the reported estimate: the leakage factor, else the parameter value."""
        return math.exp(z) if self.param.log else self.scale * z


@dataclass
class Recording:
    """The fitted signals of one axis of one bag.

    Attributes:
        name: Where it came from (the bag path).
        t: Sample times [s].
        command: Valve command held from each sample to the next.
        y: Measured (position [m], P1 [Pa], P2 [Pa]), shape (n, 3).
        supply: Measured pump pressure (/pump/pressure) [Pa], or None without the sensor.
    """

    name: str
    t: np.ndarray
    command: np.ndarray
    y: np.ndarray
    supply: np.ndarray | None = None

    @classmethod
    def from_axis_record(cls, rec: AxisRecord, name: str = '') -> 'Recording':
        """Take position, chamber pressures and command of one axis of a read bag.

        Raises:
            ValueError: fewer than 50 samples with every channel present.
        """
        y = np.asarray(rec.measurement, dtype=float)[:, _MEAS_COLUMNS]
        ok = np.isfinite(y).all(axis=1) & np.isfinite(rec.command)
        if ok.sum() < 50:
            raise ValueError(f'{name or rec.name}: fewer than 50 samples with position, both '
                             'chamber pressures and the valve command')
        first = int(np.argmax(ok))
        pump = np.asarray(rec.measurement, dtype=float)[first:, L.M_PUMP]
        supply = None
        if np.isfinite(pump).mean() > 0.9:  # hold the last reading over gaps
            last = np.maximum.accumulate(np.where(np.isfinite(pump), np.arange(pump.size), 0))
            supply = pump[last]
            supply[~np.isfinite(supply)] = supply[np.isfinite(supply)][0]
        return cls(name or rec.name, np.asarray(rec.t, dtype=float)[first:],
                   np.asarray(rec.command, dtype=float)[first:], y[first:], supply)

    def keep(self, mask: np.ndarray) -> 'Recording':
        """Return the samples of ``mask``."""
        return Recording(self.name, self.t[mask], self.command[mask], self.y[mask],
                         None if self.supply is None else self.supply[mask])

    def without_supply(self) -> 'Recording':
        """Return the recording as a rig without a pump sensor would give it."""
        return dataclasses.replace(self, supply=None)

    def valid(self) -> np.ndarray:
        """Return the mask of samples with every channel present."""
        return np.isfinite(self.y).all(axis=1) & np.isfinite(self.command)


@dataclass
class _Segments:
    starts: np.ndarray
    ends: np.ndarray
    init: np.ndarray
    dt: np.ndarray
    mask: np.ndarray  # samples compared (inside a segment, after its first)


def _local_fit(t: np.ndarray, y: np.ndarray, k: int, lo: int, hi: int, half: int,
               degree: int) -> tuple[float, float]:
    """Value and slope at t[k] of a polynomial fitted to y over k +- half (within lo..hi)."""
    a, b = max(lo, k - half), min(hi, k + half + 1)
    if b - a <= degree:
        return float(y[k]), 0.0
    c = np.polyfit(t[a:b] - t[k], y[a:b], degree)
    return float(c[-1]), float(c[-2])


def _segments(rec: Recording, horizon: float) -> _Segments:
    t, n = rec.t, rec.t.size
    dt = np.diff(t)
    typical = float(np.median(dt)) if dt.size else 1e-3
    ok = rec.valid()
    # Runs of valid samples without gaps, cut into pieces of `horizon` seconds.
    breaks = np.zeros(n, dtype=bool)
    breaks[1:] = dt > 3.0 * typical
    starts, ends = [], []
    k = 0
    while k < n:
        if not ok[k]:
            k += 1
            continue
        j = k + 1
        while j < n and ok[j] and not breaks[j] and t[j] - t[k] < horizon - 0.5 * typical:
            j += 1
        if j - k >= 3:
            starts.append(k)
            ends.append(j)
        k = j
    init = np.empty((len(starts), 4))
    half_x = max(3, int(round(0.01 / typical)))  # 10 ms for position and velocity
    half_p = max(1, int(round(0.002 / typical)))  # 2 ms for the pressures
    run_lo = np.zeros(n, dtype=int)
    run_hi = np.zeros(n, dtype=int)
    lo = 0
    for i in range(n):  # bounds of the gap-free valid run of each sample, for the local fits
        if i == 0 or breaks[i] or not ok[i] or not ok[i - 1]:
            lo = i
        run_lo[i] = lo
    hi = n
    for i in range(n - 1, -1, -1):
        if i == n - 1 or breaks[i + 1] or not ok[i] or not ok[i + 1]:
            hi = i + 1
        run_hi[i] = hi
    for j, s in enumerate(starts):
        x0, v0 = _local_fit(t, rec.y[:, 0], s, run_lo[s], run_hi[s], half_x, 2)
        p1, _ = _local_fit(t, rec.y[:, 1], s, run_lo[s], run_hi[s], half_p, 1)
        p2, _ = _local_fit(t, rec.y[:, 2], s, run_lo[s], run_hi[s], half_p, 1)
        init[j] = (x0, v0, p1, p2)
    mask = np.zeros(n, dtype=bool)
    for s, e in zip(starts, ends):
        mask[s + 1:e] = True
    dt_full = np.append(dt, typical)
    return _Segments(np.asarray(starts, dtype=np.int64), np.asarray(ends, dtype=np.int64),
                     init, dt_full, mask)


def supply_signal(rec: Recording, bench: BenchParams) -> np.ndarray:
    """Return P_s per period for the replay: the recorded pump pressure, or empty.

    The reading less the bench's pump sensor offset, averaged over the period's two ends
    (samples k and k + 1 for the period from sample k to k + 1: the mean of a signal that is
    linear over the period, with no phase lag), and held over the period like the command.
    Empty without a pump sensor: the replay then uses the bench's supply model.
    """
    if rec.supply is None:
        return np.empty(0)
    y = rec.supply - bench.pump_sensor.offset
    return 0.5 * (y + np.append(y[1:], y[-1]))


def _pressure_offsets(bench: BenchParams, axis: str) -> np.ndarray:
    s = bench.axis(axis).sensors
    return np.array([0.0, s.pressure_bottom.offset, s.pressure_rod.offset])


def _replay(bench: BenchParams, axis: str, rec: Recording, seg: _Segments,
            supply: np.ndarray) -> np.ndarray:
    """Replay the segments on ``bench``, with its pressure sensor offsets.

    The offsets are removed from the measured start states and added to the simulated
    pressures, as the rig's transducers read them.
    """
    offsets = _pressure_offsets(bench, axis)
    init = seg.init
    if offsets.any():
        init = init.copy()
        init[:, 2:] -= offsets[1:]
    out = np.full((rec.t.size, 3), np.nan)
    replay_segments(L.pack_axis(bench, axis), seg.dt, np.ascontiguousarray(rec.command),
                    supply, init, seg.starts, seg.ends, bench.simulation.max_step, out)
    return out + offsets if offsets.any() else out


def simulate(bench: BenchParams, axis: str, rec: Recording, horizon: float) -> tuple[
        np.ndarray, np.ndarray]:
    """Replay ``rec`` on ``bench``, re-initialised from the measurements every ``horizon`` s.

    ``horizon = inf`` replays the whole recording from its first sample (free run). A recorded
    pump pressure is the supply (:func:`supply_signal`); the bench's pressure sensor offsets
    are applied.

    Returns:
        (simulated outputs (n, 3) with NaN outside the segments, mask of compared samples).
    """
    seg = _segments(rec, horizon)
    return _replay(bench, axis, rec, seg, supply_signal(rec, bench)), seg.mask


def nrmse(sim: np.ndarray, meas: np.ndarray) -> float:
    """Return the normalised error RMS(sim - meas) / std(meas) (as MATLAB's ``compare``)."""
    spread = float(np.std(meas))
    if not math.isfinite(spread) or spread == 0.0:
        return math.nan
    return float(np.sqrt(np.mean((sim - meas) ** 2)) / spread)


def score(bench: BenchParams, axis: str, rec: Recording, horizon: float) -> dict[str, float]:
    """Return the NRMSE of each channel of ``rec`` replayed on ``bench`` (:func:`simulate`)."""
    sim, mask = simulate(bench, axis, rec, horizon)
    return {ch: nrmse(sim[mask, i], rec.y[mask, i]) for i, ch in enumerate(CHANNELS)}


class Problem:
    """The least-squares problem: residuals of every recording as a function of z.

    Args:
        bench: Start bench (the values not fitted, and the start of the fitted ones).
        axis: Identified axis.
        recordings: Fitted recordings.
        names: Fitted parameters (:data:`PARAMETERS` keys).
        horizon: Segment length [s].
    """

    def __init__(self, bench: BenchParams, axis: str, recordings: Sequence[Recording],
                 names: Sequence[str], horizon: float) -> None:
        self.bench, self.axis, self.horizon = bench, axis, horizon
        self.names = tuple(names)
        self.coords = [_Coordinate.build(PARAMETERS[n], bench, axis) for n in self.names]
        self.recordings = list(recordings)
        self.segments = [_segments(r, horizon) for r in self.recordings]
        self.supplies = [supply_signal(r, bench) for r in self.recordings]
        pooled = np.concatenate([r.y[s.mask] for r, s in zip(self.recordings, self.segments)])
        self.scales = np.maximum(np.std(pooled, axis=0), (1e-4, 1e3, 1e3))
        self.size = int(sum(s.mask.sum() for s in self.segments)) * 3
        self.evaluations = 0

    #: Residual channels per sample.
    channels = len(CHANNELS)

    @property
    def z0(self) -> np.ndarray:
        """Return the coordinates of the start bench."""
        return np.array([c.z0 for c in self.coords])

    @property
    def n_rec(self) -> list[int]:
        """Return the compared samples per recording."""
        return [int(s.mask.sum()) for s in self.segments]

    def bench_at(self, z: Sequence[float]) -> BenchParams:
        """Return the start bench with the fitted parameters set to coordinates ``z``."""
        bench = self.bench
        for c, zi in zip(self.coords, z):
            for path, value in zip(c.paths, c.values(float(zi))):
                bench = _set(bench, path.split('.'), float(value))
        return bench

    def outputs(self, bench: BenchParams) -> list[np.ndarray]:
        """Return the simulated outputs of every recording on ``bench``."""
        return [_replay(bench, self.axis, rec, seg, sup)
                for rec, seg, sup in zip(self.recordings, self.segments, self.supplies)]

    def residuals(self, z: Sequence[float]) -> np.ndarray:
        """Return the weighted residuals: simulated minus measured, per channel spread."""
        self.evaluations += 1
        parts = []
        for rec, seg, out in zip(self.recordings, self.segments, self.outputs(self.bench_at(z))):
            parts.append(((out[seg.mask] - rec.y[seg.mask]) / self.scales).ravel())
        r = np.concatenate(parts) / math.sqrt(self.size)
        return np.nan_to_num(r, nan=1e3, posinf=1e3, neginf=-1e3)


class PumpProblem:
    """The pump curve (:mod:`hydroservo_ros.model.supply`) fitted to the recorded supply.

    Sample k + 1 of /pump/pressure is compared with the curve at the flow delivered over the
    period from sample k: the orifice or leakage flow at the measured chamber pressures (less
    the sensor offsets), the held command and the measured supply, on ``bench`` (its valve
    identified first). The curve's kink at pump_flow, and pump_leakage beyond it, are seen
    only when the demand exceeded the pump's delivery; otherwise they are not identifiable.

    Args:
        bench: The identified bench (its supply parameters are the start values).
        axis: Identified axis.
        recordings: Recordings with the pump sensor.
        names: Fitted supply parameters (:data:`SUPPLY_PARAMETERS`).
    """

    channels = 1

    def __init__(self, bench: BenchParams, axis: str, recordings: Sequence[Recording],
                 names: Sequence[str]) -> None:
        self.bench, self.axis, self.names = bench, axis, tuple(names)
        self.coords = [_Coordinate.build(PARAMETERS[n], bench, axis) for n in self.names]
        p = L.pack_axis(bench, axis)
        offsets = _pressure_offsets(bench, axis)
        flows, measured = [], []
        for rec in recordings:
            ps = rec.supply - bench.pump_sensor.offset
            state = np.zeros(4)
            q = np.empty(rec.t.size - 1)
            for k in range(q.size):
                state[2:] = rec.y[k, 1:] - offsets[1:]
                u = clip_command(p, float(rec.command[k]))
                q[k] = delivered_flow(p, state, u, opening(u), float(ps[k + 1]))
            flows.append(q)
            measured.append(ps[1:])
        self.flows, self.measured = flows, measured
        self.n_rec = [q.size for q in flows]
        self.size = int(sum(self.n_rec))
        self.scale = max(float(np.std(np.concatenate(measured))), 1e3)
        self.evaluations = 0

    z0 = Problem.z0
    bench_at = Problem.bench_at

    def initial_bench(self) -> BenchParams:
        """Return the bench with a start for the curve from linear least squares.

        P_s = P_0 - q / K_r - max(q - Q_p, 0) (1/C_l - 1/K_r) is linear in (P_0, 1/K_r,
        1/C_l - 1/K_r) for a given kink Q_p; Q_p is searched on the quantiles of the
        delivered flow, and kept at the bench's value unless a kink lowers the cost by 5 %.
        """
        q, y = np.concatenate(self.flows), np.concatenate(self.measured)
        best = None
        for kink in [math.inf, *np.quantile(q, np.linspace(0.5, 0.99, 25))]:
            basis = [np.ones_like(q), -q]
            if math.isfinite(kink):
                basis.append(-np.maximum(q - kink, 0.0))
            coef, *_ = np.linalg.lstsq(np.column_stack(basis), y, rcond=None)
            cost = float(np.sum((np.column_stack(basis) @ coef - y) ** 2))
            if coef[1] > 0.0 and (len(coef) == 2 or coef[1] + coef[2] > 0.0) and (
                    best is None or cost < 0.95 * best[0]):
                best = (cost, kink, coef)
        if best is None:
            return self.bench
        _, kink, coef = best
        values = {'supply_pressure': coef[0], 'relief_conductance': 1.0 / coef[1]}
        if math.isfinite(kink):
            values.update(pump_flow=kink, pump_leakage=1.0 / (coef[1] + coef[2]))
        bench = self.bench
        for name, value in values.items():
            spec = _spec(bench, f'supply.{name}')
            if name in self.names and spec.low <= value <= spec.high:
                bench = _set(bench, ('supply', name), float(value))
        return bench

    def residuals(self, z: Sequence[float]) -> np.ndarray:
        """Return curve minus measured supply, per spread."""
        self.evaluations += 1
        p = L.pack_axis(self.bench_at(z), self.axis)
        parts = [np.array([pump_curve(p, qk) for qk in q]) - y
                 for q, y in zip(self.flows, self.measured)]
        return np.concatenate(parts) / self.scale / math.sqrt(self.size)


def _correlation_time(r: np.ndarray, n_rec: Sequence[int], channels: int = 3) -> float:
    """Return the covariance inflation 1 + 2 sum(autocorrelation of the residuals).

    The sum runs up to the autocorrelation's first zero, per channel, and is averaged.

    The residuals of a model fitted at 1 kHz are far from white: the effective number of
    independent samples is smaller by this factor, and so the covariance larger.
    """
    factors, weights = [], []
    offset = 0
    for n in n_rec:
        block = r[offset:offset + channels * n].reshape(n, channels)
        offset += channels * n
        for ch in range(channels):
            e = block[:, ch] - block[:, ch].mean()
            var = float(e @ e)
            if n < 10 or var == 0.0:
                continue
            spec = np.fft.rfft(e, 2 * n)
            acf = np.fft.irfft(spec * np.conj(spec))[:n] / var
            stop = int(np.argmax(acf <= 0.0)) if (acf <= 0.0).any() else n
            factors.append(1.0 + 2.0 * float(acf[1:stop].sum()))
            weights.append(var)
    if not factors:
        return 1.0
    return max(1.0, float(np.average(factors, weights=weights)))


@dataclass
class Estimate:
    """One fitted parameter.

    Attributes:
        name: Parameter (:data:`PARAMETERS` key).
        start: Start value.
        value: Estimate (the value written to the bench file), the leakage as a factor.
        ci_low: Lower end of the 95 % confidence interval (NaN when unbounded).
        ci_high: Upper end of the 95 % confidence interval (NaN when unbounded).
        identified: False when the interval is too wide: ``value`` is then the start value.
        at_bound: The estimate lies on a bound of the allowed range.
        unit: Unit of ``value``.
    """

    name: str
    start: float
    value: float
    ci_low: float
    ci_high: float
    identified: bool
    at_bound: bool
    unit: str

    @property
    def relative_ci(self) -> float:
        """Return the half-width of the interval relative to the estimate (inf if unknown)."""
        if not (math.isfinite(self.ci_low) and math.isfinite(self.ci_high)) or not self.value:
            return math.inf
        return 0.5 * (self.ci_high - self.ci_low) / abs(self.value)


@dataclass
class Result:
    """Outcome of :func:`identify`.

    Attributes:
        axis: Identified axis.
        bench: The identified bench (start bench with the identified parameters set).
        start_bench: The start bench.
        estimates: One per fitted parameter.
        correlations: (name, name, rho) for pairs with |rho| above the report threshold.
        fit_nrmse: NRMSE per recording and channel on the fitted data.
        start_nrmse: The same for the start bench.
        horizon: Segment length [s].
        inflation: Covariance inflation for the residuals' correlation in time.
        evaluations: Model replays used.
        message: The optimiser's final message.
    """

    axis: str
    bench: BenchParams
    start_bench: BenchParams
    estimates: list[Estimate]
    correlations: list[tuple[str, str, float]]
    fit_nrmse: dict[str, dict[str, float]]
    start_nrmse: dict[str, dict[str, float]]
    horizon: float
    inflation: float
    evaluations: int
    message: str
    validation: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    supply: dict[str, Any] = field(default_factory=dict)
    verdict: Verdict | None = None

    def estimate(self, name: str) -> Estimate:
        """Return the estimate of parameter ``name``."""
        return next(e for e in self.estimates if e.name == name)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for JSON (the bench as its fitted values only)."""
        return {
            'axis': self.axis, 'horizon_s': self.horizon, 'covariance_inflation': self.inflation,
            'evaluations': self.evaluations, 'optimizer': self.message,
            'estimates': [dataclasses.asdict(e) for e in self.estimates],
            'correlations': [{'a': a, 'b': b, 'rho': r} for a, b, r in self.correlations],
            'fit_nrmse': self.fit_nrmse, 'start_nrmse': self.start_nrmse,
            'validation': self.validation, 'supply': self.supply,
            'verdict': None if self.verdict is None else dataclasses.asdict(self.verdict),
        }


def _statistics(jac: np.ndarray, r: np.ndarray, inflation: float) -> tuple[np.ndarray, np.ndarray]:
    """Covariance of the coordinates from the Jacobian; inf variance in null directions."""
    m, n = jac.shape
    s2 = float(r @ r) / max(1, m - n) * inflation
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    keep = sv > sv[0] * 1e-7 if sv.size and sv[0] > 0.0 else np.zeros(n, dtype=bool)
    cov = (vt[keep].T / sv[keep] ** 2) @ vt[keep] * s2
    var = np.diag(cov).copy()
    for row in vt[~keep]:
        var[np.abs(row) > 0.1] = math.inf
    return cov, var


def _jacobian(problem: Problem, z: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """Forward-difference Jacobian with the parameters' own steps."""
    jac = np.empty((r0.size, z.size))
    for i, c in enumerate(problem.coords):
        h = c.param.diff_step * max(1.0, abs(z[i]))
        if z[i] + h > c.upper:
            h = -h
        zz = z.copy()
        zz[i] += h
        jac[:, i] = (problem.residuals(zz) - r0) / h
    return jac


def identify(bench: BenchParams, axis: str, recordings: Sequence[Recording],
             fit: str | Sequence[str] = DEFAULT_FIT, horizon: float = 1.0,
             max_ci: float = 0.1, max_factor: float = 2.0, max_nfev: int = 60,
             report_rho: float = 0.9, verbose: int = 0) -> Result:
    """Fit the bench parameters ``fit`` of ``axis`` to ``recordings``.

    When every recording has the pump sensor, the replay follows it and the supply parameters
    are not output-error fitted: a constant supply gets the measured mean, and ``pump``
    parameters are fitted to the recorded supply (:class:`PumpProblem`).

    Args:
        bench: Start bench: every value not fitted, and the start of the fitted ones.
        axis: 'compression' or 'traction'.
        recordings: Recordings of that axis (several bags are fitted together).
        fit: Parameters or groups (:data:`GROUPS`, :data:`PARAMETERS`).
        horizon: Segment length of the output-error fit [s].
        max_ci: A parameter whose 95 % interval is wider than +- this fraction of its value
            is not identifiable.
        max_factor: The same for the log-scaled leakage: the interval's upper end may be at
            most this factor above the estimate.
        max_nfev: Most function evaluations of one least-squares run.
        report_rho: Report parameter pairs whose correlation exceeds this.
        verbose: scipy's verbosity.

    Raises:
        ValueError: unknown parameters, no usable data, only supply parameters with a pump
            sensor, or ``pump`` without one on a constant-supply start bench.
    """
    names = resolve_fit(fit)
    bench.axis(axis)
    if not horizon > 0.0:
        raise ValueError(f'horizon = {horizon!r} must be positive [s]')
    supply = measured_supply(bench, recordings)
    pump = [n for n in names if n in GROUPS['pump']]
    if supply:
        # The recorded pump pressure is the replay's supply: the pump curve is fitted to it
        # (PumpProblem), a constant supply_pressure is its mean.
        supply['not_fitted'] = [n for n in names if n == 'supply_pressure' and not pump]
        names = tuple(n for n in names if n not in SUPPLY_PARAMETERS)
        if not names:
            raise ValueError('--fit names only supply parameters, and every bag has the '
                             'measured pump pressure, which the replay uses instead')
    elif pump and bench.supply.model != 'pump_relief':
        raise ValueError(f'--fit {",".join(pump)} without /pump/pressure in every bag needs a '
                         'start bench with supply.model: pump_relief')
    full = Problem(bench, axis, recordings, names, horizon)
    if full.size == 0:
        raise ValueError('no segment to fit (recordings too short or without pressures)')
    estimates, z, corr_pairs, message, inflation = _solve(
        full, max_ci, max_factor, max_nfev, report_rho, verbose)
    identified = full.bench_at(z)
    evaluations = full.evaluations
    if supply and pump:
        curve = PumpProblem(identified, axis, recordings, ('supply_pressure', *pump))
        curve = PumpProblem(curve.initial_bench(), axis, recordings, curve.names)
        more, zp, pairs, _, _ = _solve(curve, max_ci, max_factor, max_nfev, report_rho, 0)
        estimates += more
        corr_pairs += pairs
        identified = dataclasses.replace(curve.bench_at(zp), supply=dataclasses.replace(
            curve.bench_at(zp).supply, model='pump_relief'))
        evaluations += curve.evaluations
        supply['written'] = 'the fitted pump curve'
    elif supply and bench.supply.model == 'constant':
        identified = _set(identified, ('supply', 'supply_pressure'), supply['measured_mean'])
        supply['written'] = 'supply_pressure = the measured mean'
    elif supply:
        supply['written'] = "the start bench's pump (add --fit pump to fit it)"
    fit_nrmse = {r.name: score(identified, axis, r, horizon) for r in recordings}
    start_nrmse = {r.name: score(bench, axis, r, horizon) for r in recordings}
    return Result(axis, identified, bench, estimates, corr_pairs, fit_nrmse, start_nrmse,
                  horizon, inflation, evaluations, message, supply=supply)


def measured_supply(bench: BenchParams, recordings: Sequence[Recording]) -> dict[str, Any]:
    """Return the measured supply when every recording has the pump sensor, else {}.

    Keys: measured_mean (the mean reading less the pump sensor offset [Pa]), start (the
    bench's supply_pressure [Pa]), relative (their difference relative to start), min and
    max [Pa].
    """
    if not recordings or any(r.supply is None for r in recordings):
        return {}
    values = np.concatenate([r.supply for r in recordings]) - bench.pump_sensor.offset
    mean = float(np.mean(values))
    start = bench.supply.supply_pressure
    return {'measured_mean': mean, 'start': start, 'relative': mean / start - 1.0,
            'min': float(values.min()), 'max': float(values.max())}


_Solution = tuple[list[Estimate], np.ndarray, list[tuple[str, str, float]], str, float]


def _solve(full: Problem | PumpProblem, max_ci: float, max_factor: float, max_nfev: int,
           report_rho: float, verbose: int) -> _Solution:
    """Fit ``full``, keeping the non-identifiable at their start values.

    Returns the estimates, the coordinates, the correlated pairs, the optimiser's message and
    the covariance inflation (:func:`identify` describes the method).
    """
    from scipy.optimize import least_squares

    z = full.z0.copy()
    names = full.names
    free = list(range(len(names)))
    stats: dict[int, tuple[float, float]] = {}  # index -> (z, variance) when decided
    corr_pairs: list[tuple[str, str, float]] = []
    message = ''
    inflation = 1.0
    while free:
        lower = np.array([full.coords[i].lower for i in free])
        upper = np.array([full.coords[i].upper for i in free])
        x0 = np.clip(z[free], lower + 1e-9 * np.abs(lower), upper - 1e-9 * np.abs(upper))

        def fun(x: np.ndarray, free: list[int] = free) -> np.ndarray:
            zz = z.copy()
            zz[free] = x
            return full.residuals(zz)

        steps = np.array([full.coords[i].param.diff_step for i in free])
        res = least_squares(fun, x0, bounds=(lower, upper), diff_step=steps,
                            method='trf', x_scale=1.0, max_nfev=max_nfev, verbose=verbose)
        message = res.message
        z[free] = res.x
        r, moved = _polish(full, z, free, res.fun)
        if moved:  # the others may follow a moved edge: fit them again from there
            res = least_squares(fun, np.clip(z[free], lower, upper), bounds=(lower, upper),
                                diff_step=steps, method='trf', x_scale=1.0,
                                max_nfev=max_nfev, verbose=verbose)
            z[free] = res.x
            r, _ = _polish(full, z, free, res.fun, POLISH_WIDTHS[1:])
        inflation = _correlation_time(r * math.sqrt(full.size), full.n_rec, full.channels)
        jac = _jacobian(_Sub(full, free, z), z[free].copy(), r)
        cov, var = _statistics(jac, r, inflation)
        bad = []
        for k, i in enumerate(free):
            stats[i] = (float(z[i]), float(var[k]))
            if not _identified(full.coords[i], z[i], var[k], max_ci, max_factor):
                bad.append(i)
        sd = np.sqrt(np.where(np.isfinite(var), var, np.nan))
        corr_pairs = []
        for a in range(len(free)):
            for b in range(a + 1, len(free)):
                rho = cov[a, b] / (sd[a] * sd[b]) if sd[a] > 0 and sd[b] > 0 else math.nan
                if math.isfinite(rho) and abs(rho) > report_rho:
                    corr_pairs.append((names[free[a]], names[free[b]], float(rho)))
        if not bad:
            break
        # Keep the non-identifiable at their start values and fit the others again.
        for i in bad:
            z[i] = full.z0[i]
        free = [i for i in free if i not in bad]
        if not free:
            break
    estimates = []
    for i, c in enumerate(full.coords):
        zi, var = stats.get(i, (float(z[i]), math.inf))
        sd = math.sqrt(var) if math.isfinite(var) else math.inf
        ok = bool(_identified(c, zi, var, max_ci, max_factor))
        lo_z, hi_z = zi - Z95 * sd, zi + Z95 * sd
        if c.param.log:
            ci = (math.exp(lo_z), math.exp(hi_z)) if math.isfinite(sd) else (math.nan, math.nan)
        else:
            ends = sorted((c.scale * lo_z, c.scale * hi_z))
            ci = tuple(ends) if math.isfinite(sd) else (math.nan, math.nan)
        at_bound = bool(np.isclose(zi, c.lower, rtol=1e-6, atol=1e-9)
                        or np.isclose(zi, c.upper, rtol=1e-6, atol=1e-9))
        estimates.append(Estimate(
            c.param.name, c.report_value(c.z0), c.report_value(float(z[i])) if ok
            else c.report_value(c.z0), float(ci[0]), float(ci[1]), ok, at_bound, c.unit))
        if not ok:
            z[i] = c.z0
    return estimates, z, corr_pairs, message, inflation


#: Half-widths of the nested grids of :func:`_polish` (relative to the estimate).
POLISH_WIDTHS = (1e-1, 2e-2, 2e-3, 2e-4)


def _polish(problem: Problem, z: np.ndarray, free: list[int], r: np.ndarray,
            widths: Sequence[float] = POLISH_WIDTHS) -> tuple[np.ndarray, bool]:
    """Refine the edge parameters (dead zone) in place by a nested grid search.

    Between two recorded commands the cost does not depend on a dead-zone edge at all, so
    the finite-difference gradient sees the edge only through a coarse step (1 %), and the
    gradient fit can stop on a step of the staircase where other parameters (the leakage)
    compensate the edge. A search on grids of +-10 %, +-2 %, +-0.2 % and +-0.02 % around the
    estimate finds the step with the lowest cost. Returns the residuals at the refined point
    and whether an edge moved by more than the finest grid's width.
    """
    best = float(r @ r)
    start = z.copy()
    for i in free:
        c = problem.coords[i]
        if not c.param.edge:
            continue
        for width in widths:
            centre = z[i]
            for zi in centre * (1.0 + width * np.linspace(-1.0, 1.0, 11)):
                if not c.lower <= zi <= c.upper or zi == centre:
                    continue
                trial = z.copy()
                trial[i] = zi
                rt = problem.residuals(trial)
                cost = float(rt @ rt)
                if cost < best:
                    best, r = cost, rt
                    z[i] = zi
    moved = bool(np.any(np.abs(z - start) > widths[-1] * np.abs(start)))
    return r, moved


class _Sub:
    """The problem restricted to the free coordinates (for the Jacobian)."""

    def __init__(self, full: Problem, free: list[int], z: np.ndarray) -> None:
        self.full, self.free, self.z = full, free, z.copy()
        self.coords = [full.coords[i] for i in free]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        zz = self.z.copy()
        zz[self.free] = x
        return self.full.residuals(zz)


def _identified(c: _Coordinate, z: float, var: float, max_ci: float, max_factor: float) -> bool:
    if not math.isfinite(var):
        return False
    half = Z95 * math.sqrt(var)
    if c.param.log:
        return math.exp(half) <= max_factor
    if c.param.abs_ci > 0.0:
        return abs(c.scale) * half <= c.param.abs_ci
    value = c.scale * z
    return value != 0.0 and abs(c.scale) * half <= max_ci * abs(value)


def format_report(result: Result) -> str:
    """Return the estimates, correlations and fit quality as text tables."""
    lines = [f'axis {result.axis}, segments of {result.horizon:g} s, '
             f'{result.evaluations} model replays, covariance x{result.inflation:.1f} for '
             'correlated residuals', '',
             f'{"parameter":<20}{"start":>12}{"estimate":>12}{"95 % interval":>27}  '
             f'{"unit":<12}status']
    for e in result.estimates:
        if math.isfinite(e.ci_low):
            ci = f'[{e.ci_low:.4g}, {e.ci_high:.4g}]'
        else:
            ci = '(unbounded)'
        status = 'identified' if e.identified else 'NOT IDENTIFIABLE (kept at start value)'
        if e.at_bound and e.identified:
            status += ', at a bound'
        unit = e.unit if e.unit and e.unit != '-' else ''
        lines.append(f'{e.name:<20}{e.start:>12.4g}{e.value:>12.4g}{ci:>27}  {unit:<12}{status}')
    if result.supply:
        s = result.supply
        lines += ['', f'supply: measured on /pump/pressure, mean {s["measured_mean"] * 1e-5:.2f} '
                  f'bar abs (range {s["min"] * 1e-5:.2f} .. {s["max"] * 1e-5:.2f}), start bench '
                  f'{s["start"] * 1e-5:.2f} bar ({100 * s["relative"]:+.2f} %); the replay '
                  f'follows the recorded signal; bench file: {s["written"]}']
        if s.get('not_fitted'):
            lines.append(f'  not fitted (measured instead): {", ".join(s["not_fitted"])}')
    if result.correlations:
        lines += ['', 'strongly correlated pairs (poorly identifiable together):']
        lines += [f'  {a} ~ {b}: rho = {r:+.3f}' for a, b, r in result.correlations]
    lines += ['', _nrmse_table('fit NRMSE [%]', result.fit_nrmse, result.start_nrmse)]
    for title, table in result.validation.items():
        lines += ['', _nrmse_table(f'validation NRMSE [%], {title}', table['identified'],
                                   table['start'])]
    return '\n'.join(lines)


def _nrmse_table(title: str, scores: dict[str, dict[str, float]],
                 start: dict[str, dict[str, float]]) -> str:
    lines = [f'{title} (identified / start bench):',
             f'  {"recording":<40}' + ''.join(f'{ch:>24}' for ch in CHANNELS)]
    for name, row in scores.items():
        cells = ''.join(f'{100 * row[ch]:>11.3f} / {100 * start[name][ch]:<10.3f}'
                        for ch in CHANNELS)
        shown = name if len(name) <= 40 else '...' + name[-37:]
        lines.append(f'  {shown:<40}{cells}')
    return '\n'.join(lines)


#: Default PASS threshold of the held-out free-run NRMSE, every channel.
PASS_NRMSE = 0.05
#: PASS also needs the identified bench's position NRMSE at most this fraction of the start's.
PASS_MARGIN = 0.5


@dataclass
class Verdict:
    """Whether the identified bench reproduces held-out bags (:func:`judge`).

    Attributes:
        passed: On every held-out bag, the free-run NRMSE of every channel within
            ``threshold``, and the position's at most ``margin`` times the start bench's.
        identified: Free-run NRMSE per held-out recording and channel, identified bench.
        start: The same for the start bench.
        threshold: PASS threshold of the NRMSE.
        margin: Largest position ratio identified / start for PASS.
        cause: The likely cause of a FAIL (empty for a PASS).
    """

    passed: bool
    identified: dict[str, dict[str, float]]
    start: dict[str, dict[str, float]]
    threshold: float
    margin: float
    cause: str = ''

    def line(self) -> str:
        """Return the one-line verdict (and the likely cause of a FAIL on a second line)."""
        worst = max(self.identified, key=lambda k: max(self.identified[k].values()))

        def cells(row: dict[str, float]) -> str:
            return ' / '.join(f'{100 * row[ch]:.2f}' for ch in CHANNELS)

        text = (f'{"PASS" if self.passed else "FAIL"}: held-out free-run NRMSE [%] '
                f'(position / P1 / P2) {cells(self.identified[worst])} identified, '
                f'{cells(self.start[worst])} start bench (PASS needs each <= '
                f'{100 * self.threshold:g} % and position <= {self.margin:g} x start)')
        return text if self.passed else f'{text}\nlikely cause: {self.cause}'


#: Explanation of each residual correlation named by :func:`likely_cause`.
_CAUSES = {
    'supply': 'the supply: a pump pressure the replay does not follow (record /pump/pressure, '
              'or --fit supply / --fit pump)',
    'direction': 'the direction of motion: friction or flow gains that differ with direction '
                 'beyond what the model represents (--fit friction, flow)',
    'pressure': 'the pressure level: sensor offsets, bulk modulus or dead volumes '
                '(--fit offsets, beta, volumes)',
    'timing': 'the rate of change of the signal: the model leads or lags the rig, as valve '
              'dynamics or a transport delay do, which the model does not have',
}


def _smooth(y: np.ndarray, half: int) -> np.ndarray:
    kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
    return np.convolve(np.pad(y, half, mode='edge'), kernel, 'valid')


def likely_cause(bench: BenchParams, axis: str, recordings: Sequence[Recording],
                 horizon: float) -> tuple[str, str, float]:
    """Name the regressor most correlated with the segment residuals of ``bench``.

    The residuals (simulated minus measured) of position, P1 and P2 over the segments are
    correlated with the measured supply, the direction of motion (sign of the velocity), the
    mean chamber pressure and the channel's own rate of change (a time shift between model
    and rig: residual ~ shift x rate).

    Returns:
        (key of :data:`_CAUSES`, channel, correlation).
    """
    best = ('timing', CHANNELS[0], 0.0)
    for rec in recordings:
        sim, mask = simulate(bench, axis, rec, horizon)
        dt = float(np.median(np.diff(rec.t)))
        half = max(1, int(round(0.01 / dt)))
        velocity = np.gradient(_smooth(rec.y[:, 0], half), rec.t)
        regressors = {'direction': np.sign(velocity) * (np.abs(velocity) > 1e-3),
                      'pressure': 0.5 * (rec.y[:, 1] + rec.y[:, 2])}
        if rec.supply is not None:
            regressors['supply'] = rec.supply
        for i, channel in enumerate(CHANNELS):
            e = sim[mask, i] - rec.y[mask, i]
            rate = np.gradient(_smooth(rec.y[:, i], half), rec.t)
            for key, reg in (*regressors.items(), ('timing', rate)):
                r = reg[mask]
                if np.std(r) == 0.0 or np.std(e) == 0.0:
                    continue
                rho = float(np.corrcoef(e, r)[0, 1])
                if abs(rho) > abs(best[2]):
                    best = (key, channel, rho)
    return best


def judge(result: Result, held_out: Sequence[Recording], threshold: float = PASS_NRMSE,
          margin: float = PASS_MARGIN) -> Verdict:
    """Return the verdict on ``result`` from free runs of held-out recordings.

    Raises:
        ValueError: no held-out recording.
    """
    if not held_out:
        raise ValueError('a verdict needs at least one held-out recording')
    ident = {r.name: score(result.bench, result.axis, r, math.inf) for r in held_out}
    start = {r.name: score(result.start_bench, result.axis, r, math.inf) for r in held_out}
    passed = all(max(ident[k].values()) <= threshold
                 and ident[k]['position'] <= margin * start[k]['position'] for k in ident)
    cause = ''
    if not passed:
        if all(max(start[k].values()) <= threshold for k in start):
            cause = 'the start bench already reproduces the held-out bags: nothing to improve'
        else:
            key, channel, rho = likely_cause(result.bench, result.axis, held_out,
                                             result.horizon)
            cause = (f'{_CAUSES[key]} (the {channel} residual correlates with it, '
                     f'rho = {rho:+.2f})')
    return Verdict(passed, ident, start, threshold, margin, cause)
