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

"""``bench --ros --rig``: one short run of the rig-path benchmark; its figures are consistent.

A benchmark prints numbers; this checks that the command runs as documented (as root, in a
namespace of its own) and that what it prints adds up: every process exits 0, both command
frame streams are there, and the burst is counted completely (the frames the listener got,
the bridge rejected by reason, none dropped by the kernel). Skipped where the ``netns``
fixture cannot make a namespace (no root, no iproute2, no python-can multicast extra).

Marked ``realtime`` (``--realtime``): the benchmark starts its window when the 1 kHz
controller has resumed control, which a slow or loaded machine never lets it do (CI's did
not: its timing monitor held the valve neutral, and the benchmark stopped with that error).
"""

import json
import subprocess
import sys

import pytest
from requires import requires

pytestmark = [requires('rclpy'), pytest.mark.slow, pytest.mark.realtime]


BURST = 2000


def test_bench_ros_rig_prints_consistent_figures(netns):
    # (netns: only the capability check; the benchmark makes a namespace of its own.)
    result = subprocess.run(
        [sys.executable, '-m', 'hydroservo_ros', 'bench', '--ros', '--rig', '--duration', '2',
         '--burst', str(BURST), '--executors', 'events'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    out = json.loads(result.stdout)
    assert out['exit_codes'] == dict.fromkeys(out['exit_codes'], 0), out['exit_codes']
    assert set(out['cpu_percent']) == {'listener', 'rig_emulator', 'can_bridge',
                                       'smc_controller', 'reference'}
    for name in ('ValveCmdCompression', 'ValveCmdTraction'):
        assert out['command_frames'][name]['frames'] > 100, out['command_frames']
    burst = out['burst']
    counts = burst['bridge_counts']
    assert burst['sent'] == burst['listener_received'] == burst['bridge_rejected'] == BURST
    assert counts['unknown_id'] + counts['bad_dlc'] + counts['bad_checksum'] == BURST
    assert burst['bridge_socket_kernel_drops'] == 0 and counts['samples_dropped'] == 0
