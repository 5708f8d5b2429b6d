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

"""The graph and the fault injector of test_can_fault_suite.py, run inside its namespace.

Two commands, both started by the test with ``ip netns exec NAME python can_fault_graph.py``
(DDS and the udp_multicast bus only reach processes of the same network namespace)::

    can_fault_graph.py listen GROUP FILE    # the independent bus listener
    can_fault_graph.py run GROUP OUT_DIR    # the graph, the faults one after the other

The listener is a process of its own, so that the injector's work never delays it: it
writes every valve command frame and every compression sensor frame as ``time id data``,
``time`` being the kernel's receive stamp of the datagram (SO_TIMESTAMPNS,
``CLOCK_REALTIME``). The injector stamps each fault with :func:`time.time` (the same
clock) just before it acts, so latencies are the difference of the two.

``run`` starts the rig emulator (on a core of its own, :data:`RIG_CPUS`), the can_bridge node
(configured and activated through its lifecycle services), smc_controller and reference
(shipped parameter files, at the DBC's period as rig.launch.py runs them:
:mod:`hydroservo_ros.can.period`) as real processes on real rclpy, waits until valve
commands flow, then injects the faults in order, each after control has come back from the
one before (see :data:`FAULTS`), stops every process and writes ``OUT_DIR/result.json``:
per fault its instants and what the injector saw, the exit codes, the log files, the
bridge's /diagnostics counters and the load. It judges nothing; the test does, from the
listener's frames.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

#: Frame ids the listener keeps (config/bench.dbc): both valve commands, AxisCompression.
CMD_COMPRESSION, CMD_TRACTION, SENSOR_COMPRESSION = 0x100, 0x101, 0x200
KEPT_IDS = (CMD_COMPRESSION, CMD_TRACTION, SENSOR_COMPRESSION)
#: An identifier the DBC does not have (garbage).
UNKNOWN_ID = 0x7E5
#: The faults in the order injected; the signals of can_bridge come last.
FAULTS = ('garbage', 'controller_stopped', 'controller_killed', 'lifecycle', 'route_removed',
          'rig_killed', 'bridge_sigterm', 'bridge_sigint')
ROUTE = ('224.0.0.0/4', 'dev', 'lo')
#: CPUs of the rig emulator, the stand-in for the rig's ECU: a core of its own (its
#: ``cpu_affinity``), as the ECU has, beside the graph's four SCHED_FIFO processes.
RIG_CPUS = '1'
SO_RCVBUFFORCE = 33          # linux/asm-generic/socket.h (the socket module lacks it)


# -- the listener ---------------------------------------------------------------------------------

def listen(group: str, path: str) -> int:
    """Write every kept frame with its kernel receive stamp to ``path`` until SIGTERM/SIGINT."""
    import socket

    import can
    stop: list[int] = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda s, f: stop.append(s))
    bus = can.Bus(interface='udp_multicast', channel=group, ignore_config=True)
    try:      # a stall of this process must not overflow the socket: 8 MB (root)
        bus._multicast._socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 1 << 23)
    except (AttributeError, OSError) as exc:
        print(f'listener: receive buffer left as it is: {exc}', flush=True)
    others = 0
    with open(path, 'w', encoding='ascii') as out:
        print('listening', flush=True)
        flushed = time.monotonic()
        while not stop:
            msg = bus.recv(timeout=0.02)
            if msg is not None:
                if msg.arbitration_id in KEPT_IDS:
                    out.write(f'{msg.timestamp:.6f} {msg.arbitration_id:x} '
                              f'{bytes(msg.data).hex()}\n')
                else:
                    others += 1
            if time.monotonic() - flushed > 0.02:
                out.flush()
                flushed = time.monotonic()
    bus.shutdown()
    print(f'listener stopped: {others} other frames', flush=True)
    return 0


def command_value(data: bytes) -> int:
    """Return the raw PWM of a valve command frame (16-bit signed, little endian, bit 0)."""
    return int.from_bytes(data[0:2], 'little', signed=True)


class FrameTail:
    """Follows the listener's file: the compression command frames, the last sensor frame."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._rest = ''
        self.commands: list[tuple[float, int]] = []
        self.last_sensor = 0.0

    def poll(self) -> None:
        """Read the lines written since the last call."""
        if not self.path.exists():
            return
        with open(self.path, encoding='ascii') as src:
            src.seek(self._offset)
            text = src.read()
            self._offset = src.tell()
        lines = (self._rest + text).split('\n')
        self._rest = lines.pop()
        for line in lines:
            t, fid, data = line.split()
            if int(fid, 16) == CMD_COMPRESSION:
                self.commands.append((float(t), command_value(bytes.fromhex(data))))
            elif int(fid, 16) == SENSOR_COMPRESSION:
                self.last_sensor = float(t)

    def controlling(self, after: float, hold: float) -> bool:
        """Tell whether every command frame of the last ``hold`` s (after ``after``) moved."""
        self.poll()
        recent = [(t, v) for t, v in self.commands[-2000:] if t > after]
        if not recent or recent[-1][0] - recent[0][0] < hold:
            return False
        end = recent[-1][0]
        return all(v != 0 for t, v in recent if t >= end - hold)


def shm_ports(pid: int) -> list[str]:
    """Return the Fast DDS shared-memory ports process ``pid`` has mapped.

    ``(deleted)`` marks a segment unlinked since it was mapped: a port that a new process
    re-created under the same name (Fast DDS' zombie-port clean-up), which this process
    would go on writing into without the new owner reading it.
    """
    try:
        lines = Path(f'/proc/{pid}/maps').read_text().splitlines()
    except OSError:
        return []
    return sorted({line.split(None, 5)[-1] for line in lines
                   if 'fastrtps_port' in line and not line.endswith('_el')})


# -- the graph --------------------------------------------------------------------------------

class Graph:
    """The processes of the suite and the injector's ROS side (a RosGraph probe)."""

    def __init__(self, group: str, out: Path) -> None:
        import yaml
        from hydroservo_ros.can.period import rig_period
        from ros_harness import CONFIG
        self.group = group
        self.out = out
        self.logs = out / 'proc'
        self.config = CONFIG
        doc = yaml.safe_load((CONFIG / 'can_bridge.yaml').read_text())
        doc['can_bridge']['ros__parameters'].update(
            interface='udp_multicast', channel=group,
            dbc_file=str(CONFIG / 'bench.dbc'))
        doc['rig_emulator']['ros__parameters'].update(cpu_affinity=RIG_CPUS)
        self.params = out / 'can_bridge.yaml'
        self.params.write_text(yaml.safe_dump(doc, sort_keys=False))
        # The loop at the DBC's rate, as rig.launch.py sets it (hydroservo_ros.can.period).
        self.period = rig_period(self.params)
        doc = yaml.safe_load((CONFIG / 'reference.yaml').read_text())
        doc['reference']['ros__parameters'].update(rate=self.period.rate)
        self.reference = out / 'reference.yaml'
        self.reference.write_text(yaml.safe_dump(doc, sort_keys=False))
        self.procs: dict[str, list[Any]] = {}
        self.result: dict[str, Any] = {'faults': {}, 'events': []}
        self.tail = FrameTail(out / 'frames.txt')
        self.ros: Any = None
        self.lifecycle: Any = None
        self.diagnostics: list[Any] = []

    # -- processes ------------------------------------------------------------------------------
    def record_pid(self, pid: int) -> None:
        """Append a process group id to OUT_DIR/pids (the test kills what is left of them)."""
        with open(self.out / 'pids', 'a', encoding='ascii') as pids:
            pids.write(f'{pid}\n')

    def start(self, name: str, argv: list[str]) -> Any:
        """Start process ``name`` (a NodeProcess; its log under proc/)."""
        from ros_harness import NodeProcess
        proc = NodeProcess(argv, self.logs)
        proc.started_at = time.time()
        self.record_pid(proc.pid)
        self.procs.setdefault(name, []).append(proc)
        return proc

    def current(self, name: str) -> Any:
        """Return the last process started as ``name``."""
        return self.procs[name][-1]

    def start_rig(self) -> Any:
        """Start the rig emulator (``python -m hydroservo_ros rig-emulator``)."""
        return self.start('rig', [sys.executable, '-m', 'hydroservo_ros', 'rig-emulator',
                                  '--config', str(self.params), '--interface', 'udp_multicast',
                                  '--channel', self.group])

    def start_bridge(self) -> Any:
        """Start the can_bridge node process (unconfigured)."""
        return self.start('can_bridge', ['can_bridge', '--ros-args', '--params-file',
                                         str(self.params)])

    def start_controller(self) -> Any:
        """Start smc_controller with the shipped file, discretized at the rig's frame period."""
        return self.start('smc_controller', [
            'smc_controller', '--ros-args', '--params-file',
            str(self.config / 'smc_controller.yaml'), '-p',
            f'control_period:={self.period.period}'])

    def bring_up_bridge(self, timeout: float = 60.0) -> bool:
        """Configure and activate the current can_bridge through its lifecycle services."""
        from node_checks import LifecycleClient
        self.lifecycle = LifecycleClient(self.ros, '/can_bridge', timeout=timeout)
        return self.lifecycle.change('configure') and self.lifecycle.change('activate')

    # -- waiting ----------------------------------------------------------------------------------
    def spin(self, seconds: float) -> None:
        """Spin the probe for ``seconds`` (diagnostics, /rosout)."""
        self.ros.spin_for(seconds)

    def wait_control(self, after: float, timeout: float, hold: float = 0.3) -> float | None:
        """Spin until command frames moved for ``hold`` s after ``after``; the wait, or None."""
        start = time.time()
        while time.time() - start < timeout:
            if self.tail.controlling(after, hold):
                return time.time() - start
            self.spin(0.02)
        return None

    def note(self, text: str) -> None:
        """Record an event of the injector (printed in the test's failure text)."""
        self.result['events'].append(f'{time.time():.3f} {text}')

    def counts(self) -> tuple[float, dict[str, int]]:
        """Return (stamp, counters) of the last /diagnostics status of can_bridge."""
        for array in reversed(self.diagnostics):
            for status in array.status:
                if status.name.startswith('can_bridge: '):
                    stamp = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
                    return stamp, {kv.key[6:]: int(kv.value) for kv in status.values
                                   if kv.key.startswith('count.')}
        return 0.0, {}

    def counts_after(self, instant: float, timeout: float = 3.0) -> dict[str, int]:
        """Spin until a /diagnostics status stamped after ``instant`` came; its counters."""
        self.ros.spin_until(lambda: self.counts()[0] > instant, timeout)
        return self.counts()[1]

    # -- the faults -------------------------------------------------------------------------------
    def fault(self, name: str, **values: Any) -> dict[str, Any]:
        """Return the record of fault ``name`` (created on first use)."""
        record = self.result['faults'].setdefault(name, {})
        record.update(values)
        return record

    def recover(self, name: str, after: float, timeout: float = 10.0) -> None:
        """Wait for control after ``after`` and note how long the injector waited."""
        waited = self.wait_control(after, timeout)
        self.fault(name, control_wait=waited)
        if waited is None:
            self.note(f'{name}: no control within {timeout} s after it cleared')

    def inject_garbage(self, duration: float = 1.0, period: float = 0.01) -> None:
        """Bad frames next to the rig's: unknown id, bad DLC, bad checksum, repeated, stale."""
        import can
        from hydroservo_ros.can.codec import FrameCodec, load_database
        from hydroservo_ros.can.bridge import BridgeParams
        codec = FrameCodec(load_database(self.config / 'bench.dbc'), BridgeParams().e2e)
        layout = codec.layout('AxisCompression')
        before = self.counts_after(time.time() - 1.0)
        bus = can.Bus(interface='udp_multicast', channel=self.group, ignore_config=True)
        sent = dict.fromkeys(('unknown_id', 'bad_dlc', 'bad_checksum', 'repeated', 'stale'), 0)
        start = time.time()
        try:
            while time.time() - start < duration:
                latest = None
                while (msg := bus.recv(timeout=0.0)) is not None:
                    if msg.arbitration_id == SENSOR_COMPRESSION and msg.dlc == 8:
                        latest = msg
                if latest is not None:
                    data = bytes(latest.data)
                    res = codec.decode(latest, check_counter=False)
                    values = {k: v for k, v in res.signals.items()
                              if k not in ('Counter', 'Checksum')}
                    stale = codec.encode('AxisCompression', values,
                                         counter=(res.counter - 5) % 16).to_can()
                    bad = bytearray(data)
                    bad[layout.checksum_byte] ^= 0x5A
                    for kind, frame in (
                            ('repeated', can.Message(arbitration_id=SENSOR_COMPRESSION,
                                                     data=data, is_extended_id=False)),
                            ('stale', stale),
                            ('bad_checksum', can.Message(arbitration_id=SENSOR_COMPRESSION,
                                                         data=bytes(bad),
                                                         is_extended_id=False)),
                            ('bad_dlc', can.Message(arbitration_id=SENSOR_COMPRESSION,
                                                    data=data[:7], is_extended_id=False)),
                            ('unknown_id', can.Message(arbitration_id=UNKNOWN_ID,
                                                       data=data, is_extended_id=False))):
                        bus.send(frame)
                        sent[kind] += 1
                self.spin(period)
        finally:
            end = time.time()
            bus.shutdown()
        after = self.counts_after(end + 0.05)
        self.fault('garbage', t_fault=start, t_clear=end, sent=sent,
                   counts_before=before, counts_after=after)

    def run(self) -> None:
        """Start the graph, inject every fault, stop the graph (see the module docstring)."""
        from ros_harness import RosGraph
        from diagnostic_msgs.msg import DiagnosticArray
        from hydroservo_ros import topics
        out = self.result
        out['load_start'] = os.getloadavg()
        t0 = time.time()
        listener = subprocess.Popen(
            [sys.executable, __file__, 'listen', self.group, str(self.tail.path)],
            stdout=open(self.out / 'listener.log', 'w'), stderr=subprocess.STDOUT,
            start_new_session=True)
        self.record_pid(listener.pid)
        self.start_rig()
        self.start_bridge()
        self.start_controller()
        self.start('reference', ['reference', '--ros-args', '--params-file',
                                 str(self.reference)])
        import hydroservo_ros
        from std_msgs.msg import String
        out['package'] = hydroservo_ros.__file__
        out['period'] = self.period.period
        self.ros = RosGraph()
        try:
            self.diagnostics = self.ros.collect(topics.DIAGNOSTICS, DiagnosticArray)
            configs = self.ros.collect(topics.CONFIG, String)
            out['bridge_up'] = self.bring_up_bridge()
            out['startup'] = time.time() - t0
            waited = self.wait_control(t0, 60.0, hold=0.5)
            out['control_at'] = None if waited is None else time.time() - t0
            if waited is None:
                self.note('no control at start-up')
                return
            start = time.time()
            self.spin(2.0)
            out['steady'] = {'t0': start, 't1': time.time(), 'load': os.getloadavg()}
            out['configs'] = [msg.data for msg in configs]
            self.faults()
        finally:
            self.shutdown(listener)
            out['load_end'] = os.getloadavg()
            out['wall'] = time.time() - t0
            (self.out / 'result.json').write_text(json.dumps(out, indent=1))

    def faults(self) -> None:
        """Inject the faults of :data:`FAULTS` in order, each after control came back."""
        # garbage frames next to the rig's, the loop must go on unaffected
        self.inject_garbage()
        self.fault('garbage', load=os.getloadavg())
        self.recover('garbage', self.fault('garbage')['t_clear'] - 0.3)

        # the controller frozen for 0.5 s
        ctrl = self.current('smc_controller')
        t = time.time()
        os.killpg(ctrl.pid, signal.SIGSTOP)
        self.spin(0.5)
        cleared = time.time()
        os.killpg(ctrl.pid, signal.SIGCONT)
        self.fault('controller_stopped', t_fault=t, t_clear=cleared, load=os.getloadavg())
        self.recover('controller_stopped', cleared)

        # the controller killed, then a new one started
        killed_ports = shm_ports(ctrl.pid)
        t = time.time()
        os.killpg(ctrl.pid, signal.SIGKILL)
        ctrl.proc.wait(timeout=10.0)
        self.spin(0.5)
        new = self.start_controller()
        cleared = time.time()
        ready = new.wait_for_output('publishes /compression/valve_cmd', timeout=60.0)
        self.fault('controller_killed', t_fault=t, t_clear=cleared, load=os.getloadavg(),
                   ready_log=ready, killed_ports=killed_ports)
        # What to look at when the new controller gets no positions (Fast DDS SHM): the
        # ports each process has mapped, whenever they change, until control is back.
        ports: list[Any] = []
        start = time.time()
        while time.time() - start < 15.0:
            now = {name: shm_ports(self.current(name).pid)
                   for name in ('smc_controller', 'can_bridge', 'reference')}
            if not ports or ports[-1][1] != now:
                ports.append((round(time.time() - start, 3), now))
            if self.tail.controlling(start, 0.1):
                break
            self.spin(0.05)
        self.fault('controller_killed', ports=ports, control_wait=time.time() - start,
                   position_subscribers=self._subscribers('/compression/position'))
        # The next fault starts from a steady graph. Right after the restart (control back
        # in 0.2-0.6 s with the nodes' Fast DDS profile) a lifecycle request reached the
        # bridge 0.26-0.30 s late in 2 of about 35 runs, while the graph was still taking in
        # the new participant (docs/can.md); the fault is the deactivate, not that overlap.
        self.spin(1.0)

        # lifecycle deactivate for 0.5 s, then activate
        t = time.time()
        ok = self.lifecycle.change('deactivate')
        self.spin(0.5)
        cleared = time.time()
        ok = self.lifecycle.change('activate') and ok
        self.fault('lifecycle', t_fault=t, t_clear=cleared, transitions_ok=ok,
                   load=os.getloadavg())
        self.recover('lifecycle', cleared)

        # the multicast route removed for 1 s: no frame can be sent or received
        t = time.time()
        removed = subprocess.run(['ip', 'route', 'del', *ROUTE], capture_output=True,
                                 text=True)
        self.spin(1.0)
        cleared = time.time()
        added = subprocess.run(['ip', 'route', 'add', *ROUTE], capture_output=True, text=True)
        self.fault('route_removed', t_fault=t, t_clear=cleared, load=os.getloadavg(),
                   ip_rc=[removed.returncode, added.returncode],
                   ip_err=removed.stderr + added.stderr)
        self.recover('route_removed', cleared)
        diag = [s.message for a in self.diagnostics for s in a.status
                if s.name.startswith('can_bridge: ')
                and t <= a.header.stamp.sec + a.header.stamp.nanosec * 1e-9 <= time.time()]
        self.fault('route_removed', diagnostics=diag,
                   logs=self.ros.logs(name='can_bridge', severity='ERROR',
                                      contains='RECONNECTING'))

        # the rig emulator killed (sensor frames stop), then a new one started
        rig = self.current('rig')
        t = time.time()
        os.killpg(rig.pid, signal.SIGKILL)
        rig.proc.wait(timeout=10.0)
        self.spin(0.5)
        new = self.start_rig()
        started = new.wait_for_output('rig-emulator on', timeout=60.0)
        self.fault('rig_killed', t_fault=t, t_restart=new.started_at, rig_started=started,
                   load=os.getloadavg())
        self.recover('rig_killed', t + 0.5, timeout=15.0)

        # can_bridge stopped by SIGTERM, a new one brought up, then stopped by SIGINT
        for name, signum in (('bridge_sigterm', signal.SIGTERM),
                             ('bridge_sigint', signal.SIGINT)):
            bridge = self.current('can_bridge')
            t = time.time()
            code = bridge.stop(signum, timeout=20.0)
            self.fault(name, t_fault=t, rc=code, stopped_in=time.time() - t,
                       load=os.getloadavg())
            self.spin(0.3)
            if name == 'bridge_sigterm':
                self.start_bridge()
                t_up = time.time()
                self.fault(name, t_clear=t_up, bridge_up=self.bring_up_bridge())
                self.recover(name, t_up, timeout=20.0)

    def _subscribers(self, topic: str) -> list[str]:
        return sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                      for i in self.ros.probe.get_subscriptions_info_by_topic(topic))

    def shutdown(self, listener: subprocess.Popen) -> None:
        """Stop the processes still running with SIGINT; record exit codes and logs."""
        if self.ros is not None:
            self.spin(0.2)
        alive = [p for ps in self.procs.values() for p in ps if p.proc.poll() is None]
        for proc in alive:
            proc.send_signal(signal.SIGINT)
        for proc in alive:
            try:
                proc.proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                proc.dump_and_kill()
        if self.ros is not None:
            self.ros.close()
        listener.send_signal(signal.SIGTERM)
        try:
            listener.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            listener.kill()
        self.result['processes'] = [
            {'name': name, 'rc': p.proc.returncode, 'log': str(p.log_path),
             'started_at': p.started_at, 'stopped_at_end': p in alive}
            for name, ps in self.procs.items() for p in ps]
        self.result['listener_rc'] = listener.returncode
        for ps in self.procs.values():
            for p in ps:
                p.close()


def main(argv: list[str]) -> int:
    """Run ``listen GROUP FILE`` or ``run GROUP OUT_DIR``."""
    command, group, path = argv
    if command == 'listen':
        return listen(group, path)
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)

    def stop(signum: int, frame: Any) -> None:
        raise SystemExit(f'stopped by signal {signum}')     # the graph's finally: shutdown
    signal.signal(signal.SIGTERM, stop)
    Graph(group, out).run()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
