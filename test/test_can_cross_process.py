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

The can_bridge node stopped by SIGINT and SIGTERM with the rig behind it (neutral frames, exit
code 0, no traceback, "finalized: neutral sent, bus closed") is the fault suite's
(test_can_fault_suite.py: bridge_sigterm, bridge_sigint), measured there by the listener.
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest


pytestmark = pytest.mark.slow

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
