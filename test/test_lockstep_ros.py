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

"""Lockstep over ROS equals the in-process lockstep run (issue 10 item 3).

One graph of real processes on real rclpy, every node with ``clock_mode: lockstep`` and
use_sim_time: plant_sim (both axes controlled, publishing /clock), a reference per axis, the
sliding-mode controller (sigmoid variant, the shipped file) on the compression axis and the
linear controller (the shipped file) on the traction axis, and the recorder. It runs until
``DURATION`` s of simulated time are recorded; then every process is stopped with SIGINT.

The bag's measured positions and valve commands, at each recorded sample stamp (the
recorder's best-effort readers may lose a few under load), are compared with
:func:`hydroservo_ros.experiment.runner.run_axis` on the same bench, controller file and
profile: max |dx| below 1e-9 m (the issue's bound) over the ``DURATION`` s, and the commands
within 1e-9 too. What the lockstep gate counted (neutral periods, late or invalid answers) is
read from plant_sim's /diagnostics in the bag: all zero. The speed (simulated s per wall s)
is printed, not asserted (``bench --ros`` measures it).
"""

import signal
import time

from hydroservo_ros import messages, topics
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import read_bag
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.ros_benchmark import recorded_commands
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.params import from_mapping, read_ros_params
from node_checks import CONFIG, ros_args
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.slow

pytest.importorskip('rclpy')

DURATION = 10.0      # s of simulated time compared
PERIOD = 1.0e-3      # the bench's sensor period (config/bench.yaml: 1 kHz)
LAWS = {'compression': ('smc_controller', 'smc_ff_sigmoid'),
        'traction': ('linear_controller', 'linear')}
LOCKSTEP = {'clock_mode': 'lockstep', 'use_sim_time': True}
NS = 1_000_000_000


def _reference_file(tmp, name):
    """config/reference.yaml with its section renamed ``name`` (a second reference node)."""
    section = yaml.safe_load((CONFIG / 'reference.yaml').read_text())['reference']
    path = tmp / f'{name}.yaml'
    path.write_text(yaml.safe_dump({name: section}))
    return path


@pytest.fixture(scope='module')
def lockstep_run(tmp_path_factory):
    """Run the lockstep graph for DURATION s of simulated time; yield the bag and the logs."""
    from ros_harness import private_domain, RosGraph
    tmp = tmp_path_factory.mktemp('lockstep_ros')
    procs = {}
    with private_domain():     # another session's plant must not join this graph
        ros = RosGraph()
        try:
            yield _run(ros, tmp, procs)
        finally:
            for proc in procs.values():
                proc.close()
            ros.close()


def _logs(procs, tail):
    return '\n'.join(f'--- {p.argv[0]}\n{p.output()[-tail:]}' for p in procs.values())


def _run(ros, tmp, procs):
    """Start the graph (recorder first), wait for DURATION s simulated, stop it (SIGINT)."""
    from ros_harness import NodeProcess
    from sensor_msgs.msg import JointState
    bag = tmp / 'bag'
    positions = {axis: ros.collect(topics.position(axis), JointState) for axis in LAWS}

    def start(name, *args, executable=None):
        procs[name] = NodeProcess([executable or name, *args], log_dir=tmp / 'proc')

    def simulated():
        stamps = [m[-1].header.stamp for m in positions.values() if m]
        return min(s.sec + s.nanosec / NS for s in stamps) if len(stamps) == len(LAWS) else 0

    start('recorder', *ros_args(CONFIG / 'recorder.yaml', output=str(bag), use_sim_time=True))
    assert ros.spin_until(lambda: 'recording' in procs['recorder'].output(), 60.0)
    start('plant_sim', *ros_args(CONFIG / 'bench.yaml', CONFIG / 'plant_sim.yaml', **LOCKSTEP))
    start('reference', *ros_args(CONFIG / 'reference.yaml', **LOCKSTEP))
    start('reference_traction', *ros_args(_reference_file(tmp, 'reference_traction'),
                                          axis='traction', **LOCKSTEP),
          '-r', '__node:=reference_traction', executable='reference')
    # The plant holds sample 0 (published again every second) until the controllers answer:
    # the controllers start once the probe has it and the recorder had time to match too
    # (started together, a CI run's recorder missed the first 0.28 s).
    assert ros.spin_until(lambda: all(positions.values()), 120.0), _logs(procs, 2000)
    ros.spin_for(3.0)
    for axis, (executable, _) in LAWS.items():
        start(executable, *ros_args(CONFIG / f'{executable}.yaml', axis=axis, **LOCKSTEP))
    assert ros.spin_until(lambda: simulated() > 0.0, 180.0), _logs(procs, 2000)
    wall, sim = time.monotonic(), simulated()
    finished = ros.spin_until(lambda: simulated() >= DURATION + 0.05, 600.0)
    speed = (simulated() - sim) / (time.monotonic() - wall)
    print(f'lockstep over ROS: {speed:.3f} simulated s per wall s (both axes, 6 nodes)')
    codes = {name: procs[name].stop(signal.SIGINT, timeout=30.0)
             for name in ('reference', 'reference_traction', 'smc_controller',
                          'linear_controller', 'plant_sim', 'recorder')}
    logs = _logs(procs, 3000)
    assert finished, f'the lockstep graph did not reach {DURATION} s\n{logs}'
    return {'bag': bag, 'codes': codes, 'logs': logs}


def _offline(axis):
    bench = load_bench(CONFIG / 'bench.yaml')
    profile = from_mapping(ProfileParams,
                           read_ros_params(CONFIG / 'reference.yaml', 'reference')['profile'])
    executable, catalog = LAWS[axis]
    law = make_controller(catalog, bench, axis, CONFIG / f'{executable}.yaml', PERIOD)
    return run_axis(bench, axis, law, profile, DURATION + PERIOD, PERIOD)


@pytest.mark.parametrize('axis', list(LAWS))
def test_the_bag_equals_the_in_process_lockstep_run(lockstep_run, axis):
    rec = read_bag(lockstep_run['bag']).axes[axis]
    offline = _offline(axis)
    k = np.rint(np.asarray(rec.t) / PERIOD).astype(int)   # the sample index of each row
    assert np.allclose(rec.t, k * PERIOD, rtol=0.0, atol=1e-12)   # stamps on the grid
    inside = k < offline.t.size
    k = k[inside]
    # The recorder started first and the plant waits for the controllers, but the recorder
    # loses messages when it lags (its Python callbacks take 14 topics per sample): 67 of
    # 10001 positions once on a loaded machine. The loop does not: the plant waits.
    assert (np.diff(k) > 0).all() and k[0] == 0
    assert k.size >= 0.75 * offline.t.size, (k.size, offline.t.size)
    x_bag, x_off = rec.measurement[inside, 0], offline.measurement[k, 0]
    assert np.ptp(x_off) > 0.05                                   # the sine moved the axis
    assert np.max(np.abs(x_bag - x_off)) < 1e-9, np.max(np.abs(x_bag - x_off))
    # Commands as recorded, at their own stamps (a row's held command is the one before
    # when the recorder lost the sample's own; the positions prove what the plant applied).
    stamps, u_bag = recorded_commands(lockstep_run['bag'], axis)
    j = np.rint(stamps / (PERIOD * NS)).astype(int)
    keep = j < offline.t.size - 1      # not the last: the final neutral carries its stamp
    # (a reliable keep-last-10 reader that lags loses the oldest: 8957 of 10001 in a CI run)
    assert keep.sum() >= 0.5 * offline.t.size, (keep.sum(), offline.t.size)
    u_off = offline.command[j[keep]]
    assert np.count_nonzero(u_off) > 0.9 * u_off.size
    assert np.max(np.abs(u_bag[keep] - u_off)) < 1e-9, np.max(np.abs(u_bag[keep] - u_off))
    assert rec.controller == LAWS[axis][1]


def _plant_statuses(bag):
    """Return the values of every 'plant_sim: simulation' status in ``bag``, in order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topics.DIAGNOSTICS]
        for conn, _, raw in reader.messages(connections=conns):
            _, statuses = messages.read_diagnostic_array(reader.deserialize(raw, conn.msgtype))
            out += [s.values for s in statuses if s.name == 'plant_sim: simulation']
    return out


def test_the_gate_counted_nothing_and_every_node_exited_cleanly(lockstep_run):
    assert lockstep_run['codes'] == dict.fromkeys(lockstep_run['codes'], 0), \
        lockstep_run['logs']
    assert 'Traceback' not in lockstep_run['logs']
    # The first report past DURATION: what happened once the nodes were stopped is not
    # counted (a controller's final neutral answers the open sample; then nobody answers).
    reports = [v for v in _plant_statuses(lockstep_run['bag'])
               if float(v['simulated_time_s']) >= DURATION]
    assert reports, 'no plant_sim status past the compared window in the bag'
    values = reports[0]
    assert values['clock_mode'] == 'lockstep' and values['lockstep_axes'] == \
        'compression,traction'
    for axis in LAWS:
        for key in ('neutral_periods', 'late_commands', 'invalid_commands'):
            assert values[f'{key}.{axis}'] == '0', values
