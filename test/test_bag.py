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

"""Tests of the message builders, the bag writer/reader and the run outputs (no ROS needed)."""

import argparse
import array
import json
import math
from pathlib import Path
import shutil

import hydroservo_ros
from hydroservo_ros import messages, topics
from hydroservo_ros.experiment import bag as bagmod
from hydroservo_ros.experiment.bag import BagError, lost_in_transport, read_bag, write_bag
from hydroservo_ros.experiment.outputs import (add_report_arguments, default_report_dir,
                                               report, run_report, write_outputs)
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

TS = get_typestore(Stores.ROS2_JAZZY)
TYPES = messages.MessageTypes.from_typestore(TS)
DT = 1e-3
AXES = ('compression', 'traction')


def make_record(duration=2.5, dt=DT, axes=AXES, nan_reference_samples=0):
    """Build a synthetic two-axis record with distinct, known values on every channel."""
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    recs = {}
    for i, name in enumerate(axes):
        ref = 0.2 + 0.01 * (i + 1) * np.sin(2 * np.pi * t)
        ref_v = 0.02 * np.pi * (i + 1) * np.cos(2 * np.pi * t)
        ref[:nan_reference_samples] = np.nan
        ref_v[:nan_reference_samples] = np.nan
        pos = 0.2 + 0.01 * (i + 1) * np.sin(2 * np.pi * (t - 0.01))
        meas = np.column_stack([pos, 5.0e6 + 1e3 * t + i, 4.0e6 - 1e3 * t - i,
                                1.5e7 + 10.0 * t, 100.0 * (i + 1) * np.cos(t)])
        state = np.column_stack([pos, np.zeros(n), meas[:, 1], meas[:, 2]])
        fault = np.zeros(n, dtype=bool)
        if i == 1:
            fault[1500:1510] = True  # during the second [1, 2) s
        recs[name] = AxisRecord(name=name, controller=f'ctrl_{name}', t=t, state=state,
                                measurement=meas, reference_position=ref,
                                reference_velocity=ref_v, command=np.sin(30.0 * t + i),
                                fault=fault)
    config = {'profile': {'kind': 'sine', 'amplitude': 0.01},
              'bench': {'compression': {'valve': {'deadzone_pos': 0.23,
                                                  'deadzone_neg': -0.25}}},
              'tuple_value': (1, 2), 'numpy_value': np.float64(0.5)}
    return RunRecord(axes=recs, control_period=dt, config=config)


def read_all(path):
    """Messages of a bag by topic as (connection, bag timestamp, message) lists."""
    out = {}
    with AnyReader([Path(path)], default_typestore=TS) as reader:
        conns = {c.topic: c for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append(
                (stamp, reader.deserialize(raw, conn.msgtype)))
    return conns, out


# -- message builders ------------------------------------------------------------------------
def test_stamp_rounding():
    assert messages.stamp_to_sec_nanosec(0.1 + 0.2) == (0, 300_000_000)
    assert messages.stamp_to_sec_nanosec(2.9999999996) == (3, 0)
    assert messages.stamp_to_sec_nanosec(1.0000000004) == (1, 0)
    assert messages.stamp_to_sec_nanosec(12.345678901) == (12, 345_678_901)
    assert messages.stamp_to_sec_nanosec(-0.25) == (-1, 750_000_000)
    assert messages.stamp_to_sec_nanosec((3, 1_500_000_000)) == (4, 500_000_000)
    assert messages.stamp_to_ns(19.999) == 19_999_000_000


def roundtrip(msg):
    name = msg.__msgtype__
    return TS.deserialize_cdr(TS.serialize_cdr(msg, name), name)


def test_builders_with_rosbags_types():
    js = roundtrip(TYPES.joint_state(1.5, ['compression'], [0.25], [0.5], frame_id='f'))
    stamp, names, pos, vel = messages.read_joint_state(js)
    assert (stamp, names, js.header.frame_id) == (1.5, ['compression'], 'f')
    assert_array_equal(pos, [0.25])
    assert_array_equal(vel, [0.5])
    assert js.effort.size == 0 and js.position.dtype == np.float64
    assert TYPES.joint_state(0.0, ['a'], [1.0]).velocity.size == 0

    fp = roundtrip(TYPES.fluid_pressure(2.25, 1.2e7, 'pump', variance=4.0))
    assert messages.read_fluid_pressure(fp) == (2.25, 1.2e7)
    assert (fp.variance, fp.header.frame_id) == (4.0, 'pump')

    w = roundtrip(TYPES.wrench_stamped(3.0, -1234.5, 'cell'))
    assert messages.read_wrench_force_z(w) == (3.0, -1234.5)
    assert (w.wrench.force.x, w.wrench.torque.z) == (0.0, 0.0)

    assert messages.read_float64(roundtrip(TYPES.float64(-0.75))) == -0.75
    assert messages.read_string(roundtrip(TYPES.string('a: 1\n'))) == 'a: 1\n'

    cmd = roundtrip(TYPES.valve_command((7, 5), 'traction', -0.5))
    assert (cmd.name, cmd.position.size, cmd.velocity.size) == (['traction'], 0, 0)
    assert messages.read_valve_command(cmd, 'traction') == (7_000_000_005, -0.5)
    assert messages.read_valve_command(TYPES.float64(0.25)) == (0, 0.25)   # older bags
    empty = TYPES.joint_state(1.0, ['traction'], None)
    assert np.isnan(messages.read_valve_command(empty, 'traction')[1])

    statuses = [messages.DiagnosticStatusData(messages.OK, 'n1', 'OK', 'hw1', {'k': 'v'}),
                messages.DiagnosticStatusData(messages.ERROR, 'n2', 'bad', 'hw2')]
    diag = roundtrip(TYPES.diagnostic_array(4.0, statuses))
    assert diag.status[1].level == TS.types[messages.DIAGNOSTIC_STATUS].ERROR == 2
    assert messages.read_diagnostic_array(diag) == (4.0, statuses)


@pytest.mark.parametrize('stamp, received, expected', [
    (900, 1000, (900, '')),                        # answers an older sample: ages from it
    (1000, 1000, (1000, '')),
    (1050, 1000, (1050, '')),                      # ahead by no more than the tolerance
    (1051, 1000, (None, messages.AHEAD)),          # answers no sample of this clock
    (0, 1000, (1000, messages.UNSTAMPED)),         # hand-made: from its receipt
])
def test_command_time(stamp, received, expected):
    assert messages.command_time_ns(stamp, received, 50) == expected


def test_builders_with_the_real_ros_messages():
    """The builders make valid rosidl_generator_py messages (real ROS, as the nodes use)."""
    from sensor_msgs.msg import JointState
    types = messages.MessageTypes.from_ros()
    assert types.get(topics.JOINT_STATE) is JointState
    # numpy scalars and arrays in, the generated setters' own checks pass (np.int64 is no int)
    js = types.joint_state(np.float64(1.25), ('compression',), np.array([0.5]), [0.1])
    assert isinstance(js, JointState)
    assert isinstance(js.position, array.array) and type(js.header.stamp.sec) is int
    assert messages.read_joint_state(js)[0] == 1.25
    assert_array_equal(messages.read_joint_state(js)[3], [0.1])
    assert messages.read_fluid_pressure(types.fluid_pressure(0.5, np.float32(2.0), 'x')) \
        == (0.5, 2.0)
    assert messages.read_wrench_force_z(types.wrench_stamped(0.5, 3, 'c')) == (0.5, 3.0)
    assert messages.read_float64(types.float64(1)) == 1.0
    assert messages.read_string(types.string('t')) == 't'
    diag = types.diagnostic_array(2.0, [messages.DiagnosticStatusData(
        messages.ERROR, 'n', 'controller fault', 'hw', {'a': 'b'})])
    assert diag.status[0].level == b'\x02'
    _, statuses = messages.read_diagnostic_array(diag)
    assert statuses[0].level == messages.ERROR and statuses[0].values == {'a': 'b'}


def test_from_ros_names_a_missing_message_package():
    with pytest.raises(ImportError):
        messages.MessageTypes.from_ros().get('no_such_msgs/msg/JointState')


@pytest.mark.parametrize('frame_id', ['', 'a', 'ab', 'abc', 'abcd', 'compression/rod_chamber'])
def test_vectorised_cdr_matches_rosbags(frame_id):
    rng = np.random.default_rng(len(frame_id))
    n = 7
    t_ns = rng.integers(0, 10**12, n)
    sec, nanosec = bagmod._split_ns(t_ns)
    vals = rng.normal(size=(n, 3))

    def st(k):
        return int(sec[k]), int(nanosec[k])
    cases = [
        (bagmod._joint_state_template(TS, TYPES, ['axis_x'], frame_id, True),
         {'position': vals[:, 0], 'velocity': vals[:, 1]},
         lambda k: TYPES.joint_state(st(k), ['axis_x'], [vals[k, 0]], [vals[k, 1]], frame_id)),
        (bagmod._fluid_pressure_template(TS, TYPES, frame_id),
         {'pressure': vals[:, 0], 'variance': vals[:, 1]},
         lambda k: TYPES.fluid_pressure(st(k), vals[k, 0], frame_id, vals[k, 1])),
        (bagmod._wrench_template(TS, TYPES, frame_id),
         {'fx': np.zeros(n), 'fy': np.zeros(n), 'fz': vals[:, 2], 'tx': np.zeros(n),
          'ty': np.zeros(n), 'tz': np.zeros(n)},
         lambda k: TYPES.wrench_stamped(st(k), vals[k, 2], frame_id)),
    ]
    for template, cols, make in cases:
        data = template.serialize({'sec': sec, 'nanosec': nanosec, **cols})
        for k in range(n):
            assert data[k] == TS.serialize_cdr(make(k), template.msgtype)
        decoded = template.deserialize(data)
        assert_array_equal(decoded['sec'], sec)
        for key, col in cols.items():
            assert_array_equal(decoded[key], col)
    command = bagmod._command_template(TS, TYPES, ['traction'], '')
    data = command.serialize({'sec': sec, 'nanosec': nanosec, 'effort': vals[:, 0]})
    for k in range(n):
        assert data[k] == TS.serialize_cdr(TYPES.valve_command(st(k), 'traction', vals[k, 0]),
                                           topics.VALVE_COMMAND)
    assert_array_equal(command.deserialize(data)['effort'], vals[:, 0])
    f64 = bagmod._float64_template(TS, TYPES)
    assert f64.serialize({'data': vals[:, 0]}) == [
        TS.serialize_cdr(TYPES.float64(v), topics.FLOAT64) for v in vals[:, 0]]


# -- write_bag -------------------------------------------------------------------------------
def test_write_bag_topics_counts_values_qos(tmp_path):
    rec = make_record()
    n = rec.axes['compression'].t.size
    path = write_bag(rec, tmp_path / 'run')
    assert (path / 'metadata.yaml').exists() and (path / 'run.mcap').exists()
    conns, msgs = read_all(path)

    expected = topics.all_topics(AXES)
    assert {t: c.msgtype for t, c in conns.items()} == expected
    for topic in expected:
        count = {topics.DIAGNOSTICS: 3, topics.CONFIG: 1}.get(topic, n)
        assert len(msgs[topic]) == count, topic
        assert conns[topic].msgcount == count

    for topic in [*topics.sensor_topics(AXES), *map(topics.reference, AXES),
                  *map(topics.valve_cmd, AXES)]:
        (qos,) = conns[topic].ext.offered_qos_profiles
        assert qos.reliability == QosReliability.BEST_EFFORT and qos.depth == 5, topic
    (qos,) = conns[topics.DIAGNOSTICS].ext.offered_qos_profiles
    assert qos.reliability == QosReliability.RELIABLE and qos.depth == 10
    (qos,) = conns[topics.CONFIG].ext.offered_qos_profiles
    assert qos.durability == QosDurability.TRANSIENT_LOCAL
    assert qos.reliability == QosReliability.RELIABLE

    t_ns = [round(k * DT * 1e9) for k in range(n)]
    for axis in AXES:
        a = rec.axes[axis]
        pos = msgs[topics.position(axis)]
        assert [s for s, _ in pos] == t_ns  # bag time = simulated time, from 0
        assert [messages.read_stamp_ns(m) for _, m in pos] == t_ns
        assert_array_equal([m.position[0] for _, m in pos], a.measurement[:, 0])
        assert pos[0][1].name == [axis] and pos[0][1].velocity.size == 0
        for topic, col in ((topics.pressure_bottom(axis), 1), (topics.pressure_rod(axis), 2)):
            assert_array_equal([m.fluid_pressure for _, m in msgs[topic]], a.measurement[:, col])
        assert msgs[topics.pressure_bottom(axis)][0][1].header.frame_id == \
            f'{axis}/bottom_chamber'
        assert_array_equal([m.wrench.force.z for _, m in msgs[topics.load_cell(axis)]],
                           a.measurement[:, 4])
        ref = msgs[topics.reference(axis)]
        assert_array_equal([m.position[0] for _, m in ref], a.reference_position)
        assert_array_equal([m.velocity[0] for _, m in ref], a.reference_velocity)
        cmd = msgs[topics.valve_cmd(axis)]
        assert_array_equal([m.effort[0] for _, m in cmd], a.command)
        assert [messages.read_stamp_ns(m) for _, m in cmd] == t_ns  # the sample it answers
        assert [s for s, _ in cmd] == t_ns
        assert cmd[0][1].name == [axis] and cmd[0][1].position.size == 0
    assert_array_equal([m.fluid_pressure for _, m in msgs[topics.PUMP_PRESSURE]],
                       rec.axes['compression'].measurement[:, 3])

    diags = msgs[topics.DIAGNOSTICS]
    assert [s for s, _ in diags] == [999_000_000, 1_999_000_000, 2_499_000_000]
    levels = [[(st.hardware_id, st.level, st.message) for st in m.status] for _, m in diags]
    assert levels[0] == [('compression', 0, 'OK'), ('traction', 0, 'OK')]
    assert levels[1] == [('compression', 0, 'OK'), ('traction', 2, 'controller fault')]
    assert levels[2] == levels[0]
    assert {kv.key: kv.value for kv in diags[1][1].status[1].values} == {
        'controller': 'ctrl_traction', 'fault_samples': '10'}

    ((stamp, cfg),) = msgs[topics.CONFIG]
    assert stamp == 0
    doc = yaml.safe_load(cfg.data)
    assert doc['hydroservo_ros_version'] == hydroservo_ros.__version__
    assert doc['control_period'] == DT
    assert doc['config']['profile'] == {'kind': 'sine', 'amplitude': 0.01}
    assert doc['config']['tuple_value'] == [1, 2] and doc['config']['numpy_value'] == 0.5
    assert doc['controllers'] == {'compression': 'ctrl_compression',
                                  'traction': 'ctrl_traction'}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip(tmp_path, storage):
    rec = make_record(nan_reference_samples=5)
    path = write_bag(rec, tmp_path / 'run', storage=storage)
    assert (path / f'run.{"mcap" if storage == "mcap" else "db3"}').exists()
    back = read_bag(path)
    assert lost_in_transport(path) is None   # only the recorder node's bags count losses
    assert list(back.axes) == list(AXES)
    assert back.control_period == DT
    assert back.config['profile'] == rec.config['profile']
    assert back.config['tuple_value'] == [1, 2]
    for axis in AXES:
        a, b = rec.axes[axis], back.axes[axis]
        assert b.name == axis and b.controller == a.controller
        assert_allclose(b.t, a.t, rtol=0, atol=1e-12)
        assert_array_equal(b.measurement, a.measurement)
        assert_array_equal(b.command, a.command)
        assert_array_equal(b.reference_position, a.reference_position)  # NaN == NaN here
        assert_array_equal(b.reference_velocity, a.reference_velocity)
        assert np.isnan(b.reference_position[:5]).all()
        assert_array_equal(b.state[:, 0], a.measurement[:, 0])
        assert np.isnan(b.state[:, 1:]).all()
        assert not b.fault.any() and b.fault.shape == a.fault.shape


def test_write_bag_refuses_existing_path_and_bad_input(tmp_path):
    rec = make_record(duration=0.01)
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        write_bag(rec, tmp_path / 'exists')
    with pytest.raises(ValueError, match='storage'):
        write_bag(rec, tmp_path / 'x', storage='rosbag1')
    with pytest.raises(ValueError, match='no axes'):
        write_bag(RunRecord(axes={}, control_period=DT), tmp_path / 'y')
    assert not (tmp_path / 'x').exists() and not (tmp_path / 'y').exists()


def test_write_time_20s_two_axes(tmp_path):
    import time
    rec = make_record(duration=20.0)
    start = time.perf_counter()
    write_bag(rec, tmp_path / 'big')
    elapsed = time.perf_counter() - start
    print(f'write_bag 20 s x 2 axes at 1 kHz: {elapsed:.2f} s')
    assert elapsed < 10.0


# -- read_bag errors -------------------------------------------------------------------------
@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    return write_bag(make_record(duration=0.5), tmp_path_factory.mktemp('good') / 'run')


def test_read_missing_path(tmp_path):
    with pytest.raises(BagError, match='does not exist') as info:
        read_bag(tmp_path / 'nope')
    assert str(tmp_path / 'nope') in str(info.value)


def test_read_directory_that_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='no metadata.yaml'):
        read_bag(tmp_path)
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='notes.txt'):
        read_bag(tmp_path / 'notes.txt')


def test_read_truncated_and_corrupt_mcap(tmp_path, good_bag):
    for name, damage in (('truncated', lambda b: b[:len(b) // 2]),
                         ('garbage', lambda b: b'\x00garbage' * 100)):
        copy = tmp_path / name
        shutil.copytree(good_bag, copy)
        (copy / 'run.mcap').write_bytes(damage((good_bag / 'run.mcap').read_bytes()))
        with pytest.raises(BagError, match='cannot open bag') as info:
            read_bag(copy)
        assert str(copy) in str(info.value)
    with pytest.raises(BagError, match='mcap recover'):
        read_bag(tmp_path / 'truncated' / 'run.mcap')


def test_read_metadata_missing_hints_at_storage_file(tmp_path, good_bag):
    copy = tmp_path / 'nometa'
    shutil.copytree(good_bag, copy)
    (copy / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='run.mcap'):
        read_bag(copy)
    assert list(read_bag(copy / 'run.mcap').axes) == list(AXES)  # the file itself reads


def test_read_bag_without_position_topic(tmp_path):
    path = tmp_path / 'pump_only'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.PUMP_PRESSURE, topics.FLUID_PRESSURE, typestore=TS)
        writer.write(conn, 0, TS.serialize_cdr(TYPES.fluid_pressure(0.0, 1e7, 'pump'),
                                               topics.FLUID_PRESSURE))
    with pytest.raises(BagError, match=r'no /<axis>/position topic.*/pump/pressure'):
        read_bag(path)


def test_read_bag_with_wrong_position_type(tmp_path):
    path = tmp_path / 'wrong'
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/compression/position', topics.FLOAT64, typestore=TS)
        writer.write(conn, 0, TS.serialize_cdr(TYPES.float64(0.1), topics.FLOAT64))
    with pytest.raises(BagError, match='/compression/position has type std_msgs/msg/Float64'):
        read_bag(path)


# -- bags recorded on the rig ------------------------------------------------------------------
EPOCH_NS = 1_733_000_000_123_456_789


def write_rig_bag(path, two_joints=False):
    """Write a bag shaped like `ros2 bag record`: only position (1 kHz) and valve_cmd (250 Hz).

    Stamps are wall-clock times; positions are received 0.1 ms after their header stamps;
    the commands (no header) arrive every 4 ms from 2.3 ms after the first position on.
    """
    pos_t = EPOCH_NS + np.arange(1000) * 1_000_000
    cmd_t = EPOCH_NS + 2_300_000 + np.arange(250) * 4_000_000
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        pconn = writer.add_connection('/compression/position', topics.JOINT_STATE,
                                      typestore=TS,
                                      offered_qos_profiles=[bagmod.sensor_qos()])
        cconn = writer.add_connection('/compression/valve_cmd', topics.FLOAT64, typestore=TS)
        events = [(int(s), 0, k) for k, s in enumerate(pos_t)]
        events += [(int(s), 1, k) for k, s in enumerate(cmd_t)]
        for stamp, kind, k in sorted(events):
            if kind == 0:
                names, values = ['compression'], [0.1 + 1e-5 * k]
                if two_joints:
                    names, values = ['traction', 'compression'], [9.0, 0.1 + 1e-5 * k]
                msg = TYPES.joint_state((stamp // 10**9, stamp % 10**9), names, values,
                                        frame_id='base' if k % 2 else '')
                writer.write(pconn, stamp + 100_000,
                             TS.serialize_cdr(msg, topics.JOINT_STATE))
            else:
                writer.write(cconn, stamp, TS.serialize_cdr(TYPES.float64(0.01 * k),
                                                            topics.FLOAT64))
    return pos_t, cmd_t


def test_read_stamped_commands_at_the_sample_they_answer(tmp_path):
    """A command is placed at its stamp, however late it was received (and by receipt order)."""
    pos_t = EPOCH_NS + np.arange(200) * 1_000_000
    with Writer(tmp_path / 'rig', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        pconn = writer.add_connection('/compression/position', topics.JOINT_STATE,
                                      typestore=TS)
        cconn = writer.add_connection('/compression/valve_cmd', topics.VALVE_COMMAND,
                                      typestore=TS)
        late = [7_300_000 if k % 50 == 10 else 300_000 for k in range(200)]
        events = [(int(s), 0, k) for k, s in enumerate(pos_t)]
        events += [(int(s) + late[k], 1, k) for k, s in enumerate(pos_t) if k % 2 == 0]
        for stamp, kind, k in sorted(events):
            st = (int(pos_t[k]) // 10**9, int(pos_t[k]) % 10**9)
            if kind == 0:
                writer.write(pconn, stamp, TS.serialize_cdr(
                    TYPES.joint_state(st, ['compression'], [0.1]), topics.JOINT_STATE))
            else:
                msg = TYPES.valve_command(st, 'compression', 1e-3 * k)
                writer.write(cconn, stamp, TS.serialize_cdr(msg, topics.VALVE_COMMAND))
    a = read_bag(tmp_path / 'rig').axes['compression']
    k = np.arange(200)
    assert_allclose(a.command, 1e-3 * (k - k % 2))     # row k: the command answering k


def test_a_sample_published_twice_is_one_row(tmp_path):
    """plant_sim in lockstep publishes a sample again when its answer is late."""
    with Writer(tmp_path / 'again', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/compression/position', topics.JOINT_STATE, typestore=TS)
        for k, stamp in enumerate((0, 1, 1, 2, 3, 3, 3)):
            msg = TYPES.joint_state((0, stamp * 1_000_000), ['compression'], [0.1 + 0.01 * k])
            writer.write(conn, k, TS.serialize_cdr(msg, topics.JOINT_STATE))
    a = read_bag(tmp_path / 'again').axes['compression']
    assert_allclose(a.t, [0.0, 1e-3, 2e-3, 3e-3])
    assert_allclose(a.position, [0.10, 0.12, 0.13, 0.16])       # the last of each stamp


def test_read_bag_refuses_two_types_on_the_command_topic(tmp_path):
    with Writer(tmp_path / 'mixed', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        pconn = writer.add_connection('/compression/position', topics.JOINT_STATE,
                                      typestore=TS)
        writer.write(pconn, 1, TS.serialize_cdr(TYPES.joint_state(0.0, ['compression'], [0.1]),
                                                topics.JOINT_STATE))
        for msgtype, msg in ((topics.FLOAT64, TYPES.float64(0.1)),
                             (topics.VALVE_COMMAND, TYPES.valve_command(0.0, 'compression', 0))):
            conn = writer.add_connection('/compression/valve_cmd', msgtype, typestore=TS)
            writer.write(conn, 2, TS.serialize_cdr(msg, msgtype))
    with pytest.raises(BagError, match='/compression/valve_cmd has type '
                       'sensor_msgs/msg/JointState, std_msgs/msg/Float64'):
        read_bag(tmp_path / 'mixed')


@pytest.mark.parametrize('two_joints', [False, True])
def test_read_rig_bag(tmp_path, two_joints):
    pos_t, cmd_t = write_rig_bag(tmp_path / 'rig', two_joints)
    rec = read_bag(tmp_path / 'rig')
    assert list(rec.axes) == ['compression'] and rec.config == {}
    a = rec.axes['compression']
    assert a.controller == 'unknown'
    assert_allclose(a.t, (pos_t - pos_t[0]) * 1e-9, atol=1e-12)  # relative: wall clock
    assert_allclose(rec.control_period, 1e-3)
    assert_allclose(a.position, 0.1 + 1e-5 * np.arange(1000))
    # zero-order hold: command k computed at 2.3 ms + 4 ms k holds from there on; 0 before.
    k = np.arange(1000)
    held = np.floor((k - 2.3) / 4.0)
    expected = np.where(held >= 0, 0.01 * held, 0.0)
    assert_allclose(a.command, expected)
    assert np.isnan(a.reference_position).all() and np.isnan(a.measurement[:, 1:]).all()
    assert np.isnan(a.state[:, 1:]).all() and not a.fault.any()
    absolute = read_bag(tmp_path / 'rig', relative_time=False)
    assert_allclose(absolute.axes['compression'].t[0], pos_t[0] * 1e-9)


def test_read_unstamped_positions_use_bag_time(tmp_path):
    path = tmp_path / 'unstamped'
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/traction/position', topics.JOINT_STATE, typestore=TS)
        for k in range(10):
            writer.write(conn, EPOCH_NS + k * 2_000_000, TS.serialize_cdr(
                TYPES.joint_state(0.0, ['traction'], [0.01 * k]), topics.JOINT_STATE))
    rec = read_bag(path)
    assert_allclose(rec.axes['traction'].t, np.arange(10) * 2e-3, atol=1e-12)
    assert_allclose(rec.control_period, 2e-3)
    assert_array_equal(rec.axes['traction'].command, np.zeros(10))


def test_report_on_rig_bag(tmp_path, capsys):
    write_rig_bag(tmp_path / 'rig')
    metrics = report(tmp_path / 'rig')
    out = tmp_path / 'rig_report'
    assert (out / 'run.png').stat().st_size > 10_000
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['metrics'] == json.loads(json.dumps(metrics, allow_nan=True).replace(
        'NaN', 'null'))
    m = doc['metrics']['compression']
    assert m['rms_error_m'] is None and m['overshoot_percent'] is None  # no reference
    assert m['chattering_tv_per_s'] > 0.0
    assert doc['metadata']['controllers'] == {'compression': 'unknown'}

    parser = argparse.ArgumentParser()
    add_report_arguments(parser)
    args = parser.parse_args([str(tmp_path / 'rig'), '--out', str(tmp_path / 'r2'),
                              '--t-start', '0.5'])
    assert run_report(args) == 0
    printed = capsys.readouterr().out
    assert 'compression' in printed and 'TV(u)' in printed
    doc = json.loads((tmp_path / 'r2' / 'metrics.json').read_text())
    assert doc['metrics']['compression']['t_start_s'] == 0.5
    assert run_report(parser.parse_args([str(tmp_path / 'missing')])) == 2
    assert 'missing' in capsys.readouterr().err


def test_report_of_a_bag_file_goes_beside_the_bag_directory(tmp_path):
    write_rig_bag(tmp_path / 'rig')
    (storage,) = [p for p in (tmp_path / 'rig').iterdir() if p.name != 'metadata.yaml']
    assert default_report_dir(storage) == tmp_path / 'rig_report'
    assert default_report_dir(tmp_path / 'rig') == tmp_path / 'rig_report'
    loose = tmp_path / 'loose.mcap'
    loose.write_bytes(b'')
    assert default_report_dir(loose) == tmp_path / 'loose_report'


@pytest.mark.slow
def test_write_outputs(tmp_path):
    rec = make_record()
    paths = write_outputs(rec, tmp_path / 'out', storage='sqlite3', t_start=0.5)
    assert paths == {'bag': tmp_path / 'out' / 'bag', 'metrics': tmp_path / 'out' /
                     'metrics.json', 'figure': tmp_path / 'out' / 'run.png'}
    doc = json.loads(paths['metrics'].read_text())
    assert doc['metadata'] == {
        'hydroservo_ros_version': hydroservo_ros.__version__, 'control_period_s': DT,
        'duration_s': pytest.approx(2.499, abs=1e-12),
        'controllers': {'compression': 'ctrl_compression', 'traction': 'ctrl_traction'},
        't_start_s': 0.5}
    assert set(doc['metrics']) == set(AXES)
    assert doc['metrics']['compression']['overshoot_percent'] is None  # sine: not a step
    assert math.isclose(doc['metrics']['compression']['t_start_s'], 0.5)
    # the report of the written bag gives the same metrics
    again = report(paths['bag'], tmp_path / 'rep', t_start=0.5)
    for axis in AXES:
        for key, value in doc['metrics'][axis].items():
            if value is None:
                assert math.isnan(again[axis][key])
            else:
                assert_allclose(again[axis][key], value, rtol=1e-12, atol=1e-15)
    with pytest.raises(BagError):
        write_outputs(rec, tmp_path / 'out')


def test_config_messages_of_several_nodes_are_merged(tmp_path):
    """A `ros2 bag record` bag holds one /hydroservo/config per node: all sections are kept."""
    path = tmp_path / 'graph'
    texts = [
        yaml.safe_dump({'hydroservo_ros_version': '0.1.0', 'node': '/plant_sim',
                        'config': {'/plant_sim': {'command_timeout': 0.1}}}),
        yaml.safe_dump({'hydroservo_ros_version': '0.1.0', 'node': '/smc_controller',
                        'control_period': 0.001, 'controllers': {'compression': 'smc'},
                        'config': {'/smc_controller': {'kp': 4.5}}}),
    ]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        pconn = writer.add_connection('/compression/position', topics.JOINT_STATE,
                                      typestore=TS)
        cconn = writer.add_connection(topics.CONFIG, topics.STRING, typestore=TS)
        for k, text in enumerate(texts):
            writer.write(cconn, k, TS.serialize_cdr(TYPES.string(text), topics.STRING))
        for k in range(20):
            msg = TYPES.joint_state((0, k * 1_000_000), ['compression'], [0.2])
            writer.write(pconn, k * 1_000_000, TS.serialize_cdr(msg, topics.JOINT_STATE))
    record = bagmod.read_bag(path)
    assert record.config == {'/plant_sim': {'command_timeout': 0.1},
                             '/smc_controller': {'kp': 4.5}}
    assert record.axes['compression'].controller == 'smc'
    assert record.control_period == 0.001
