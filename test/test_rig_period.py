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

"""The rig files agree on the sample period, and rig.launch.py runs the loop at it.

The controllers' control_period and the reference's rate on the rig come from the DBC cycle
time of the position frames (hydroservo_ros.can.period); the shipped DBC, bridge file and
emulator section must give one period. No ROS here, except the last test, which evaluates
rig.launch.py's node parameters with launch (no process is started).
"""

import importlib.util
from pathlib import Path
import re
import shutil

from hydroservo_ros import graph
from hydroservo_ros.can.bridge import load_bridge_params
from hydroservo_ros.can.codec import load_database
from hydroservo_ros.can.emulator import load_emulator_params
from hydroservo_ros.can.period import rig_period
from hydroservo_ros.nodes.options import ControllerNodeOptions
from hydroservo_ros.params import ParameterError, read_ros_params
import pytest
from requires import requires
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'


def _config_with_cycles(tmp_path: Path, cycles: dict[int, int | None]) -> Path:
    """Copy config/ with the GenMsgCycleTime of frame ids ``cycles`` changed (None: removed)."""
    config = tmp_path / 'config'
    shutil.copytree(CONFIG, config)
    dbc = config / 'bench.dbc'
    text = dbc.read_text()
    for frame_id, cycle in cycles.items():
        line = re.compile(rf'^BA_ "GenMsgCycleTime" BO_ {frame_id} \d+;\n', re.MULTILINE)
        assert line.search(text), frame_id
        text = line.sub('' if cycle is None else
                        f'BA_ "GenMsgCycleTime" BO_ {frame_id} {cycle};\n', text)
    dbc.write_text(text)
    return config


def _controller_and_reference(specs: list) -> dict:
    """Return {executable: the parameters its last dict sets} of the specs."""
    return {s.executable: s.parameters[-1] for s in specs}


def test_the_shipped_rig_files_give_one_period():
    period = rig_period(CONFIG / 'can_bridge.yaml')
    db = load_database(CONFIG / 'bench.dbc')
    mapping = load_bridge_params(CONFIG / 'can_bridge.yaml').mapping
    sensors = {db.get_message_by_name(name).cycle_time for name in mapping.sensor_signals()}
    commands = {db.get_message_by_name(ref.message).cycle_time
                for ref in mapping.command_messages().values()}
    assert period.period == pytest.approx(0.002)
    assert sensors == commands == {2}        # ms: every frame of the loop, both directions
    assert period.command_period == pytest.approx(period.period)   # command_rate_hz 500
    # the emulated ECU sends its sensor frames at the DBC's cycle times
    assert load_emulator_params(CONFIG / 'can_bridge.yaml').sensor_rate_hz == 0.0
    # plant_sim's period is not the rig's: the controller files leave control_period to the
    # node's default (1 ms), which the rig's launch must not keep
    for name in ('smc_controller', 'linear_controller'):
        params = read_ros_params(CONFIG / f'{name}.yaml', name)
        assert params.get('control_period', ControllerNodeOptions.control_period) != \
            pytest.approx(period.period)


def test_the_period_follows_the_dbc(tmp_path):
    config = _config_with_cycles(tmp_path, {512: 10, 513: 10})
    period = rig_period(config / 'can_bridge.yaml')
    assert period.period == pytest.approx(0.01) and period.rate == pytest.approx(100.0)
    assert period.messages == ('AxisCompression', 'AxisTraction')
    assert '10 ms' in period.describe() and str(config / 'bench.dbc') in period.describe()


@pytest.mark.parametrize('cycles, message', [
    ({513: 4}, 'different cycle times (AxisCompression 2 ms, AxisTraction 4 ms)'),
    ({512: None}, 'AxisCompression has no GenMsgCycleTime'),
])
def test_a_dbc_without_one_position_period_is_refused(tmp_path, cycles, message):
    config = _config_with_cycles(tmp_path, cycles)
    with pytest.raises(ParameterError, match=re.escape(message)):
        rig_period(config / 'can_bridge.yaml')


@pytest.mark.parametrize('axis', ['compression', 'both'])
def test_the_controllers_and_references_take_the_period_last(axis):
    specs = graph.at_sample_period(graph.controller_specs(CONFIG, axis=axis), 0.002)
    assert len(specs) == (4 if axis == 'both' else 2)
    for spec in specs:
        last = spec.parameters[-1]
        if spec.executable == 'reference':
            assert last == {'rate': pytest.approx(500.0)}
        else:
            assert spec.executable == 'smc_controller'
            assert last == {'control_period': 0.002}
    with pytest.raises(ValueError, match='must be positive'):
        graph.at_sample_period(specs, 0.0)


def _rig_launch():
    pytest.importorskip('launch', reason='needs launch (../shared/ros2-jazzy/install.sh)')
    pytest.importorskip('launch_ros', reason='needs launch_ros (../shared/ros2-jazzy/install.sh)')
    spec = importlib.util.spec_from_file_location('hydroservo_rig_launch',
                                                  ROOT / 'launch' / 'rig.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@requires('launch', 'launch_ros')
@pytest.mark.parametrize('cycle', [None, 10])
def test_rig_launch_runs_the_controller_at_the_dbc_period(tmp_path, cycle):
    from launch import LaunchContext
    rig = _rig_launch()
    config = CONFIG if cycle is None else _config_with_cycles(tmp_path, {512: cycle, 513: cycle})
    context = LaunchContext()
    context.launch_configurations.update({name: default for name, default, _ in rig.ARGUMENTS})
    context.launch_configurations['config_dir'] = str(config)
    expected = (cycle or 2) / 1000.0
    # also with another controller file that sets plant_sim's 1 ms itself
    for controller_params in ('', str(tmp_path / 'smc.yaml')):
        doc = yaml.safe_load((CONFIG / 'smc_controller.yaml').read_text())
        doc['smc_controller']['ros__parameters']['control_period'] = 1.0e-3
        (tmp_path / 'smc.yaml').write_text(yaml.safe_dump(doc))
        context.launch_configurations['controller_params'] = controller_params
        period, specs = rig.controller_specs(context, str(config))
        assert period.period == pytest.approx(expected)
        assert _controller_and_reference(specs) == {
            'reference': {'rate': pytest.approx(1.0 / expected)},
            'smc_controller': {'control_period': pytest.approx(expected)}}
    log = [a for a in rig.controller_actions(context, str(config))
           if type(a).__name__ == 'LogInfo']
    assert len(log) == 1
    assert f'control period {expected * 1e3:g} ms' in ''.join(
        part.perform(context) for part in log[0].msg)


def test_a_controller_period_the_samples_do_not_have_is_named():
    from hydroservo_ros.control.timing import PERIOD_SAMPLES, period_mismatch
    every_2ms = [2_000_000] * PERIOD_SAMPLES
    text = period_mismatch(every_2ms, 1.0e-3)
    assert 'position samples every 2 ms' in text and 'control_period 1 ms' in text
    assert period_mismatch(every_2ms, 2.0e-3) == ''
    # jitter and a few lost samples do not make another period of it
    jittered = [1_900_000, 2_100_000] * (PERIOD_SAMPLES // 2 - 2) + [4_000_000] * 4
    assert period_mismatch(jittered, 2.0e-3) == ''
    assert period_mismatch(every_2ms[:-1], 1.0e-3) == ''     # too few to judge
