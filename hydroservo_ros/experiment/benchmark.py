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

"""``python -m hydroservo_ros bench``: speed and accuracy of the simulated bench, as JSON.

Simulates a closed-loop sine experiment of one axis (default 20 s at a 1 ms control period with
the best controller available), after a warm-up run that compiles the kernels, and prints the
real-time factor (simulated seconds per wall second, process start-up and compilation
excluded), the integration steps taken, and the error of the integrator against scipy's Radau
(rtol 1e-9) replaying the run's recorded valve command. With ``--experiment`` it also times a
whole ``python -m hydroservo_ros experiment`` process (bag, metrics and figure included).

With ``--sweep`` it times the batch simulator instead (:mod:`hydroservo_ros.experiment.batch`):
``--n`` variants (default 1000) of the default uncertainty set, each a ``--duration`` sine run
(default 20 s at 1 ms) with the controller, on ``--threads`` worker threads (default: all
cores), after a short warm-up that loads or compiles the kernels. It prints the aggregate
real-time factor (variants x simulated seconds per wall second, end to end: drawing and
packing the variants plus simulating them), the kernel-only figure, a one-thread figure on a
tenth of the variants (per-core speed and parallel efficiency) and the load average, since
other processes on the machine share its cores. With ``--cluster local:N`` or ``--scheduler
ADDRESS`` as well it runs the same sweep (nominal bench and variants) on local threads and on
the Dask cluster and prints the speedup, the chunking, the scheduling overhead per chunk
and whether the two results are identical (:func:`cluster_sweep_benchmark`).

With ``--ros`` it measures the real-time ROS graph instead: the nodes as processes, each
executor of ``--executors`` (:mod:`hydroservo_ros.experiment.ros_benchmark`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

from hydroservo_ros.control.registry import best, entries, make_controller
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model._jit import backend
from hydroservo_ros.model.cylinder import derivatives
from hydroservo_ros.model.integrator import rk4_period
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.model.plant import AxisPlant
from hydroservo_ros.model.valve import clip_command, opening
from hydroservo_ros.progress import compile_note, Progress
import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``bench``."""
    parser.add_argument('--controller', choices=sorted(entries()), default=best(),
                        metavar='NAME', help='timed controller, a catalog name '
                        '(default: %(default)s)')
    parser.add_argument('--axis', choices=('compression', 'traction'), default='compression',
                        help='simulated axis (default: %(default)s)')
    parser.add_argument('--duration', type=float, default=20.0, metavar='S',
                        help='simulated time of each run [s] (default: %(default)g)')
    parser.add_argument('--period', type=float, default=1e-3, metavar='S',
                        help='control period [s] (default: %(default)g)')
    parser.add_argument('--repeat', type=int, default=5,
                        help='timed runs, the median is reported (default: %(default)s)')
    parser.add_argument('--radau-window', type=float, default=2.0, metavar='S',
                        help='seconds of the run replayed with Radau, 0 to skip; the whole '
                             'run takes about 3.5 s of Radau per simulated second '
                             '(default: %(default)g)')
    parser.add_argument('--experiment', action='store_true',
                        help='also time a whole `experiment` process')
    parser.add_argument('--bench', type=Path, default=None, metavar='YAML',
                        help='bench parameter file (default: the shipped config/bench.yaml)')
    parser.add_argument('--sweep', action='store_true',
                        help='time the batch simulator on --n variants instead')
    parser.add_argument('--n', type=int, default=1000,
                        help='variants of --sweep (default: %(default)s)')
    parser.add_argument('--threads', type=int, default=0,
                        help='worker threads of --sweep (default 0: all cores)')
    parser.add_argument('--seed', type=int, default=1,
                        help='seed of the --sweep variants (default: %(default)s)')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar or notes on stderr')
    from hydroservo_ros.experiment.distributed import add_cluster_arguments
    from hydroservo_ros.experiment.ros_benchmark import add_arguments as add_ros_arguments

    add_cluster_arguments(parser)
    add_ros_arguments(parser)


def radau_error(bench, axis: str, commands: np.ndarray, period: float) -> dict[str, float]:
    """Replay ``commands`` (ZOH) with RK4 and with Radau; return the largest differences."""
    from scipy.integrate import solve_ivp

    plant = AxisPlant(bench, axis)
    p = plant.params
    y = plant.initial_state.copy()
    ours = plant.initial_state.copy()
    err_x = err_p = 0.0
    for u in commands:
        xv = clip_command(p, float(u))
        g = opening(xv)
        sol = solve_ivp(lambda t, s: np.array(derivatives(p, s[0], s[1], s[2], s[3], xv, g)),
                        (0.0, period), y, method='Radau', rtol=1e-9,
                        atol=np.array([1e-12, 1e-10, 1e-3, 1e-3]))
        y = sol.y[:, -1]
        rk4_period(p, ours, float(u), period, plant.max_step)
        err_x = max(err_x, abs(ours[0] - y[0]))
        err_p = max(err_p, float(np.abs(ours[2:] - y[2:]).max()))
    return {'max_position_error_m': err_x, 'max_pressure_error_pa': err_p}


def step_statistics(bench, axis: str, commands: np.ndarray, period: float) -> dict[str, float]:
    """Replay ``commands`` and count the RK4 steps the integrator chose."""
    plant = AxisPlant(bench, axis)
    steps = np.array([rk4_period(plant.params, plant.state, float(u), period, plant.max_step)
                      for u in commands])
    return {'max_step_s': plant.max_step, 'mean_step_s': period / steps.mean(),
            'steps_per_period_mean': float(steps.mean()),
            'steps_per_period_max': int(steps.max())}


def time_experiment_process(duration: float) -> float:
    """Wall time of a whole ``python -m hydroservo_ros experiment`` process [s]."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, '-m', 'hydroservo_ros', 'experiment', '--duration',
                        str(duration), '--out', os.path.join(tmp, 'run')], check=True,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def sweep_benchmark(args: argparse.Namespace) -> dict:
    """Time ``args.n`` variants of the default uncertainty set on the batch simulator."""
    from hydroservo_ros.experiment import batch
    from hydroservo_ros.experiment.uncertainty import (DEFAULT_UNCERTAINTY, generate,
                                                       parse_specs)

    bench = load_bench(args.bench)
    profile = ProfileParams(kind='sine')
    controller = make_controller(args.controller, bench, args.axis, None, args.period)
    specs = parse_specs(DEFAULT_UNCERTAINTY, args.axis)
    shown = not getattr(args, 'no_progress', False)
    compile_note('batch_kernel', shown)
    # The phases, not the rows: a callback per chunk would change the timed run.
    progress = Progress(3, 'bench --sweep', shown, 'phase')
    warm = generate(bench, specs, 4, args.seed, args.axis)
    batch.run_batch(warm.benches, controller, profile, 10 * args.period, args.period,
                    args.axis)  # loads (or compiles) the parallel kernel
    progress.advance()
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    variants = generate(bench, specs, args.n, args.seed, args.axis)
    result = batch.run_batch(variants.benches, controller, profile, args.duration, args.period,
                             args.axis, threads=args.threads or None)
    wall = time.perf_counter() - t0
    progress.advance()
    k = max(1, args.n // 10)
    single = batch.run_batch(variants.benches[:k], controller, profile, args.duration,
                             args.period, args.axis, threads=1)
    progress.advance()
    progress.close()
    simulated = args.n * args.duration
    per_core = k * args.duration / single.wall_s
    aggregate = simulated / wall
    return {
        'benchmark': 'batch sweep: closed-loop sine runs of bench variants, one axis',
        'controller': args.controller,
        'axis': args.axis,
        'kernel_backend': backend(),
        'threading_layer': batch.threading_layer(),
        'threads': result.threads,
        'cpu_count': os.cpu_count(),
        'uncertainty': list(DEFAULT_UNCERTAINTY),
        'variants': args.n,
        'seed': args.seed,
        'simulated_s_per_variant': args.duration,
        'control_period_s': args.period,
        'wall_s': wall,
        'wall_s_kernel': result.wall_s,
        'aggregate_real_time_factor': aggregate,
        'aggregate_real_time_factor_kernel': simulated / result.wall_s,
        'single_thread_real_time_factor': per_core,
        'single_thread_variants': k,
        'parallel_efficiency': aggregate / (per_core * result.threads),
        'load_average_1min_before': load_before,
        'load_average_1min_after': os.getloadavg()[0],
        'target': {'wall_s_max_for_1000x20s': 30.0, 'aggregate_real_time_factor_min': 670.0,
                   'met': aggregate >= 670.0},
        'faults': int(np.nansum(result.metrics['fault'])),
    }


#: Near-empty tasks (one row of one control tick) timed for the scheduling overhead.
OVERHEAD_TASKS = 200


def cluster_sweep_benchmark(args: argparse.Namespace) -> dict:
    """Time the sweep of ``--sweep`` locally on threads and on the Dask cluster.

    Both run the nominal bench and ``args.n`` variants. Local: drawing the variants plus the
    batch on all cores (end to end). Cluster: every chunk submitted, run (the workers draw
    their variants) and gathered; the cluster's start and warm-up are timed apart. The
    results are compared bit for bit. The scheduling overhead per chunk is the wall time of
    OVERHEAD_TASKS near-empty chunks (one row of one tick each, through the same path) times
    the worker threads, divided by the chunks: the worker time a chunk costs beyond its
    simulation, an upper bound since client and scheduler latency count in it.
    """
    from hydroservo_ros.experiment import batch
    from hydroservo_ros.experiment import distributed as dist
    from hydroservo_ros.experiment.uncertainty import (DEFAULT_UNCERTAINTY, generate,
                                                       parse_specs)

    bench = load_bench(args.bench)
    profile = ProfileParams(kind='sine')
    controller = make_controller(args.controller, bench, args.axis, None, args.period)
    controller.name = args.controller
    specs = parse_specs(DEFAULT_UNCERTAINTY, args.axis)
    batch.run_batch(bench, controller, profile, 10 * args.period, args.period,
                    args.axis)  # loads (or compiles) the parallel kernel
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    variants = generate(bench, specs, args.n, args.seed, args.axis)
    local = batch.run_batch([bench] + variants.benches, controller, profile, args.duration,
                            args.period, args.axis, threads=args.threads or None)
    local_wall = time.perf_counter() - t0
    executor = dist.executor_from_args(args)
    t0 = time.perf_counter()
    with executor:
        startup = time.perf_counter() - t0
        spec = dist.BatchSpec(profile, args.duration, args.period, args.axis)
        job = dist.Job(dist.BenchSource.of(variants), (controller,), spec, dist.identity())
        chunk = executor.chunk_rows(job)
        t0 = time.perf_counter()
        remote = executor.run_rows(job)
        remote_wall = time.perf_counter() - t0
        tasks = executor.last_tasks
        threads = executor.threads()
        tiny = dist.Job(dist.BenchSource.of(variants), (controller,),
                        dist.BatchSpec(profile, args.period, args.period, args.axis),
                        dist.identity())
        saved, executor.chunk = executor.chunk, 1
        tiny = dataclasses.replace(tiny, source=dataclasses.replace(
            tiny.source, n=min(tiny.source.n, OVERHEAD_TASKS - 1)))
        t0 = time.perf_counter()
        executor.run_rows(tiny)
        tiny_wall = time.perf_counter() - t0
        executor.chunk = saved
        tiny_tasks = executor.last_tasks
    identical = all(np.array_equal(local.metrics[k], remote.metrics[k], equal_nan=True)
                    for k in local.metrics) and np.array_equal(local.final_state,
                                                               remote.final_state)
    rows = len(variants) + 1
    overhead = tiny_wall * threads / tiny_tasks
    # Worker time of one chunk's simulation, from the local run's per-thread throughput.
    row_thread_s = local.wall_s * local.threads / rows
    return {
        'benchmark': 'batch sweep on a Dask cluster against local threads',
        'cluster': executor.where,
        'controller': args.controller,
        'variants': args.n,
        'rows': rows,
        'simulated_s_per_row': args.duration,
        'control_period_s': args.period,
        'cpu_count': os.cpu_count(),
        'local_threads': local.threads,
        'local_wall_s': local_wall,
        'local_kernel_wall_s': local.wall_s,
        'cluster_threads': threads,
        'cluster_startup_s': startup,
        'cluster_wall_s': remote_wall,
        'chunk_rows': chunk,
        'chunks': tasks,
        'speedup_vs_local_threads': local_wall / remote_wall,
        'scheduling_overhead_per_chunk_s': overhead,
        'overhead_tasks': tiny_tasks,
        'row_thread_s': row_thread_s,
        'overhead_fraction_at_chunk': overhead / (overhead + chunk * row_thread_s),
        'identical_to_local': bool(identical),
        'load_average_1min_before': load_before,
        'load_average_1min_after': os.getloadavg()[0],
    }


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print its JSON."""
    if args.ros:
        from hydroservo_ros.experiment import ros_benchmark

        return ros_benchmark.run(args)
    if args.sweep and (args.scheduler or args.cluster):
        from hydroservo_ros.experiment.distributed import ClusterError

        try:
            print(json.dumps(cluster_sweep_benchmark(args), indent=2))
        except (ClusterError, ValueError) as exc:
            print(f'bench: {exc}', file=sys.stderr)
            return 2
        return 0
    if args.sweep:
        print(json.dumps(sweep_benchmark(args), indent=2))
        return 0
    bench = load_bench(args.bench)
    profile = ProfileParams(kind='sine')
    controller = make_controller(args.controller, bench, args.axis, None, args.period)
    shown = not args.no_progress
    compile_note('closed_loop', shown)
    run_axis(bench, args.axis, controller, profile, 10 * args.period, args.period)  # compile
    progress = Progress(max(1, args.repeat) + (args.radau_window > 0) + bool(args.experiment),
                        'bench', shown, 'step')
    walls = []
    for _ in range(max(1, args.repeat)):
        t0 = time.perf_counter()
        record = run_axis(bench, args.axis, controller, profile, args.duration, args.period)
        walls.append(time.perf_counter() - t0)
        progress.advance()
    wall = statistics.median(walls)
    result = {
        'benchmark': 'closed-loop sine, one axis',
        'controller': args.controller,
        'axis': args.axis,
        'kernel_backend': backend(),
        'simulated_s': args.duration,
        'control_period_s': args.period,
        'wall_s_median': wall,
        'real_time_factor': args.duration / wall,
        'real_time_factor_best': args.duration / min(walls),
        'integration': step_statistics(bench, args.axis, record.command, args.period),
    }
    if args.radau_window > 0:
        n = min(len(record.command), int(round(args.radau_window / args.period)))
        result['radau'] = {'window_s': n * args.period,
                           **radau_error(bench, args.axis, record.command[:n], args.period)}
        progress.advance()
    if args.experiment:
        result['experiment_process_wall_s'] = time_experiment_process(args.duration)
        progress.advance()
    progress.close()
    print(json.dumps(result, indent=2))
    return 0
