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

"""reference node on real rclpy: parameters, topics, profiles, runtime switching, shutdown.

Parameters and topics are checked on the node in the test's process; what the node publishes
over time, on the console script (its 1 kHz timer in a process of its own, as on the bench).
The profile time origin t0 is read from the node's /diagnostics (``profile_time_s`` at the
message's stamp, to the millisecond), so the published samples are compared with the core's
``profiles.evaluate`` at (stamp - t0) to the position change of 1.5 ms.
"""

import dataclasses
import signal
import time

from hydroservo_ros import topics
from hydroservo_ros.experiment.profiles import evaluate, ProfileParams
from hydroservo_ros.nodes.options import REFERENCE_READ_ONLY, ReferenceNodeParams
from hydroservo_ros.params import from_mapping, read_ros_params
from node_checks import (check_defaults_match_yaml, check_endpoints, check_parameters,
                         collect_diagnostics, CONFIG, diagnostics_levels, joint_state,
                         ros_args)
import numpy as np
import pytest
from requires import requires

pytestmark = requires('rclpy')


YAML = CONFIG / 'reference.yaml'
AXIS = 'compression'
STROKE = 0.4
NS = 1_000_000_000
#: Largest position change of the shipped sine over 1.5 ms (amplitude 2 pi f * 1.5 ms) [m],
#: with a margin: the tolerance of a sample against the profile at a t0 known to 1 ms.
ATOL = 2e-4


def _profile(**changes):
    profile = from_mapping(ProfileParams, read_ros_params(YAML, 'reference').get('profile', {}))
    return dataclasses.replace(profile, **changes)


def _stamp(msg):
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _references(ros, axis=AXIS):
    from sensor_msgs.msg import JointState
    return ros.collect(topics.reference(axis), JointState)


def _samples(msgs, after_ns=0):
    """Return (stamps [ns], positions, velocities) of the references stamped after_ns on."""
    rows = sorted((_stamp(m), m.position[0], m.velocity[0]) for m in msgs)
    rows = [r for r in rows if r[0] >= after_ns]
    return (np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows]))


def _process(ros, processes, *files, period=0.2):
    """Start the console script; wait until its references reach the probe; diagnostics fast.

    Also waits until the probe's position writer matched the node's reader (a best-effort
    message before that is lost).
    """
    from sensor_msgs.msg import JointState
    references = _references(ros)
    diagnostics = collect_diagnostics(ros)
    proc = processes(['reference', *ros_args(*(files or (YAML,)))])
    assert ros.spin_until(lambda: len(references) > 0, timeout=30.0), proc.output()
    writer = ros.publisher(topics.position(AXIS), JointState)
    assert ros.spin_until(lambda: writer.get_subscription_count() >= 1, timeout=30.0)
    assert ros.set_parameter('reference', 'diagnostics_period', period) == \
        'Set parameter successful'
    return proc, references, diagnostics


def _plant_runs(ros):
    """Publish one /<axis>/position sample, as the plant does: the profile time starts."""
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2))


def _statuses(diagnostics):
    return [(array.header, s) for array in diagnostics
            for s in diagnostics_levels([array]) if s['name'].endswith(f': {AXIS}')]


def _t0_ns(ros, diagnostics, timeout=10.0):
    """Return the profile time origin [ns] from the first status with profile time > 0."""
    def started():
        return [(h, s) for h, s in _statuses(diagnostics)
                if float(s['values']['profile_time_s']) > 0.0]
    assert ros.spin_until(lambda: bool(started()), timeout), 'the profile time never started'
    header, status = started()[0]
    stamp_ns = header.stamp.sec * NS + header.stamp.nanosec
    return stamp_ns - int(round(float(status['values']['profile_time_s']) * 1e3)) * 1_000_000


def test_parameters_and_defaults_match_yaml(ros):
    from hydroservo_ros.nodes.reference import ReferenceNode
    node = ros.start(ReferenceNode, YAML)
    check_parameters(node, [ReferenceNodeParams], [(YAML, 'reference')], REFERENCE_READ_ONLY)
    check_defaults_match_yaml(ReferenceNodeParams, YAML, 'reference')
    assert node.stroke == STROKE   # from the shipped bench.yaml (bench_file empty)


def test_topics_types_and_qos_match_the_table(ros):
    from hydroservo_ros.nodes.reference import ReferenceNode
    node = ros.start(ReferenceNode, YAML, axis='traction')
    check_endpoints(ros, node,
                    publishes={topics.reference('traction'), topics.DIAGNOSTICS,
                               topics.CONFIG},
                    subscribes={topics.position('traction')})


def test_position_subscription_only_while_the_node_needs_it(ros):
    # Real time: the positions start the profile, then only the excite guard needs them.
    from hydroservo_ros.nodes.reference import ReferenceNode
    node = ros.start(ReferenceNode, YAML, rate=200.0)
    refs = _references(ros)

    def subscribed():
        return topics.position(AXIS) in {s.topic_name for s in node.subscriptions}
    assert subscribed()
    ros.wait_for_subscribers(topics.position(AXIS))
    ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2))
    assert ros.spin_until(lambda: not subscribed(), timeout=10.0)
    assert ros.wait_for_log('profile time starts', timeout=10.0)
    n = len(refs)
    assert ros.spin_until(lambda: len(refs) > n + 20, timeout=10.0)   # still publishing
    assert ros.set_parameter('/reference', 'profile.kind', 'excite') == \
        'Set parameter successful'
    assert subscribed()
    assert ros.set_parameter('/reference', 'profile.kind', 'sine') == \
        'Set parameter successful'
    assert ros.spin_until(lambda: not subscribed(), timeout=10.0)


@pytest.mark.slow
def test_profile_time_starts_with_the_first_position_then_follows_the_profile(ros, processes):
    proc, references, diagnostics = _process(ros, processes)
    ros.spin_for(1.5)
    _, pos, vel = _samples(references)
    assert (pos == 0.2).all() and (vel == 0.0).all()   # the profile at t = 0, held
    assert all(s['values']['profile_time_s'] == '0.000' for _, s in _statuses(diagnostics))
    _plant_runs(ros)
    assert proc.wait_for_output('profile time starts', timeout=10.0)
    t0 = _t0_ns(ros, diagnostics)
    ros.spin_for(2.5)
    stamps, pos, vel = _samples(references, after_ns=t0 + 2_000_000)
    tau = (stamps - t0) * 1e-9
    assert tau[-1] > 2.0   # into the sine (start delay 1 s)
    profile = _profile()
    want_pos, want_vel = evaluate(profile, tau, STROKE)
    np.testing.assert_allclose(pos, want_pos, atol=ATOL)
    # t0 is known to +-1 ms (the status gives the profile time in ms): the velocity, which
    # jumps from 0 to A omega where the sine starts, is compared away from that instant.
    away = np.abs(tau - profile.start_delay) > 2e-3
    np.testing.assert_allclose(vel[away], want_vel[away], atol=ATOL)
    assert pos.max() > 0.2 + 0.01
    # At most one sample per period of the 1 kHz timer.
    assert len(stamps) <= (stamps[-1] - stamps[0]) / 1e6 * 1.02 + 2
    assert diagnostics_levels(diagnostics)[-1]['level'] == 0


@pytest.mark.slow
def test_clamped_to_the_stroke(ros, processes):
    proc, references, diagnostics = _process(ros, processes)
    _plant_runs(ros)
    assert proc.wait_for_output('profile time starts', timeout=10.0)
    # (set at run time: the profile restarts from the change)
    out = ros.set_parameters('reference', {'profile.offset': 0.39, 'profile.start_delay': 0.0})
    assert out == ['Set parameter successful'] * 2
    after = time.time_ns()
    ros.spin_for(2.0)
    _, pos, vel = _samples(references, after_ns=after)
    assert pos.max() == STROKE and (vel[pos == STROKE] == 0.0).all()
    assert pos.min() >= 0.39 - 0.05 - 1e-12
    start = len(diagnostics)
    assert ros.spin_until(lambda: len(_statuses(diagnostics[start:])) > 0, timeout=5.0)
    _, status = _statuses(diagnostics[start:])[-1]
    assert status['level'] == 1 and status['message'] == 'clamped to the stroke'
    assert int(status['values']['clamped_samples']) > 0


@pytest.mark.slow
def test_profile_switch_at_run_time_restarts_it(ros, processes):
    proc, references, _ = _process(ros, processes)
    _plant_runs(ros)
    assert proc.wait_for_output('profile time starts', timeout=10.0)
    ros.spin_for(1.5)
    before = time.time_ns()
    assert ros.set_parameter('reference', 'profile.kind', 'step') == 'Set parameter successful'
    after = time.time_ns()
    ros.spin_for(1.6)
    stamps, pos, _ = _samples(references, after_ns=after)
    assert set(pos) == {0.2, 0.25}   # the step: offset, then offset + amplitude
    first_high = stamps[np.argmax(pos == 0.25)]
    assert not (pos[stamps > first_high] == 0.2).any()
    # The step comes start_delay (1 s) after the update, not after the first start (that
    # was 1.5 s earlier); the profile time restarts at the first timer tick after the update,
    # which a loaded machine delays (up to 0.25 s allowed).
    assert before + 0.99 * NS <= first_high <= after + 1.25 * NS
    assert 'profile now' in proc.output()


def test_lockstep_publishes_one_reference_per_position_sample_with_its_stamp(ros):
    """clock_mode lockstep: no timer; the profile at the sample's time since the first one."""
    from hydroservo_ros.nodes.reference import ReferenceNode
    from sensor_msgs.msg import JointState
    references = _references(ros)
    ros.start(ReferenceNode, YAML, clock_mode='lockstep')
    writer = ros.publisher(topics.position(AXIS), JointState)
    assert ros.spin_until(lambda: writer.get_subscription_count() >= 1, timeout=30.0)
    ros.spin_for(0.3)
    assert references == []                        # nothing without samples: no timer
    first = 5 * NS
    stamps = [first + k * 1_000_000 for k in range(0, 1500, 7)]
    for stamp in stamps:
        ros.publish(topics.position(AXIS), joint_state(AXIS, 0.2, None, stamp))
        assert ros.spin_until(lambda: references and _stamp(references[-1]) >= stamp, 10.0)
    ros.spin_for(0.1)
    got, pos, vel = _samples(references)
    # One each, stamped with its sample; from the second sample on, the next sample's
    # reference is sent ahead (its stamp: the last one plus the last interval).
    assert list(got) == stamps + [stamps[-1] + 7_000_000]
    assert [_stamp(m) for m in references[:3]] == [stamps[0], stamps[1], stamps[2]]
    tau = (np.array(list(got)) - first) / NS
    expected_pos, expected_vel = evaluate(_profile(), tau, STROKE)
    assert np.ptp(expected_pos) > 0.01              # the sine started after its delay
    np.testing.assert_allclose(pos, expected_pos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vel, expected_vel, rtol=0, atol=1e-15)


def test_invalid_updates_are_refused_with_the_reason(ros):
    from hydroservo_ros.nodes.reference import ReferenceNode
    node = ros.start(ReferenceNode, YAML)
    out = ros.set_parameter('reference', 'profile.kind', 'square')
    assert out.startswith('Setting parameter failed') and 'profile.kind' in out
    out = ros.set_parameter('reference', 'profile.frequency', -1.0)
    assert out.startswith('Setting parameter failed') and 'profile.frequency' in out
    out = ros.set_parameter('reference', 'rate', 0.0)
    assert out.startswith('Setting parameter failed') and 'rate' in out
    out = ros.set_parameter('reference', 'axis', 'traction')
    assert out.startswith('Setting parameter failed') and 'read-only' in out
    assert node.get_parameter('profile.kind').value == 'sine'
    assert node.get_parameter('profile.frequency').value == 0.2
    assert node.get_parameter('rate').value == 1000.0
    assert node.get_parameter('axis').value == AXIS
    assert node.param_groups.objects[0].profile.kind == 'sine'


def test_rate_update_reschedules_the_timer(ros):
    from hydroservo_ros.nodes.reference import ReferenceNode
    references = _references(ros)
    node = ros.start(ReferenceNode, YAML)
    assert ros.spin_until(lambda: len(references) > 0, timeout=10.0)
    assert ros.set_parameter('reference', 'rate', 500.0) == 'Set parameter successful'
    assert node._timer.timer_period_ns == 2_000_000
    after = time.time_ns()
    ros.spin_for(1.0)
    stamps, _, _ = _samples(references, after_ns=after)
    # A 500 Hz timer cannot give more than 500 samples a second (a loaded machine, fewer).
    assert 10 <= len(stamps) <= (stamps[-1] - stamps[0]) / 2e6 * 1.02 + 2


def test_unknown_parameter_in_the_file_is_an_error(processes, tmp_path):
    bad = tmp_path / 'reference.yaml'
    bad.write_text(YAML.read_text().replace('amplitude:', 'amplitde:'))
    proc = processes(['reference', *ros_args(bad)])
    assert proc.proc.wait(timeout=60) == 1
    out = proc.output()
    assert 'FATAL' in out and 'profile.amplitde' in out, out
    assert 'Traceback' not in out


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly(ros, processes, signum):
    proc, references, _ = _process(ros, processes)
    assert proc.stop(signum) == 0, proc.output()
    exited = time.time_ns()
    ros.spin_for(0.3)
    stamps, _, _ = _samples(references)
    assert stamps[-1] < exited   # nothing after the exit (the in-flight ones are older)
    assert 'Traceback' not in proc.output()
