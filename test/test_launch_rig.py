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

The loop runs at the DBC's rates, as the launch sets them: the emulator's sensor frames and
the bridge's command frames every 2 ms (the shipped bridge file), and the launch gives the
controller ``control_period`` 2 ms and the reference 500 Hz from the position frames' cycle
time, although the config directory's controller and reference files say plant_sim's 1 ms and
1 kHz; the bag's recorded control period must be the DBC's. The rig emulator, standing in
for the rig's ECU, runs on a core of its own (``--cpu-affinity 1``); the recorder records
the driven axis' topics. The sine is started by
``ros2 param set`` once control runs. After Ctrl-C: ros2 launch and the emulator exit 0, every
node reports a clean exit, nothing printed a traceback, and the recorded tracking is compared
loosely with the lockstep run of the same law and period: the path has more delay than
plant_sim's (the emulator applies a command when its frame arrives, the bridge forwards it at
its next 2 ms tick) and the CAN signals are scaled integers. So: max |e| within 1/2 and 7
times, RMS within 1/2 and 5 times the lockstep value, at least 40 % of the samples, the
measured position spanning 80-150 % of the reference's span. No control (span 0) or an
unstable loop (x30) fail.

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
FILE_RATE = 1000.0          # Hz: plant_sim's, in the config directory's controller files
RIG_CPUS = '1'              # the rig emulator's core
SINE = 5.0                  # s of the sine compared
START_DELAY = 1.0           # s, profile.start_delay of config/reference.yaml
#: s recorded after the compared window: the recorder (default scheduler, beside four
#: SCHED_FIFO processes) may run that far behind when ros2 launch stops it.
TAIL = 3.0
MAX_RATIO = (1 / 2, 7.0)
RMS_RATIO = (1 / 2, 5.0)


def _record_only(config: Path, names: dict) -> None:
    """Let the recorder of ``config`` record the topics ``names`` only (the driven axis).

    Half the messages of the whole table at 500 Hz: the recorder runs at the default
    scheduler on what the four SCHED_FIFO processes leave of the two cores.
    """
    path = config / 'recorder.yaml'
    doc = yaml.safe_load(path.read_text())
    doc['recorder']['ros__parameters']['topics'] = ' '.join(names)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def _bridge_config(config: Path) -> Path:
    """Check that can_bridge.yaml of ``config`` is the shipped one (bus, rates); return it.

    The bus stays the shipped one (socketcan can0, absent in the namespace): the emulator's
    ``--interface``/``--channel`` and the launch's ``interface:=``/``channel:=`` point both
    ends at the multicast group, so the bridge reaches the bus only through the arguments.
    """
    path = config / 'can_bridge.yaml'
    doc = yaml.safe_load(path.read_text())
    bridge = doc['can_bridge']['ros__parameters']
    assert (bridge['interface'], bridge['channel']) == ('socketcan', 'can0')
    assert doc['rig_emulator']['ros__parameters']['sensor_rate_hz'] == 0.0   # the DBC's
    return path


def test_rig_launch_closes_the_loop_over_can(ros_package, ros2_cli, processes, tmp_path, netns):
    from hydroservo_ros.can.period import rig_period
    from hydroservo_ros import topics
    config = write_config(tmp_path / 'config', FILE_RATE, FILE_RATE, 0.05)
    _record_only(config, topics.all_topics(('compression',)))
    bridge_params = _bridge_config(config)
    period = rig_period(bridge_params).period
    assert period == pytest.approx(0.002) and period != pytest.approx(1.0 / FILE_RATE)
    prefix = ('ip', 'netns', 'exec', netns)
    rig = processes([*prefix, sys.executable, '-m', 'hydroservo_ros', 'rig-emulator',
                     '--config', str(bridge_params), '--bench', str(config / 'bench.yaml'),
                     '--interface', 'udp_multicast', '--channel', GROUP,
                     '--cpu-affinity', RIG_CPUS])
    assert rig.wait_for_output('rig-emulator on', timeout=120.0), rig.output()
    bag = tmp_path / 'bag'
    run = LaunchRun(processes, 'rig.launch.py', {
        'controller': 'smc', 'axis': 'compression', 'profile': 'hold', 'record': 'true',
        'recorder': 'node', 'bag': str(bag), 'config_dir': str(config),
        'bridge_params': str(bridge_params), 'interface': 'udp_multicast',
        'channel': GROUP}, prefix=prefix)
    run.wait_for('control resumed', timeout=240.0)
    assert f'rig: control period {period * 1e3:g} ms' in run.output(), run.output()[-4000:]
    ready = time.monotonic()
    restarted = run.start_profile('sine')
    set_at = time.monotonic()
    time.sleep(START_DELAY + SINE + TAIL)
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

    cmp = compare_with_lockstep(bag, config, 'smc', 'compression', period, SINE, restarted)
    print(f'\nsmc on compression over CAN: {cmp.summary()}; {timing}\n'
          f'{rig_out.strip()[-300:]}')
    assert cmp.controller == CATALOG['smc']
    assert cmp.control_period == pytest.approx(period)      # the DBC's, not the file's
    assert cmp.samples >= 0.4 * cmp.expected_samples, cmp.summary()
    assert 0.8 <= cmp.position_span <= 1.5, cmp.summary()
    for key, (low, high) in (('max_abs_error_m', MAX_RATIO), ('rms_error_m', RMS_RATIO)):
        assert low <= cmp.ratio(key) <= high, f'{key}: {cmp.summary()}'
