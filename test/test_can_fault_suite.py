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

"""Fault injection across processes (issue 15 item 8): the valves go neutral, then recover.

One graph of real processes on real rclpy in a private network namespace that the module
makes (``netns_module``; skipped without root or python-can's multicast extra): the rig
emulator and can_bridge on python-can ``udp_multicast`` (the namespace's loopback only, so no
datagram leaves the machine), smc_controller and reference with the shipped parameter files,
DDS over shared memory inside the namespace too, and an independent bus listener process
that stamps every frame with the kernel's receive time. test/can_fault_graph.py drives it:
the faults are injected one after the other into the same graph (one start-up for the whole
suite, about 40 s of wall time), each stamped with ``time.time()`` on the clock of the
listener's stamps. The tests below judge the listener's frames against those instants.

Per fault, from the issue:

* a neutral compression valve command frame within the bound of the mechanism that acts:
  the bridge's command watchdog, ``command_timeout`` + 2 command periods = 0.05 + 2 x 0.002 =
  54 ms (controller killed or stopped, lifecycle deactivate, SIGTERM/SIGINT of can_bridge),
  or its sensor-loss check, ``sensor_timeout`` + 2 periods = 104 ms (rig emulator killed: the
  bridge must notice the silence itself; the design bound of docs/can.md is sensor_timeout
  plus one period after the last sensor frame, and the kill comes after that frame);
* no non-neutral frame after that until the fault clears;
* control back (non-neutral frames) within 1 s after it clears; for a controller killed
  and restarted, within 2 s of the new controller's start-up line (it must receive positions:
  a restarted subscriber that Fast DDS' shared-memory transport starves shows here);
* garbage frames next to the rig's (unknown id, bad DLC, bad checksum, repeated and stale
  counters) counted by the bridge as such, and no neutral frame meanwhile;
* the multicast route removed for 1 s: the bridge reports ``bus RECONNECTING`` (ERROR) and
  the first frame after the route is back is neutral;
* no traceback in any log, exit code 0 for every process stopped at the end and for the
  bridges stopped by SIGTERM and SIGINT (which log their neutral shutdown).

The tests hold the issue's bounds as they are. The restart's holds because every node
process starts with the package's Fast DDS profile (config/fastdds_profiles.xml,
hydroservo_ros.dds_profile: participants announced every 0.25 s instead of 3 s). Without it
the new controller's inputs came when Fast DDS' shared memory and its 3 s announcements let
them: the publishers write for a while into the killed process's unlinked port
(eProsima/Fast-DDS #4737, docs/can.md), and a lost answer to the newcomer waits for the next
announcement. With Fast DDS' defaults control came back 0.9-3.01 s after the start-up line,
or not within 15 s (1 of 3 runs of one session); with the profile 0.20-0.59 s in 25 of 26
runs and 1.61 s once, over shared memory and over UDPv4 alike, two of them beside two busy
loops (docs/can.md; the loop at 100 Hz then). At the DBC's 2 ms, in 5 runs at load 2.3-7.0,
the watchdog's neutral frames came 48.9-51.8 ms after the fault (bound 54 ms: the last
command answers a sample at most a period old) and control came back 0.25-0.76 s after the
restarted controller's start-up line (docs/can.md). The steady command rate must
be within MIN_FLOW of the configured one. The report says which of the issue's bounds a run
missed.

The loop runs at the DBC's rates, as rig.launch.py runs it: the rig's sensor frames and the
bridge's command frames every 2 ms, the controller's control_period and the reference's rate
from the position frames' cycle time (hydroservo_ros.can.period); the rig emulator, standing in
for the rig's ECU, on a core of its own (can_bridge.yaml ``cpu_affinity``), beside can_bridge,
smc_controller and reference, all four under SCHED_FIFO 50. A failure prints the measured
table: latency, frames after the fault, recovery and load, per fault.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
from typing import Any

import pytest


TEST_DIR = Path(__file__).resolve().parent
ROOT = TEST_DIR.parent
GROUP = '239.74.163.4'          # IPv4 administratively scoped group, inside the namespace only
PERIOD = 0.002                  # s, command frame period (command_rate_hz 500)
COMMAND_TIMEOUT = 0.05          # s, config/can_bridge.yaml
SENSOR_TIMEOUT = 0.1            # s, config/can_bridge.yaml
WATCHDOG_BOUND = COMMAND_TIMEOUT + 2 * PERIOD     # 54 ms
SENSOR_BOUND = SENSOR_TIMEOUT + 2 * PERIOD        # 104 ms
RECOVERY = 1.0                  # s after the fault cleared
RESTART_RECOVERY = 2.0          # s after the restarted controller's start-up line
#: The bound of the first neutral frame, per fault (the route removal has none: no frame
#: crosses a bus without its route; garbage must cause no neutral frame at all).
BOUNDS = {'controller_stopped': WATCHDOG_BOUND, 'controller_killed': WATCHDOG_BOUND,
          'lifecycle': WATCHDOG_BOUND, 'rig_killed': SENSOR_BOUND,
          'bridge_sigterm': WATCHDOG_BOUND, 'bridge_sigint': WATCHDOG_BOUND}
#: Smallest steady command frame rate, as a fraction of the configured one (the bridge under
#: SCHED_FIFO: 499.96 Hz beside two busy loops).
MIN_FLOW = 0.9
#: Largest relative difference of the median sensor frame interval from the period.
PERIOD_TOLERANCE = 0.05
#: Smallest command frame rate during the garbage burst, as a fraction of the steady rate
#: (CI, on a slow machine: 393 against 473 Hz, 0.83; quiet runs 0.95-1.0).
GARBAGE_RATE_RATIO = 0.7
_READY = re.compile(r'^\[INFO\] \[(\d+\.\d+)\] \[smc_controller\]: .* publishes '
                    r'/compression/valve_cmd', re.MULTILINE)

sys.path.insert(0, str(TEST_DIR))
from can_fault_graph import CMD_COMPRESSION, SENSOR_COMPRESSION  # noqa: E402, I100
from requires import requires  # noqa: E402

pytestmark = [requires('rclpy'), pytest.mark.slow]


class Frames:
    """The listener's frames: compression commands (time, value, counter), sensor times."""

    def __init__(self, path: Path) -> None:
        from hydroservo_ros.can.bridge import BridgeParams
        from hydroservo_ros.can.codec import FrameCodec, load_database
        import can
        codec = FrameCodec(load_database(ROOT / 'config' / 'bench.dbc'), BridgeParams().e2e)
        self.commands: list[tuple[float, float, int]] = []
        self.sensors: list[float] = []
        for line in path.read_text().splitlines():
            t, fid, data = line.split()
            fid = int(fid, 16)
            if fid == CMD_COMPRESSION:
                res = codec.decode(can.Message(arbitration_id=fid, data=bytes.fromhex(data),
                                               is_extended_id=False), check_counter=False)
                self.commands.append((float(t), res.signals['ValvePwmCompression'],
                                      res.counter))
            elif fid == SENSOR_COMPRESSION:
                self.sensors.append(float(t))

    def between(self, t0: float, t1: float) -> list[tuple[float, float, int]]:
        """Return the command frames received in [t0, t1)."""
        return [f for f in self.commands if t0 <= f[0] < t1]

    def lost(self) -> int:
        """Frames the listener missed: counter steps other than +1 between close frames."""
        return sum(1 for a, b in zip(self.commands, self.commands[1:])
                   if b[0] - a[0] < 0.01 and (b[2] - a[2]) % 16 != 1)


def _ready_time(log: str) -> float | None:
    match = _READY.search(Path(log).read_text(errors='replace'))
    return float(match.group(1)) if match else None


def _log_time(log: str, level: str, text: str, after: float) -> float | None:
    """Return the stamp of the first ``level`` line of ``log`` with ``text`` after ``after``."""
    pattern = re.compile(rf'^\[{level}\] \[(\d+\.\d+)\] \[[^]]+\]: (.*)$', re.MULTILINE)
    for match in pattern.finditer(Path(log).read_text(errors='replace')):
        stamp = float(match.group(1))
        if stamp > after and text in match.group(2):
            return stamp
    return None


def analyse(result: dict[str, Any], frames: Frames) -> dict[str, dict[str, Any]]:
    """Return the measured numbers per fault (see the module docstring)."""
    faults = result['faults']
    out: dict[str, dict[str, Any]] = {}
    end = max(f[0] for f in frames.commands) + 1.0 if frames.commands else 0.0
    for name, rec in faults.items():
        t_fault = rec.get('t_fault')
        if t_fault is None:
            continue
        t_clear = rec.get('t_clear', end)
        m: dict[str, Any] = {'load': rec.get('load', [None])[0]}
        if name == 'rig_killed':
            after = [t for t in frames.sensors if t > rec['t_restart']]
            t_clear = after[0] if after else end
            before = [t for t in frames.sensors if t <= t_fault]
            m['last_sensor_before'] = t_fault - before[-1] if before else None
        if name == 'controller_killed':
            procs = [p for p in result['processes'] if p['name'] == 'smc_controller']
            ready = _ready_time(procs[-1]['log']) if len(procs) > 1 else None
            m['restart_start_up'] = None if ready is None else ready - rec['t_clear']
            first = (_log_time(procs[-1]['log'], 'INFO', 'first /compression/position sample',
                               0.0) if len(procs) > 1 else None)
            m['restart_first_position'] = (None if first is None or ready is None
                                           else first - ready)
            t_clear = ready if ready is not None else end
        m['t_clear'] = t_clear
        window = frames.between(t_fault, t_clear)
        neutral = [f for f in window if f[1] == 0.0]
        if name == 'garbage':
            m['neutral_frames'] = sum(1 for f in frames.between(t_fault, t_clear + 0.1)
                                      if f[1] == 0.0)
            m['rate_hz'] = len(window) / max(t_clear - t_fault, 1e-9)
        else:
            first = neutral[0][0] if neutral else None
            m['latency'] = None if first is None else first - t_fault
            m['moving_before_neutral'] = sum(1 for f in window if first is None or f[0] < first)
            m['moving_after_neutral'] = sum(1 for f in window
                                            if first is not None and f[0] > first
                                            and f[1] != 0.0)
            m['frames_during'] = len(window)
        if name == 'rig_killed':
            bridge = [p for p in result['processes'] if p['name'] == 'can_bridge'][0]
            loss = _log_time(bridge['log'], 'ERROR', 'sensor loss (sensor frames stopped',
                             t_fault)
            m['sensor_loss_logged'] = None if loss is None else loss - t_fault
        if name in ('garbage', 'bridge_sigint'):
            out[name] = m
            continue
        later = [f for f in frames.commands if f[0] >= t_clear]
        moving = [f for f in later if f[1] != 0.0]
        m['recovery'] = moving[0][0] - t_clear if moving else None
        m['first_after_clear'] = later[0][1] if later else None
        out[name] = m
    steady = result.get('steady')
    if steady:
        window = frames.between(steady['t0'], steady['t1'])
        out['steady'] = {'rate_hz': len(window) / (steady['t1'] - steady['t0']),
                         'load': steady['load'][0],
                         'neutral_frames': sum(1 for f in window if f[1] == 0.0)}
    return out


def _fmt(value: Any) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.4f}'
    return str(value)


def format_table(metrics: dict[str, dict[str, Any]]) -> str:
    """Return the measured numbers as a text table (times in s)."""
    keys = ('latency', 'moving_before_neutral', 'moving_after_neutral', 'frames_during',
            'recovery', 'first_after_clear', 'neutral_frames', 'rate_hz', 'load',
            'last_sensor_before', 'sensor_loss_logged', 'restart_start_up',
            'restart_first_position')
    rows = [' | '.join(['fault', *keys])]
    for name, m in metrics.items():
        rows.append(' | '.join([name] + [_fmt(m.get(k)) for k in keys]))
    return '\n'.join(rows)


def strict_missed(metrics: dict[str, dict[str, Any]]) -> list[str]:
    """Return the issue's bounds that a fault missed (the tests allow a little more)."""
    out = []
    for fault, bound in BOUNDS.items():
        latency = metrics.get(fault, {}).get('latency')
        if latency is None or latency > bound:
            out.append(f'{fault}: neutral after {_fmt(latency)} s > {bound:.3f} s')
    for fault in ('controller_stopped', 'lifecycle', 'route_removed', 'rig_killed',
                  'controller_killed'):
        recovery = metrics.get(fault, {}).get('recovery')
        bound = RESTART_RECOVERY if fault == 'controller_killed' else RECOVERY
        if recovery is None or recovery > bound:
            out.append(f'{fault}: control back after {_fmt(recovery)} s > {bound} s')
    first = metrics.get('controller_killed', {}).get('restart_first_position')
    if first is None or first > RESTART_RECOVERY:
        out.append(f'controller_killed: first position after {_fmt(first)} s > '
                   f'{RESTART_RECOVERY} s')
    loss = metrics.get('rig_killed', {}).get('sensor_loss_logged')
    if loss is None or loss > SENSOR_BOUND:
        out.append(f'rig_killed: sensor loss entered after {_fmt(loss)} s > {SENSOR_BOUND} s')
    return out


def _kill_leftovers(pids: Path, netns: str) -> None:
    """SIGKILL the process groups the driver started that still run in namespace ``netns``."""
    if not pids.exists():
        return
    try:
        inode = os.stat(f'/run/netns/{netns}').st_ino
    except OSError:
        return
    for line in pids.read_text().split():
        try:
            if os.stat(f'/proc/{line}/ns/net').st_ino == inode:
                os.killpg(int(line), signal.SIGKILL)
        except (OSError, ValueError):
            pass


@pytest.fixture(scope='module')
def suite(netns_module: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Run the graph and its faults once; return the result, the metrics and a report."""
    out = tmp_path_factory.mktemp('can_fault_suite')
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    start = time.monotonic()
    driver = subprocess.Popen(
        ['ip', 'netns', 'exec', netns_module, sys.executable, str(TEST_DIR / 'can_fault_graph.py'),
         'run', GROUP, str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL)
    try:
        try:
            output, _ = driver.communicate(timeout=240.0)
        except subprocess.TimeoutExpired:
            driver.terminate()                  # the driver stops its graph on SIGTERM
            output, _ = driver.communicate(timeout=60.0)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.communicate(timeout=10.0)
        _kill_leftovers(out / 'pids', netns_module)
    wall = time.monotonic() - start
    assert driver.returncode == 0, output[-6000:]
    result = json.loads((out / 'result.json').read_text())
    frames = Frames(out / 'frames.txt')
    metrics = analyse(result, frames)
    report = (f'suite wall {wall:.1f} s (driver {result["wall"]:.1f} s, start-up to control '
              f'{_fmt(result.get("control_at"))} s), load {result["load_start"][0]:.2f} -> '
              f'{result["load_end"][0]:.2f}, listener lost {frames.lost()} of '
              f'{len(frames.commands)} command frames, package {result["package"]}\n'
              f"{format_table(metrics)}\nthe issue's own bounds missed: "
              f'{strict_missed(metrics) or "none"}\nevents: {result["events"]}\n'
              f'logs: {out / "proc"}')
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=1))
    print(f'\n{report}')
    return {'result': result, 'metrics': metrics, 'report': report, 'frames': frames}


def test_graph_comes_up_and_commands_flow(suite):
    result, metrics = suite['result'], suite['metrics']
    assert result['bridge_up'] and result.get('control_at') is not None, suite['report']
    # The bridge holds its configured rate in the closed loop (issue 15 item 3), within
    # MIN_FLOW. Neutral frames in that window (a rig or bridge stalled for more than
    # sensor_timeout) are reported, not judged here.
    assert metrics['steady']['rate_hz'] > MIN_FLOW / PERIOD, suite['report']


@pytest.mark.parametrize('fault', sorted(BOUNDS))
def test_neutral_within_the_bound(suite, fault):
    m = suite['metrics'][fault]
    bound = BOUNDS[fault]
    assert m['latency'] is not None and m['latency'] <= bound, \
        f'{fault}: neutral after {_fmt(m["latency"])} s > {bound:.3f} s\n{suite["report"]}'


@pytest.mark.parametrize('fault', sorted(BOUNDS))
def test_no_command_until_the_fault_clears(suite, fault):
    m = suite['metrics'][fault]
    assert m['moving_after_neutral'] == 0, f'{fault}\n{suite["report"]}'


@pytest.mark.parametrize('fault', ['controller_stopped', 'lifecycle', 'route_removed',
                                   'rig_killed', 'controller_killed'])
def test_control_comes_back(suite, fault):
    m = suite['metrics'][fault]
    bound = RESTART_RECOVERY if fault == 'controller_killed' else RECOVERY
    assert m['recovery'] is not None and m['recovery'] <= bound, \
        f'{fault}: control back after {_fmt(m["recovery"])} s > {bound} s\n{suite["report"]}'
    if fault == 'controller_killed':     # the new controller receives positions
        first = m['restart_first_position']
        assert first is not None and first <= bound, suite['report']


def test_rig_killed_the_bridge_enters_sensor_loss_by_itself(suite):
    # The first neutral frame comes from the command watchdog (the controller computes on
    # each position, so its commands stop with the rig's frames); the bridge's own sensor
    # check must still hold the valves within sensor_timeout + 2 periods, whatever a
    # controller sends (its ERROR line is logged at the tick that enters sensor loss).
    m = suite['metrics']['rig_killed']
    bound = SENSOR_BOUND
    assert m['sensor_loss_logged'] is not None and m['sensor_loss_logged'] <= bound, \
        suite['report']


def test_garbage_frames_are_counted_and_rejected(suite):
    rec, m = suite['result']['faults']['garbage'], suite['metrics']['garbage']
    sent, before, after = rec['sent'], rec['counts_before'], rec['counts_after']
    delta = {k: after.get(k, 0) - before.get(k, 0) for k in after}
    report = f'sent {sent}, bridge counters {delta}\n{suite["report"]}'
    # Garbage costs the bridge no command frame: the rate in the window is that of the steady
    # window of the same run (within GARBAGE_RATE_RATIO), whatever the machine's speed.
    steady = suite['metrics']['steady']['rate_hz']
    assert m['neutral_frames'] == 0 and m['rate_hz'] > GARBAGE_RATE_RATIO * steady, report
    for kind in ('unknown_id', 'bad_dlc', 'bad_checksum'):
        assert delta[kind] == sent[kind] > 0, (kind, report)
    counter = delta['counter_repeated'] + delta['counter_stale'] + delta['counter_resync']
    assert counter >= sent['repeated'] + sent['stale'] > 0, report
    assert delta['frames_ok'] > 0 and delta['decode_error'] == 0, report


def test_route_removed_reports_reconnecting_and_restarts_neutral(suite):
    rec, m = suite['result']['faults']['route_removed'], suite['metrics']['route_removed']
    assert rec['ip_rc'] == [0, 0], rec['ip_err']
    assert any('RECONNECTING' in line for line in rec['logs']), suite['report']
    assert any('bus RECONNECTING' in message for message in rec['diagnostics']), \
        (rec['diagnostics'], suite['report'])
    assert m['first_after_clear'] == 0.0, suite['report']


def test_the_loop_runs_at_the_dbc_period(suite):
    # rig.launch.py's period (the position frames' GenMsgCycleTime), the shipped 2 ms; the
    # emulator's frames came at it, the controller was discretized with it, and the
    # reference published at its rate.
    import yaml
    from hydroservo_ros.can.period import rig_period
    result, frames = suite['result'], suite['frames']
    period = rig_period(ROOT / 'config' / 'can_bridge.yaml').period
    assert result['period'] == pytest.approx(period) == pytest.approx(PERIOD)
    t0, t1 = result['steady']['t0'], result['steady']['t1']
    sensors = [t for t in frames.sensors if t0 <= t <= t1]
    median = sorted(b - a for a, b in zip(sensors, sensors[1:]))[len(sensors) // 2]
    assert median == pytest.approx(period, rel=PERIOD_TOLERANCE), suite['report']
    configs = [yaml.safe_load(text) for text in result['configs']]
    assert [c['control_period'] for c in configs if c['node'] == '/smc_controller'] == \
        [pytest.approx(period)], result['configs']
    procs = {p['name']: p for p in result['processes']}
    assert f'at {1.0 / period:g} Hz' in Path(procs['reference']['log']).read_text()
    assert 'rig-emulator CPUs: CPUs 1 for ' in Path(procs['rig']['log']).read_text()


def test_exit_codes_and_logs(suite):
    result, faults = suite['result'], suite['result']['faults']
    for name in ('bridge_sigterm', 'bridge_sigint'):
        assert faults[name]['rc'] == 0, (name, suite['report'])
    assert faults['bridge_sigterm']['bridge_up'], suite['report']
    for proc in result['processes']:
        log = Path(proc['log']).read_text(errors='replace')
        for bad in ('Traceback', 'RCLError', 'context is invalid'):
            assert bad not in log, (proc['log'], log[-3000:])
        if proc['stopped_at_end'] or proc['name'] == 'can_bridge':
            assert proc['rc'] == 0, (proc, log[-3000:])
        if proc['name'] == 'can_bridge':
            assert 'finalized: neutral sent, bus closed' in log, (proc['log'], log[-3000:])
    assert result['listener_rc'] == 0


def test_the_bridge_and_the_rig_run_under_sched_fifo(suite):
    # config/can_bridge.yaml asks for priority 50 for both; the suite runs as root (it makes
    # the network namespace), which may ask for it. Every start of each, restarts included.
    texts = {'can_bridge': '[can_bridge]: scheduling: SCHED_FIFO priority 50 on ',
             'rig': 'rig-emulator scheduling: SCHED_FIFO priority 50 on '}
    seen = dict.fromkeys(texts, 0)
    for proc in suite['result']['processes']:
        if proc['name'] in texts:
            log = Path(proc['log']).read_text(errors='replace')
            assert texts[proc['name']] in log, (proc['log'], log[:3000])
            seen[proc['name']] += 1
    assert seen == {'can_bridge': 2, 'rig': 2}, seen


def test_every_node_process_ran_with_the_packages_fast_dds_profile(suite):
    # hydroservo_ros.dds_profile: the restart bound rests on it (module docstring). The
    # environment of the suite names no profile of its own, so each node process took it.
    from hydroservo_ros.dds_profile import PROFILE_FILE
    nodes = {'can_bridge', 'smc_controller', 'reference'}
    seen = dict.fromkeys(nodes, 0)
    for proc in suite['result']['processes']:
        if proc['name'] in nodes:
            log = Path(proc['log']).read_text(errors='replace')
            assert 'Fast DDS profile ' in log and PROFILE_FILE in log, (proc['log'], log[:3000])
            assert 'XMLPARSER' not in log, (proc['log'], log[:3000])
            seen[proc['name']] += 1
    assert seen['smc_controller'] == 2 and seen['can_bridge'] >= 1, seen
