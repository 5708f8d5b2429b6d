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

Two graphs, each on real rclpy with every node in ``clock_mode: lockstep`` and use_sim_time:
the composed graph (``python -m hydroservo_ros.nodes.sim_graph --axis both``: plant_sim
publishing /clock, a reference and a controller per axis, the shipped files) and the
recorder, a process of its own. One graph runs the sliding-mode controller (sigmoid variant),
the other the linear controller, on both axes; plant_sim ends each run at ``DURATION`` s of
simulated time (``lockstep_end_time``), then SIGINT stops the processes.

plant_sim holds sample 0 until the recorder subscribes (``lockstep_wait_for``), which it does
once the controllers' and references' publishers matched (``await_publishers``). The bag's
measured positions and valve commands, at each recorded sample stamp (the recorder's
best-effort readers may lose a few under load), are compared with
:func:`hydroservo_ros.experiment.runner.run_axis` on the same bench, controller file and
profile: max |dx| below 1e-9 m (the issue's bound) over the ``DURATION`` s, and the commands
within 1e-9 too. What the lockstep gate counted (neutral periods, late or invalid answers) is
read from plant_sim's /diagnostics in the bag: all zero. The speed (simulated s per wall s)
is printed, not asserted (``bench --ros`` measures it).

Why composed: the same nodes as separate processes run the 10 s at 0.13-0.2 simulated s per
wall s on a loaded 2-core machine (79 s of CI for this module); composed, about 1. The
separate processes in lockstep are checked through sim.launch.py ``clock:=lockstep``
(test_launch_sim.py) and by ``bench --ros`` (test_ros_benchmark.py), over shorter runs.
"""

import signal
import sys
import time

from hydroservo_ros import messages, topics
from hydroservo_ros.control.registry import make_controller
from hydroservo_ros.experiment.bag import read_bag
from hydroservo_ros.experiment.profiles import ProfileParams
from hydroservo_ros.experiment.ros_benchmark import recorded_commands
from hydroservo_ros.experiment.runner import run_axis
from hydroservo_ros.graph import recorder_awaits
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.params import from_mapping, read_ros_params
from node_checks import CONFIG, ros_args
import numpy as np
import pytest
from requires import requires

pytestmark = [requires('rclpy'), pytest.mark.slow]


DURATION = 10.0      # s of simulated time compared
PERIOD = 1.0e-3      # the bench's sensor period (config/bench.yaml: 1 kHz)
#: the graph's --controller -> (the node's executable, the catalog name of its shipped file)
LAWS = {'smc': ('smc_controller', 'smc_ff_sigmoid'),
        'linear': ('linear_controller', 'linear')}
AXES = ('compression', 'traction')
NS = 1_000_000_000


@pytest.fixture(scope='module')
def lockstep_runs(tmp_path_factory):
    """Run each lockstep graph for DURATION s of simulated time; yield the bags and logs."""
    from ros_harness import private_domain, RosGraph
    tmp = tmp_path_factory.mktemp('lockstep_ros')
    end = tmp / 'end.yaml'
    # The end of the run, and sample 0 held until the recorder subscribes (a CI run's
    # recorder, matched only after discovery, missed the first 3.75 s without it).
    end.write_text(f'plant_sim:\n  ros__parameters:\n    lockstep_end_time: {DURATION!r}\n'
                   '    lockstep_wait_for: recorder\n')
    runs, procs = {}, []
    with private_domain():     # another session's plant must not join these graphs
        ros = RosGraph()
        try:
            for controller in LAWS:
                runs[controller] = _run(ros, tmp / controller, end, controller, procs)
            yield runs
        finally:
            for proc in procs:
                proc.close()
            ros.close()


def _logs(procs, tail):
    return '\n'.join(f'--- {p.argv[0]}\n{p.output()[-tail:]}' for p in procs.values())


def _run(ros, tmp, end, controller, started):
    """Start the recorder, then the composed graph; wait for its end; stop both (SIGINT)."""
    from ros_harness import NodeProcess
    bag = tmp / 'bag'
    procs = {}

    def start(name, *argv):
        procs[name] = NodeProcess(list(argv), log_dir=tmp / 'proc')
        started.append(procs[name])
        return procs[name]

    # The positions once the controllers' and references' publishers matched (as
    # sim.launch.py does): the bag's commands start at sample 0 too.
    recorder = start('recorder', 'recorder',
                     *ros_args(CONFIG / 'recorder.yaml', output=str(bag), use_sim_time=True,
                               await_publishers=recorder_awaits('both')))
    assert ros.spin_until(lambda: 'recording' in recorder.output(), 60.0), _logs(procs, 2000)
    wall = time.monotonic()
    graph = start('sim_graph', sys.executable, '-m', 'hydroservo_ros.nodes.sim_graph',
                  '--axis', 'both', '--controller', controller, '--clock', 'lockstep',
                  '--config-dir', str(CONFIG), '--ros-args', '--params-file', str(end))
    finished = ros.spin_until(lambda: 'lockstep: end of run' in graph.output(), 600.0)
    speed = DURATION / (time.monotonic() - wall)
    print(f'lockstep over ROS, {controller}: {speed:.3f} simulated s per wall s (both axes, '
          'start-up included)')
    # the recorder takes the last samples, and a plant_sim report past the end (1 s)
    ros.spin_for(1.5)
    codes = {name: procs[name].stop(signal.SIGINT, timeout=30.0)
             for name in ('sim_graph', 'recorder')}
    logs = _logs(procs, 3000)
    assert finished, f'the lockstep graph did not reach {DURATION} s\n{logs}'
    return {'bag': bag, 'codes': codes, 'logs': logs}


def _offline(controller, axis):
    bench = load_bench(CONFIG / 'bench.yaml')
    profile = from_mapping(ProfileParams,
                           read_ros_params(CONFIG / 'reference.yaml', 'reference')['profile'])
    executable, catalog = LAWS[controller]
    law = make_controller(catalog, bench, axis, CONFIG / f'{executable}.yaml', PERIOD)
    return run_axis(bench, axis, law, profile, DURATION + PERIOD, PERIOD)


@pytest.mark.parametrize('controller, axis', [(c, a) for c in LAWS for a in AXES])
def test_the_bag_equals_the_in_process_lockstep_run(lockstep_runs, controller, axis):
    bag = lockstep_runs[controller]['bag']
    rec = read_bag(bag).axes[axis]
    offline = _offline(controller, axis)
    k = np.rint(np.asarray(rec.t) / PERIOD).astype(int)   # the sample index of each row
    assert np.allclose(rec.t, k * PERIOD, rtol=0.0, atol=1e-12)   # stamps on the grid
    inside = k < offline.t.size
    k = k[inside]
    # The recorder loses messages when it lags (its Python callbacks take 14 topics per
    # sample: 67 of 10001 positions once on a loaded machine). The loop does not: the plant
    # waits.
    assert (np.diff(k) > 0).all() and k[0] == 0 and k[-1] == offline.t.size - 1, \
        (k[:3], k[-3:])
    assert k.size >= 0.75 * offline.t.size, (k.size, offline.t.size)
    x_bag, x_off = rec.measurement[inside, 0], offline.measurement[k, 0]
    assert np.ptp(x_off) > 0.05                                   # the sine moved the axis
    assert np.max(np.abs(x_bag - x_off)) < 1e-9, np.max(np.abs(x_bag - x_off))
    # Commands as recorded, at their own stamps (a row's held command is the one before
    # when the recorder lost the sample's own; the positions prove what the plant applied).
    stamps, u_bag = recorded_commands(bag, axis)
    j = np.rint(stamps / (PERIOD * NS)).astype(int)
    keep = j < offline.t.size - 1      # not the last: the final neutral carries its stamp
    assert j.min() <= 5, j[:3]         # from sample 0 (a few: each side of a match in turn)
    # (a reliable keep-last-10 reader that lags loses the oldest: 8957 of 10001 in a CI run)
    assert keep.sum() >= 0.5 * offline.t.size, (keep.sum(), offline.t.size)
    u_off = offline.command[j[keep]]
    assert np.count_nonzero(u_off) > 0.9 * u_off.size
    assert np.max(np.abs(u_bag[keep] - u_off)) < 1e-9, np.max(np.abs(u_bag[keep] - u_off))
    assert rec.controller == LAWS[controller][1]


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


@pytest.mark.parametrize('controller', list(LAWS))
def test_the_gate_counted_nothing_and_every_node_exited_cleanly(lockstep_runs, controller):
    run = lockstep_runs[controller]
    assert run['codes'] == dict.fromkeys(run['codes'], 0), run['logs']
    assert 'Traceback' not in run['logs']
    # A report of the end (plant_sim holds the last sample): the gate's counts over the run.
    reports = [v for v in _plant_statuses(run['bag'])
               if float(v['simulated_time_s']) >= DURATION]
    assert reports, 'no plant_sim status of the end of the run in the bag'
    values = reports[0]
    assert values['clock_mode'] == 'lockstep' and values['lockstep_axes'] == \
        'compression,traction'
    for axis in AXES:
        for key in ('neutral_periods', 'late_commands', 'invalid_commands'):
            assert values[f'{key}.{axis}'] == '0', values
