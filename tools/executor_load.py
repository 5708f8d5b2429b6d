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


"""Measure the CPU load of the simulated loop with each executor (issue 10): prints numbers.

    python tools/executor_load.py                  # both executors, 20 s each
    python tools/executor_load.py --seconds 10 --executors events

For each executor, plant_sim (config/bench.yaml + plant_sim.yaml), reference
(reference.yaml) and smc_controller (smc_controller.yaml) run as processes with
``-p executor:=<kind>``; after a warm-up the script reads each process' CPU time from
/proc/<pid>/stat over the window and counts the /compression/position and /reference
messages a probe receives (spun by the EventsExecutor where rclpy has it, the cheaper
one: the probe shares the two cores). The processes are then stopped with SIGINT and
their exit codes printed. plant_sim's own achieved tick rate (its /diagnostics
``achieved_rate_hz``) gives the CPU time per simulation tick, the figure that stays
comparable when the machine is saturated (a starved process uses less CPU and ticks
less). The DDS graph is private (a random domain, shared memory, localhost). Other load on
the machine changes the numbers: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
BIN = Path(sys.executable).parent
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'SHM')
CLK_TCK = os.sysconf('SC_CLK_TCK')


def nodes(executor: str) -> dict[str, list[str]]:
    """Return the command line of each node process."""
    def cmd(name: str, *files: str) -> list[str]:
        argv = [str(BIN / name), '--ros-args']
        for f in files:
            argv += ['--params-file', str(CONFIG / f)]
        return argv + ['-p', f'executor:={executor}']
    return {'plant_sim': cmd('plant_sim', 'bench.yaml', 'plant_sim.yaml'),
            'reference': cmd('reference', 'reference.yaml'),
            'smc_controller': cmd('smc_controller', 'smc_controller.yaml')}


def cpu_seconds(pid: int) -> float:
    """Return utime + stime of process ``pid`` [s] (/proc/<pid>/stat fields 14, 15)."""
    text = Path(f'/proc/{pid}/stat').read_text()
    fields = text[text.rindex(')') + 2:].split()      # the name may contain spaces
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def measure(executor: str, seconds: float, warmup: float) -> None:
    """Run the three nodes with ``executor`` and print CPU %, rate and error."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from hydroservo_ros import topics
    from hydroservo_ros.nodes.common import make_executor, qos_for
    logs = {}
    procs = {}
    for name, argv in nodes(executor).items():
        logs[name] = open(f'/tmp/executor_load_{executor}_{name}.log', 'wb')
        procs[name] = subprocess.Popen(argv, stdout=logs[name], stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('executor_load_probe', context=context)
    counts = {'position': 0, 'reference': 0}
    axis = 'compression'

    def counter(key: str):
        def count(msg: JointState) -> None:
            counts[key] += 1
        return count
    node.create_subscription(JointState, topics.position(axis), counter('position'),
                             qos_for(topics.position(axis), subscriber=True))
    node.create_subscription(JointState, topics.reference(axis), counter('reference'),
                             qos_for(topics.reference(axis), subscriber=True))
    plant_rates: list[float] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': simulation'):
                plant_rates.extend(float(kv.value) for kv in status.values
                                   if kv.key == 'achieved_rate_hz')
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics,
                             qos_for(topics.DIAGNOSTICS, subscriber=True))
    spinner = make_executor('events', context)
    spinner.add_node(node)

    def spin(duration: float) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end:
            spinner.spin_once(timeout_sec=0.05)
    try:
        end = time.monotonic() + 60.0
        while not (counts['position'] and counts['reference']) and time.monotonic() < end:
            spin(0.1)
        spin(warmup)
        counts.update(position=0, reference=0)
        plant_rates.clear()
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        t0 = time.monotonic()
        spin(seconds)
        wall = time.monotonic() - t0
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        load = os.getloadavg()
    finally:
        spinner.remove_node(node)        # before the context goes (EventsExecutor)
        spinner.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        codes = {}
        for name, proc in procs.items():
            proc.send_signal(signal.SIGINT)
        for name, proc in procs.items():
            try:
                codes[name] = proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                codes[name] = proc.wait()
            logs[name].close()
    print(f'executor {executor}: {wall:.1f} s window, load average {load[0]:.2f} '
          f'{load[1]:.2f} {load[2]:.2f}')
    for name in procs:
        print(f'  {name:15s} CPU {100.0 * (cpu1[name] - cpu0[name]) / wall:6.1f} %   '
              f'exit code {codes[name]}')
    if plant_rates:
        rate = sum(plant_rates) / len(plant_rates)
        cpu = (cpu1['plant_sim'] - cpu0['plant_sim']) / wall
        print(f'  plant_sim ticks {rate:7.1f} Hz (its /diagnostics), '
              f'{1e6 * cpu / rate:.0f} us CPU per tick')
    for key in counts:
        print(f'  /{axis}/{key:10s} {counts[key] / wall:7.1f} Hz received by the probe')


def main(argv: list[str] | None = None) -> int:
    """Measure each executor in turn."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='measured window [s]')
    parser.add_argument('--warmup', type=float, default=3.0, help='after discovery [s]')
    parser.add_argument('--executors', nargs='+', default=['events', 'single'],
                        choices=['events', 'single'])
    args = parser.parse_args(argv)
    print(f'{os.cpu_count()} CPUs, ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}')
    for executor in args.executors:
        measure(executor, args.seconds, args.warmup)
    return 0


if __name__ == '__main__':
    sys.exit(main())
