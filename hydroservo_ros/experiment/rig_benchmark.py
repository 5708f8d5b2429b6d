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

"""``bench --ros --rig``: can_bridge in the closed loop over CAN, measured (prints numbers).

    .venv/bin/python -m hydroservo_ros bench --ros --rig     # as root: 20 s, then the burst
    .venv/bin/python -m hydroservo_ros bench --ros --rig --duration 14 --burst 10000 \
        --executors single

A benchmark, not a test. Needs root (``ip netns``) and python-can's multicast extra. In a
private network namespace made here (loopback only, multicast on it, deleted at the end;
/work/shared/can-testing-notes.md) it starts as processes: the rig emulator
(``python -m hydroservo_ros rig-emulator``, udp_multicast, sensor frames at the DBC's
500 Hz), the can_bridge lifecycle node (configured and activated by this script),
smc_controller (control period 2 ms) and reference (500 Hz sine), plus an independent bus
listener process that timestamps every frame (kernel receive stamps, a large receive
buffer of its own). DDS stays in the namespace, over shared memory, in a random domain.

It prints, as JSON:

- ``command_frames``: per valve command identifier, frames the listener saw in the window,
  their rate [Hz] against ``command_rate_hz``, interval p50/p99/max [ms] and the intervals
  longer than 2 periods; ``rig_sensor_frames`` the same for the emulator's AxisCompression
  frames (500 Hz): what another process's 2 ms loop achieves on the machine meanwhile;
- ``bridge``: the bridge's /diagnostics counters over the window (frames_rx, frames_lost,
  samples_dropped, ...) per second, and its receive socket's kernel drops
  (``/proc/<pid>/net/udp``, column drops: datagrams the socket buffer had no room for);
- ``cpu_percent``: per process, user + system time over the window (100 = one core), with
  the load average before and after;
- ``burst``: ``--burst`` garbage frames (unknown identifiers, wrong DLC, bad checksums on the
  sensor identifiers) sent as fast as one process can: how many the listener received, how
  many the bridge's core counted as rejected (unknown_id + bad_dlc + bad_checksum), the
  kernel drops of the bridge's socket, the samples the node dropped, the longest gap in
  the command frames around the burst and the time from the burst's last frame until they
  are back at their period (50 intervals in a row of at most 2 periods); the same for the
  emulator's frames, which has the same burst to work off.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
from pathlib import Path
import random
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any
import uuid

from hydroservo_ros.experiment.ros_benchmark import Process

MODULE = 'hydroservo_ros.experiment.rig_benchmark'   # run as python -m MODULE
GROUP = '239.74.163.4'          # IPv4 administratively scoped group, inside the namespace only
PORT = 43113                    # python-can udp_multicast's default port
COMMAND_IDS = {0x100: 'ValveCmdCompression', 0x101: 'ValveCmdTraction'}
RATE = 500.0                    # Hz: emulator sensor frames, control rate, command rate


# -- the independent listener (its own process) ---------------------------------------------

def listen(out: Path, stop_file: Path) -> None:
    """Record (kernel stamp, id) of every frame on the group until ``stop_file`` exists."""
    import can
    bus = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
    _set_rcvbuf(bus.fileno(), 64 * 1024 * 1024)
    rows = []
    try:
        while not stop_file.exists():
            msg = bus.recv(timeout=0.1)
            if msg is not None:
                rows.append((msg.timestamp, msg.arbitration_id, bytes(msg.data).hex()))
    finally:
        bus.shutdown()
    out.write_text(json.dumps(rows))


def _set_rcvbuf(fd: int, size: int) -> int:
    sock = socket.socket(fileno=os.dup(fd))
    try:
        try:
            sock.setsockopt(socket.SOL_SOCKET, 33, size)      # SO_RCVBUFFORCE (root)
        except OSError:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
        return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    finally:
        sock.close()


# -- helpers --------------------------------------------------------------------------------

class Proc(Process):
    """One child process with its log file (``work/<name>.log``), its udp drops."""

    def __init__(self, name: str, argv: list[str], work: Path, env: dict[str, str]) -> None:
        super().__init__(name, argv, work / f'{name}.log', env, cwd=work)

    def udp_drops(self) -> int | None:
        """Kernel drops of the process' udp sockets on PORT (sum; None if it has none)."""
        inodes = set()
        for fd in Path(f'/proc/{self.proc.pid}/fd').iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith('socket:['):
                inodes.add(target[8:-1])
        total, found = 0, False
        for line in Path(f'/proc/{self.proc.pid}/net/udp').read_text().splitlines()[1:]:
            f = line.split()
            if f[1].endswith(f':{PORT:04X}') and f[9] in inodes:
                total += int(f[12])
                found = True
        return total if found else None

    def wait_for(self, text: str, timeout: float) -> None:
        end = time.monotonic() + timeout
        while text not in self.output():
            if self.proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError(f'{self.name}: no {text!r} within {timeout:g} s:\n'
                                   f'{self.output()[-3000:]}')
            time.sleep(0.1)

    def stop(self, timeout: float = 20.0) -> int:
        return super().stop(timeout)


def write_config(work: Path, executor: str, bridge: dict[str, Any] | None = None) -> Path:
    """Copy config/ to ``work``/config with the loop at RATE over udp_multicast.

    The config/ of the hydroservo_ros that Python imports, so that ``PYTHONPATH=OTHER_TREE``
    measures another tree's bridge with its own files.
    """
    import yaml
    from hydroservo_ros.can.bridge import default_config_dir
    config = work / 'config'
    shutil.copytree(default_config_dir(), config)      # that of the hydroservo_ros imported

    def edit(name: str, section: str, **values: Any) -> None:
        path = config / name
        doc = yaml.safe_load(path.read_text())
        doc[section]['ros__parameters'].update(values)
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
    edit('can_bridge.yaml', 'can_bridge', interface='udp_multicast', channel=GROUP,
         command_rate_hz=RATE, executor=executor, dbc_file=str(config / 'bench.dbc'),
         **(bridge or {}))
    edit('reference.yaml', 'reference', rate=RATE, executor=executor)
    edit('smc_controller.yaml', 'smc_controller', control_period=1.0 / RATE,
         executor=executor)
    return config


def quantiles_ms(values: list[float]) -> dict[str, float]:
    import numpy as np
    if not values:
        return {}
    v = np.asarray(values) * 1e3
    return {'p50': round(float(np.percentile(v, 50)), 3),
            'p99': round(float(np.percentile(v, 99)), 3), 'max': round(float(v.max()), 3)}


def command_stats(rows: list[Any], t0: float, t1: float, period: float,
                  ids: dict[int, str] | None = None) -> dict[str, Any]:
    """Rate and intervals of the frames of ``ids`` (the command ids) stamped in [t0, t1]."""
    out = {}
    for fid, name in (ids or COMMAND_IDS).items():
        stamps = sorted(r[0] for r in rows if r[1] == fid and t0 <= r[0] <= t1)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        out[name] = {'frames': len(stamps), 'rate_hz': round(len(stamps) / (t1 - t0), 1),
                     'interval_ms': quantiles_ms(gaps),
                     'intervals_over_2_periods': sum(g > 2.0 * period for g in gaps)}
    return out


def recovery(rows: list[Any], start: float, end: float, period: float, fid: int = 0x100,
             run: int = 50) -> dict[str, float | None]:
    """Longest gap of ``fid``'s frames from ``start`` on, when they are back at their period.

    Back at the period: the first of ``run`` intervals in a row of at most 2 periods that
    begins after ``end`` (the burst's last frame), counted from ``end``.
    """
    stamps = sorted(r[0] for r in rows if r[1] == fid and r[0] >= start - 0.1)
    gaps = [(b - a, b) for a, b in zip(stamps, stamps[1:])]
    worst = max((g for g, _ in gaps), default=None)
    back = None
    ok = 0
    for k, (gap, t) in enumerate(gaps):
        ok = ok + 1 if gap <= 2.0 * period else 0
        first = gaps[k - run + 1][1] - gaps[k - run + 1][0] if ok >= run else None
        if first is not None and first >= end:
            back = max(0.0, first - end)
            break
    return {'longest_gap_ms': None if worst is None else round(worst * 1e3, 2),
            'back_at_period_after_ms': None if back is None else round(back * 1e3, 1)}


def garbage(n: int) -> list[Any]:
    """Return the burst: :func:`hydroservo_ros.can.emulator.garbage_frames` (seed 15)."""
    from hydroservo_ros.can.bridge import BridgeParams, resolve_config_file
    from hydroservo_ros.can.codec import FrameCodec, load_database
    from hydroservo_ros.can.emulator import garbage_frames
    params = BridgeParams()
    return garbage_frames(FrameCodec(load_database(resolve_config_file(params.dbc_file)),
                                     params.e2e), n)


# -- the measurement (inside the namespace) ---------------------------------------------------

class Diagnostics:
    """The can_bridge's latest /diagnostics values, spun in a thread."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        rclpy.init()
        self.node = rclpy.create_node(f'can_bridge_load_{uuid.uuid4().hex[:6]}')
        self.latest: dict[str, str] = {}
        self.stamp = 0.0
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith('can_bridge'):
                self.latest = {kv.key: kv.value for kv in status.values}
                self.stamp = time.monotonic()

    def fresh(self, after: float, timeout: float = 5.0) -> tuple[float, dict[str, str]]:
        end = time.monotonic() + timeout
        while self.stamp <= after and time.monotonic() < end:
            time.sleep(0.02)
        return self.stamp, dict(self.latest)

    def lifecycle(self, transition: str, timeout: float = 60.0) -> bool:
        from lifecycle_msgs.srv import ChangeState
        client = self.node.create_client(ChangeState, '/can_bridge/change_state')
        if not client.wait_for_service(timeout_sec=timeout):
            return False
        request = ChangeState.Request()
        request.transition.label = transition
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            time.sleep(0.01)
        return bool(future.done() and future.result().success)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


COUNTERS = ('frames_rx', 'frames_ok', 'frames_lost', 'frames_tx', 'own_echo', 'unknown_id',
            'bad_dlc', 'bad_checksum', 'counter_stale', 'counter_repeated', 'counter_resync',
            'foreign_command_frame', 'watchdog_timeout', 'sensor_loss')
NODE_COUNTS = ('samples_published', 'samples_dropped', 'commands_forwarded')


def counts(values: dict[str, str]) -> dict[str, int]:
    out = {k: int(values.get(f'count.{k}', 0)) for k in COUNTERS}
    out.update({k: int(values.get(k, 0)) for k in NODE_COUNTS})
    return out


def delta(a: dict[str, int], b: dict[str, int]) -> dict[str, int]:
    return {k: b[k] - a[k] for k in a}


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Run the loop, the window and the burst; return the figures (module docstring)."""
    env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0',
               FASTDDS_BUILTIN_TRANSPORTS='SHM', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.update(env)
    work = Path(tempfile.mkdtemp(prefix='can_bridge_load_'))
    import yaml
    config = write_config(work, args.executor, {
        key: yaml.safe_load(value) for key, value in
        (item.split('=', 1) for item in args.bridge_param)})
    py = sys.executable
    stop_file = work / 'stop'
    procs: dict[str, Proc] = {}
    diag = None
    result: dict[str, Any] = {}
    try:
        procs['listener'] = Proc('listener', [py, '-m', MODULE, '--listen',
                                              str(work / 'rows.json'), str(stop_file)],
                                 work, env)
        procs['rig_emulator'] = Proc('rig_emulator', [
            py, '-m', 'hydroservo_ros', 'rig-emulator', '--config',
            str(config / 'can_bridge.yaml'), '--interface', 'udp_multicast', '--channel',
            GROUP], work, env)
        procs['rig_emulator'].wait_for('rig-emulator on', 60.0)

        def node(name: str, *files: str) -> Proc:
            argv = [py, '-m', f'hydroservo_ros.nodes.{name}', '--ros-args']
            for f in files:
                argv += ['--params-file', str(config / f)]
            return Proc(name, argv, work, env)
        procs['can_bridge'] = node('can_bridge', 'can_bridge.yaml')
        diag = Diagnostics()
        if not (diag.lifecycle('configure') and diag.lifecycle('activate')):
            raise RuntimeError('can_bridge did not configure/activate:\n'
                               + procs['can_bridge'].output()[-3000:])
        procs['smc_controller'] = node('smc_controller', 'smc_controller.yaml')
        procs['reference'] = node('reference', 'reference.yaml')
        procs['smc_controller'].wait_for('control resumed', 120.0)
        time.sleep(args.warmup)
        load_before = os.getloadavg()
        t_a, d_a = diag.fresh(time.monotonic())
        cpu_a = {n: p.cpu_s() for n, p in procs.items()}
        drops_a = procs['can_bridge'].udp_drops()
        wall_a, mono_a = time.time(), time.monotonic()
        time.sleep(args.seconds)
        wall_b = time.time()
        cpu_b = {n: p.cpu_s() for n, p in procs.items()}
        wall = time.monotonic() - mono_a
        drops_b = procs['can_bridge'].udp_drops()
        t_b, d_b = diag.fresh(time.monotonic())
        load_during = os.getloadavg()
        window = delta(counts(d_a), counts(d_b))
        result['window_s'] = round(wall, 2)
        result['cpu_percent'] = {n: round(100.0 * (cpu_b[n] - cpu_a[n]) / wall, 1)
                                 for n in procs}
        result['load_average_before'] = load_before
        result['load_average_during'] = load_during
        result['bridge'] = {'counter_window_s': round(t_b - t_a, 2), 'counts': window,
                            'per_second': {k: round(v / (t_b - t_a), 1)
                                           for k, v in window.items()},
                            'socket_kernel_drops': (None if drops_a is None
                                                    else drops_b - drops_a)}
        burst: dict[str, Any] = {}
        if args.burst:
            import can
            frames = garbage(args.burst)
            time.sleep(1.5)
            _, d_c = diag.fresh(time.monotonic())
            drops_c = procs['can_bridge'].udp_drops()
            bus = can.Bus(interface='udp_multicast', channel=GROUP, ignore_config=True)
            t_start = time.time()
            for msg in frames:
                bus.send(msg)
            t_end = time.time()
            bus.shutdown()
            time.sleep(3.0)
            _, d_d = diag.fresh(time.monotonic())
            d_d = diag.fresh(time.monotonic())[1]     # two fresh statuses: all counted
            drops_d = procs['can_bridge'].udp_drops()
            b = delta(counts(d_c), counts(d_d))
            burst = {'sent': args.burst, 'send_s': round(t_end - t_start, 3),
                     'bridge_rejected': b['unknown_id'] + b['bad_dlc'] + b['bad_checksum'],
                     'bridge_counts': b,
                     'bridge_socket_kernel_drops': (None if drops_c is None
                                                    else drops_d - drops_c),
                     't_start': t_start}
        result['burst'] = burst
        result['processes_alive'] = {n: p.proc.poll() is None for n, p in procs.items()}
    finally:
        stop_file.write_text('')
        codes = {}
        for name in ('reference', 'smc_controller', 'can_bridge', 'rig_emulator', 'listener'):
            if name in procs:
                codes[name] = procs[name].stop()
        if diag is not None:
            diag.close()
    result['exit_codes'] = codes
    rows_path = work / 'rows.json'
    if rows_path.exists() and 'window_s' in result:
        rows = json.loads(rows_path.read_text())
        period = 1.0 / RATE
        result['command_frames'] = command_stats(rows, wall_a, wall_b, period)
        # the same figures for the emulator's AxisCompression frames: what a process with a
        # 2 ms loop achieves on this machine meanwhile (the reference for the bridge's)
        result['rig_sensor_frames'] = command_stats(rows, wall_a, wall_b, period,
                                                    {0x200: 'AxisCompression'})
        result['command_rate_hz'] = RATE
        if result['burst']:
            t_start = result['burst'].pop('t_start')
            result['burst']['listener_received'] = listener_garbage(rows, args.burst)
            sent = [r[0] for r in rows if 0x700 <= r[1] < 0x710]
            end = max(sent) if sent else t_start
            result['burst']['on_the_wire_s'] = round(end - t_start, 3)
            result['burst']['command_frames_after_burst'] = recovery(rows, t_start, end,
                                                                     period)
            result['burst']['rig_sensor_frames_after_burst'] = recovery(rows, t_start, end,
                                                                        period, 0x200)
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    else:
        result['work'] = str(work)
    return result


def listener_garbage(rows: list[Any], n: int) -> int:
    """Frames of the burst the listener received (matched by id and payload)."""
    sent = collections.Counter((m.arbitration_id, bytes(m.data).hex()) for m in garbage(n))
    got = collections.Counter((r[1], r[2]) for r in rows if (r[1], r[2]) in sent)
    return sum(min(c, sent[k]) for k, c in got.items())


# -- entry: make the namespace, run inside it -------------------------------------------------

def in_namespace(argv: list[str]) -> int:
    """Run this script with ``argv`` inside a new network namespace; delete it afterwards."""
    name = f'hs-bench-{uuid.uuid4().hex[:8]}'

    def ip(*cmd: str) -> None:
        subprocess.run(['ip', *cmd], check=True, capture_output=True, timeout=10)
    ip('netns', 'add', name)
    try:
        for cmd in (('link', 'set', 'lo', 'up'), ('link', 'set', 'lo', 'multicast', 'on'),
                    ('route', 'add', '224.0.0.0/4', 'dev', 'lo')):
            ip('netns', 'exec', name, 'ip', *cmd)
        return subprocess.run(['ip', 'netns', 'exec', name, sys.executable, '-m', MODULE,
                               '--inside', *argv]).returncode
    finally:
        subprocess.run(['ip', 'netns', 'del', name], capture_output=True, timeout=10)


def main(argv: list[str] | None = None) -> int:
    """Parse the options; measure inside a fresh network namespace."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=14.0,
                        help='measurement window [s] (default: %(default)s)')
    parser.add_argument('--warmup', type=float, default=3.0,
                        help='wait after control resumed [s] (default: %(default)s)')
    parser.add_argument('--burst', type=int, default=10000,
                        help='garbage frames sent after the window, 0: none '
                             '(default: %(default)s)')
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help='executor of the nodes (default: %(default)s)')
    parser.add_argument('--bridge-param', action='append', default=[], metavar='KEY=VALUE',
                        help='set a can_bridge parameter (YAML value), e.g. '
                             'send_on_command=false; repeatable')
    parser.add_argument('--keep', action='store_true', help='keep the logs (prints where)')
    parser.add_argument('--inside', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--listen', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.listen:
        listen(Path(args.listen[0]), Path(args.listen[1]))
        return 0
    if not args.inside:
        return in_namespace(list(sys.argv[1:] if argv is None else argv))
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(101, 200)))
    try:
        figures = measure(args)
    except RuntimeError as exc:     # the graph did not start, or never took control
        print(f'bench --ros --rig: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
