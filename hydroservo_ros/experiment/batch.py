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

"""The batch simulator: many closed-loop runs of one axis, in parallel, metrics only.

Each row of a batch is one (bench variant, controller) pair run on the same reference. The
rows are packed into matrices (plant parameters, sensor parameters, initial states,
controller parameters and states, one row each) and a numba ``parallel=True`` kernel runs
them with ``prange``, each row through the very same compiled loop as a lockstep run
(:func:`hydroservo_ros.experiment.kernel.closed_loop`: same integrator, same controller
dispatch), so a row gives bit-for-bit the trajectory of
:func:`~hydroservo_ros.experiment.runner.run_axis` with the same bench and controller.

Memory: a row's trajectory lives only in scratch arrays of its worker (about 2 MB for a
20 s run at 1 ms) while its metrics are reduced in compiled code; only the metrics (and, for
``keep=True``, the trajectories, meant for a handful of rows) are returned. 1000 variants x
20 s never hold more than one trajectory per thread.

Metrics, over the window t >= ``t_start`` (the definitions of
:func:`hydroservo_ros.analysis.metrics.axis_metrics`, measured position, samples with a
non-finite error left out): max |e| and RMS e [m], steady-state mean |e| [m] (last 10 % of
the window or the final hold), chattering as the total variation of the command per second
[1/s], sign changes of the command per second [1/s]; over the whole run:
max |v_p| [m/s] and whether the controller latched a fault. With ``bounds=True`` also the
sliding-mode bound statistics of :func:`hydroservo_ros.control.bounds.profile_bound` (force
rate dF_p/dt, ks of eq (31), beta H1, H0/H1), from the same compiled
:func:`~hydroservo_ros.control.bounds.force_rate_and_h`.

Threads: numba's default threading layer with ``threads`` workers (default: all cores,
``numba.config.NUMBA_NUM_THREADS``) and dynamic scheduling, one row at a time. The kernel is
called in chunks of rows so a progress callback can report between them. Results do not
depend on the number of threads or the chunking. Without numba (or with
``HYDROSERVO_NO_NUMBA=1``) the same kernel runs as plain Python, ``prange`` being ``range``:
identical results, one core, far slower.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Callable, Sequence

from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.bounds import force_rate_and_h, transient_mask
from hydroservo_ros.experiment.kernel import closed_loop
from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
from hydroservo_ros.experiment.record import AxisRecord
from hydroservo_ros.experiment.runner import tick_count
from hydroservo_ros.model import _jit
from hydroservo_ros.model import layout as L
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import equilibrium_state
from hydroservo_ros.model.sensors import noise_draws
import numpy as np

if _jit.COMPILED:
    import numba

    prange = numba.prange

    def _parallel_jit(func):
        return numba.njit(cache=True, parallel=True)(func)
else:  # pragma: no cover - depends on the environment
    numba = None
    prange = range

    def _parallel_jit(func):
        return func

# Columns of the metrics matrix.
(MAX_ABS_ERROR, RMS_ERROR, STEADY_ERROR, CHATTERING_TV, SIGN_CHANGES, MAX_SPEED, FAULT,
 WINDOW_SAMPLES, UB_FORCE_RATE, T_AT_MAX, KS31_ALL, UB_FORCE_RATE_SUSTAINED, KS31_SUSTAINED,
 BETA_H1_MIN, H0_OVER_H1_MAX) = range(15)
N_METRICS = 15

#: Metric names (keys of :attr:`BatchResult.metrics`), in column order, with units.
METRIC_NAMES: tuple[str, ...] = (
    'max_abs_error_m', 'rms_error_m', 'steady_state_error_m', 'chattering_tv_per_s',
    'sign_changes_per_s',
    'max_speed_m_per_s', 'fault', 'window_samples',
    'ub_force_rate_n_per_s', 't_at_max_s', 'ks31_all', 'ub_force_rate_sustained_n_per_s',
    'ks31_sustained', 'beta_h1_min_n_per_s', 'h0_over_h1_max_s_per_m')
#: Metrics computed only with ``bounds=True``.
BOUND_METRICS = METRIC_NAMES[UB_FORCE_RATE:]

ProgressCallback = Callable[[int], None]


@_jit.njit
def window_metrics(period, ref_pos, meas, cmd, k_start, k_steady, out) -> None:
    """Tracking and chattering metrics of one run over samples k >= ``k_start``.

    Args:
        period: Control period [s].
        ref_pos: (n,) reference position [m].
        meas: (n, 5) readings; column 0 is the measured position [m].
        cmd: (n,) valve commands.
        k_start: First sample of the window.
        k_steady: First sample of the steady-state window (mean |e|).
        out: Metrics row, columns MAX_ABS_ERROR .. SIGN_CHANGES and WINDOW_SAMPLES written
            (NaN where undefined, as axis_metrics).
    """
    n = ref_pos.shape[0]
    e_max = 0.0
    e_sq = 0.0
    count = 0
    e_steady = 0.0
    count_steady = 0
    tv = 0.0
    changes = 0
    last_sign = 0.0
    for k in range(k_start, n):
        e = ref_pos[k] - meas[k, 0]
        if math.isfinite(e):
            a = abs(e)
            if a > e_max:
                e_max = a
            e_sq += a * a
            count += 1
            if k >= k_steady:
                e_steady += a
                count_steady += 1
        if k > k_start:
            tv += abs(cmd[k] - cmd[k - 1])
        s = 1.0 if cmd[k] > 0.0 else (-1.0 if cmd[k] < 0.0 else 0.0)
        if s != 0.0:
            if last_sign != 0.0 and s != last_sign:
                changes += 1
            last_sign = s
    out[WINDOW_SAMPLES] = n - k_start
    if count > 0:
        out[MAX_ABS_ERROR] = e_max
        out[RMS_ERROR] = math.sqrt(e_sq / count)
    else:
        out[MAX_ABS_ERROR] = math.nan
        out[RMS_ERROR] = math.nan
    out[STEADY_ERROR] = e_steady / count_steady if count_steady > 0 else math.nan
    duration = (n - 1) * period - k_start * period if n > k_start else 0.0
    if duration > 0.0:
        out[CHATTERING_TV] = tv / duration
        out[SIGN_CHANGES] = changes / duration
    else:
        out[CHATTERING_TV] = math.nan
        out[SIGN_CHANGES] = math.nan


@_jit.njit
def bound_metrics(p, period, states, cmd, steady, out) -> None:
    """Sliding-mode bound statistics of one run (as bounds.profile_bound), into ``out``.

    Args:
        p: Axis parameter vector of the bench variant.
        period: Control period [s].
        states: (n, 4) true states.
        cmd: (n,) commands.
        steady: (n,) True for samples away from reference discontinuities.
        out: Metrics row; columns UB_FORCE_RATE .. H0_OVER_H1_MAX written.
    """
    n = states.shape[0]
    rate = np.empty(n)
    h0 = np.empty(n)
    h1 = np.empty(n)
    force_rate_and_h(p, states, cmd, rate, h0, h1)
    beta = p[L.BETA]
    ub = -1.0
    k_max = 0
    ks_all = -math.inf
    ub_s = -math.inf
    ks_s = -math.inf
    bh_min = math.inf
    ratio_max = -math.inf
    for k in range(n):
        a = abs(rate[k])
        need = a / (beta * h1[k])
        if a > ub:
            ub = a
            k_max = k
        ks_all = max(ks_all, need)
        bh_min = min(bh_min, beta * h1[k])
        ratio_max = max(ratio_max, h0[k] / h1[k])
        if steady[k]:
            ub_s = max(ub_s, a)
            ks_s = max(ks_s, need)
    out[UB_FORCE_RATE] = ub
    out[T_AT_MAX] = k_max * period
    out[KS31_ALL] = ks_all
    out[UB_FORCE_RATE_SUSTAINED] = ub_s if ub_s >= 0.0 else math.nan
    out[KS31_SUSTAINED] = ks_s if ks_s >= 0.0 else math.nan
    out[BETA_H1_MIN] = bh_min
    out[H0_OVER_H1_MAX] = ratio_max


@_parallel_jit
def batch_kernel(plant, sensor, x0, max_step, kind, cparams, cstate, period, ref_pos, ref_vel,
                 z, k_start, k_steady, steady, with_bounds, keep, out_metrics, out_final,
                 keep_state, keep_meas, keep_cmd) -> None:
    """Run every row of a batch in closed loop (rows in parallel) and reduce its metrics.

    Args:
        plant: (N, AXIS_SIZE) axis parameter vectors.
        sensor: (N, SENSOR_SIZE) sensor vectors.
        x0: (N, 4) initial states.
        max_step: (N,) longest RK4 steps [s].
        kind: (N,) controller kinds.
        cparams: (N, P) controller parameter vectors (zero-padded).
        cstate: (N, S) controller states after reset (zero-padded); not modified.
        period: Control period [s].
        ref_pos: (n,) reference position [m].
        ref_vel: (n,) reference velocity [m/s].
        z: (n, 5) standard normal sensor draws.
        k_start: First sample of the metrics window.
        k_steady: First sample of the steady-state error window.
        steady: (n,) bool, samples away from reference jumps (bound statistics).
        with_bounds: Compute the bound statistics.
        keep: Copy row i's trajectory into keep_state[i], keep_meas[i], keep_cmd[i].
        out_metrics: (N, N_METRICS) written.
        out_final: (N, 4) final states, written.
        keep_state: (N, n, 4) or unused.
        keep_meas: (N, n, 5) or unused.
        keep_cmd: (N, n) or unused.
    """
    rows = plant.shape[0]
    n = ref_pos.shape[0]
    for i in prange(rows):
        state = x0[i].copy()
        cs = cstate[i].copy()
        traj = np.empty((n, L.STATE_SIZE))
        meas = np.empty((n, L.MEAS_SIZE))
        cmd = np.empty(n)
        fault = np.zeros(n, dtype=np.bool_)
        closed_loop(plant[i], sensor[i], state, period, max_step[i], ref_pos, ref_vel, z,
                    kind[i], cparams[i], cs, traj, meas, cmd, fault)
        row = out_metrics[i]
        window_metrics(period, ref_pos, meas, cmd, k_start, k_steady, row)
        speed = 0.0
        faulted = 0.0
        for k in range(n):
            speed = max(speed, abs(traj[k, 1]))
            if fault[k]:
                faulted = 1.0
        row[MAX_SPEED] = speed
        row[FAULT] = faulted
        if with_bounds:
            bound_metrics(plant[i], period, traj, cmd, steady, row)
        else:
            for c in range(UB_FORCE_RATE, N_METRICS):
                row[c] = math.nan
        out_final[i, :] = state
        if keep:
            keep_state[i, :, :] = traj
            keep_meas[i, :, :] = meas
            keep_cmd[i, :] = cmd


def available_threads() -> int:
    """Return the number of worker threads numba may use (1 without numba)."""
    return int(numba.config.NUMBA_NUM_THREADS) if numba is not None else 1


def set_threads(threads: int | None) -> int:
    """Set the kernel's thread count (None or 0: all cores); return the count in effect."""
    if numba is None:
        return 1
    limit = available_threads()
    count = limit if not threads else max(1, min(int(threads), limit))
    numba.set_num_threads(count)
    return count


def threading_layer() -> str:
    """Name of numba's threading layer in use ('none' before the first parallel call)."""
    if numba is None:
        return 'python'
    try:
        return str(numba.threading_layer())
    except ValueError:
        return 'none'


@dataclass
class PlantBatch:
    """Packed plant rows.

    Attributes:
        params: (N, AXIS_SIZE) axis parameter vectors.
        sensors: (N, SENSOR_SIZE) sensor vectors.
        initial: (N, 4) initial states (static equilibrium at the start position).
        max_step: (N,) longest RK4 step of each variant [s].
    """

    params: np.ndarray
    sensors: np.ndarray
    initial: np.ndarray
    max_step: np.ndarray


def pack_plants(benches: Sequence[BenchParams], axis: str,
                initial_position: float | None = None) -> PlantBatch:
    """Pack bench variants into plant rows (as :class:`~hydroservo_ros.model.plant.AxisPlant`).

    Args:
        benches: One bench per row (repeated objects are packed once).
        axis: Simulated axis.
        initial_position: Start position [m] of every row; None for each bench's own.
    """
    cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, float]] = {}
    rows = []
    for bench in benches:
        key = id(bench)
        if key not in cache:
            p = L.pack_axis(bench, axis)
            x0 = (bench.axis(axis).initial_position if initial_position is None
                  else initial_position)
            cache[key] = (p, L.pack_sensors(bench, axis), equilibrium_state(p, x0),
                          bench.simulation.max_step)
        rows.append(cache[key])
    return PlantBatch(np.ascontiguousarray([r[0] for r in rows], dtype=float),
                      np.ascontiguousarray([r[1] for r in rows], dtype=float),
                      np.ascontiguousarray([r[2] for r in rows], dtype=float),
                      np.array([r[3] for r in rows], dtype=float))


@dataclass
class ControllerBatch:
    """Packed controller rows (parameter and reset-state vectors zero-padded to one width).

    Attributes:
        kind: (N,) kinds of the compiled laws.
        params: (N, P) parameter vectors.
        state: (N, S) states after ``reset()``.
        names: Controller name of each row.
    """

    kind: np.ndarray
    params: np.ndarray
    state: np.ndarray
    names: list[str]


def pack_controllers(controllers: Sequence[KernelController]) -> ControllerBatch:
    """Pack compiled controllers into rows (each is reset first).

    Raises:
        TypeError: a controller has no compiled law (not a KernelController).
    """
    for c in controllers:
        if not isinstance(c, KernelController):
            raise TypeError(f'{type(c).__name__} has no compiled law: the batch simulator '
                            'runs KernelController subclasses only')
    width_p = max(c.params.size for c in controllers)
    width_s = max(c.state.size for c in controllers)
    params = np.zeros((len(controllers), width_p))
    state = np.zeros((len(controllers), width_s))
    for i, c in enumerate(controllers):
        c.reset()
        params[i, :c.params.size] = c.params
        state[i, :c.state.size] = c.state
    return ControllerBatch(np.array([c.kind for c in controllers], dtype=np.int64), params,
                           state, [getattr(c, 'name', type(c).__name__) for c in controllers])


@dataclass
class BatchResult:
    """What a batch returns.

    Attributes:
        metrics: Metric name (:data:`METRIC_NAMES`) -> (N,) values; the bound statistics
            are NaN unless the batch ran with ``bounds=True``.
        final_state: (N, 4) state at the end of each run.
        controllers: Controller name of each row.
        t: (n,) sample times [s].
        reference_position: (n,) [m].
        reference_velocity: (n,) [m/s].
        t_start: Start of the metrics window [s].
        wall_s: Wall time of the simulation [s] (packing excluded).
        threads: Worker threads used.
        axis: Simulated axis.
        control_period: Control period [s].
        state: (N, n, 4) trajectories, only with ``keep=True``.
        measurement: (N, n, 5) readings, only with ``keep=True``.
        command: (N, n) commands, only with ``keep=True``.
    """

    metrics: dict[str, np.ndarray]
    final_state: np.ndarray
    controllers: list[str]
    t: np.ndarray
    reference_position: np.ndarray
    reference_velocity: np.ndarray
    t_start: float
    wall_s: float
    threads: int
    state: np.ndarray | None = None
    measurement: np.ndarray | None = None
    command: np.ndarray | None = None
    axis: str = 'compression'
    control_period: float = 1e-3

    def __len__(self) -> int:
        """Return the number of rows."""
        return self.final_state.shape[0]

    @property
    def simulated_s(self) -> float:
        """Return the simulated time of all rows together [s]."""
        return len(self) * self.t.size * self.control_period

    def record(self, i: int) -> AxisRecord:
        """Return the AxisRecord of row ``i`` (needs ``keep=True``; fault flags not kept)."""
        if self.state is None:
            raise ValueError('trajectories were not kept: run the batch with keep=True')
        fault = np.zeros(self.t.size, dtype=bool)
        return AxisRecord(self.axis, self.controllers[i], self.t, self.state[i],
                          self.measurement[i], self.reference_position,
                          self.reference_velocity, self.command[i], fault)


def _broadcast(items: Sequence, n: int, what: str) -> list:
    items = list(items)
    if len(items) == 1:
        return items * n
    if len(items) != n:
        raise ValueError(f'{what}: {len(items)} given for {n} rows')
    return items


def first_index(t: np.ndarray, t_start: float) -> int:
    """Index of the first sample with t >= ``t_start`` (t.size if none)."""
    hits = np.flatnonzero(t >= t_start)
    return int(hits[0]) if hits.size else int(t.size)


def steady_start_index(t: np.ndarray, ref_pos: np.ndarray, k_start: int) -> int:
    """First sample of the steady-state window of axis_metrics (last 10 % or final hold)."""
    from hydroservo_ros.analysis.metrics import _final_hold_start, STEADY_FRACTION

    tw, rw = t[k_start:], ref_pos[k_start:]
    if tw.size == 0:
        return int(t.size)
    start = float(tw[-1] - STEADY_FRACTION * (tw[-1] - tw[0]))
    hold = _final_hold_start(tw, rw)
    if hold is not None:
        start = max(start, hold)
    return first_index(t, start)


def reference_trajectory(base: BenchParams, profile: ProfileParams, duration: float,
                         control_period: float, axis: str = 'compression'
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the sample times [s], reference position [m] and velocity [m/s] of a batch."""
    n = tick_count(duration, control_period)
    t = np.arange(n) * control_period
    ref_pos, ref_vel = evaluate(profile, t, base.axis(axis).cylinder.stroke)
    return (t, np.ascontiguousarray(ref_pos, dtype=float),
            np.ascontiguousarray(ref_vel, dtype=float))


def run_batch(benches: Sequence[BenchParams] | BenchParams,
              controllers: Sequence[KernelController] | KernelController,
              profile: ProfileParams, duration: float, control_period: float = 1e-3,
              axis: str = 'compression', t_start: float = 0.0, *, bounds: bool = False,
              settle: float = 0.5, keep: bool = False, threads: int | None = None,
              progress: ProgressCallback | None = None, chunk: int | None = None,
              initial_position: float | None = None,
              reference: BenchParams | None = None) -> BatchResult:
    """Simulate rows of (bench, controller) pairs in closed loop on one reference.

    Args:
        benches: One bench per row, or one for every row.
        controllers: One compiled controller per row, or one for every row (its parameters
            are copied; the object itself is only reset).
        profile: Reference profile of every row.
        duration: Simulated time of each row [s].
        control_period: Control period [s].
        axis: Simulated axis.
        t_start: Start of the metrics window [s].
        bounds: Also compute the sliding-mode bound statistics.
        settle: Transient length after a reference jump for the bound statistics [s].
        keep: Return the trajectories too (N x n x 10 floats: for a few rows only).
        threads: Worker threads (None: all cores).
        progress: Called with the number of rows finished so far, after each chunk.
        chunk: Rows per kernel call (None: about 25 calls with a progress callback, else
            one call).
        initial_position: Start position of every row [m] (None: each bench's own).
        reference: Bench whose stroke gives the reference and whose seed the sensor noise
            (None: the first row's). A chunk of a larger batch passes the first bench of the
            whole batch, so its rows equal those of the whole batch.

    Returns:
        The metrics of every row.

    The reference comes from the first bench's stroke and its sensor noise from the first
    bench's seed, as :func:`~hydroservo_ros.experiment.runner.run_axis` draws them.
    """
    bench_list = [benches] if isinstance(benches, BenchParams) else list(benches)
    ctrl_list = ([controllers] if isinstance(controllers, KernelController)
                 else list(controllers))
    rows = max(len(bench_list), len(ctrl_list))
    if rows == 0:
        raise ValueError('a batch needs at least one row')
    bench_list = _broadcast(bench_list, rows, 'benches')
    ctrl_list = _broadcast(ctrl_list, rows, 'controllers')
    base = bench_list[0] if reference is None else reference
    t, ref_pos, ref_vel = reference_trajectory(base, profile, duration, control_period, axis)
    n = t.size
    rng = np.random.default_rng(base.simulation.seed)
    z = np.ascontiguousarray(noise_draws(rng, n, len(AXES))[:, AXES.index(axis), :])
    plants = pack_plants(bench_list, axis, initial_position)
    unique = {id(c): c for c in ctrl_list}
    packed = pack_controllers(list(unique.values()))
    index = {key: j for j, key in enumerate(unique)}
    sel = np.array([index[id(c)] for c in ctrl_list])
    kind = np.ascontiguousarray(packed.kind[sel])
    cparams = np.ascontiguousarray(packed.params[sel])
    cstate = np.ascontiguousarray(packed.state[sel])
    names = [packed.names[j] for j in sel]
    k_start = first_index(t, t_start)
    k_steady = steady_start_index(t, ref_pos, k_start)
    steady = np.ascontiguousarray(~transient_mask(t, ref_pos, ref_vel, settle)) if bounds \
        else np.ones(n, dtype=bool)
    metrics = np.empty((rows, N_METRICS))
    final = np.empty((rows, L.STATE_SIZE))
    if keep:
        ks, km, kc = np.empty((rows, n, 4)), np.empty((rows, n, 5)), np.empty((rows, n))
    else:
        ks, km, kc = np.empty((1, 1, 4)), np.empty((1, 1, 5)), np.empty((1, 1))
    used = set_threads(threads)
    if chunk is None:
        chunk = rows if progress is None else max(4 * used, -(-rows // 25))
    chunk = max(1, int(chunk))
    started = time.perf_counter()
    done = 0
    with _dynamic_schedule():
        while done < rows:
            a, b = done, min(rows, done + chunk)
            batch_kernel(plants.params[a:b], plants.sensors[a:b], plants.initial[a:b],
                         plants.max_step[a:b], kind[a:b], cparams[a:b], cstate[a:b],
                         float(control_period), ref_pos, ref_vel, z, k_start, k_steady, steady,
                         bool(bounds), bool(keep), metrics[a:b], final[a:b],
                         ks[a:b] if keep else ks, km[a:b] if keep else km,
                         kc[a:b] if keep else kc)
            done = b
            if progress is not None:
                progress(done)
    wall = time.perf_counter() - started
    return BatchResult({name: metrics[:, j].copy() for j, name in enumerate(METRIC_NAMES)},
                       final, names, t, ref_pos, ref_vel, float(t[k_start]) if k_start < n
                       else float(t_start), wall, used, ks if keep else None,
                       km if keep else None, kc if keep else None, axis,
                       float(control_period))


class _dynamic_schedule:
    """Context manager: hand out prange iterations one at a time (balances slow variants)."""

    def __enter__(self) -> None:
        self._old = None
        setter = getattr(numba, 'set_parallel_chunksize', None) if numba is not None else None
        if setter is not None:
            self._old = setter(1)

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            numba.set_parallel_chunksize(self._old)
