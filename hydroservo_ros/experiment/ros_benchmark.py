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

"""``python -m hydroservo_ros bench --ros``: the real-time ROS graph measured against its targets.

A benchmark, not a test: it starts the simulated bench as real processes, the layout
sim.launch.py starts unless ``--process`` says otherwise (``composed``: plant_sim, the
reference(s) and the controller(s) in one ``sim_graph`` process; ``separate``: a process per
node), with the shipped parameter files and the nodes' own scheduling defaults, plus a
recorder process. It runs ``--duration`` s of the reference's profile in real time, for
each ``--axes``, executor and layout, and in lockstep, then prints per run a table of the
targets (:data:`TARGETS`), each with its measured value, threshold and verdict, and one
verdict line. ``--json FILE`` writes every figure (``-``: to stdout, the tables to stderr).

The targets are judged on what control depends on, from the controller's own /diagnostics
(recorded): the samples that reached it, the intervals between their stamps, its
sensor-to-command delay; and the graph's CPU (``/proc``, composed layout) and the tracking
against the offline lockstep run of the same files. The recorder's receive jitter is
reported, not judged: the bags keep the header stamps. A lockstep run reports its speed
(simulated s per wall s) and its bag against the offline run, sample by sample.

``--busy N`` runs N busy loops at the default scheduler beside the graph, ``--ros2-cli``
calls ``ros2 node list`` and ``ros2 param get`` every second during each run: the machine a
user has. ``bench --ros --rig`` measures the rig path over CAN instead
(:mod:`hydroservo_ros.experiment.rig_benchmark`).

The graph is private: a random ROS_DOMAIN_ID (101-232), discovery on localhost only, Fast
DDS over shared memory (unless FASTDDS_BUILTIN_TRANSPORTS is set). This module does not
import rclpy; its children need it (the ``ros`` extra or a sourced Jazzy).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable

from hydroservo_ros import graph, topics
from hydroservo_ros.experiment import machine
import numpy as np
import yaml

NS = 1_000_000_000
CLK_TCK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``bench --ros`` (next to those of ``bench``)."""
    parser.add_argument('--ros', action='store_true',
                        help='measure the real-time ROS graph instead (needs rclpy)')
    parser.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                        help="--ros: SCHED_FIFO priority (1-99) of the graph's nodes in the "
                             "real-time runs, 0: the default scheduler (default: the nodes' "
                             'own, SCHED_FIFO 50 where the process may ask for it)')
    parser.add_argument('--cpu-affinity', default='', metavar='CPUS',
                        help="--ros: CPUs of the graph's processes (every thread; taskset -c "
                             "form, e.g. 1), their cpu_affinity parameter; '': every CPU "
                             '(default: %(default)r)')
    parser.add_argument('--recorder-cpu-affinity', default='', metavar='CPUS',
                        help="--ros: CPUs of the recorder's threads, e.g. 0; '': every CPU "
                             '(default: %(default)r)')
    parser.add_argument('--executors', default='events',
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
    parser.add_argument('--process', default='composed',
                        help='--ros: process layouts to run, comma separated: composed (as '
                             'sim.launch.py: plant_sim, reference(s) and controller(s) in one '
                             'sim_graph process) and separate (a process per node) '
                             '(default: %(default)s)')
    parser.add_argument('--axes', default='compression', choices=graph.AXIS_CHOICES,
                        help='--ros: the axis driven, or both (a reference and a controller '
                             'per axis) (default: %(default)s)')
    parser.add_argument('--clocks', default='realtime,lockstep',
                        help='--ros: clock modes to run, comma separated: realtime (once per '
                             'executor) and lockstep (/clock, events executor) '
                             '(default: %(default)s)')
    parser.add_argument('--node-controller', choices=('smc', 'linear'), default='smc',
                        help='--ros: controller node, with its shipped parameter file '
                             '(default: %(default)s)')
    parser.add_argument('--busy', type=int, default=0, metavar='N',
                        help='--ros: N busy loops at the default scheduler beside the graph '
                             'during each real-time run (default: %(default)s)')
    parser.add_argument('--ros2-cli', action='store_true',
                        help='--ros: call ros2 node list and ros2 param get every second '
                             'during each real-time run (needs ros2cli)')
    parser.add_argument('--json', default=None, metavar='FILE',
                        help="--ros: write every figure as JSON to FILE ('-': stdout, the "
                             'tables then go to stderr)')
    parser.add_argument('--keep', type=Path, default=None, metavar='DIR',
                        help="--ros: keep each run's bag and node logs in DIR/<run> "
                             '(composed_events, composed_lockstep_events, events, ...; '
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


def _choices(config: Path, controller: str) -> dict[str, str]:
    """Return the graph choices the shipped files make: the law's variant, the profile."""
    from hydroservo_ros.params import read_ros_params
    node = f'{controller}_controller'
    law = read_ros_params(config / f'{node}.yaml', node)
    profile = read_ros_params(config / 'reference.yaml', 'reference').get('profile', {})
    choices = {'controller': controller, 'profile': str(profile.get('kind', 'sine'))}
    if 'variant' in law:
        choices['variant'] = str(law['variant'])
    return choices


def node_argv(spec: graph.NodeSpec, work: Path, extra: dict[str, Any]) -> list[str]:
    """Return the command of one node of ``spec`` with ``extra`` parameters applied last.

    Parameter dicts go to a file in ``work`` under the node's name (rcl applies a file's
    section of the node after ``/**``), so the node gets exactly what launch gives it.
    """
    args = ['--ros-args', '-r', f'__node:={spec.name}']
    for index, params in enumerate(spec.parameters + ((extra,) if extra else ())):
        if isinstance(params, dict):
            path = work / f'{spec.name}_{index}.yaml'
            path.write_text(yaml.safe_dump({spec.name: {'ros__parameters': params}}))
            params = str(path)
        args += ['--params-file', str(params)]
    return [sys.executable, '-m', f'hydroservo_ros.nodes.{spec.executable}', *args]


def composed_argv(config: Path, choices: dict[str, str], axes: str, executor: str,
                  priority: int | None, cpu_affinity: str,
                  lockstep_params: Path | None = None) -> list[str]:
    """Return the sim_graph command of the graph (the launch file's composed layout)."""
    argv = [sys.executable, '-m', 'hydroservo_ros.nodes.sim_graph', '--axis', axes,
            '--config-dir', str(config), '--executor', executor,
            '--cpu-affinity', cpu_affinity]
    argv += [f'--{name}={value}' for name, value in choices.items()]
    if priority is not None:
        argv.append(f'--realtime-priority={priority}')
    if lockstep_params is None:
        return argv
    return argv + ['--clock', 'lockstep', '--lockstep-wait-for', 'recorder', '--ros-args',
                   '--params-file', str(lockstep_params)]


def controller_names(controller: str, axes: str) -> dict[str, str]:
    """Return the controller node's name per axis driven (suffixed with two axes)."""
    one = axes != 'both'
    return {axis: f'{controller}_controller' + ('' if one else f'_{axis}')
            for axis in ((axes,) if one else graph.AXES)}


@dataclasses.dataclass
class GraphRun:
    """How to run the graph once: the layout, the clock and what runs beside it."""

    config: Path
    controller: str
    axes: str = 'compression'
    executor: str = 'events'
    process: str = 'composed'
    lockstep: bool = False
    duration: float = 20.0
    priority: int | None = None
    cpu_affinity: str = ''
    recorder_cpu_affinity: str = ''
    busy: int = 0
    ros2_cli: bool = False


def run_graph(plan: GraphRun, work: Path,
              progress: Callable[[str], None] = lambda line: None) -> dict[str, Any]:
    """Run the graph once; return the bag path, CPU per process, exit codes and logs.

    In lockstep the run lasts until plant_sim logs the end of ``duration`` + 1 s of simulated
    time (its ``lockstep_end_time``), and the bag starts at sample 0 (the recorder's
    ``await_publishers``, plant_sim's ``lockstep_wait_for``).
    """
    env = _env()
    work.mkdir(parents=True, exist_ok=True)
    bag = work / 'bag'
    config = plan.config
    clock = 'lockstep' if plan.lockstep else 'realtime'
    end_time = float(plan.duration + 1.0)
    choices = _choices(config, plan.controller)
    spin = {'executor': plan.executor}
    if plan.cpu_affinity:
        spin['cpu_affinity'] = plan.cpu_affinity
    if plan.priority is not None and not plan.lockstep:
        spin['realtime_priority'] = plan.priority
    plant_extra = ({'lockstep_end_time': end_time} if plan.lockstep else {})
    recorder = {'output': str(bag), 'executor': plan.executor}
    if plan.recorder_cpu_affinity:
        recorder['cpu_affinity'] = plan.recorder_cpu_affinity
    if plan.lockstep:
        recorder.update(use_sim_time=True, await_publishers=graph.recorder_awaits(plan.axes))
    procs: dict[str, Process] = {}
    beside: list[Process] = []
    stop_cli = threading.Event()
    cli: threading.Thread | None = None
    names = controller_names(plan.controller, plan.axes)
    cpu: dict[str, float] = {}
    try:
        progress('starting the recorder')
        procs['recorder'] = Process('recorder', node_argv(graph.NodeSpec(
            'recorder', 'recorder', (str(config / 'recorder.yaml'),)), work, recorder),
            work / 'recorder.log', env)
        _wait_for(procs['recorder'], 'recording', 120.0)
        progress(f'starting the graph ({plan.process})')
        if plan.process == 'composed':
            extra = None
            if plan.lockstep:
                extra = work / 'plant_sim_lockstep.yaml'
                extra.write_text(yaml.safe_dump({'plant_sim': {'ros__parameters': plant_extra}}))
            procs['sim_graph'] = Process('sim_graph', composed_argv(
                config, choices, plan.axes, plan.executor,
                None if plan.lockstep else plan.priority, plan.cpu_affinity, extra),
                work / 'sim_graph.log', env)
            waits = [(procs['sim_graph'], f'controller on axis {axis}') for axis in names]
            waits.append((procs['sim_graph'], 'profile time starts'))
        else:
            specs = graph.sim_specs(config, axis=plan.axes, clock=clock,
                                    wait_for='recorder' if plan.lockstep else '', **choices)
            plant, rest = specs[0], specs[1:]
            procs['plant_sim'] = Process('plant_sim', node_argv(plant, work, {
                **spin, **plant_extra}), work / 'plant_sim.log', env)
            controllers = [s for s in rest if s.executable != 'reference']
            for spec in controllers:
                procs[spec.name] = Process(spec.name, node_argv(spec, work, spin),
                                           work / f'{spec.name}.log', env)
            for spec in controllers:
                _wait_for(procs[spec.name], 'controller on axis', 120.0)
            waits = []
            for spec in rest:
                if spec.executable == 'reference':
                    procs[spec.name] = Process(spec.name, node_argv(spec, work, spin),
                                               work / f'{spec.name}.log', env)
                    waits.append((procs[spec.name], 'profile time starts'))
        for proc, text in waits:
            _wait_for(proc, text, 120.0)
        if not plan.lockstep:
            beside = [Process(f'busy_{k}', [sys.executable, '-c', 'while True: pass'],
                              work / f'busy_{k}.log', env) for k in range(plan.busy)]
            if plan.ros2_cli:
                cli = threading.Thread(target=_ros2_cli_loop, daemon=True,
                                       args=(env, next(iter(names.values())), stop_cli,
                                             work / 'ros2_cli.log'))
                cli.start()
        cpu0 = {name: p.cpu_s() for name, p in procs.items()}
        t0 = time.monotonic()
        if plan.lockstep:
            progress(f'running {end_time:g} s of simulated time in lockstep')
            _wait_for(procs.get('sim_graph') or procs['plant_sim'], 'lockstep: end of run',
                      60.0 + 60.0 * plan.duration)
        else:
            progress(f'running {plan.duration + 1.0:g} s in real time'
                     + (f' beside {plan.busy} busy loop(s)' if plan.busy else '')
                     + (', ros2 CLI calls every second' if plan.ros2_cli else ''))
            time.sleep(plan.duration + 1.0)
        wall = time.monotonic() - t0
        cpu = {name: 100.0 * (p.cpu_s() - cpu0[name]) / wall for name, p in procs.items()}
    finally:
        stop_cli.set()
        if cli is not None:
            cli.join(timeout=30.0)
        for proc in beside:
            proc.stop(timeout=5.0)
        codes = {}
        for name in reversed(list(procs)):      # the recorder last
            codes[name] = procs[name].stop()
    logs = {name: proc.output() for name, proc in procs.items()}
    return {'bag': bag, 'cpu_percent': cpu, 'exit_codes': codes, 'logs': logs,
            'controllers': names, 'scheduling': _scheduling_lines(logs)}


def _ros2_cli_loop(env: dict[str, str], node: str, stop: threading.Event, log: Path) -> None:
    """Call ``ros2 node list`` and ``ros2 param get`` once a second until ``stop``."""
    ros2 = shutil.which('ros2') or str(Path(sys.executable).with_name('ros2'))
    with open(log, 'w') as out:
        while not stop.is_set():
            for cmd in ([ros2, 'node', 'list', '--no-daemon'],
                        [ros2, 'param', 'get', '--no-daemon', f'/{node}', 'stale_timeout']):
                try:
                    done = subprocess.run(cmd, env=env, capture_output=True, text=True,
                                          timeout=30, stdin=subprocess.DEVNULL)
                    out.write(f'{" ".join(cmd[1:3])}: rc {done.returncode}\n')
                except (OSError, subprocess.TimeoutExpired) as exc:
                    out.write(f'{" ".join(cmd[1:3])}: {exc}\n')
            stop.wait(1.0)


def _scheduling_lines(logs: dict[str, str]) -> dict[str, list[str]]:
    """Return each process's ``scheduling:`` log lines (what it asked for and got)."""
    out = {}
    for name, text in logs.items():
        lines = [line.split('scheduling: ', 1)[1] for line in text.splitlines()
                 if 'scheduling: ' in line]
        out[name] = lines
    return out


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
    intervals = [float(v['stamp_interval_p99_total_ms']) for v in own
                 if 'stamp_interval_p99_total_ms' in v]
    intervals = [v for v in intervals if np.isfinite(v)]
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
            'answered_of_grid': None if answered is None else answered * period,
            # intervals between the stamps of the samples it received, since its start
            'stamp_interval_p99_ms': intervals[-1] if intervals else None},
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
        if bad or not values:
            raise RuntimeError(f'{option}: unknown {", ".join(bad) or "(none given)"} '
                               f'(allowed: {", ".join(allowed)})')
        return values
    from hydroservo_ros.scheduling import check_realtime_priority, parse_cpu_list
    try:
        if args.realtime_priority is not None:
            check_realtime_priority(args.realtime_priority,
                                    f'--realtime-priority {args.realtime_priority}')
        for option in ('cpu_affinity', 'recorder_cpu_affinity'):
            value = getattr(args, option, '')
            parse_cpu_list(value, f'--{option.replace("_", "-")} {value!r}')
    except ValueError as exc:
        raise RuntimeError(str(exc)) from None
    if args.busy < 0:
        raise RuntimeError(f'--busy {args.busy}: allowed 0 or more busy loops')
    if args.ros2_cli and not (shutil.which('ros2')
                              or Path(sys.executable).with_name('ros2').exists()):
        raise RuntimeError('--ros2-cli: no ros2 command here (ros2cli: a ROS install or '
                           '../shared/ros2-jazzy/install.sh)')
    clocks = listed(args.clocks, '--clocks', ('realtime', 'lockstep'))
    layouts = listed(args.process, '--process', graph.PROCESSES)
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


def ros_benchmark(args: argparse.Namespace,
                  report: Callable[[str], None] = lambda text: None) -> dict[str, Any]:
    """Run the graph once per case; return the figures (module docstring).

    Args:
        args: The parsed options.
        report: Called with the progress lines and each run's table as they come.
    """
    from hydroservo_ros.model.parameters import default_config_path, load_bench
    config = args.config_dir or default_config_path().parent
    period = 1.0 / load_bench(config / 'bench.yaml').simulation.sensor_rate
    load_before = os.getloadavg()
    cases = _cases(args)
    probe = getattr(args, 'machine_probe', 0.0)
    if probe > 0:
        report(f"bench --ros: the machine's own 1 kHz wake-up latency ({probe:g} s)")
    machine_before = machine.wakeup_latency(probe, period) if probe > 0 else None
    runs = []
    with tempfile.TemporaryDirectory(prefix='hydroservo_bench_ros_') as tmp:
        for number, (process, executor, lockstep) in enumerate(cases, 1):
            name = _work_name(process, executor, lockstep)
            work = (args.keep or Path(tmp)) / name
            if (work / 'bag').exists():
                raise RuntimeError(f'{work / "bag"} exists: choose another --keep directory')
            label = f'[{number}/{len(cases)}] {name}, axes {args.axes}'
            plan = GraphRun(config, args.node_controller, args.axes, executor, process,
                            lockstep, args.duration, args.realtime_priority,
                            args.cpu_affinity, args.recorder_cpu_affinity,
                            0 if lockstep else args.busy, args.ros2_cli and not lockstep)
            load = os.getloadavg()
            times = machine.cpu_times()
            run = run_graph(plan, work, lambda line: report(f'{label}: {line}'))
            report(f'{label}: analysing the bag')
            cpu = run['cpu_percent']
            common = {'name': name, 'process': process, 'executor': executor,
                      'axes': args.axes, 'realtime_priority': args.realtime_priority,
                      'scheduling': run['scheduling'], 'busy_loops': plan.busy,
                      'ros2_cli': plan.ros2_cli, 'cpu_affinity': args.cpu_affinity,
                      'recorder_cpu_affinity': args.recorder_cpu_affinity,
                      'cpu_percent': cpu, 'cpu_percent_total': sum(cpu.values()),
                      'cpu_percent_graph': sum(v for k, v in cpu.items() if k != 'recorder'),
                      'exit_codes': run['exit_codes'],
                      'load_average_before': list(load),
                      'load_average_after': list(os.getloadavg()),
                      'cpu_steal_percent': machine.steal_percent(times, machine.cpu_times())}
            plant_log = run['logs'].get('plant_sim') or run['logs']['sim_graph']
            axes = {}
            for axis, node in run['controllers'].items():
                if lockstep:
                    axes[axis] = lockstep_figures(run['bag'], config, args.node_controller,
                                                  axis, period, plant_log)
                    continue
                log = run['logs'].get(node) or run['logs']['sim_graph']
                axes[axis] = {**analyze(run['bag'], axis, period, args.duration, node),
                              'controller': {
                                  'timing_neutral_lines': log.count('neutral command: timing'),
                                  'neutral_lines': log.count('neutral command:'),
                                  'held_neutral_lines': log.count('valve held neutral for')},
                              'tracking': tracking(run['bag'], config, args.node_controller,
                                                   axis, period, args.duration)}
            result = {'clock': 'lockstep' if lockstep else 'realtime', **common, 'axis': axes}
            if not lockstep:
                result['targets'] = targets(result)
            runs.append(result)
            report(format_run(result))
    return {'benchmark': 'real-time ROS graph: recorder, plant_sim, '
                         f'{args.node_controller}_controller, reference',
            'axes': args.axes, 'duration_s': args.duration, 'sample_period_s': period,
            'cpu_count': os.cpu_count(), 'load_average_1min_before': load_before[0],
            'load_average_1min_after': os.getloadavg()[0],
            'machine_wakeup_latency_ms': {
                'before': machine_before,
                'after': machine.wakeup_latency(probe, period) if probe > 0 else None},
            'runs': runs}


#: The real-time targets, each judged per controlled axis (:func:`targets`): (label,
#: threshold as printed).
TARGETS = {
    'delivered': ('samples at the controller', '>= 99 %'),
    'interval_p99': ('controller sample interval p99 (stamps)', '<= 1.5 ms'),
    'delay': ('sensor-to-command delay p99', '< 1 ms'),
    'cpu': ('CPU of the composed graph', '< 100 % of a core'),
    'tracking': ('max |e| against lockstep', '<= 1.10 x'),
}


def targets(run: dict[str, Any]) -> dict[str, bool | None]:
    """Return, per target of :data:`TARGETS`, whether a real-time run met it on every axis.

    None: no data (e.g. a controller that never computed has no delay), or, for the CPU, a
    layout of separate processes (reported, not judged: they run on both cores).
    """
    def all_axes(check: Callable[[dict[str, Any]], bool | None]) -> bool | None:
        verdicts = [check(figures) for figures in run['axis'].values()]
        if any(v is False for v in verdicts):
            return False
        return None if any(v is None for v in verdicts) else True

    def delivered(f: dict[str, Any]) -> bool | None:
        share = f['controller_samples']['answered_of_grid']
        return None if share is None else share >= 0.99

    def interval(f: dict[str, Any]) -> bool | None:
        p99 = f['controller_samples']['stamp_interval_p99_ms']
        return None if p99 is None else p99 <= 1.5

    def delay(f: dict[str, Any]) -> bool | None:
        p99 = f['sensor_to_command_ms']['p99_run']
        return None if p99 is None else p99 < 1.0

    return {
        'delivered': all_axes(delivered),
        'interval_p99': all_axes(interval),
        'delay': all_axes(delay),
        'cpu': run['cpu_percent_graph'] < 100.0 if run['process'] == 'composed' else None,
        'tracking': all_axes(lambda f: f['tracking']['ratio_to_lockstep'] <= 1.10),
    }


def _measured(key: str, run: dict[str, Any], figures: dict[str, Any]) -> str:
    if key == 'cpu':
        return f'{run["cpu_percent_graph"]:.0f} %'
    value = {'delivered': lambda: figures['controller_samples']['answered_of_grid'],
             'interval_p99': lambda: figures['controller_samples']['stamp_interval_p99_ms'],
             'delay': lambda: figures['sensor_to_command_ms']['p99_run'],
             'tracking': lambda: figures['tracking']['ratio_to_lockstep']}[key]()
    if value is None:
        return 'none'
    return {'delivered': f'{100.0 * value:.2f} %', 'interval_p99': f'{value:.2f} ms',
            'delay': f'{value:.2f} ms',
            'tracking': f'{value:.2f} x ({figures["tracking"]["max_abs_error_mm"]:.2f} '
                        'mm)'}[key]


def _scheduling_text(run: dict[str, Any]) -> str:
    lines = sorted({line for name, got in run['scheduling'].items() if name != 'recorder'
                    for line in got if 'CPUs' not in line})
    return '; '.join(lines) or 'default scheduler'


def format_run(run: dict[str, Any]) -> str:
    """Return the table of one run: each target per axis, measured, threshold, verdict."""
    head = (f'{run["name"]} ({run["process"]}, {run["executor"]} executor, {run["clock"]}, '
            f'axes {run["axes"]})')
    beside = ([f'{run["busy_loops"]} busy loop(s)'] if run['busy_loops'] else []) + (
        ['ros2 CLI calls'] if run['ros2_cli'] else [])
    lines = [head, f'  scheduling of the graph: {_scheduling_text(run)}'
             + (f'; beside it: {", ".join(beside)}' if beside else '')]
    if run['clock'] == 'lockstep':
        for axis, f in run['axis'].items():
            rtf = f['real_time_factor']
            lines.append(f'  {axis}: {rtf:.2f} simulated s per wall s, max |dx| '
                         f'{f["max_abs_dx_m"]:.1e} m, max |du| {f["max_abs_du"]:.1e} '
                         f'against the offline run, {f["samples_recorded"]} of '
                         f'{f["samples_simulated"]} samples recorded' if rtf is not None
                         else f'  {axis}: no end of run logged')
        lines.append(f'  CPU: {_cpu_text(run)}')
        return '\n'.join(lines)
    verdicts = run['targets']
    width = max(len(label) for label, _ in TARGETS.values()) + 2
    lines.append(f'  {"target":<{width}}{"axis":<13}{"measured":<20}{"threshold":<19}verdict')
    for key, (label, threshold) in TARGETS.items():
        per_axis = [(axis, f) for axis, f in run['axis'].items()] if key != 'cpu' else [
            ('graph', next(iter(run['axis'].values())))]
        for axis, f in per_axis:
            verdict = verdicts[key] if key == 'cpu' else targets(
                {**run, 'axis': {axis: f}})[key]
            text = {True: 'pass', False: 'FAIL', None: 'reported' if key == 'cpu' else 'no data'}
            lines.append(f'  {label:<{width}}{axis:<13}{_measured(key, run, f):<20}'
                         f'{threshold:<19}{text[verdict]}')
    for axis, f in run['axis'].items():
        lines.append(f'  reported, {axis}: recorder receive interval p99 '
                     f'{f["position"]["interval_from_receive_ms"]["p99"]:.2f} ms, '
                     f'{f["position"]["recorded_of_grid"] * 100:.2f} % of samples recorded, '
                     f'timing trips {f["controller"]["timing_neutral_lines"]}, plant_sim '
                     f'late ticks {f["plant_sim"]["late_ticks_total"]}')
    lines.append(f'  CPU: {_cpu_text(run)}; load {run["load_average_before"][0]:.1f} -> '
                 f'{run["load_average_after"][0]:.1f}')
    judged = [v for v in verdicts.values() if v is not None]
    met = sum(bool(v) for v in judged)
    lines.append(f'  verdict: {"PASS" if met == len(judged) else "FAIL"} ({met} of '
                 f'{len(judged)} targets met)')
    return '\n'.join(lines)


def _cpu_text(run: dict[str, Any]) -> str:
    return ', '.join(f'{name} {value:.0f} %' for name, value in run['cpu_percent'].items())


def summary(result: dict[str, Any]) -> str:
    """Return the one verdict line over every real-time run."""
    realtime = [r for r in result['runs'] if r['clock'] == 'realtime']
    passed = [r for r in realtime if all(v is not False for v in r['targets'].values())]
    if not realtime:
        return 'bench --ros: no real-time run (--clocks lockstep)'
    verdict = 'PASS' if len(passed) == len(realtime) else 'FAIL'
    return (f'bench --ros: {verdict}: {len(passed)} of {len(realtime)} real-time runs met '
            'every target')


def run(args: argparse.Namespace) -> int:
    """Print the tables and the verdict (``--json``: the figures); 2 if the graph did not run."""
    if args.rig:
        from hydroservo_ros.experiment import rig_benchmark
        executor = next(e.strip() for e in args.executors.split(',') if e.strip())
        return rig_benchmark.main(['--seconds', f'{args.duration:g}', '--burst',
                                   str(args.burst), '--executor', executor]
                                  + (['--keep'] if args.keep else []))
    to_stdout = args.json == '-'
    out = sys.stderr if to_stdout else sys.stdout

    def report(text: str) -> None:
        print(text, file=out if '\n' in text else sys.stderr, flush=True)
    # The graph's processes run in sessions of their own (a terminal's Ctrl-C reaches only
    # this one, which stops them in order): a SIGTERM (timeout, a job runner) must stop them
    # too, through the same finally, not leave a 1 kHz graph running.
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        result = ros_benchmark(args, report)
    except RuntimeError as exc:
        print(f'bench --ros: {exc}', file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(summary(result), file=out, flush=True)
    if args.json:
        text = json.dumps(result, indent=2, default=str)
        if to_stdout:
            print(text)
        else:
            Path(args.json).write_text(text + '\n')
    return 0


def _terminated(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)
