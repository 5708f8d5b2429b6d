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

"""Batches beyond one machine: chunks of rows on a dask.distributed cluster.

``sweep``, ``tune`` and ``smc-bounds --vary`` take ``--scheduler tcp://HOST:8786`` (a running
Dask scheduler) or ``--cluster local:N`` (a LocalCluster of N worker processes on this
machine). Without either they run the local compiled batch on threads, and Dask is not
needed; with one, the ``distributed`` extra (``pip install hydroservo_ros[distributed]``).

A batch is rows of (bench, controller) pairs, row r running controller ``r // B`` on bench
``r % B`` of B benches (bench 0 the nominal one, bench i >= 1 variant i - 1). The rows are
cut into chunks of consecutive rows; each chunk is one task, one
:func:`~hydroservo_ros.experiment.batch.run_batch` call on a worker. A task carries the
recipe of its benches (nominal bench, uncertainty specifications, seed), not the benches:
the worker draws its variants from their indices
(:func:`~hydroservo_ros.experiment.uncertainty.generate_range`), and every chunk takes the
reference and sensor noise of the nominal bench, so a row's result does not depend on the
chunk it lands in, nor on the worker or the number of workers: the same seed gives the
results of the local run, bit for bit.

Faults: a task is a pure function of its arguments, so when a worker dies the scheduler
runs its chunks again elsewhere and the result is complete and identical. An unreachable
scheduler gives a one-line :class:`ClusterError` after ``--connect-timeout`` seconds. Every
worker must run the same hydroservo_ros (version and a digest of its sources, which decide
the compiled kernels); a worker that differs is refused with both versions named, when the
client connects and again by each task (for workers that join later).

Workers compile nothing twice: numba caches the kernels on disk (``hydroservo_ros.model._jit``,
keyed by the sources), so a worker on this machine loads what the client compiled, and a
remote worker compiles once per installation. Each worker process runs one kernel at a time
on all the threads Dask gives it (``dask worker --nthreads``).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import functools
import math
import threading
import time
from typing import Any, Callable, Sequence
import uuid

from hydroservo_ros.experiment.batch import (BatchResult, first_index, METRIC_NAMES,
                                             reference_trajectory, run_batch)
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.uncertainty import generate_range, UncertainSpec, VariantSet
from hydroservo_ros.model.parameters import BenchParams
import numpy as np

#: Seconds to wait for the scheduler (and, for --cluster, the workers) before giving up.
DEFAULT_CONNECT_TIMEOUT = 10.0
#: Smallest chunk, in simulated control ticks (rows x ticks per row): 50 rows of 20 s, about
#: 0.65 s of one idle core. ``bench --sweep --cluster local:2`` measured 0.53 s of worker time
#: per chunk of scheduling overhead on this 2-core machine at a load average of 12-23, where
#: a 20 s row took 0.40 s: 1.3 rows, so 50-row chunks keep it under 3 %.
MIN_CHUNK_TICKS = 1_000_000
#: Chunks per worker thread at least, when the batch is large enough: balances the load.
CHUNKS_PER_THREAD = 8


class ClusterError(RuntimeError):
    """The cluster cannot be used (unreachable, wrong versions, a failed chunk): one line."""


# --- what a task runs ----------------------------------------------------------------------

@dataclass(frozen=True)
class BenchSource:
    """The benches of a batch by index, drawn where they are needed.

    Bench 0 is ``base``; bench i >= 1 is variant i - 1 of ``generate(base, specs, n, seed)``.

    Attributes:
        base: Nominal bench.
        specs: Uncertainty specifications (empty with n = 0).
        seed: Seed of the draws.
        n: Number of variants.
    """

    base: BenchParams
    specs: tuple[UncertainSpec, ...] = ()
    seed: int = 0
    n: int = 0

    @classmethod
    def of(cls, variants: VariantSet | None, base: BenchParams | None = None) -> BenchSource:
        """Return the source of ``[variants.base] + variants.benches`` (``[base]`` if None)."""
        if variants is None:
            return cls(base)
        return cls(variants.base, tuple(variants.specs), variants.seed, len(variants))

    def __len__(self) -> int:
        """Return the number of benches, the nominal one included."""
        return self.n + 1

    def benches(self, start: int, stop: int) -> list[BenchParams]:
        """Return benches ``start`` to ``stop - 1``."""
        out = [self.base] if start == 0 and stop > 0 else []
        a, b = max(start, 1) - 1, stop - 1
        if b > a:
            out += generate_range(self.base, self.specs, self.seed, a, b)
        return out


@dataclass(frozen=True)
class BatchSpec:
    """Everything of a batch but its rows (the arguments of run_batch after the rows)."""

    profile: ProfileParams
    duration: float
    control_period: float = 1e-3
    axis: str = 'compression'
    t_start: float = 0.0
    bounds: bool = False
    settle: float = 0.5
    initial_position: float | None = None

    @property
    def ticks(self) -> int:
        """Return the samples of one row."""
        return int(round(self.duration / self.control_period)) + 1


@dataclass(frozen=True)
class Job:
    """A batch as shipped to the workers: benches, controllers, settings, expected version."""

    source: BenchSource
    controllers: tuple[Any, ...]
    spec: BatchSpec
    identity: str

    @property
    def rows(self) -> int:
        """Return the number of rows: every controller on every bench."""
        return len(self.controllers) * len(self.source)


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    from hydroservo_ros.model._jit import _source_hash

    return _source_hash()


def identity() -> str:
    """Return this process's hydroservo_ros: ``VERSION (sources DIGEST)``."""
    import hydroservo_ros

    return f'{hydroservo_ros.__version__} (sources {_source_digest()})'


_KERNEL_LOCK = threading.Lock()


def _worker_threads() -> int | None:
    try:
        from distributed import get_worker

        return int(get_worker().state.nthreads)
    except (ImportError, ValueError, AttributeError):
        return None


def run_chunk(job: Job, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulate rows ``start`` to ``stop - 1`` of ``job`` (a task, run on a worker).

    Returns:
        The (rows, len(METRIC_NAMES)) metrics and the (rows, 4) final states.

    Raises:
        ClusterError: this worker runs another hydroservo_ros than the client.
    """
    mine = identity()
    if mine != job.identity:
        raise ClusterError(f'worker runs hydroservo_ros {mine}, the client '
                           f'{job.identity}: install the same version on every worker')
    per = len(job.source)
    # The chunk's benches: one index range, two when it wraps to the next controller.
    first, last = start % per, (stop - 1) % per
    if stop - start >= per:
        ranges = [(0, per)]
    elif first <= last:
        ranges = [(first, last + 1)]
    else:
        ranges = [(first, per), (0, last + 1)]
    pool = {}
    for lo, hi in ranges:
        pool.update(zip(range(lo, hi), job.source.benches(lo, hi)))
    benches = [pool[r % per] for r in range(start, stop)]
    ctrls = [job.controllers[r // per] for r in range(start, stop)]
    s = job.spec
    # One kernel at a time per process: numba's default threading layer is not re-entrant.
    with _KERNEL_LOCK:
        res = run_batch(benches, ctrls, s.profile, s.duration, s.control_period, s.axis,
                        s.t_start, bounds=s.bounds, settle=s.settle,
                        threads=_worker_threads(), initial_position=s.initial_position,
                        reference=job.source.base)
    metrics = np.column_stack([res.metrics[k] for k in METRIC_NAMES])
    return metrics, res.final_state


def _warm_up() -> str:
    """Load (or compile) the batch kernel in this worker; return its identity."""
    from hydroservo_ros.control.simple import OpenLoop, OpenLoopParams

    run_batch(BenchParams(), OpenLoop(OpenLoopParams(command=0.0)), ProfileParams(kind='hold'),
              2e-3, 1e-3, threads=1)
    return identity()


# --- the client side -----------------------------------------------------------------------

def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError('--scheduler and --cluster need dask.distributed: pip install '
                           "'hydroservo_ros[distributed]'") from None
    return distributed


def _one_line(exc: BaseException) -> str:
    text = ' '.join(str(exc).split())
    return text or type(exc).__name__


def parse_cluster(text: str) -> int:
    """Return N of ``local:N``.

    Raises:
        ValueError: another form, or N < 1.
    """
    kind, _, count = text.partition(':')
    if kind != 'local' or not count.isdigit() or int(count) < 1:
        raise ValueError(f'--cluster {text!r}: expected local:N with N >= 1 worker processes')
    return int(count)


class DaskExecutor:
    """Runs batches on a dask.distributed cluster; a context manager.

    Args:
        scheduler: Address of a running scheduler (tcp://host:8786), or None.
        local_workers: Start a LocalCluster of this many worker processes (one thread each)
            instead, or None.
        chunk: Rows per task (None: :func:`chunk_rows`).
        timeout: Seconds to wait for the scheduler and the workers.

    Raises:
        ClusterError: from ``__enter__``: distributed missing, scheduler unreachable, no
            worker within the timeout, or a worker with another hydroservo_ros.
    """

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None,
                 chunk: int | None = None, timeout: float = DEFAULT_CONNECT_TIMEOUT) -> None:
        if (scheduler is None) == (local_workers is None):
            raise ValueError('give a scheduler address or a number of local workers')
        self.scheduler = scheduler
        self.local_workers = local_workers
        self.chunk = chunk
        self.timeout = float(timeout)
        self.client = None
        self.cluster = None
        #: Tasks submitted and wall time of the last batch (for the benchmark).
        self.last_tasks = 0
        self.last_wall_s = 0.0

    @property
    def where(self) -> str:
        """Return a description of the cluster for messages."""
        if self.scheduler is not None:
            return f'the Dask scheduler at {self.scheduler}'
        return f'a local Dask cluster of {self.local_workers} worker processes'

    def __enter__(self) -> DaskExecutor:
        """Connect (or start the local cluster), check the workers, warm them up."""
        distributed = _import_distributed()
        if self.local_workers is not None:
            # Compile (or load) the kernels here first: the workers then load them from the
            # disk cache instead of each compiling them at once.
            _warm_up()
        try:
            if self.scheduler is not None:
                self.client = distributed.Client(self.scheduler, timeout=self.timeout,
                                                 set_as_default=False)
            else:
                self.cluster = distributed.LocalCluster(
                    n_workers=self.local_workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, host='127.0.0.1')
                self.client = distributed.Client(self.cluster, timeout=self.timeout,
                                                 set_as_default=False)
            self.client.wait_for_workers(1, timeout=self.timeout)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ClusterError(f'cannot reach {self.where} within {self.timeout:g} s: '
                               f'{_one_line(exc)}') from None
        except Exception:
            self.close()
            raise
        try:
            self.check_workers()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the client (and the local cluster)."""
        self.close()

    def close(self) -> None:
        """Close the client and the local cluster, if any."""
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    def worker_pids(self) -> dict[str, int]:
        """Return the PID of every worker process, by worker address."""
        import os

        return self.client.run(os.getpid)

    def check_workers(self) -> dict[str, str]:
        """Load the kernels on every worker and refuse those with another hydroservo_ros.

        Returns:
            Worker address -> identity.

        Raises:
            ClusterError: a worker runs another version or other sources.
        """
        found = self.client.run(_warm_up)
        mine = identity()
        other = {addr: who for addr, who in found.items() if who != mine}
        if other:
            named = '; '.join(f'{addr} runs {who}' for addr, who in sorted(other.items()))
            raise ClusterError(f'refused {len(other)} worker(s) of {self.where}: {named}; '
                               f'this client runs hydroservo_ros {mine}')
        return found

    def threads(self) -> int:
        """Return the total number of worker threads."""
        return int(sum(self.client.nthreads().values())) or 1

    def chunk_rows(self, job: Job) -> int:
        """Rows per task: at least MIN_CHUNK_TICKS of simulation, CHUNKS_PER_THREAD a thread.

        Fewer, larger chunks when the rows are few; never below one row.
        """
        if self.chunk:
            return max(1, int(self.chunk))
        floor = math.ceil(MIN_CHUNK_TICKS / job.spec.ticks)
        balanced = math.ceil(job.rows / (CHUNKS_PER_THREAD * self.threads()))
        return max(1, floor, balanced)

    def run_rows(self, job: Job, progress: Callable[[int], None] | None = None) -> BatchResult:
        """Run every row of ``job`` on the cluster; rows return in order, as a BatchResult.

        Args:
            job: The batch.
            progress: Called with the number of rows finished so far, as chunks return.

        Raises:
            ClusterError: a chunk failed (its error, on one line).
        """
        distributed = _import_distributed()
        rows = job.rows
        size = self.chunk_rows(job)
        bounds = [(a, min(rows, a + size)) for a in range(0, rows, size)]
        tag = uuid.uuid4().hex[:8]
        started = time.perf_counter()
        futures = {}
        for a, b in bounds:
            fut = self.client.submit(run_chunk, job, a, b, key=f'hydroservo-{tag}-{a}',
                                     pure=False)
            futures[fut.key] = (fut, a, b)
        metrics = np.empty((rows, len(METRIC_NAMES)))
        final = np.empty((rows, 4))
        done = 0
        try:
            pending = distributed.as_completed([v[0] for v in futures.values()],
                                               with_results=True, loop=self.client.loop)
            for fut, (m, f) in pending:
                _, a, b = futures[fut.key]
                metrics[a:b], final[a:b] = m, f
                done += b - a
                if progress is not None:
                    progress(done)
        except ClusterError:
            raise
        except Exception as exc:  # noqa: B902 - any task error ends the batch, on one line
            raise ClusterError(f'a chunk failed on {self.where}: {type(exc).__name__}: '
                               f'{_one_line(exc)}') from None
        finally:
            for fut, _, _ in futures.values():
                fut.release()
        wall = time.perf_counter() - started
        self.last_tasks, self.last_wall_s = len(bounds), wall
        s = job.spec
        t, ref_pos, ref_vel = reference_trajectory(job.source.base, s.profile, s.duration,
                                                   s.control_period, s.axis)
        k_start = first_index(t, s.t_start)
        per = len(job.source)
        names = [getattr(job.controllers[r // per], 'name', type(job.controllers[r // per])
                         .__name__) for r in range(rows)]
        return BatchResult({k: metrics[:, j].copy() for j, k in enumerate(METRIC_NAMES)},
                           final, names, t, ref_pos, ref_vel,
                           float(t[k_start]) if k_start < t.size else float(s.t_start), wall,
                           self.threads(), axis=s.axis, control_period=float(s.control_period))

    def run_batch(self, source: BenchSource, controllers: Sequence[Any], spec: BatchSpec,
                  progress: Callable[[int], None] | None = None) -> BatchResult:
        """Run every controller on every bench of ``source`` (controller-major rows)."""
        return self.run_rows(Job(source, tuple(controllers), spec, identity()), progress)


# --- command line --------------------------------------------------------------------------

def add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --scheduler, --cluster, --chunk and --connect-timeout."""
    group = parser.add_argument_group(
        'distributed', 'run the simulations on a dask.distributed cluster (needs the '
        'distributed extra); default: this machine, threads')
    where = group.add_mutually_exclusive_group()
    where.add_argument('--scheduler', default=None, metavar='ADDRESS',
                       help='address of a running Dask scheduler, e.g. tcp://host:8786')
    where.add_argument('--cluster', default=None, metavar='local:N',
                       help='start a local Dask cluster of N worker processes')
    group.add_argument('--chunk', type=int, default=None, metavar='ROWS',
                       help='runs per task (default: enough to keep the scheduling under '
                            '5 %% of the run, and several tasks per worker thread)')
    group.add_argument('--connect-timeout', type=float, default=DEFAULT_CONNECT_TIMEOUT,
                       metavar='S', help='seconds to wait for the scheduler and its workers '
                       '(default: %(default)s)')


def executor_from_args(args: argparse.Namespace) -> DaskExecutor | None:
    """Return the (not yet entered) executor the options ask for, or None for local threads.

    Raises:
        ValueError: a bad --cluster or --chunk.
    """
    scheduler = getattr(args, 'scheduler', None)
    cluster = getattr(args, 'cluster', None)
    chunk = getattr(args, 'chunk', None)
    if chunk is not None and chunk < 1:
        raise ValueError(f'--chunk = {chunk} must be at least 1')
    if scheduler is None and cluster is None:
        return None
    workers = parse_cluster(cluster) if cluster is not None else None
    return DaskExecutor(scheduler, workers, chunk,
                        getattr(args, 'connect_timeout', DEFAULT_CONNECT_TIMEOUT))
