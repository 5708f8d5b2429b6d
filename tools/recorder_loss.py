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

"""Measure how many /<axis>/position samples the recorder node loses in a closed-loop run.

    .venv/bin/python tools/recorder_loss.py [--duration 20] [--axis compression]
        [--recorder FILE]

``--recorder FILE`` runs another recorder module as the recorder (``python FILE``), e.g. the
one before the fix: ``git show b23554a:hydroservo_ros/nodes/recorder.py > /tmp/old.py``.

Starts plant_sim, reference, smc_controller and recorder as real processes with the shipped
parameter files (Fast DDS over shared memory only, a random ROS_DOMAIN_ID), and a plain rclpy
subscriber of the position topic in this process (``qos_profile_sensor_data``, a
SingleThreadedExecutor), for ``--duration`` seconds after the controller reports
``control resumed``. Then every process gets SIGINT and the bag is read back.

Printed, over the stamps both receivers cover (plant_sim stamps sample k at t0 + k ms):
``grid`` the number of 1 ms sample instants in that window, then for the recorder and the
plain subscriber the samples received, their loss against the grid, and the samples the
other one received but this one did not. plant_sim does not publish the samples it skips on
a late tick (it publishes the newest one only), so the loss against the grid includes those;
the "missed" column does not. The last lines: the samples DDS reported lost on their way to
the recorder (the recorder's message_lost count, from the bag's metadata) and the runs of
consecutive samples the recorder missed. A benchmark on a shared machine: the numbers vary
with load.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
BIN = Path(sys.executable).parent
PERIOD_NS = 1_000_000


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(FASTDDS_BUILTIN_TRANSPORTS='SHM', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(random.SystemRandom().randint(101, 200)),
               RMW_IMPLEMENTATION=env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'),
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


def _start(argv: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    if argv[0].endswith('.py'):
        argv = [sys.executable, *argv]
    else:
        argv = [str(BIN / argv[0]), *argv[1:]]
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL,
                            stdout=open(log, 'wb'), stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def _wait_for(log: Path, text: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in log.read_text(errors='replace'):
            return True
        time.sleep(0.1)
    return False


def bag_stamps(bag: Path, topic: str) -> list[int]:
    """Return the header stamps [ns] of every message on ``topic`` in ``bag``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            stamp = reader.deserialize(raw, conn.msgtype).header.stamp
            out.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return out


def summary(recorded: list[int], plain: list[int]) -> dict[str, dict[str, float]]:
    """Return grid, received, loss and missed of both receivers over their common window."""
    lo, hi = max(min(recorded), min(plain)), min(max(recorded), max(plain))
    grid = (hi - lo) // PERIOD_NS + 1
    rec = {s for s in recorded if lo <= s <= hi}
    sub = {s for s in plain if lo <= s <= hi}
    out = {'grid': {'samples': grid}}
    for name, mine, other in (('recorder', rec, sub), ('plain subscriber', sub, rec)):
        out[name] = {'received': len(mine), 'loss_percent': 100.0 * (1 - len(mine) / grid),
                     'missed_that_other_got': len(other - mine)}
    return out


def missed_runs(recorded: list[int], plain: list[int]) -> list[tuple[float, int]]:
    """Return (start [s], length) of the runs of samples only the plain subscriber got.

    A run: consecutive samples (gaps of at most 3 ms) the recorder missed; its start is the
    time after the first sample of the common window.
    """
    lo, hi = max(min(recorded), min(plain)), min(max(recorded), max(plain))
    have = set(recorded)
    missed = sorted(s for s in plain if lo <= s <= hi and s not in have)
    runs: list[tuple[float, int]] = []
    start, last, length = None, None, 0
    for stamp in missed:
        if last is not None and stamp - last <= 3 * PERIOD_NS:
            length += 1
        else:
            if start is not None:
                runs.append(((start - lo) / 1e9, length))
            start, length = stamp, 1
        last = stamp
    if start is not None:
        runs.append(((start - lo) / 1e9, length))
    return runs


def main(argv: list[str] | None = None) -> int:
    """Run the measurement and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--axis', default='compression')
    parser.add_argument('--recorder', default='recorder', metavar='FILE',
                        help='recorder to run: the console script (default) or a .py file')
    args = parser.parse_args(argv)
    env = _env()
    os.environ.update({k: env[k] for k in ('FASTDDS_BUILTIN_TRANSPORTS', 'ROS_DOMAIN_ID',
                                           'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'RMW_IMPLEMENTATION')})
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    work = Path(tempfile.mkdtemp(prefix='recorder_loss_'))
    bag = work / 'bag'
    topic = f'/{args.axis}/position'
    procs = {
        'plant_sim': _start(['plant_sim', '--ros-args', '--params-file',
                             str(CONFIG / 'bench.yaml'), '--params-file',
                             str(CONFIG / 'plant_sim.yaml')], work / 'plant_sim.log', env),
        'reference': _start(['reference', '--ros-args', '--params-file',
                             str(CONFIG / 'reference.yaml')], work / 'reference.log', env),
        'smc_controller': _start(['smc_controller', '--ros-args', '--params-file',
                                  str(CONFIG / 'smc_controller.yaml')],
                                 work / 'smc_controller.log', env),
        'recorder': _start([args.recorder, '--ros-args', '--params-file',
                            str(CONFIG / 'recorder.yaml'), '-p', f'output:={bag}'],
                           work / 'recorder.log', env),
    }
    rclpy.init()
    node = rclpy.create_node('plain_subscriber')
    plain: list[int] = []
    node.create_subscription(
        JointState, topic,
        lambda m: plain.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
        qos_profile_sensor_data)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if not _wait_for(work / 'smc_controller.log', 'control resumed', 120.0):
            print(f'the controller never resumed control; logs in {work}', file=sys.stderr)
            return 1
        end = time.monotonic() + args.duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        codes = {}
        for name in ('recorder', 'smc_controller', 'reference', 'plant_sim'):
            os.killpg(procs[name].pid, signal.SIGINT)
            try:
                codes[name] = procs[name].wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(procs[name].pid, signal.SIGKILL)
                codes[name] = -9
    recorded = bag_stamps(bag, topic)
    result = summary(recorded, plain)
    print(f'{topic}, {args.duration:g} s closed loop (exit codes {codes}); logs in {work}')
    print(f'grid samples in the common window: {result["grid"]["samples"]}')
    for name in ('recorder', 'plain subscriber'):
        r = result[name]
        print(f'{name:17s} received {r["received"]:6d}  loss {r["loss_percent"]:6.2f} %  '
              f'missed (the other got them) {r["missed_that_other_got"]:5d}')
    from hydroservo_ros.experiment.bag import lost_in_transport
    lost = lost_in_transport(bag) or {}
    print(f'the recorder counted {lost.get(topic, "no")} samples of {topic} lost in transport '
          '(DDS message_lost) before they reached it')
    runs = missed_runs(recorded, plain)
    if runs:
        print(f'runs of samples the recorder missed: {len(runs)}, the longest '
              f'{max(n for _, n in runs)}; (t [s], length): '
              + ', '.join(f'({t:.2f}, {n})' for t, n in runs[:20]))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
