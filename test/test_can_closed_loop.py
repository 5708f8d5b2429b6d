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

"""Closed loop over the CAN path (no ROS): controller -> BridgeCore -> CAN -> rig emulator.

controller core -> BridgeCore -> python-can ``virtual`` bus -> RigEmulator (BenchPlant) ->
sensor frames -> BridgeCore -> controller, in lockstep on one simulated clock (the emulator's
plant time): ``threaded_rx=False``, the test calls ``poll``/``tick`` and ``RigEmulator.step``,
so the run is deterministic. The result is compared with the lockstep reference
(:func:`hydroservo_ros.experiment.runner.run_axis`) with the same controller, bench and
profile: the max |e| after the first sine period (as the ``compare`` command reports it) must
be within 10 %.

Two orderings of one control period T are run:

* ``ros_graph`` (what the ROS graph does): the bridge tick receives the sensor frames and
  sends the command it holds; the controller computes from the new sample afterwards, so its
  command leaves at the next tick: one period (1 ms) of transport delay.
* ``same_tick``: the command computed from the sample goes out in the same period (what
  run_axis does); only the DBC quantisation differs from the lockstep reference.

Observed (10 s, max |e| over t >= 6 s, smc_ff_sigmoid, default profile, 1 ms): lockstep
3.085 mm; same_tick 3.090 mm (+0.15 %); ros_graph 3.158 mm (+2.4 %), as over 20 s. CI runs
``ros_graph``; ``same_tick`` with ``--extended``.
"""

import dataclasses
import time
import uuid

from hydroservo_ros.analysis.metrics import axis_metrics
from hydroservo_ros.can.bridge import BridgeCore, load_bridge_params
from hydroservo_ros.can.emulator import EmulatorParams, RigEmulator
from hydroservo_ros.control.registry import best, make_controller
from hydroservo_ros.experiment.options import default_t_start
from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
from hydroservo_ros.experiment.runner import run_axis, tick_count
from hydroservo_ros.model.measurement import Reference
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.model.plant import BenchPlant
import numpy as np
import pytest

pytestmark = pytest.mark.slow

AXIS = 'compression'
OTHER = 'traction'
DURATION = 10.0
PERIOD = 1.0e-3
WALL_LIMIT = 180.0          # s; the loop fails rather than run longer


def run_can_loop(bench, name, profile, duration, ordering):
    """Run the CAN closed loop; return (t, reference, measured position, command, bridge, emu)."""
    ch = f'closed-loop-{uuid.uuid4().hex[:8]}'
    params = dataclasses.replace(load_bridge_params(), interface='virtual', channel=ch,
                                 command_rate_hz=1.0 / PERIOD)
    plant = BenchPlant(bench)
    emu = RigEmulator.from_params(plant, params, EmulatorParams(sensor_rate_hz=1.0 / PERIOD))
    bridge = BridgeCore(params, clock=lambda: emu.time, threaded_rx=False)
    controller = make_controller(name, bench, AXIS, None, PERIOD)
    controller.reset()
    n = tick_count(duration, PERIOD)
    t = np.arange(n) * PERIOD
    ref_pos, ref_vel = evaluate(profile, t, bench.axis(AXIS).cylinder.stroke)
    pos = np.full(n, np.nan)
    cmd = np.zeros(n)
    deadline = time.monotonic() + WALL_LIMIT
    try:
        bridge.configure()
        bridge.activate()
        emu.emit_due()                               # sensor frames of t = 0
        for k in range(n):
            now = emu.time
            if ordering == 'ros_graph':
                bridge.tick(now)                     # receive; send the command held
            else:
                bridge.poll(now)
            m = bridge.measurement(AXIS)
            if m is not None:                        # None until every quantity arrived
                u = float(controller.update(t[k], m, Reference(ref_pos[k], ref_vel[k])))
                pos[k] = m.position
                cmd[k] = u
                bridge.set_command(AXIS, u, now)
            bridge.set_command(OTHER, 0.0, now)
            if ordering == 'same_tick':
                bridge.tick(now)                     # send this period's command now
            emu.step(PERIOD)                         # rig: apply, advance T, send sensors
            if k % 1000 == 0 and time.monotonic() > deadline:
                pytest.fail(f'closed loop slower than {WALL_LIMIT} s wall time')
        bridge.poll(emu.time)
        return t, ref_pos, pos, cmd, bridge, emu
    finally:
        bridge.stop()
        emu.close()


def max_abs_error(t, ref, pos, t_start):
    sel = t >= t_start
    return float(np.max(np.abs(ref[sel] - pos[sel])))


@pytest.mark.parametrize('ordering', ['ros_graph',
                                      pytest.param('same_tick', marks=pytest.mark.extended)])
def test_can_closed_loop_tracks_the_sine_like_the_lockstep_run(ordering):
    bench = load_bench()
    profile = ProfileParams()
    assert profile.kind == 'sine'
    name = best()
    assert name == 'smc_ff_sigmoid'
    t_start = default_t_start(profile, DURATION)
    assert t_start == pytest.approx(6.0)

    ref_rec = run_axis(bench, AXIS, make_controller(name, bench, AXIS, None, PERIOD), profile,
                       DURATION, PERIOD)
    lockstep = axis_metrics(ref_rec, t_start)['max_abs_error_m']

    t, ref, pos, cmd, bridge, emu = run_can_loop(bench, name, profile, DURATION, ordering)
    assert np.all(np.isfinite(pos[1:]))              # a sample at every period after the 1st
    can_error = max_abs_error(t, ref, pos, t_start)
    diff = (can_error - lockstep) / lockstep
    text = (f'{ordering}: max |e| CAN {can_error * 1e3:.4f} mm, lockstep '
            f'{lockstep * 1e3:.4f} mm ({diff:+.2%})')
    print(text)
    assert abs(diff) <= 0.10, text
    if ordering == 'same_tick':                      # only the DBC quantisation differs
        assert abs(diff) <= 0.01, text
        assert np.max(np.abs(pos[1:] - ref_rec.position[1:])) < 1e-4
    assert can_error < 0.01                          # tracks the 50 mm sine to < 10 mm

    n = t.size
    diag = bridge.diagnostics()
    values = diag['values']
    for key in ('bad_checksum', 'counter_stale', 'counter_repeated', 'frames_lost', 'tx_error',
                'watchdog_timeout', 'clipped_command', 'invalid_command'):
        assert values[f'count.{key}'] == 0, key
    assert emu.counters['accepted'] == 2 * n and emu.counters['rejected'] == 0
    assert emu.state == 'OK'
    assert np.max(np.abs(cmd)) <= 1.0
