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

"""Rig emulator and BridgeCore in two processes over python-can ``udp_multicast``.

Only inside a private network namespace that this test creates (``ip netns add``, loopback
up with multicast and the 224.0.0.0/4 route on it, as /work/shared/can-testing-notes.md
describes), so no datagram can leave the machine; both processes run under
``ip netns exec``. The namespace is always deleted in the fixture's teardown. The test skips
where ``ip netns add`` fails (needs root) or python-can's multicast extra (msgpack) is
missing. Every wait is bounded.

udp_multicast loops every datagram back to its sender too (python-can cannot switch
``receive_own_messages`` off for it): the rig counts its own sensor frames as ``ignored``; the
bridge recognises its own command frames by content (``own_echo``), so none may count as
``foreign_command_frame``.

The rig process starts with SIGINT ignored, as a background job of a non-interactive shell
does; it must still stop on SIGINT (its own handler) with its summary and exit code 0.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
GROUP = '239.74.163.2'          # IPv4 administratively scoped group, inside the namespace only

BRIDGE_SCRIPT = r"""
import dataclasses, json, sys, time
from hydroservo_ros.can.bridge import BridgeCore, load_bridge_params
params = dataclasses.replace(load_bridge_params(), interface='udp_multicast',
                             channel=sys.argv[1])
samples = []
bridge = BridgeCore(params, on_measurement=lambda axis, m: samples.append((axis, m.position)))
out = {'started': False}
try:
    bridge.start()                          # configure, activate, tick thread at 500 Hz
    deadline = time.monotonic() + 30.0      # the rig process may still be starting
    while not any(a == 'compression' for a, _ in samples) and time.monotonic() < deadline:
        time.sleep(0.01)
    first = [p for a, p in list(samples) if a == 'compression'][:1]
    out['started'] = bool(first)
    end = time.monotonic() + 1.0            # 1 s of valve command across the processes
    while time.monotonic() < end:
        bridge.set_command('compression', 0.3)
        time.sleep(0.005)
    time.sleep(0.2)                         # then silence: the watchdog sends neutral
    diag = bridge.diagnostics()
    last = [p for a, p in list(samples) if a == 'compression'][-1:]
    out.update(first=first, last=last, n=len(samples),
               rig_state=diag['values']['rig.state'],
               watchdog=diag['values']['watchdog.compression'],
               counts={k: v for k, v in diag['values'].items() if k.startswith('count.')})
finally:
    bridge.stop()
print(json.dumps(out), flush=True)
"""


def _background_job():
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # what `cmd &` in `sh -c` does


def _in_netns(name, *args):
    return ['ip', 'netns', 'exec', name, sys.executable, *args]


def test_rig_emulator_and_bridge_in_two_processes_over_udp_multicast(netns):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    rig = subprocess.Popen(
        _in_netns(netns, '-m', 'hydroservo_ros', 'rig-emulator', '--interface',
                  'udp_multicast', '--channel', GROUP, '--duration', '40'),
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_background_job)
    try:
        bridge = subprocess.run(_in_netns(netns, '-c', BRIDGE_SCRIPT, GROUP), cwd=ROOT,
                                env=env, capture_output=True, text=True, timeout=60)
        rig.send_signal(signal.SIGINT)
        rig_out, rig_err = rig.communicate(timeout=15)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.communicate(timeout=5)
    assert bridge.returncode == 0, bridge.stderr
    result = json.loads(bridge.stdout.strip().splitlines()[-1])
    assert result['started'], ('no sensor frame crossed the processes', bridge.stderr, rig_err)
    assert result['n'] > 200                          # 2 axes at 500 Hz for > 1 s
    assert result['rig_state'] in ('OK', 'CMD_TIMEOUT')
    assert result['watchdog'] == 'TIMEOUT'            # commands stopped: neutral
    assert result['last'][0] > result['first'][0] + 1e-3    # the valve moved the rig's plant
    counts = result['counts']
    for key in ('count.bad_checksum', 'count.counter_stale', 'count.decode_error',
                'count.tx_error', 'count.foreign_command_frame'):
        assert counts[key] == 0, (key, counts)
    assert counts['count.own_echo'] > 400, counts        # the echoes udp_multicast loops back
    assert rig.returncode == 0, rig_err
    assert 'rig-emulator stopped by SIGINT' in rig_out, rig_out
    rig_counts = dict(item.split('=') for item in
                      rig_out.strip().splitlines()[-1].split('; ')[1].split(', '))
    assert int(rig_counts['accepted']) > 400, rig_counts      # 2 axes at 500 Hz, > 0.4 s
    # A stall of the rig process (first plant step, scheduling on two cores) can overflow its
    # socket buffer: after the lost datagrams the next command frame's counter has jumped by
    # more than e2e.max_counter_delta (stale) or by a multiple of 16 (repeated), and the rig
    # rejects that one frame (E2E doing its job). A stall of the bridge process longer than
    # 14 command periods (28 ms) makes the rig distrust the next counter (age check): one
    # frame dropped to resynchronise. No other rejection is allowed.
    rejected = {k: int(v) for k, v in rig_counts.items() if k.startswith('rejected')}
    counter = (rejected.get('rejected_counter_stale', 0)
               + rejected.get('rejected_counter_repeated', 0)
               + rejected.get('rejected_counter_resync', 0))
    assert rejected.get('rejected', 0) == counter <= 10, rig_counts


# The can_bridge node process with the rig emulator behind it, stopped by a signal while
# sensor samples flow (the case that gave rc 1 and "RCLError: ... publisher's context is
# invalid" from _publish_samples on SIGTERM). DDS does not cross network namespaces, so the
# ROS side of the test (a RosGraph probe that drives the node) runs inside the namespace too.
NODE_SCRIPT = r"""
import json, signal, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])                  # the test helpers
from hydroservo_ros import topics
from node_checks import LifecycleClient, valve_command
from ros_harness import NodeProcess, RosGraph
from sensor_msgs.msg import JointState
params, signum, log_dir = sys.argv[2], getattr(signal, sys.argv[3]), Path(sys.argv[4])
ros = RosGraph()
node = NodeProcess(['can_bridge', '--ros-args', '--params-file', params], log_dir)
out = {}
try:
    lc = LifecycleClient(ros, '/can_bridge', timeout=60.0)
    out['configured'] = lc.change('configure') and lc.change('activate')
    position = ros.collect(topics.position('compression'), JointState)
    cmd = ros.publisher(topics.valve_cmd('compression'), JointState)
    ros.wait_for_subscribers(topics.valve_cmd('compression'), timeout=30.0)
    out['samples_flowing'] = ros.spin_until(lambda: len(position) > 50, timeout=30.0)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        cmd.publish(valve_command('compression', 0.3, time.time_ns()))
        ros.spin_for(0.002)
    node.send_signal(signum)
    end = time.monotonic() + 30.0
    while node.proc.poll() is None and time.monotonic() < end:   # commands and samples go on
        cmd.publish(valve_command('compression', 0.3, time.time_ns()))
        ros.spin_for(0.002)
    out['rc'] = node.proc.wait(timeout=15.0)
    out['samples'] = len(position)
finally:
    out['output'] = node.output()
    node.close()
    ros.close()
print(json.dumps(out), flush=True)
"""


@pytest.mark.parametrize('signame', ['SIGINT', 'SIGTERM'])
def test_can_bridge_node_with_the_rig_stops_on_signal_with_neutral_frames(netns, tmp_path,
                                                                          signame):
    import can
    import yaml
    from hydroservo_ros.can.bridge import BridgeParams
    from hydroservo_ros.can.codec import FrameCodec, load_database
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    doc = yaml.safe_load((ROOT / 'config' / 'can_bridge.yaml').read_text())
    raw = tmp_path / 'frames.asc'
    # long command and sensor timeouts: the last neutral frame can only come from the
    # shutdown path (not from the watchdog, nor from a sensor loss when the rig stalls)
    doc['can_bridge']['ros__parameters'].update(
        interface='udp_multicast', channel=GROUP, command_timeout=1.0, sensor_timeout=1.0,
        raw_log_file=str(raw),
        dbc_file=str(ROOT / 'config' / 'bench.dbc'))
    params = tmp_path / 'can_bridge.yaml'
    params.write_text(yaml.safe_dump({'can_bridge': doc['can_bridge']}))
    rig = subprocess.Popen(
        _in_netns(netns, '-m', 'hydroservo_ros', 'rig-emulator', '--interface',
                  'udp_multicast', '--channel', GROUP, '--duration', '120'),
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_background_job)
    try:
        driver = subprocess.run(
            _in_netns(netns, '-c', NODE_SCRIPT, str(ROOT / 'test'), str(params), signame,
                      str(tmp_path / 'proc')),
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
        rig.send_signal(signal.SIGTERM)
        rig.communicate(timeout=15)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.communicate(timeout=5)
    assert driver.returncode == 0, driver.stderr
    result = json.loads(driver.stdout.strip().splitlines()[-1])
    out = result['output']
    assert result['configured'] and result['samples_flowing'], out
    assert result['rc'] == 0, out
    for bad in ('Traceback', 'RCLError', 'context is invalid'):
        assert bad not in out, out
    assert 'finalized: neutral sent, bus closed' in out, out
    codec = FrameCodec(load_database(ROOT / 'config' / 'bench.dbc'), BridgeParams().e2e)
    fid = codec.frame_id('ValveCmdCompression')
    values = [codec.decode(m, check_counter=False).signals['ValvePwmCompression']
              for m in can.ASCReader(str(raw)) if m.arbitration_id == fid and not m.is_rx]
    assert values[-1] == 0.0 and values[-2] == pytest.approx(0.3, abs=1e-4), values[-5:]
