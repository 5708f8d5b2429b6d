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

"""Helpers of the launch tests: a parameter set at a chosen rate, ros2 launch runs, lockstep.

:func:`write_config` copies config/ into a directory with the sample rate of plant_sim, the
rate of the reference and the control period of both controllers set to one chosen rate
(``config_dir:=`` of the launch files). :class:`LaunchRun` runs ``ros2 launch`` as a real
process in its own session, stops it with SIGINT to its process group (Ctrl-C in a terminal:
every node gets the terminal's SIGINT and launch's own) and parses launch's report of every
process' exit. :func:`compare_with_lockstep` reads the recorded bag and runs the in-process
lockstep experiment of the same configuration. :func:`loop_interruptions` says what stopped
the recorded loop for longer than a stale timeout inside a window: then the graph ran another
loop than the lockstep one, and the tests compare with a looser bound.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
import random
import re
import shutil
import signal
import subprocess
import time
from typing import Any, Callable

from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import read_bag
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.params import from_mapping, read_ros_params
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
#: launch node name -> catalog name of its law (smc: the launch default variant sigmoid).
CATALOG = {'linear': 'linear', 'smc': 'smc_ff_sigmoid'}
#: Node exits as ros2 launch reports them.
_STARTED = re.compile(r'\[INFO\] \[([\w.-]+)-\d+\]: process started with pid')
_CLEAN = re.compile(r'\[INFO\] \[([\w.-]+)-\d+\]: process has finished cleanly')
_DIED = re.compile(r'\[ERROR\] \[([\w.-]+)-\d+\]: process has died \[pid \d+, exit code (-?\d+)')
#: A controller's neutral episode in its log (wall-clock time, reason).
_NEUTRAL = re.compile(r'\[WARN\] \[(\d+\.\d+)\] \[\w+_controller\]: neutral command: (.+)')
NS = 1_000_000_000


def bag_rows(bag: Path, topic: str, stamped: bool = True) -> list[tuple[int, int]]:
    """Return (header stamp, bag receive time) [ns] of the messages on ``topic`` in ``bag``.

    With ``stamped`` false the stamp is the receive time.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, t, raw in reader.messages(connections=conns):
            if stamped:
                stamp = reader.deserialize(raw, conn.msgtype).header.stamp
                out.append((stamp.sec * NS + stamp.nanosec, t))
            else:
                out.append((t, t))
    return out


def loop_interruptions(bag: Path, axis: str, start_ns: int, end_ns: int, log: str,
                       stale_timeout: float) -> list[str]:
    """Return what interrupted the recorded loop of ``axis`` in [start_ns, end_ns] (wall clock).

    Checked: gaps longer than ``stale_timeout`` between the position samples and between the
    references (header stamps: the publisher stalled), between the commands (receive times),
    and the controller's neutral episodes in ``log`` (an input stale for it: a late delivery
    the recorder may not have seen). Empty when the loop ran through the window.
    """
    from hydroservo_ros import topics
    found = []
    for name, topic, stamped in (('position', topics.position(axis), True),
                                 ('reference', topics.reference(axis), True),
                                 ('valve command', topics.valve_cmd(axis), False)):
        times = np.array([s for s, _ in bag_rows(bag, topic, stamped)], dtype=np.int64)
        inside = np.concatenate(([start_ns], times[(times > start_ns) & (times < end_ns)],
                                 [end_ns]))
        gap = float(np.diff(inside).max()) / NS
        if gap > stale_timeout:
            found.append(f'{name} gap of {gap * 1e3:.0f} ms')
    for stamp, reason in _NEUTRAL.findall(log):
        if start_ns <= float(stamp) * NS <= end_ns:
            found.append(f'controller neutral at +{float(stamp) - start_ns / NS:.2f} s: {reason}')
    return found


def _edit(path: Path, node: str, change: Callable[[dict], None]) -> None:
    doc = yaml.safe_load(path.read_text())
    change(doc[node]['ros__parameters'])
    # safe_dump writes every float with a '.' and a signed exponent, as rcl and load_bench need
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def write_config(directory: Path, rate: float, reference_rate: float,
                 stale_timeout: float, start_delay: float | None = None,
                 **controller: Any) -> Path:
    """Copy config/ to ``directory`` with the bench running at ``rate`` [Hz].

    plant_sim samples and publishes at ``rate`` (bench ``simulation.sensor_rate``), both
    controllers are discretized with ``control_period = 1 / rate`` and consider an input
    stale after ``stale_timeout`` [s], the reference publishes at ``reference_rate`` and, if
    given, holds its offset ``start_delay`` [s] before the profile moves. ``controller``:
    more parameters of both controllers (e.g. ``timing_max_delay=10.0``).
    """
    shutil.copytree(ROOT / 'config', directory)
    _edit(directory / 'bench.yaml', 'plant_sim',
          lambda p: p['simulation'].update(sensor_rate=float(rate)))

    def reference(p: dict) -> None:
        p.update(rate=float(reference_rate))
        if start_delay is not None:
            p['profile'].update(start_delay=float(start_delay))
    _edit(directory / 'reference.yaml', 'reference', reference)
    for node in ('linear_controller', 'smc_controller'):
        _edit(directory / f'{node}.yaml', node,
              lambda p: p.update(control_period=1.0 / rate, stale_timeout=float(stale_timeout),
                                 **controller))
    return directory


def node_exits(output: str) -> tuple[set[str], set[str], dict[str, int]]:
    """Return the processes ros2 launch started, those that finished cleanly, and the others.

    The third item maps each process that died to its exit code.
    """
    started = set(_STARTED.findall(output))
    clean = set(_CLEAN.findall(output))
    died = {name: int(code) for name, code in _DIED.findall(output)}
    return started, clean, died


def check_clean_exits(output: str, expected: set[str]) -> None:
    """Assert that ros2 launch started ``expected`` and each finished with 0, no traceback."""
    started, clean, died = node_exits(output)
    assert expected <= started, f'not started: {sorted(expected - started)}\n{output[-4000:]}'
    assert not died, f'processes died (exit codes): {died}\n{output[-4000:]}'
    assert clean == started, (f'no clean exit reported for {sorted(started - clean)}\n'
                              f'{output[-4000:]}')
    for marker in ('Traceback (most recent call last)', 'Exception ignored in'):
        assert marker not in output, f'a process printed a traceback:\n{output}'


class LaunchRun:
    """``ros2 launch hydroservo_ros FILE ARGS`` as a process of the ``processes`` fixture.

    Args:
        start: The ``processes`` fixture.
        launch_file: sim.launch.py or rig.launch.py.
        arguments: Launch arguments (name -> value).
        prefix: Command put before ``ros2`` (e.g. ``ip netns exec NAME``).
    """

    #: Seconds launch waits after its SIGINT before it escalates to SIGTERM (launch's
    #: ``sigterm_timeout``, default 5). Fast DDS' teardown at process exit alone takes 2-5 s
    #: when other jobs load the two cores (measured), which is not a failure of the node.
    SIGTERM_TIMEOUT = 30
    #: ROS_DOMAIN_ID range of the runs. Test sessions (conftest.py) and ros2-jazzy's env.sh
    #: pick 1-100 at random; a launch sharing its domain with another session's graph would
    #: record that graph's messages (seen: another controller's /hydroservo/config). 215-232
    #: are the other IDs ROS 2 documents as safe on Linux.
    DOMAIN_IDS = range(215, 233)

    def __init__(self, start: Any, launch_file: str, arguments: dict[str, str],
                 prefix: tuple[str, ...] = ()) -> None:
        from ros_harness import BIN
        self.prefix = tuple(prefix)
        self.env = {'ROS_DOMAIN_ID': str(random.SystemRandom().choice(self.DOMAIN_IDS))}
        args = [f'{k}:={v}' for k, v in arguments.items()]
        args.append(f'sigterm_timeout:={self.SIGTERM_TIMEOUT}')
        self.proc = start([*prefix, str(BIN / 'ros2'), 'launch', 'hydroservo_ros', launch_file,
                           *args], env=self.env)
        self.started_at = time.monotonic()

    def output(self) -> str:
        """Return everything ros2 launch and its nodes printed so far."""
        return self.proc.output()

    def wait_for(self, text: str, timeout: float) -> None:
        """Wait until ``text`` was printed; fail with the output otherwise."""
        assert self.proc.wait_for_output(text, timeout), (
            f'{text!r} not printed within {timeout:g} s\n{self.output()[-4000:]}')

    def set_parameter(self, node: str, name: str, value: str, attempts: int = 3) -> None:
        """``ros2 param set`` (no daemon, with the run's prefix); fail unless it succeeded."""
        from ros_harness import BIN
        cmd = [*self.prefix, str(BIN / 'ros2'), 'param', 'set', '--no-daemon', '--timeout',
               '30', node, name, value]
        for _ in range(attempts):   # its service wait is 5 s: short on a loaded machine
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                                 stdin=subprocess.DEVNULL, env={**os.environ, **self.env})
            if 'Set parameter successful' in res.stdout:
                return
        raise AssertionError(f'{" ".join(cmd)}: {res.stdout} {res.stderr}')

    def start_profile(self, kind: str) -> float:
        """Switch the reference to profile ``kind``; return the wall-clock time just before.

        The reference starts its profile time at its first position sample, which may come
        long before the controller has loaded (compiled) its law. So the launch starts with
        ``profile:=hold`` and, once control has resumed, the test sets ``profile.kind`` with
        ``ros2 param set`` as a user would: with ``restart_on_change`` the profile time starts
        again, its start delay included.
        """
        at_rest = time.time()
        self.set_parameter('/reference', 'profile.kind', kind)
        return at_rest

    def stop(self, timeout: float = 120.0) -> int:
        """Ctrl-C: SIGINT to the process group; return ros2 launch's exit code."""
        return self.proc.stop(signal.SIGINT, timeout=timeout)


@dataclasses.dataclass
class Comparison:
    """Tracking of the recorded graph run and of the lockstep run, over the same window."""

    graph: dict[str, float]
    lockstep: dict[str, float]
    samples: int           # position samples of the graph in the window
    expected_samples: int  # window length times the sample rate
    largest_gap: float     # largest interval between position samples in the window [s]
    median_interval: float  # median interval between position samples in the window [s]
    controller: str        # controller name recorded in the bag
    control_period: float  # control period recorded in the bag [s]
    reference_amplitude: float  # max |reference - offset| of the graph in the window [m]
    position_span: float   # peak-to-peak measured position / peak-to-peak reference, graph
    window_start: float    # wall-clock time [s] of the graph's window start (profile moves)
    window: float          # window length [s]

    def ratio(self, key: str) -> float:
        """Return graph / lockstep of metric ``key``."""
        return self.graph[key] / self.lockstep[key]

    def kept_rate(self, period: float) -> bool:
        """Return True if the graph kept its rate: 95 % of the samples, no gap over 3 periods."""
        return (self.samples >= 0.95 * self.expected_samples
                and self.largest_gap <= 3.0 * period * 1.01)

    def interruptions(self, bag: Path, axis: str, log: str, stale_timeout: float) -> list[str]:
        """Return :func:`loop_interruptions` over this comparison's window."""
        start = int(self.window_start * NS)
        return loop_interruptions(bag, axis, start, start + int(self.window * NS), log,
                                  stale_timeout)

    def summary(self) -> str:
        """Return one line with the numbers."""
        g, k = self.graph, self.lockstep
        return (f'max|e| {g["max_abs_error_m"] * 1e3:.3f} mm (lockstep '
                f'{k["max_abs_error_m"] * 1e3:.3f}, x{self.ratio("max_abs_error_m"):.2f}), '
                f'rms {g["rms_error_m"] * 1e3:.3f} mm (lockstep {k["rms_error_m"] * 1e3:.3f}, '
                f'x{self.ratio("rms_error_m"):.2f}), {self.samples}/{self.expected_samples} '
                f'samples, median interval {self.median_interval * 1e3:.1f} ms, largest gap '
                f'{self.largest_gap * 1e3:.0f} ms, position span {self.position_span:.2f} of '
                'the reference span')


def _window(rec: Any, t_start: float, t_end: float) -> Any:
    """Return AxisRecord ``rec`` restricted to t_start <= t < t_end."""
    t = np.asarray(rec.t)
    sel = (t >= t_start) & (t < t_end)
    return dataclasses.replace(
        rec, t=t[sel], state=np.asarray(rec.state)[sel],
        measurement=np.asarray(rec.measurement)[sel],
        reference_position=np.asarray(rec.reference_position)[sel],
        reference_velocity=np.asarray(rec.reference_velocity)[sel],
        command=np.asarray(rec.command)[sel], fault=np.asarray(rec.fault)[sel])


def compare_with_lockstep(bag: Path, config: Path, controller: str, axis: str,
                          period: float, duration: float, after: float) -> Comparison:
    """Compare the bag's tracking with the lockstep run of the same configuration.

    The window is the first ``duration`` seconds of the profile after its start delay, the
    part where the reference moves: in the bag it starts at the first reference sample after
    ``after`` that left the profile's offset (see :meth:`LaunchRun.start_profile`), in the
    lockstep run at ``start_delay``.

    Args:
        bag: The recorded bag.
        config: The parameter directory the launch used.
        controller: ``linear`` or ``smc`` (the launch argument).
        axis: The axis.
        period: The control period [s].
        duration: Window length [s].
        after: Wall-clock time [s since the epoch] before the profile was started.
    """
    bench = load_bench(config / 'bench.yaml')
    profile = from_mapping(ProfileParams,
                           read_ros_params(config / 'reference.yaml', 'reference')['profile'])
    law = make_controller(CATALOG[controller], bench, axis,
                          config / f'{controller}_controller.yaml', period)
    t0 = profile.start_delay
    lockstep = run_axis(bench, axis, law, profile, t0 + duration + 2 * period, period)
    expected = axis_metrics(_window(lockstep, t0, t0 + duration), t0)

    record = read_bag(bag, relative_time=False)   # header stamps: the nodes' wall clock
    assert axis in record.axes, f'no /{axis}/position in {bag}: {sorted(record.axes)}'
    rec = record.axes[axis]
    t, r = np.asarray(rec.t), np.asarray(rec.reference_position)
    moving = np.flatnonzero((t > after) & np.isfinite(r) & (np.abs(r - profile.offset) > 1e-9))
    assert moving.size, (f'the reference never left its offset {profile.offset} m in {bag} '
                         'after the profile restart')
    t_move = float(t[moving[0]])
    assert t[-1] - t_move >= duration, (
        f'the bag holds {t[-1] - t_move:.2f} s after the profile started, {duration} s needed')
    shifted = _window(dataclasses.replace(rec, t=t - t_move + t0), t0, t0 + duration)
    measured = axis_metrics(shifted, t0)
    gaps = np.diff(shifted.t)
    return Comparison(
        graph=measured, lockstep=expected, samples=int(shifted.t.size),
        expected_samples=int(round(duration / period)),
        largest_gap=float(gaps.max()) if gaps.size else float('nan'),
        median_interval=float(np.median(gaps)) if gaps.size else float('nan'),
        controller=rec.controller, control_period=record.control_period,
        reference_amplitude=float(np.nanmax(np.abs(shifted.reference_position
                                                   - profile.offset))),
        position_span=float(np.ptp(shifted.position) / (
            np.nanmax(shifted.reference_position) - np.nanmin(shifted.reference_position))),
        window_start=t_move, window=duration)
