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

"""``bench --ros``: its bag analysis on a lockstep bag, and one short run on real ROS."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import write_bag
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.ros_benchmark import analyze, TARGETS
from hydroservo_ros.experiment.runner import run_experiment
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.scheduling import available_cpus
import pytest

pytestmark = pytest.mark.slow

PERIOD = 1e-3


def test_analysis_of_a_lockstep_bag_sees_a_perfect_loop(tmp_path):
    # experiment's bag: a sample every 1 ms (stamps and bag times), one command per sample
    # at the sample's time, the reference from t = 0.
    bench = load_bench()
    law = make_controller('smc_ff_sigmoid', bench, 'compression', None, PERIOD)
    record = run_experiment(bench, {'compression': law}, ProfileParams(kind='sine'), 2.0,
                            PERIOD)
    figures = analyze(write_bag(record, tmp_path / 'run'), 'compression', PERIOD, 1.5)
    position = figures['position']
    assert position['grid'] == 1500
    assert position['recorded'] in (1500, 1501)          # both window ends included
    assert position['interval_from_stamps_ms'] == pytest.approx(
        {'p50': 1.0, 'p99': 1.0, 'max': 1.0}, abs=1e-6)
    assert position['interval_from_receive_ms']['max'] == pytest.approx(1.0, abs=1e-6)
    assert figures['commands']['per_position_sample'] == pytest.approx(1.0, abs=2e-3)
    # no controller /diagnostics in an experiment bag: no delay figures
    assert figures['sensor_to_command_ms']['windows'] == 0
    assert figures['plant_sim']['achieved_rate_hz_median'] is None   # not a plant_sim bag


def test_bench_ros_runs_the_graph_and_prints_its_table(tmp_path):
    """Both axes, both layouts, real time and lockstep: tables, verdicts, JSON to a file."""
    pytest.importorskip('rclpy')
    cpus = sorted(available_cpus())      # the graph on the last CPU, the recorder on the first
    figures = tmp_path / 'figures.json'
    result = subprocess.run(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', '--duration', '3',
         '--axes', 'both', '--process', 'composed,separate', '--cpu-affinity', str(cpus[-1]),
         '--recorder-cpu-affinity', str(cpus[0]), '--machine-probe', '0.5', '--keep',
         str(tmp_path), '--json', str(figures)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    out = result.stdout
    # progress on stderr, one table per run and the verdict line on stdout
    assert '[1/4] composed_events, axes both: running 4 s in real time' in result.stderr
    for name in ('composed_events', 'composed_lockstep_events', 'events', 'lockstep_events'):
        assert f'\n{name} (' in '\n' + out, out
    for label, threshold in TARGETS.values():
        assert label in out and threshold in out
    for axis in ('compression', 'traction'):
        assert f'samples at the controller                {axis}' in out
    verdicts = [line for line in out.splitlines() if line.strip().startswith('verdict: ')]
    assert len(verdicts) == 2 and all('targets met' in v for v in verdicts), verdicts
    assert out.rstrip().splitlines()[-1].startswith('bench --ros: ')
    assert out.rstrip().endswith('of 2 real-time runs met every target')
    data = json.loads(figures.read_text())
    composed, composed_lockstep, run, lockstep = data['runs']
    assert (composed['process'], run['process']) == ('composed', 'separate')
    assert (run['cpu_affinity'], run['recorder_cpu_affinity']) == (str(cpus[-1]), str(cpus[0]))
    for name, cpu in (('plant_sim', cpus[-1]), ('recorder', cpus[0])):
        log = (tmp_path / 'events' / f'{name}.log').read_text()
        assert f'[{name}]: scheduling: CPUs {cpu} for ' in log, log[-2000:]
    # the nodes' own scheduling: asked for by default, reported; the recorder's default
    assert run['realtime_priority'] is None
    assert all(line.startswith('SCHED_FIFO priority 50') or 'refused' in line
               for name, lines in run['scheduling'].items() if name != 'recorder'
               for line in lines if 'CPUs' not in line), run['scheduling']
    assert not any('SCHED_FIFO' in line for line in run['scheduling']['recorder'])
    assert set(run['cpu_percent']) == {
        'recorder', 'plant_sim', 'smc_controller_compression', 'smc_controller_traction',
        'reference_compression', 'reference_traction'}
    assert set(composed['cpu_percent']) == {'recorder', 'sim_graph'}
    for realtime in (composed, run):
        assert realtime['exit_codes'] == dict.fromkeys(realtime['exit_codes'], 0)
        assert set(realtime['targets']) == set(TARGETS)
        assert realtime['targets']['cpu'] is (None if realtime is run else
                                              realtime['cpu_percent_graph'] < 100.0)
        for axis, f in realtime['axis'].items():
            assert f['position']['grid'] == 3000 and f['position']['recorded'] > 100
            assert f['position']['interval_from_stamps_ms']['p50'] >= 1.0 - 1e-9
            assert f['commands']['recorded'] > 100
            tracking = f['tracking']
            assert tracking['controller'] == 'smc_ff_sigmoid'
            assert 1.0 < tracking['lockstep_max_abs_error_mm'] < 10.0
            assert tracking['max_abs_error_mm'] > 0.0
    # Lockstep: both axes' bags equal the offline run; duration + 1 s simulated, every sample.
    for stepped in (composed_lockstep, lockstep):
        assert stepped['exit_codes'] == dict.fromkeys(stepped['exit_codes'], 0)
        for axis, f in stepped['axis'].items():
            assert f['simulated_s'] == pytest.approx(4.0)
            assert f['samples_simulated'] == 4001
            assert f['samples_recorded'] >= 0.75 * 4001
            assert f['max_abs_dx_m'] < 1e-9 and f['max_abs_du'] < 1e-9, f
            assert 0.0 < f['real_time_factor'] < 100.0


def test_bench_ros_prints_its_figures_as_json_on_stdout_with_json_dash(tmp_path):
    pytest.importorskip('rclpy')
    result = subprocess.run(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', '--duration', '2',
         '--clocks', 'realtime', '--machine-probe', '0', '--json', '-'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(result.stdout)                 # nothing else on stdout
    assert [r['process'] for r in data['runs']] == ['composed']    # the launch file's layout
    assert 'verdict: ' in result.stderr and 'bench --ros: ' in result.stderr


def test_bench_ros_stopped_by_sigterm_stops_the_graph_it_started(tmp_path):
    """The graph's processes are in sessions of their own: a SIGTERM of the bench stops them."""
    pytest.importorskip('rclpy')
    bench = subprocess.Popen(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', '--duration', '60',
         '--process', 'separate', '--clocks', 'realtime', '--machine-probe', '0',
         '--keep', str(tmp_path)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def graph_pids():
        pids = []
        for pid in filter(str.isdigit, os.listdir('/proc')):
            try:
                cmdline = Path(f'/proc/{pid}/cmdline').read_bytes()
            except OSError:
                continue
            if str(tmp_path).encode() in cmdline and int(pid) != bench.pid:
                pids.append(int(pid))
        return pids
    try:
        end = time.monotonic() + 120.0
        log = tmp_path / 'events' / 'reference.log'
        while not (log.exists() and 'profile time starts' in log.read_text()):
            assert bench.poll() is None and time.monotonic() < end, bench.stderr.read()[-3000:]
            time.sleep(0.2)
        assert graph_pids(), 'the graph runs'
        bench.send_signal(signal.SIGTERM)
        assert bench.wait(timeout=120) == 128 + signal.SIGTERM
        assert graph_pids() == []
        assert 'shutdown: neutral published' in (tmp_path / 'events' /
                                                 'smc_controller.log').read_text()
    finally:
        if bench.poll() is None:
            bench.kill()
        for pid in graph_pids():
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize('option', ['--cpu-affinity', '--recorder-cpu-affinity'])
def test_bench_ros_refuses_a_bad_cpu_list(option):
    result = subprocess.run(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', option, '0-x'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    assert f"{option} '0-x': '0-x' is not a CPU number or range; allowed: CPUs of" in \
        result.stderr


def test_bench_ros_refuses_a_bad_realtime_priority():
    result = subprocess.run(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', '--realtime-priority', '100'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr[-3000:]
    assert '--realtime-priority 100: allowed 0 (the default scheduler) to 99' in result.stderr
