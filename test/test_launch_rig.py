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

"""Real ROS 2 Jazzy: rig.launch.py closing the loop through can_bridge and the rig emulator.

The rig emulator (``python -m hydroservo_ros rig-emulator``) and ``ros2 launch hydroservo_ros
rig.launch.py controller:=smc axis:=compression profile:=hold record:=true`` (can_bridge
lifecycle node, configured and activated by the launch file, reference, smc controller,
recorder) run in a private network namespace that this test creates, with python-can's
``udp_multicast`` bus on the namespace's loopback: no datagram can leave the machine (see
/work/shared/can-testing-notes.md). DDS stays inside the namespace too, over shared memory.
The namespace is deleted in the fixture's teardown; the test skips where ``ip netns add``
fails (needs root) or python-can's multicast extra (msgpack) is missing.

The sine is started by ``ros2 param set`` once control runs, and the loop runs at 50 Hz, as
in test_launch_sim.py (the emulator's sensor frames, the
controller's period; the bridge's command frames at 100 Hz). After Ctrl-C: ros2 launch and the
emulator exit 0, every node reports a clean exit, nothing printed a traceback, and the
recorded tracking is compared loosely with the lockstep run of the same law and period:
the path has more delay than plant_sim's (the bridge publishes a sample and forwards a command
at its next 10 ms tick, the emulator applies a command when its frame arrives) and the CAN
signals are scaled integers. Measured under load (load average 17, 249 of 250 samples): max
|e| 19.7 mm against 5.2 mm lockstep (x3.8), RMS 6.4 mm against 3.2 mm (x2.0). So: max |e|
within 1/2 and 7 times, RMS within 1/2 and 5 times the lockstep value, at least 40 % of the
samples, the measured position spanning 80-150 % of the reference's span. No control (span
0) or an unstable loop (x30) fail.

Needs can_bridge on the shared shutdown path of the nodes (``common.run``): with rclpy's own
signal handler a second SIGINT (Ctrl-C reaches every node, then launch sends its own) ends its
exit with a KeyboardInterrupt traceback and exit code -2.
"""

from pathlib import Path
import sys
import time

from launch_runs import (CATALOG, check_clean_exits, compare_with_lockstep, LaunchRun,
                         write_config)
import pytest
from requires import requires
import yaml

pytestmark = [requires('rclpy', 'launch', 'launch_ros'), pytest.mark.slow]

GROUP = '239.74.163.3'      # IPv4 administratively scoped group, inside the namespace only
RATE = 50.0                 # Hz: emulator sensor frames, control period 1 / RATE
COMMAND_RATE = 100.0        # Hz: the bridge's tick (sensor publishing, command frames)
SINE = 5.0                  # s of the sine compared
START_DELAY = 1.0           # s, profile.start_delay of config/reference.yaml
MAX_RATIO = (1 / 2, 7.0)
RMS_RATIO = (1 / 2, 5.0)


def _bridge_config(config: Path) -> Path:
    """Set the test's rates in can_bridge.yaml of ``config``.

    The bus stays the shipped one (socketcan can0, absent in the namespace): the emulator's
    ``--interface``/``--channel`` and the launch's ``interface:=``/``channel:=`` point both
    ends at the multicast group, so the bridge reaches the bus only through the arguments.
    """
    path = config / 'can_bridge.yaml'
    doc = yaml.safe_load(path.read_text())
    bridge = doc['can_bridge']['ros__parameters']
    assert (bridge['interface'], bridge['channel']) == ('socketcan', 'can0')
    bridge.update(command_rate_hz=COMMAND_RATE, command_timeout=0.2, sensor_timeout=0.3)
    doc['rig_emulator']['ros__parameters'].update(sensor_rate_hz=RATE, command_timeout=0.3)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_rig_launch_closes_the_loop_over_can(ros_package, ros2_cli, processes, tmp_path, netns):
    config = write_config(tmp_path / 'config', RATE, 100.0, 0.2)
    bridge_params = _bridge_config(config)
    prefix = ('ip', 'netns', 'exec', netns)
    rig = processes([*prefix, sys.executable, '-m', 'hydroservo_ros', 'rig-emulator',
                     '--config', str(bridge_params), '--bench', str(config / 'bench.yaml'),
                     '--interface', 'udp_multicast', '--channel', GROUP])
    assert rig.wait_for_output('rig-emulator on', timeout=120.0), rig.output()
    bag = tmp_path / 'bag'
    run = LaunchRun(processes, 'rig.launch.py', {
        'controller': 'smc', 'axis': 'compression', 'profile': 'hold', 'record': 'true',
        'recorder': 'node', 'bag': str(bag), 'config_dir': str(config),
        'bridge_params': str(bridge_params), 'interface': 'udp_multicast',
        'channel': GROUP}, prefix=prefix)
    run.wait_for('control resumed', timeout=240.0)
    ready = time.monotonic()
    restarted = run.start_profile('sine')
    set_at = time.monotonic()
    time.sleep(START_DELAY + SINE + 1.0)
    stop_at = time.monotonic()
    code = run.stop()
    timing = (f'start {ready - run.started_at:.0f} s, param set {set_at - ready:.1f} s, '
              f'stop {time.monotonic() - stop_at:.1f} s')
    output = run.output()
    rig_code = rig.stop()
    rig_out = rig.output()
    assert code == 0, f'ros2 launch exited with {code}\n{output[-4000:]}'
    check_clean_exits(output, {'recorder', 'can_bridge', 'reference', 'smc_controller'})
    assert rig_code == 0, rig_out
    assert 'rig-emulator stopped' in rig_out and 'Traceback' not in rig_out, rig_out

    cmp = compare_with_lockstep(bag, config, 'smc', 'compression', 1.0 / RATE, SINE, restarted)
    print(f'\nsmc on compression over CAN: {cmp.summary()}; {timing}\n'
          f'{rig_out.strip()[-300:]}')
    assert cmp.controller == CATALOG['smc']
    assert cmp.control_period == pytest.approx(1.0 / RATE)
    assert cmp.samples >= 0.4 * cmp.expected_samples, cmp.summary()
    assert 0.8 <= cmp.position_span <= 1.5, cmp.summary()
    for key, (low, high) in (('max_abs_error_m', MAX_RATIO), ('rms_error_m', RMS_RATIO)):
        assert low <= cmp.ratio(key) <= high, f'{key}: {cmp.summary()}'
