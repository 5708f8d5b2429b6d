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

"""plant_sim node on real rclpy: parameters, topics, real-time stepping, commands, shutdown.

The node runs in the test's process (the ``ros`` fixture) and is talked to over DDS only;
the start-up errors are checked on the real console script, the signals with each executor
in test_node_executor.py. Wall-clock timing on a shared 2-core machine varies: the checks are
on what cannot depend on it (stamps on the 1 ms grid, the physics per simulated second,
counts of warnings) or have wide bounds.
"""

import math
import signal
import time

from hydroservo_ros import topics
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams, load_bench
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.nodes.options import PLANT_SIM_READ_ONLY, PlantSimOptions
from node_checks import (check_defaults_match_yaml, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, diagnostics_levels, ros_args,
                         valve_command, yaml_values)
import numpy as np
import pytest
from requires import requires

pytestmark = requires('rclpy')


BENCH = CONFIG / 'bench.yaml'
YAML = CONFIG / 'plant_sim.yaml'
PERIOD_NS = 1_000_000
NS = 1_000_000_000


def _node(ros, **params):
    from hydroservo_ros.nodes.plant_sim import PlantSimNode
    return ros.start(PlantSimNode, BENCH, YAML, **params)


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _positions(ros, axis='compression'):
    from sensor_msgs.msg import JointState
    return ros.collect(topics.position(axis), JointState)


def _series(msgs):
    """Return (stamps [ns], positions [m]) of JointState messages, by stamp."""
    pairs = sorted((_stamp(m), m.position[0]) for m in msgs)
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def _command(ros, axis, value, stamp_ns=0):
    """Publish a valve command stamped ``stamp_ns`` (0: unstamped, aged from its receipt)."""
    ros.publish(topics.valve_cmd(axis), valve_command(axis, value, stamp_ns))


def _plant(ros, processes, positions):
    """Start plant_sim as a process; wait until the probe hears it and it hears the probe.

    The simulator runs in its own process, as on the bench: in the test's executor its
    catch-up work on a loaded machine would starve the probe. Waits for DDS matching (the
    probe's command writers matched the node's readers, the probe's /diagnostics reader its
    writer), not only for the graph to list the endpoints: a reliable volatile message
    published before its reader matched is not delivered.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    collect_diagnostics(ros)
    proc = processes(['plant_sim', *ros_args(BENCH, YAML)])
    assert ros.spin_until(lambda: len(positions) > 0, timeout=60.0), proc.output()
    writers = [ros.publisher(topics.valve_cmd(axis), JointState) for axis in AXES]
    assert ros.spin_until(lambda: all(w.get_subscription_count() >= 1 for w in writers),
                          timeout=30.0), 'the command readers did not match'
    readers = [s for s in ros.probe.subscriptions if s.topic_name == topics.DIAGNOSTICS
               and s.msg_type is DiagnosticArray]
    assert ros.spin_until(lambda: all(r.get_publisher_count() >= 1 for r in readers),
                          timeout=30.0), 'the /diagnostics reader did not match'
    return proc


def _diagnostics_period(ros, period=0.2):
    assert ros.set_parameter('plant_sim', 'diagnostics_period', period) == \
        'Set parameter successful'


def _latest_statuses(ros, diagnostics, wanted, timeout=5.0):
    """Spin until a status named ``*wanted`` arrives; return the new statuses by name."""
    start = len(diagnostics)
    ros.spin_until(lambda: any(s['name'].endswith(wanted)
                               for s in diagnostics_levels(diagnostics[start:])), timeout)
    return {s['name'].split(': ')[1]: s for s in diagnostics_levels(diagnostics[start:])}


def test_parameters_and_defaults_match_the_two_files(ros):
    node = _node(ros)
    check_parameters(node, [PlantSimOptions, BenchParams],
                     [(BENCH, 'plant_sim'), (YAML, 'plant_sim')], PLANT_SIM_READ_ONLY)
    check_defaults_match_yaml(PlantSimOptions, YAML, 'plant_sim')
    assert node.bench == load_bench(BENCH)
    # plant_sim.yaml holds no bench number (bench.yaml is the only copy).
    bench_keys = {name for name in node.param_groups.specs
                  if name.startswith(PLANT_SIM_READ_ONLY)}
    assert not bench_keys & set(yaml_values(YAML, 'plant_sim'))


def test_topics_types_and_qos_match_the_table(ros):
    node = _node(ros)
    check_endpoints(ros, node,
                    publishes=set(topics.sensor_topics(AXES)) | {topics.DIAGNOSTICS,
                                                                 topics.CONFIG},
                    subscribes={topics.valve_cmd(axis) for axis in AXES})


@pytest.mark.slow
def test_publishes_every_sensor_on_the_clock_time_line(ros, processes):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import FluidPressure
    received = {t: ros.collect(t, WrenchStamped if t.endswith('load_cell') else FluidPressure)
                for t in topics.sensor_topics(AXES) if not t.endswith('/position')}
    positions = _positions(ros)
    diagnostics = collect_diagnostics(ros)
    _plant(ros, processes, positions)
    ros.spin_for(1.5)
    for topic, msgs in received.items():
        assert msgs, topic
    stamps, x = _series(positions)
    # Sample k is stamped t0 + k * 1 ms on the clock's time line, published once, in order.
    assert np.all(np.diff(stamps) > 0)
    assert np.all((stamps - stamps[0]) % PERIOD_NS == 0)
    assert len(stamps) <= (stamps[-1] - stamps[0]) // PERIOD_NS + 1
    assert list(positions[-1].name) == ['compression']
    # Simulated time keeps up with the clock: the newest sample is from the last moments.
    assert 0 <= time.time_ns() - stamps[-1] < 0.5e9
    # No command: the axis holds its initial position (valve in the dead zone, leakage only).
    assert x == pytest.approx(0.2, abs=1e-3)
    statuses = _latest_statuses(ros, diagnostics, 'simulation')
    sim = statuses['simulation']
    assert sim['values']['configured_rate_hz'] == '1000'
    assert 0.0 < float(sim['values']['achieved_rate_hz']) <= 1010.0
    assert float(sim['values']['simulated_time_s']) > 1.0


@pytest.mark.slow
def test_command_moves_the_axis_like_the_core_plant(ros, processes):
    positions = _positions(ros)
    diagnostics = collect_diagnostics(ros)
    _plant(ros, processes, positions)
    _diagnostics_period(ros)
    # A loaded machine can delay a command by more than the 0.1 s timeout: hold it longer.
    assert ros.set_parameter('plant_sim', 'command_timeout', 2.0) == 'Set parameter successful'
    end = time.monotonic() + 1.5
    while time.monotonic() < end:   # +0.6 on compression, every 10 ms
        _command(ros, 'compression', 0.6)
        ros.spin_for(0.01)
    ros.spin_for(0.3)
    # The velocity per simulated second, from the (simulated time, position) pairs of the
    # diagnostics: immune to late ticks, skipped stalls and samples the probe missed.
    pairs = [(float(sim['values']['simulated_time_s']), float(axes['values']['position_m']),
              axes['values']['command'], float(other['values']['position_m']))
             for sim, axes, other in _diagnostics_triples(diagnostics)]
    commanded = [p for p in pairs if p[2] == '0.6']
    assert commanded, pairs
    steady = [p for p in commanded if p[0] >= commanded[0][0] + 0.3]   # accelerated by then
    assert len(steady) >= 2 and steady[-1][0] - steady[0][0] >= 0.2, pairs
    (t_a, x_a, _, _), (t_b, x_b, _, _) = steady[0], steady[-1]
    plant = BenchPlant(load_bench(BENCH))
    for _ in range(600):
        plant.step(1e-3, {'compression': 0.6})
    v_core = plant.state('compression')[1]
    assert v_core > 0.01
    assert (x_b - x_a) / (t_b - t_a) == pytest.approx(v_core, rel=0.05)
    # The other axis got no command: it creeps as the core plant's does (closed valve,
    # leakage only), at the same simulated instants.
    idle = BenchPlant(load_bench(BENCH))
    creep = []
    for _ in range(int(round(pairs[-1][0] * 1000))):
        creep.append(idle.state('traction')[0])
        idle.step(1e-3, {})
    creep.append(idle.state('traction')[0])
    assert [p[3] for p in pairs] == pytest.approx(
        [creep[int(round(p[0] * 1000))] for p in pairs], abs=2e-5)


def _diagnostics_triples(diagnostics):
    """Return (simulation, compression, traction) statuses of each plant_sim message."""
    out = []
    for array in diagnostics:
        by_name = {s['name'].split(': ')[-1]: s for s in diagnostics_levels([array])}
        if {'simulation', 'compression', 'traction'} <= set(by_name):
            out.append((by_name['simulation'], by_name['compression'], by_name['traction']))
    return out


@pytest.mark.slow
def test_a_command_is_as_old_as_the_sample_it_answers(ros, processes):
    """Commands queued behind a stalled controller are stale on arrival (issue 15 item 1)."""
    positions = _positions(ros)
    diagnostics = collect_diagnostics(ros)
    proc = _plant(ros, processes, positions)
    _diagnostics_period(ros)
    assert ros.set_parameter('plant_sim', 'command_timeout', 0.5) == 'Set parameter successful'

    def drive(seconds, value, age_ns, axis='compression'):
        start_ns = max(_stamp(m) for m in positions)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            newest = max(_stamp(m) for m in positions[-50:])
            _command(ros, axis, value, newest - age_ns)
            ros.spin_for(0.01)
        stamps, x = _series(positions)
        return x[stamps > start_ns]

    # A backlog: every command arrives at once but answers a sample 1.5 s old: neutral.
    stale = drive(0.8, 0.6, 1_500_000_000)
    assert stale.size > 100 and np.ptp(stale) < 2e-4, np.ptp(stale)
    # Answering the newest sample (as a controller does): the axis moves.
    fresh = drive(0.8, 0.6, 0)
    assert np.ptp(fresh) > 1e-3, np.ptp(fresh)
    # Stamped ahead of the plant's clock (it answers no sample of it): refused, neutral.
    ahead = drive(0.8, 0.6, -2_000_000_000)
    assert np.ptp(ahead[ahead.size // 2:]) < 2e-4, np.ptp(ahead)
    # Unstamped: aged from its receipt, applied, warned once.
    for _ in range(3):
        _command(ros, 'traction', 0.0)
        ros.spin_for(0.05)
    values = _latest_statuses(ros, diagnostics, 'compression')['simulation']['values']
    assert int(values['commands_ahead']) >= 10, values
    assert int(values['commands_unstamped']) == 3, values
    out = proc.output()
    assert out.count('/compression/valve_cmd: command stamped') == 1, out
    assert out.count('/traction/valve_cmd: unstamped command (stamp 0)') == 1, out


def test_lockstep_advances_one_sample_per_answer_and_waits_bounded(ros):
    """clock_mode lockstep: /clock, one sample per complete answer, resend, then neutral."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    positions = _positions(ros)
    from hydroservo_ros.nodes.common import CLOCK_QOS
    clock = ros.collect('/clock', Clock, CLOCK_QOS)
    node = _node(ros, clock_mode='lockstep', lockstep_axes='compression',
                 lockstep_timeout=0.3)
    writer = ros.publisher(topics.valve_cmd('compression'), JointState)
    assert ros.spin_until(lambda: writer.get_subscription_count() >= 1, timeout=30.0)
    plant = BenchPlant(load_bench(BENCH))

    def answer(stamp_ns, value):
        count = len({_stamp(m) for m in positions})
        writer.publish(valve_command('compression', value, stamp_ns))
        assert ros.spin_until(lambda: len({_stamp(m) for m in positions}) > count, 10.0)
        plant.step(1e-3, {'compression': value})
        return _stamp(positions[-1])

    # Unanswered, sample 0 is published again (every 0.3 s, as long as it takes).
    assert ros.spin_until(lambda: len(positions) >= 3, timeout=10.0)
    assert {_stamp(m) for m in positions} == {0}
    assert {m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in clock} == {0}
    # Each answer stamped with the open sample advances exactly one period.
    for k in range(20):
        assert answer(k * 1_000_000, 0.5) == (k + 1) * 1_000_000
    assert node.plant.state('compression') == pytest.approx(plant.state('compression'),
                                                            rel=1e-12, abs=1e-15)
    assert plant.state('compression')[1] > 1e-3        # the command moved the axis
    assert ros.spin_until(lambda: clock[-1].clock.nanosec == 20_000_000, timeout=10.0)
    # An answer to another sample is ignored; the traction axis is not waited for.
    writer.publish(valve_command('compression', 0.5, 3_000_000))
    ros.spin_for(0.1)
    assert _stamp(positions[-1]) == 20_000_000
    # No answer: published again after 0.3 s, neutral for that period after 0.6 s.
    start = time.monotonic()
    assert ros.spin_until(lambda: _stamp(positions[-1]) == 21_000_000, timeout=10.0)
    waited = time.monotonic() - start
    assert 0.5 <= waited < 3.0, waited
    assert sum(_stamp(m) == 20_000_000 for m in positions) >= 2      # published again
    counts = node._lockstep.gate.counts
    assert counts.neutral == {'compression': 1} and counts.late == {'compression': 1}
    assert ros.wait_for_log('lockstep: still no command from compression', name='plant_sim')
    plant.step(1e-3, {})
    assert node.plant.state('compression') == pytest.approx(plant.state('compression'),
                                                            rel=1e-12, abs=1e-15)


@pytest.mark.slow
def test_stale_and_nan_commands_mean_neutral(ros, processes):
    positions = _positions(ros)
    diagnostics = collect_diagnostics(ros)
    proc = _plant(ros, processes, positions)
    _diagnostics_period(ros)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        _command(ros, 'compression', 0.5)
        ros.spin_for(0.01)
    stop_ns = time.time_ns()
    _command(ros, 'traction', math.nan)
    ros.spin_for(0.01)
    _command(ros, 'traction', math.nan)
    ros.spin_for(1.0)
    stamps, x = _series(positions)
    assert x[stamps <= stop_ns][-1] > 0.2 + 1e-3, 'the command did not move the axis'
    # command_timeout 0.1 s after the last command, neutral: the axis stops.
    after = x[stamps > stop_ns + 0.3e9]
    assert after.size >= 3 and np.ptp(after) < 2e-4, (after.size, np.ptp(after))
    # Each kind of warning is throttled on its own: the NaN is not hidden by the timeout
    # warning, and the repeated NaN within 1 s is logged once.
    out = proc.output()
    assert out.count('/compression/valve_cmd: no command for 0.1 s, neutral') >= 1, out
    assert out.count('/traction/valve_cmd: non-finite command nan') == 1, out
    axes = _latest_statuses(ros, diagnostics, 'compression')
    assert axes['compression']['level'] == 1
    assert axes['compression']['message'] == 'no valve command: neutral'
    assert axes['compression']['values']['command'] == '0'
    assert int(axes['compression']['values']['timeouts']) >= 1
    assert axes['traction']['values']['invalid_commands'] == '2'
    assert axes['traction']['values']['command'] == '0'


@pytest.mark.slow
def test_a_stall_is_skipped_and_reported(ros, processes):
    positions = _positions(ros)
    diagnostics = collect_diagnostics(ros)
    proc = _plant(ros, processes, positions)
    _diagnostics_period(ros)
    ros.spin_for(0.2)
    proc.send_signal(signal.SIGSTOP)   # the process stalls: longer than max_catch_up (0.1 s)
    time.sleep(0.6)
    proc.send_signal(signal.SIGCONT)
    ros.spin_for(0.5)
    stamps, _ = _series(positions)
    # Simulated time skips (not integrated, reported) and stays on the clock's time line.
    assert np.max(np.diff(stamps)) >= 0.45e9
    assert 0 <= time.time_ns() - stamps[-1] < 0.5e9
    assert 'stall of' in proc.output()
    start = len(diagnostics)
    sim = _latest_statuses(ros, diagnostics, 'simulation')['simulation']
    skipped = float(sim['values']['skipped_time_total_s'])
    assert 0.35 <= skipped < 5.0
    assert int(sim['values']['late_ticks_total']) >= 1
    assert float(sim['values']['worst_lag_total_s']) >= 0.45
    # Late ticks integrate every period they missed (catch-up): simulated plus skipped time
    # covers the clock time since the first sample the probe got (the node may have run
    # before), to the lateness of the last tick.
    header = diagnostics[start:][-1].header
    elapsed = (header.stamp.sec * NS + header.stamp.nanosec - stamps[0]) * 1e-9
    total = float(sim['values']['simulated_time_s']) + skipped
    assert total >= elapsed - 0.15, (total, elapsed)


def test_invalid_updates_are_refused_with_the_reason(ros):
    node = _node(ros)
    name = node.get_name()
    out = ros.set_parameter(name, 'command_timeout', -1.0)
    assert out.startswith('Setting parameter failed') and 'command_timeout' in out
    out = ros.set_parameter(name, 'compression.valve.k1_pos', 0.06)
    assert out.startswith('Setting parameter failed') and 'read-only' in out
    out = ros.set_parameter(name, 'command_timeout', 1)   # an integer for a double
    assert out.startswith('Setting parameter failed')
    assert node.get_parameter('command_timeout').value == 0.1
    assert node.get_parameter('compression.valve.k1_pos').value == 0.052
    assert node._timeout_ns == 100_000_000
    out = ros.set_parameter(name, 'command_timeout', 0.5)
    assert out == 'Set parameter successful'
    assert node.get_parameter('command_timeout').value == 0.5
    assert node._timeout_ns == 500_000_000


def test_invalid_bench_file_names_the_parameter(processes, tmp_path):
    bad = tmp_path / 'bench.yaml'
    bad.write_text(BENCH.read_text().replace('rod: 0.03', 'rod: 0.06', 1))
    proc = processes(['plant_sim', *ros_args(bad, YAML)])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'FATAL' in out and 'compression.cylinder.rod' in out, out
    assert 'Traceback' not in out
