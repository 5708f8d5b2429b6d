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

"""Sweeps on a dask.distributed cluster: loopback only, a LocalCluster of 2 worker processes.

Every comparison with the local run is exact (bit for bit), chunks cut across controllers
and at sizes that do not divide the rows. The fault tests kill a worker by its own PID while
its chunk runs, and point a sweep at a loopback port where no scheduler listens.
"""

import json
import os
import signal
import socket
import sys
import time

from hydroservo_ros.__main__ import main
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment import distributed as D
from hydroservo_ros.experiment import smc_bounds, sweep, tune
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.uncertainty import (DEFAULT_UNCERTAINTY, generate,
                                                   generate_range, parse_specs)
from hydroservo_ros.model.parameters import BenchParams
import numpy as np
import pytest
from requires import requires

pytestmark = requires('distributed')


BENCH = BenchParams()
SPECS = parse_specs(DEFAULT_UNCERTAINTY)
SINE = ProfileParams(kind='sine')
# Generous: the machine has 2 cores shared with other work; startup is not what is tested.
TIMEOUT = 120.0


@pytest.fixture(scope='module')
def cluster():
    with D.DaskExecutor(local_workers=2, timeout=TIMEOUT) as ex:
        yield ex


def controllers(*names):
    out = {}
    for n in names:
        out[n] = make_controller(n, BENCH, 'compression')
        out[n].name = n
    return out


def assert_same(a, b):
    assert a.metrics.keys() == b.metrics.keys()
    for key in a.metrics:
        assert np.array_equal(a.metrics[key], b.metrics[key], equal_nan=True), key
    assert np.array_equal(a.final_state, b.final_state)
    assert a.t_start == b.t_start
    assert np.array_equal(a.reference_velocity, b.reference_velocity)


def test_variants_are_drawn_from_their_index():
    whole = generate(BENCH, SPECS, 12, seed=5).benches
    for start, stop in ((0, 12), (0, 1), (3, 7), (11, 12), (5, 5)):
        assert generate_range(BENCH, SPECS, 5, start, stop) == whole[start:stop]
    lazy = generate(BENCH, SPECS, 12, seed=5, build=False)  # the client of a cluster sweep
    assert len(lazy.benches) == 12 and lazy.benches[::-1] == whole[::-1]
    source = D.BenchSource.of(lazy)
    assert len(source) == 13
    assert source.benches(0, 3) == [BENCH] + whole[:2]
    assert source.benches(4, 13) == whole[3:]


def test_chunk_of_another_version_is_refused():
    job = D.Job(D.BenchSource(BENCH), tuple(controllers('linear').values()),
                D.BatchSpec(SINE, 0.01), '0.0.1 (sources 0123456789abcdef)')
    with pytest.raises(D.ClusterError) as exc:
        D.run_chunk(job, 0, 1)
    assert '0.0.1 (sources 0123456789abcdef)' in str(exc.value)
    assert D.identity() in str(exc.value)


def test_sweep_on_the_cluster_equals_the_local_sweep(cluster):
    variants = generate(BENCH, SPECS, 8, seed=3)
    ctrls = controllers('linear', 'smc_ff_sigmoid')
    local = sweep.run_sweep(variants, ctrls, SINE, 1.5, t_start=0.5)
    seen = []
    for chunk in (5, 18):  # chunks that straddle the two controllers; one chunk for all
        cluster.chunk = chunk
        remote = sweep.run_sweep(variants, ctrls, SINE, 1.5, t_start=0.5, progress=seen.append,
                                 executor=cluster)
        assert_same(local.batch, remote.batch)
        np.testing.assert_equal(remote.nominal, local.nominal)  # NaN equals NaN here
        assert seen[-1] == 18
    assert cluster.last_tasks == 1
    assert sorted(seen[:4]) == seen[:4] and len(seen) == 4 + 1  # progress per chunk


def test_worker_killed_mid_sweep_loses_nothing(cluster):
    variants = generate(BENCH, SPECS, 15, seed=4)
    ctrls = controllers('smc_ff_sigmoid')
    local = sweep.run_sweep(variants, ctrls, SINE, 2.0)
    cluster.chunk = 2
    client = cluster.client
    killed = []

    def kill_a_busy_worker(done):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if not busy:
            return
        pid = cluster.worker_pids()[busy[0]]
        os.kill(pid, signal.SIGKILL)  # our own worker process, by its PID
        killed.append((pid, done))

    remote = sweep.run_sweep(variants, ctrls, SINE, 2.0, progress=kill_a_busy_worker,
                             executor=cluster)
    assert killed and killed[0][1] < 16, 'the worker must die before the sweep ends'
    assert_same(local.batch, remote.batch)
    # The nanny starts a replacement; the cluster stays usable.
    client.wait_for_workers(2, timeout=TIMEOUT)
    assert killed[0][0] not in cluster.worker_pids().values()


def test_tune_and_smc_bounds_on_the_cluster_equal_the_local_runs(cluster):
    cluster.chunk = 3
    variants = generate(BENCH, SPECS, 4, seed=1)
    base = sweep.build_controller('smc_ff_sigmoid', BENCH, 'compression', None, 1e-3)
    benches = [BENCH] + variants.benches
    configs = [base.config, tune.dataclasses.replace(base.config, kp=base.config.kp * 1.5)]
    args = (base, ('kp', 'ks'), benches, SINE, 1.0, 1e-3, 'compression', 0.2)
    local = tune.Problem(*args).simulate(configs)
    remote = tune.Problem(*args, executor=cluster,
                          source=D.BenchSource.of(variants)).simulate(configs)
    np.testing.assert_equal(remote, local)
    variants = generate(BENCH, SPECS, 2, seed=1)
    local = smc_bounds.evaluate_sweep(BENCH, variants, duration=1.5)
    remote = smc_bounds.evaluate_sweep(BENCH, variants, duration=1.5, executor=cluster)
    for key, rows in local['rows'].items():
        assert np.array_equal(rows, remote['rows'][key], equal_nan=True), key


def test_sweep_command_against_a_running_scheduler(cluster, tmp_path, capsys):
    # What a user types: the same sweep, local threads and --scheduler ADDRESS.
    common = ['sweep', '--controller', 'linear', '--n', '5', '--seed', '2', '--duration',
              '1.5', '--t-start', '0.5', '--no-progress']
    assert main(common + ['--out', str(tmp_path / 'local')]) == 0
    address = cluster.client.scheduler.address
    assert main(common + ['--scheduler', address, '--chunk', '4',
                          '--out', str(tmp_path / 'dask')]) == 0
    capsys.readouterr()
    docs = [json.loads((tmp_path / d / 'sweep.json').read_text()) for d in ('local', 'dask')]
    for key in ('metrics', 'nominal', 'summary', 'worst', 'factors'):
        assert docs[0][key] == docs[1][key], key
    worst = [(tmp_path / d / 'worst_linear.yaml').read_text() for d in ('local', 'dask')]
    assert worst[0] == worst[1]


def test_worker_with_another_version_is_refused(cluster):
    import hydroservo_ros

    address = cluster.client.scheduler.address
    one = sorted(cluster.worker_pids())[0]

    def set_version(value):
        hydroservo_ros.__version__ = value
        return value

    cluster.client.run(set_version, '0.0.0-other', workers=[one])
    try:
        with pytest.raises(D.ClusterError) as exc:
            with D.DaskExecutor(scheduler=address, timeout=TIMEOUT):
                pass
    finally:
        cluster.client.run(set_version, hydroservo_ros.__version__, workers=[one])
    message = str(exc.value)
    assert '\n' not in message
    assert f'{one} runs 0.0.0-other (sources' in message
    assert f'this client runs hydroservo_ros {D.identity()}' in message


def test_unreachable_scheduler_is_one_line_within_the_timeout(tmp_path, capsys):
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    started = time.monotonic()
    rc = main(['sweep', '--n', '2', '--duration', '0.5', '--no-progress', '--out',
               str(tmp_path), '--scheduler', f'tcp://127.0.0.1:{port}', '--connect-timeout',
               '2'])
    elapsed = time.monotonic() - started
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f'sweep: cannot reach the Dask scheduler at tcp://127.0.0.1:{port} '
                          'within 2 s')
    assert elapsed < 2 + 30, elapsed  # the timeout, plus room for a loaded machine


@pytest.mark.parametrize('text', ['local', 'local:0', 'remote:2', 'local:x'])
def test_bad_cluster_option(text, tmp_path, capsys):
    rc = main(['sweep', '--n', '2', '--no-progress', '--out', str(tmp_path), '--cluster', text])
    assert rc == 2
    assert 'expected local:N' in capsys.readouterr().err


@pytest.mark.slow
def test_default_sweep_needs_no_dask(tmp_path):
    # The local compiled batch with dask made unimportable; --cluster then says what to do.
    import subprocess

    code = ('import sys; sys.modules["distributed"] = None; sys.modules["dask"] = None\n'
            'from hydroservo_ros.__main__ import main\n'
            f'argv = ["sweep", "--n", "1", "--duration", "0.2", "--no-progress", "--out", '
            f'{str(tmp_path)!r}]\n'
            'print("rc", main(argv), main(argv + ["--force", "--cluster", "local:1"]))')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=600)
    assert 'rc 0 2' in proc.stdout, proc.stderr
    assert (tmp_path / 'sweep.json').exists()
    assert "pip install 'hydroservo_ros[distributed]'" in proc.stderr
