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

"""``python -m hydroservo_ros bench --ros``: the real-time ROS graph measured, as JSON.

A benchmark, not a test: it starts the simulated bench as real processes (recorder,
plant_sim, the controller node, reference; each ``python -m hydroservo_ros.nodes.<node>``
with the shipped parameter files and ``-p executor:=<kind>``), runs ``--duration`` seconds
of the reference's sine in real time, once per executor of ``--executors`` and per process
layout of ``--process`` (``separate``: a process per node; ``composed``: plant_sim, the
reference and the controller in one ``python -m hydroservo_ros.nodes.sim_graph`` process on
one executor, the recorder still a process of its own), and prints per run, from the
recorder's bag and /proc:

- ``position``: samples recorded in the window against plant_sim's grid (duration / period;
  a sample plant_sim skipped after a late tick counts as missing), their rate, and the
  sample interval p50/p99/max from the header stamps and from the recorder's receive times;
- ``commands``: valve commands recorded, per position sample;
- ``controller_samples``: the position samples the controller received (one command each,
  from its own ``computed`` + ``neutral`` counts on /diagnostics between its first and last
  status in the window) per second and against the grid: what reached the controller, where
  ``position`` is what reached the recorder (a separate process that may lose samples);
- ``sensor_to_command_ms``: the controller's own measure (command time minus the sample's
  stamp; its timing monitor's p50 and p95 over each /diagnostics window of ``timing_window``
  periods, and the p99 over every command since its previous report): the median over the
  windows of p50 and p95, the largest p95 and p99, the windows with a
  computed command (a window in which the controller stayed neutral has none). Receive
  times at the recorder are no measure of it: a recorder that lags stamps its backlog late;
- ``cpu_percent``: per process, user + system time over the window (100 = one core);
  ``cpu_percent_graph``: the processes of plant_sim, reference and controller together (the
  recorder left out);
- ``plant_sim``: its achieved rate and late ticks (its /diagnostics);
- ``controller``: its timing-monitor trips and the neutral episodes it logged;
- ``tracking``: max |e| over the window and its ratio to the offline lockstep run of the
  same configuration (:func:`hydroservo_ros.experiment.runner.run_axis`);
- ``cpu_steal_percent``: CPU time the hypervisor took from the machine during the run;
  and once, ``machine_wakeup_latency_ms``: how late an idle process that sleeps to each
  period wakes up, before and after the runs (``--machine-probe`` s each,
  :mod:`hydroservo_ros.experiment.machine`): the floor under every delay and interval
  figure of the graph on this machine at this time.

With ``--clocks`` including ``lockstep`` (the default runs both), one more run per process
layout puts every node in lockstep (use_sim_time, ``clock_mode: lockstep``, plant_sim's
``lockstep_end_time`` at
``--duration`` + 1 s, events executor) and prints ``real_time_factor`` (simulated s per wall s
from plant_sim's first answered sample to its end of run, its own log line), the samples
recorded, ``max_abs_dx_m`` and ``max_abs_du`` (the bag's measured positions and commands
against :func:`~hydroservo_ros.experiment.runner.run_axis` of the same files, sample by
sample) and the CPU per node over the run.

``bench --ros --rig`` measures the rig path instead, over CAN in a private network
namespace (:mod:`hydroservo_ros.experiment.rig_benchmark`: command frame rate and intervals
from an independent bus listener, the bridge's counters and kernel drops, CPU per process,
then a ``--burst`` of garbage frames); ``--duration`` is its window, the first of
``--executors`` its nodes' executor.

The graph is private: a random ROS_DOMAIN_ID (101-232), discovery on localhost only, Fast
DDS over shared memory (unless FASTDDS_BUILTIN_TRANSPORTS is set). Needs rclpy in the
interpreter's environment (the ``ros`` extra or a sourced Jazzy); this module itself does
not import it. The numbers depend on what else runs on the machine: the load average is
printed with them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

from hydroservo_ros import graph, topics
from hydroservo_ros.experiment import machine
import numpy as np

#: Node process name -> module of its console script.
MODULES = {'recorder': 'recorder', 'plant_sim': 'plant_sim', 'reference': 'reference',
           'linear_controller': 'linear_controller', 'smc_controller': 'smc_controller'}
NS = 1_000_000_000
CLK_TCK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``bench --ros`` (next to those of ``bench``)."""
    parser.add_argument('--ros', action='store_true',
                        help='measure the real-time ROS graph instead (needs rclpy)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help="--ros: SCHED_FIFO priority (1-99) of the graph's nodes in the "
                             'real-time runs (the recorder and lockstep runs: the default '
                             'scheduler); needs root, CAP_SYS_NICE or an rtprio limit '
                             '(default: 0, the default scheduler)')
    parser.add_argument('--cpu-affinity', default='', metavar='CPUS',
                        help="--ros: CPUs of the graph's processes (every thread; taskset -c "
                             "form, e.g. 1), their cpu_affinity parameter; '': every CPU "
                             '(default: %(default)r)')
    parser.add_argument('--recorder-cpu-affinity', default='', metavar='CPUS',
                        help="--ros: CPUs of the recorder's threads, e.g. 0; '': every CPU "
                             '(default: %(default)r)')
    parser.add_argument('--executors', default='events,single',
                        help='--ros: executors to run, comma separated, from events and '
                             'single (default: %(default)s)')
    parser.add_argument('--rig', action='store_true',
                        help='--ros: measure the rig path instead: rig emulator, can_bridge, '
                             'smc_controller and reference over CAN (udp_multicast) in a '
                             'private network namespace (needs root), then a burst of '
                             'garbage frames (hydroservo_ros.experiment.rig_benchmark)')
    parser.add_argument('--burst', type=int, default=10000, metavar='N',
                        help='--ros --rig: garbage frames sent after the window, 0: none '
                             '(default: %(default)s)')
    parser.add_argument('--process', default='separate',
                        help='--ros: process layouts to run, comma separated: separate (a '
                             'process per node) and composed (plant_sim, reference and '
                             'controller in one sim_graph process, one executor) '
                             '(default: %(default)s)')
    parser.add_argument('--clocks', default='realtime,lockstep',
                        help='--ros: clock modes to run, comma separated: realtime (once per '
                             'executor) and lockstep (/clock, events executor) '
                             '(default: %(default)s)')
    parser.add_argument('--node-controller', choices=('smc', 'linear'), default='smc',
                        help='--ros: controller node, with its shipped parameter file '
                             '(default: %(default)s)')
    parser.add_argument('--keep', type=Path, default=None, metavar='DIR',
                        help="--ros: keep each run's bag and node logs in DIR/<run> "
                             '(<executor>, lockstep_<executor>, composed_<executor>, ...; '
                             'default: a temporary directory, removed)')
    parser.add_argument('--config-dir', type=Path, default=None,
                        help='--ros: directory of the parameter files (default: the shipped '
                             'config/)')
    parser.add_argument('--machine-probe', type=float, default=5.0, metavar='S',
                        help="--ros: seconds of the machine's own 1 kHz wake-up latency "
                             'measured before and after the runs, 0 to skip '
                             '(hydroservo_ros.experiment.machine; default: %(default)s)')


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'SHM')
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(random.SystemRandom().randint(101, 232)),
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


class Process:
    """One child process in a session of its own, with its log file.

    Args:
        name: Its name in the figures.
        argv: The command.
        log: The log file (stdout and stderr).
        env: Its environment.
        cwd: Its working directory (None: this one).
    """

    def __init__(self, name: str, argv: list[str], log: Path, env: dict[str, str],
                 cwd: Path | None = None) -> None:
        self.name = name
        self.log = log
        self._file = open(log, 'wb')
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._file,
                                     stderr=subprocess.STDOUT, env=env, cwd=cwd,
                                     start_new_session=True)

    def output(self) -> str:
        return self.log.read_text(errors='replace')

    def cpu_s(self) -> float:
        """User + system CPU time of the process so far [s] (Linux /proc)."""
        fields = Path(f'/proc/{self.proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK

    def stop(self, timeout: float = 30.0) -> int:
        code = stop_group(self.proc, timeout)
        self._file.close()
        return code


def stop_group(proc: subprocess.Popen, timeout: float) -> int:
    """SIGINT the process group of ``proc`` (SIGKILL after ``timeout`` s); its exit code."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait()


def _wait_for(proc: Process, text: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while text not in proc.output():
        if proc.proc.poll() is not None or time.monotonic() > end:
            raise RuntimeError(f'{proc.name}: no {text!r} within {timeout:g} s (exit code '
                               f'{proc.proc.poll()}); log {proc.log}:\n{proc.output()[-2000:]}')
        time.sleep(0.1)


def composed_argv(config: Path, controller: str, executor: str,
                  extra_params: Path | None = None, priority: int = 0,
                  cpu_affinity: str = '') -> list[str]:
    """Return the sim_graph command of the graph ``run_graph`` runs as separate processes.

    The same files and choices: the controller's variant and the reference's profile as its
    files say (sim_graph, like sim.launch.py, applies its own); with ``extra_params`` (a
    global parameter file whose section names plant_sim alone: its ``lockstep_end_time``)
    the lockstep clock.
    """
    from hydroservo_ros.params import read_ros_params
    node = f'{controller}_controller'
    law = read_ros_params(config / f'{node}.yaml', node)
    profile = read_ros_params(config / 'reference.yaml', 'reference').get('profile', {})
    argv = [sys.executable, '-m', 'hydroservo_ros.nodes.sim_graph', '--controller', controller,
            '--axis', 'compression', '--profile', str(profile.get('kind', 'sine')),
            '--config-dir', str(config), '--executor', executor,
            '--realtime-priority', str(priority), '--cpu-affinity', cpu_affinity]
    if 'variant' in law:
        argv += ['--variant', str(law['variant'])]
    if extra_params is None:
        return argv
    return argv + ['--clock', 'lockstep', '--ros-args', '--params-file', str(extra_params)]


def run_graph(config: Path, controller: str, executor: str, duration: float,
              work: Path, lockstep: bool = False, process: str = 'separate',
              priority: int = 0, cpu_affinity: str = '',
              recorder_cpu_affinity: str = '') -> dict[str, Any]:
    """Run the graph once; return the bag path, CPU per process and the exit codes.

    With ``lockstep`` every node runs with use_sim_time and ``clock_mode: lockstep``; the run
    lasts until plant_sim logs the end of ``duration`` s of simulated time (its
    ``lockstep_end_time``), and its log line gives the speed. With ``process='composed'``
    plant_sim, the controller and the reference are one process, ``sim_graph``
    (:func:`composed_argv`). ``priority``: the graph's nodes' ``realtime_priority``
    (SCHED_FIFO; the recorder keeps the default scheduler). ``cpu_affinity`` and
    ``recorder_cpu_affinity``: the ``cpu_affinity`` parameter of the graph's nodes and of
    the recorder ('': every CPU).
    """
    env = _env()
    work.mkdir(parents=True, exist_ok=True)
    bag = work / 'bag'
    node = f'{controller}_controller'
    end_time = float(duration + 1.0)
    files = {'recorder': ['recorder.yaml'], 'plant_sim': ['bench.yaml', 'plant_sim.yaml'],
             node: [f'{node}.yaml'], 'reference': ['reference.yaml']}

    def start(name: str, *extra: str) -> Process:
        args = ['--ros-args']
        for f in files[name]:
            args += ['--params-file', str(config / f)]
        args += ['-p', f'executor:={executor}', *extra]
        if priority and name != 'recorder':
            args += ['-p', f'realtime_priority:={priority}']
        cpus = recorder_cpu_affinity if name == 'recorder' else cpu_affinity
        if cpus:
            args += ['-p', f'cpu_affinity:={cpus}']
        if lockstep:
            args += ['-p', 'use_sim_time:=true']
            if name == 'recorder':
                args += ['-p', f'await_publishers:={graph.recorder_awaits("compression")}']
            else:
                args += ['-p', 'clock_mode:=lockstep']
            if name == 'plant_sim':
                args += ['-p', 'lockstep_axes:=compression', '-p',
                         f'lockstep_end_time:={end_time!r}', '-p', 'lockstep_wait_for:=recorder']
        return Process(name, [sys.executable, '-m', f'hydroservo_ros.nodes.{MODULES[name]}',
                              *args], work / f'{name}.log', env)

    procs: dict[str, Process] = {}
    try:
        procs['recorder'] = start('recorder', '-p', f'output:={bag}')
        _wait_for(procs['recorder'], 'recording', 120.0)
        if process == 'composed':
            extra = work / 'plant_sim_lockstep.yaml' if lockstep else None
            if extra is not None:
                extra.write_text(f'plant_sim:\n  ros__parameters:\n    lockstep_end_time: '
                                 f'{end_time!r}\n    lockstep_wait_for: recorder\n')
            procs['sim_graph'] = Process('sim_graph', composed_argv(
                config, controller, executor, extra, priority, cpu_affinity),
                work / 'sim_graph.log', env)
            plant = controller_proc = reference = procs['sim_graph']
        else:
            plant = procs['plant_sim'] = start('plant_sim')
            controller_proc = procs[node] = start(node)
        _wait_for(controller_proc, 'controller on axis', 120.0)
        if process != 'composed':
            reference = procs['reference'] = start('reference')
        # Not the controller's "control resumed": where the graph cannot keep its rate the
        # timing monitor may hold the controller neutral from the start.
        _wait_for(reference, 'profile time starts', 120.0)
        cpu0 = {name: p.cpu_s() for name, p in procs.items()}
        t0 = time.monotonic()
        if lockstep:
            _wait_for(plant, 'lockstep: end of run', 60.0 + 60.0 * duration)
        else:
            time.sleep(duration + 1.0)
        wall = time.monotonic() - t0
        cpu = {name: 100.0 * (p.cpu_s() - cpu0[name]) / wall for name, p in procs.items()}
    finally:
        codes = {}
        for name in ('reference', node, 'plant_sim', 'sim_graph', 'recorder'):
            if name in procs:
                codes[name] = procs[name].stop()
    return {'bag': bag, 'cpu_percent': cpu, 'exit_codes': codes,
            'controller_log': controller_proc.output(), 'plant_log': plant.output()}


def _quantiles_ms(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan')}
    return {'p50': float(np.percentile(values, 50)) * 1e-6,
            'p99': float(np.percentile(values, 99)) * 1e-6,
            'max': float(values.max()) * 1e-6}


def _bag_rows(reader: Any, topic: str, stamped: bool = True) -> np.ndarray:
    """Return (header stamp, receive time) [ns] of ``topic``'s messages (stamp 0 if none)."""
    conns = [c for c in reader.connections if c.topic == topic]
    rows = []
    for conn, t, raw in reader.messages(connections=conns):
        stamp = 0
        if stamped:
            s = reader.deserialize(raw, conn.msgtype).header.stamp
            stamp = s.sec * NS + s.nanosec
        rows.append((stamp, t))
    return np.asarray(rows, dtype=np.int64).reshape(-1, 2)


def _diagnostic_values(reader: Any, name: str,
                       times: list[int] | None = None) -> list[dict[str, str]]:
    """Return the key/values of every /diagnostics status called ``name``, in order.

    ``times``, if given, gets the time [ns] of each: the array's header stamp (the node's
    clock when it published; a recorder that lags takes the reports in late, and rates
    over its receive times came out 1.2 times too high once), else the bag receive time.
    """
    conns = [c for c in reader.connections if c.topic == topics.DIAGNOSTICS]
    out = []
    for conn, t, raw in reader.messages(connections=conns):
        array = reader.deserialize(raw, conn.msgtype)
        stamp = array.header.stamp.sec * NS + array.header.stamp.nanosec
        for status in array.status:
            if status.name == name:
                out.append({kv.key: kv.value for kv in status.values})
                if times is not None:
                    times.append(stamp or t)
    return out


def _answered_rate(statuses: list[dict[str, str]], times: list[int], start_ns: int,
                   end_ns: int) -> float | None:
    """Return the samples the controller answered per second in [start_ns, end_ns].

    From its own counts (``computed`` + ``neutral``: one command per position sample it
    received) in its first and last /diagnostics status of the window; None with fewer than
    two.
    """
    rows = [(t, int(v['computed']) + int(v['neutral'])) for v, t in zip(statuses, times)
            if start_ns <= t <= end_ns and 'computed' in v and 'neutral' in v]
    if len(rows) < 2 or rows[-1][0] <= rows[0][0]:
        return None
    return (rows[-1][1] - rows[0][1]) / ((rows[-1][0] - rows[0][0]) / NS)


def _delays(statuses: list[dict[str, str]]) -> dict[str, float | None]:
    """Sensor-to-command delay from the controller's own windows (its timing monitor)."""
    def column(key: str) -> np.ndarray:
        values = np.asarray([float(v[key]) for v in statuses if key in v], dtype=float)
        return values[np.isfinite(values)]
    p50, p95 = column('delay_p50_ms'), column('delay_p95_ms')
    # p99 over every command between two reports (a report with no command: NaN, dropped)
    p99 = column('delay_p99_ms')
    # p99 over every command since the controller's start, as of its last report
    total = column('delay_p99_total_ms')
    if not p95.size:
        return {'p50_median': None, 'p95_median': None, 'p95_max': None, 'p99_max': None,
                'p99_run': None, 'windows': 0}
    return {'p50_median': float(np.median(p50)), 'p95_median': float(np.median(p95)),
            'p95_max': float(p95.max()), 'p99_max': float(p99.max()) if p99.size else None,
            'p99_run': float(total[-1]) if total.size else None, 'windows': int(p95.size)}


def analyze(bag: Path, axis: str, period: float, duration: float,
            controller_node: str = 'smc_controller') -> dict[str, Any]:
    """Return the timing figures of a recorded run over ``duration`` s from the first reference.

    Args:
        bag: The recorder's bag.
        axis: The controlled axis.
        period: plant_sim's sample period [s].
        duration: Length of the window [s].
        controller_node: Name of the controller node (its /diagnostics status).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        ref = _bag_rows(reader, topics.reference(axis))
        pos = _bag_rows(reader, topics.position(axis))
        cmd = _bag_rows(reader, topics.valve_cmd(axis), stamped=False)
        plant = _diagnostic_values(reader, 'plant_sim: simulation')
        own_times: list[int] = []
        own = _diagnostic_values(reader, f'{controller_node}: {axis}', own_times)
    if not ref.size or not pos.size:
        raise RuntimeError(f'{bag}: no reference or position samples recorded')
    start = ref[0, 0]
    pos = pos[(pos[:, 0] >= start) & (pos[:, 0] <= start + int(duration * NS))]
    pos = pos[np.argsort(pos[:, 1])]
    cmd = cmd[(cmd[:, 1] >= pos[0, 1]) & (cmd[:, 1] <= pos[-1, 1])]
    grid = int(round(duration / period))
    rates = [float(v['achieved_rate_hz']) for v in plant if 'achieved_rate_hz' in v]
    answered = _answered_rate(own, own_times, int(pos[0, 1]), int(pos[-1, 1]))
    return {
        'position': {
            'recorded': int(pos.shape[0]), 'grid': grid,
            'recorded_of_grid': pos.shape[0] / grid,
            'rate_hz': pos.shape[0] / duration,
            'interval_from_stamps_ms': _quantiles_ms(np.diff(np.sort(pos[:, 0]))),
            'interval_from_receive_ms': _quantiles_ms(np.diff(pos[:, 1]))},
        'commands': {'recorded': int(cmd.shape[0]),
                     'per_position_sample': cmd.shape[0] / max(1, pos.shape[0])},
        'sensor_to_command_ms': _delays(own),
        'controller_samples': {
            'answered_rate_hz': answered,
            'answered_of_grid': None if answered is None else answered * period},
        'plant_sim': {'achieved_rate_hz_median': float(np.median(rates)) if rates else None,
                      'late_ticks_total': int(plant[-1]['late_ticks_total']) if plant else None},
    }


def tracking(bag: Path, config: Path, controller: str, axis: str, period: float,
             duration: float) -> dict[str, float]:
    """Max |e| of the run's window and of the offline lockstep run of the configuration."""
    from hydroservo_ros.analysis.metrics import axis_metrics
    from hydroservo_ros.control.registry import make_controller
    from hydroservo_ros.experiment.bag import read_bag
    from hydroservo_ros.experiment.profiles import ProfileParams
    from hydroservo_ros.experiment.runner import run_axis
    from hydroservo_ros.model.parameters import load_bench
    from hydroservo_ros.params import from_mapping, read_ros_params
    record = read_bag(bag)
    rec = record.axes[axis]
    finite = np.flatnonzero(np.isfinite(rec.reference_position))
    t_ref = float(rec.t[finite[0]])
    shifted = dataclasses.replace(rec, t=np.asarray(rec.t) - t_ref)
    skip = 0.2                                  # the controller's recovery after the start
    graph = axis_metrics(shifted, skip, t_end=duration)['max_abs_error_m']
    bench = load_bench(config / 'bench.yaml')
    profile = from_mapping(ProfileParams, read_ros_params(config / 'reference.yaml',
                                                          'reference').get('profile', {}))
    law = make_controller(rec.controller, bench, axis,
                          config / f'{controller}_controller.yaml', period)
    offline = axis_metrics(run_axis(bench, axis, law, profile, duration, period),
                           skip)['max_abs_error_m']
    window = (shifted.t >= 0.0) & (shifted.t <= duration)
    return {'controller': rec.controller, 'max_abs_error_mm': graph * 1e3,
            'position_min_m': float(np.min(rec.position[window])),
            'position_max_m': float(np.max(rec.position[window])),
            'lockstep_max_abs_error_mm': offline * 1e3, 'ratio_to_lockstep': graph / offline}


def recorded_commands(bag: Path, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """Return (stamps [ns], values) of the valve commands of ``axis`` as recorded."""
    from hydroservo_ros import messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    pairs = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topics.valve_cmd(axis)]
        for conn, _, raw in reader.messages(connections=conns):
            pairs.append(messages.read_valve_command(reader.deserialize(raw, conn.msgtype),
                                                     axis))
    return (np.array([p[0] for p in pairs], dtype=np.int64),
            np.array([p[1] for p in pairs], dtype=float))


def lockstep_figures(bag: Path, config: Path, controller: str, axis: str, period: float,
                     plant_log: str) -> dict[str, Any]:
    """Speed of a lockstep run (plant_sim's end-of-run line) and its bag against offline."""
    import re
    from hydroservo_ros.control.registry import make_controller
    from hydroservo_ros.experiment.bag import read_bag
    from hydroservo_ros.experiment.profiles import ProfileParams
    from hydroservo_ros.experiment.runner import run_axis
    from hydroservo_ros.model.parameters import load_bench
    from hydroservo_ros.params import from_mapping, read_ros_params
    end = re.search(r'end of run at ([\d.]+) s simulated, ([\d.]+) s of wall time', plant_log)
    rec = read_bag(bag).axes[axis]
    k = np.rint(np.asarray(rec.t) / period).astype(int)
    bench = load_bench(config / 'bench.yaml')
    profile = from_mapping(ProfileParams, read_ros_params(config / 'reference.yaml',
                                                          'reference').get('profile', {}))
    law = make_controller(rec.controller, bench, axis,
                          config / f'{controller}_controller.yaml', period)
    offline = run_axis(bench, axis, law, profile, (int(k.max()) + 1) * period, period)
    # The rows of the samples the graph simulated (after its end, nobody advanced it). A run
    # stopped by a signal has no end: a controller's shutdown neutral may have answered the
    # last open sample, so that sample's period and the sample after it are not the law's.
    last = int(round(float(end.group(1)) / period)) if end else int(k.max()) - 1
    rows = k <= last
    dx = np.abs(rec.measurement[rows, 0] - offline.measurement[k[rows], 0])
    # The commands at their own stamps (a lagging recorder may lose one; a row then holds
    # the one before), but the last sample's: the final neutral carries its stamp too.
    stamps, values = recorded_commands(bag, axis)
    j = np.rint(stamps / (period * NS)).astype(int)
    answered = (j >= 0) & (j < last)
    du = np.abs(values[answered] - offline.command[j[answered]])
    return {'simulated_s': float(end.group(1)) if end else None,
            'wall_s': float(end.group(2)) if end else None,
            'real_time_factor': float(end.group(1)) / float(end.group(2)) if end else None,
            'samples_recorded': int(rows.sum()), 'samples_simulated': last + 1,
            'commands_recorded': int(answered.sum()),
            # 0 when the bag starts at sample 0 (the recorder's await_publishers)
            'first_sample_recorded': int(k.min()),
            'first_command_recorded': int(j.min()) if j.size else None,
            'max_abs_dx_m': float(dx.max()), 'max_abs_du': float(du.max())}


def _cases(args: argparse.Namespace) -> list[tuple[str, str, bool]]:
    """Return the runs (process layout, executor, lockstep) of the options, checked."""
    def listed(text: str, option: str, allowed: tuple[str, ...]) -> list[str]:
        values = [v.strip() for v in text.split(',') if v.strip()]
        bad = sorted(set(values) - set(allowed))
        if bad:
            raise RuntimeError(f'{option}: unknown {", ".join(bad)} (allowed: '
                               f'{", ".join(allowed)})')
        return values
    from hydroservo_ros.scheduling import check_realtime_priority, parse_cpu_list
    try:
        check_realtime_priority(args.realtime_priority,
                                f'--realtime-priority {args.realtime_priority}')
        for option in ('cpu_affinity', 'recorder_cpu_affinity'):
            value = getattr(args, option, '')
            parse_cpu_list(value, f'--{option.replace("_", "-")} {value!r}')
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    clocks = listed(args.clocks, '--clocks', ('realtime', 'lockstep'))
    layouts = listed(args.process, '--process', ('separate', 'composed'))
    executors = listed(args.executors, '--executors', ('events', 'single'))
    cases = []
    for process in layouts:
        if 'realtime' in clocks:
            cases += [(process, executor, False) for executor in executors]
        if 'lockstep' in clocks:
            cases.append((process, 'events', True))
    return cases


def _work_name(process: str, executor: str, lockstep: bool) -> str:
    name = f'lockstep_{executor}' if lockstep else executor
    return name if process == 'separate' else f'{process}_{name}'


def ros_benchmark(args: argparse.Namespace) -> dict[str, Any]:
    """Run the graph with each executor and process layout; return the figures (module doc)."""
    from hydroservo_ros.model.parameters import default_config_path, load_bench
    config = args.config_dir or default_config_path().parent
    period = 1.0 / load_bench(config / 'bench.yaml').simulation.sensor_rate
    axis = 'compression'
    load_before = os.getloadavg()
    probe = getattr(args, 'machine_probe', 0.0)
    machine_before = machine.wakeup_latency(probe, period) if probe > 0 else None
    runs = []
    cases = _cases(args)
    with tempfile.TemporaryDirectory(prefix='hydroservo_bench_ros_') as tmp:
        for process, executor, lockstep in cases:
            work = (args.keep or Path(tmp)) / _work_name(process, executor, lockstep)
            if (work / 'bag').exists():
                raise RuntimeError(f'{work / "bag"} exists: choose another --keep directory')
            load = os.getloadavg()
            priority = 0 if lockstep else args.realtime_priority
            times = machine.cpu_times()
            cpus = {'cpu_affinity': getattr(args, 'cpu_affinity', ''),
                    'recorder_cpu_affinity': getattr(args, 'recorder_cpu_affinity', '')}
            run = run_graph(config, args.node_controller, executor, args.duration, work,
                            lockstep, process, priority, **cpus)
            cpu = run['cpu_percent']
            common = {'process': process, 'executor': executor, 'realtime_priority': priority,
                      **cpus,
                      'cpu_percent': cpu,
                      'cpu_percent_total': sum(cpu.values()),
                      'cpu_percent_graph': sum(v for k, v in cpu.items() if k != 'recorder'),
                      'exit_codes': run['exit_codes'],
                      'load_average_before': list(load),
                      'load_average_after': list(os.getloadavg()),
                      'cpu_steal_percent': machine.steal_percent(times, machine.cpu_times())}
            if lockstep:
                runs.append({'clock': 'lockstep', **common,
                             **lockstep_figures(run['bag'], config, args.node_controller, axis,
                                                period, run['plant_log'])})
                continue
            log = run['controller_log']
            result = {'clock': 'realtime', **common,
                      **analyze(run['bag'], axis, period, args.duration,
                                f'{args.node_controller}_controller'),
                      'controller': {'timing_neutral_lines': log.count('neutral command: timing'),
                                     'neutral_lines': log.count('neutral command:')},
                      'tracking': tracking(run['bag'], config, args.node_controller, axis,
                                           period, args.duration)}
            result['targets'] = targets(result)
            runs.append(result)
    return {'benchmark': 'real-time ROS graph: recorder, plant_sim, '
                         f'{args.node_controller}_controller, reference (sine)',
            'axis': axis, 'duration_s': args.duration, 'sample_period_s': period,
            'cpu_count': os.cpu_count(), 'load_average_1min_before': load_before[0],
            'load_average_1min_after': os.getloadavg()[0],
            'machine_wakeup_latency_ms': {
                'before': machine_before,
                'after': machine.wakeup_latency(probe, period) if probe > 0 else None},
            'runs': runs}


#: The targets of issue 10 for the real-time 1 kHz graph (what :func:`targets` checks).
TARGETS = {
    'delivered': 'at least 99 % of the samples of the grid reached the controller '
                 '(controller_samples)',
    'interval_p99': 'p99 of the sample interval below 1.5 ms (both from the stamps: samples '
                    'missing, and from the recorder receive times: jitter)',
    'delay': "the controller's sensor-to-command delay p99 below 1 ms, over every command "
             'it computed since its start (p99_run; p99_max is the largest p99 of its '
             '/diagnostics periods, a stricter figure)',
    'cpu': 'plant_sim, reference and controller together below 100 % of one core',
    'tracking': 'max |e| within 10 % of the offline lockstep run',
}


def targets(run: dict[str, Any]) -> dict[str, bool | None]:
    """Return, per target of :data:`TARGETS`, whether a real-time run met it (None: no data)."""
    delay = run['sensor_to_command_ms']['p99_run']
    return {
        'delivered': (None if run['controller_samples']['answered_of_grid'] is None
                      else run['controller_samples']['answered_of_grid'] >= 0.99),
        'interval_p99': max(run['position']['interval_from_receive_ms']['p99'],
                            run['position']['interval_from_stamps_ms']['p99']) < 1.5,
        'delay': None if delay is None else delay < 1.0,
        'cpu': run['cpu_percent_graph'] < 100.0,
        'tracking': run['tracking']['ratio_to_lockstep'] <= 1.10,
    }


def run(args: argparse.Namespace) -> int:
    """Print the JSON of :func:`ros_benchmark`; exit code 2 when the graph did not start."""
    if args.rig:
        from hydroservo_ros.experiment import rig_benchmark
        executor = next(e.strip() for e in args.executors.split(',') if e.strip())
        return rig_benchmark.main(['--seconds', f'{args.duration:g}', '--burst',
                                   str(args.burst), '--executor', executor]
                                  + (['--keep'] if args.keep else []))
    # The graph's processes run in sessions of their own (a terminal's Ctrl-C reaches only
    # this one, which stops them in order): a SIGTERM (timeout, a job runner) must stop them
    # too, through the same finally, not leave a 1 kHz graph running.
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        print(json.dumps(ros_benchmark(args), indent=2))
    except RuntimeError as exc:
        print(f'bench --ros: {exc}', file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


def _terminated(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)
