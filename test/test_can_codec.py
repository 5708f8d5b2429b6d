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

"""Tests of the bench-bus codec: round trips, clipping, checksum, counter, DLC, mapping checks."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import can
import cantools
from hydroservo_ros.can.bridge import BridgeParams, load_bridge_params
from hydroservo_ros.can.codec import (crc8_sae_j1850, E2EParams, FrameCodec, FrameStatus,
                                      load_database, signal_range, SignalRef, sum_complement)
from hydroservo_ros.params import ParameterError
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
DBC = CONFIG / 'bench.dbc'


@pytest.fixture()
def codec() -> FrameCodec:
    return FrameCodec.from_file(DBC)


def data_signals(codec: FrameCodec):
    for msg in codec.db.messages:
        for sig in msg.signals:
            if sig.name not in ('Counter', 'Checksum'):
                yield msg, sig


def frame(encoded, **changes) -> can.Message:
    fields = {'arbitration_id': encoded.frame_id, 'is_extended_id': encoded.is_extended_id,
              'data': encoded.data}
    fields.update(changes)
    return can.Message(**fields)


# -- DBC ---------------------------------------------------------------------------------------

def test_dbc_bus_attributes_and_layout(codec):
    db = codec.db
    assert db.dbc.attributes['Baudrate'].value == 500000
    assert db.dbc.attributes['BusType'].value == 'CAN'
    assert [b.baudrate for b in db.buses] == [500000]
    for msg in db.messages:
        assert not msg.is_extended_frame and msg.frame_id <= 0x7FF
        assert msg.cycle_time
        layout = codec.layout(msg.name)
        assert layout.counter is not None and layout.modulus == 16
        assert layout.checksum_byte == msg.length - 1
        for sig in msg.signals:
            if sig.name not in ('Counter', 'Checksum') and not sig.choices:
                assert sig.unit, f'{msg.name}.{sig.name} has no unit'
    state = db.get_message_by_name('RigStatus').get_signal_by_name('RigState')
    assert {'OK', 'FAULT', 'ESTOP'} <= {str(v) for v in state.choices.values()}


def test_dbc_resolution_meets_requirements(codec):
    for _, sig in data_signals(codec):
        lo, hi = signal_range(sig)
        if sig.unit == 'Pa':
            assert sig.scale <= 1000.0 and lo <= 0.0 and hi >= 250.0e+5
        elif sig.unit == 'N':
            assert sig.scale <= 1.0 and sig.is_signed and lo <= -5.0e+4 and hi >= 5.0e+4
        elif sig.unit == 'm':
            assert sig.scale <= 1.0e-5 and lo <= 0.0 and hi >= 0.4
        elif sig.unit == '1':
            assert sig.scale <= 1.0 / 32767 + 1e-15 and (lo, hi) == (-1.0, 1.0)


# -- round trips and clipping ------------------------------------------------------------------

def test_round_trip_every_signal_at_minimum_maximum_and_zero(codec):
    checked = 0
    for msg, sig in data_signals(codec):
        lo, hi = signal_range(sig)
        for value in (lo, hi, 0.0):
            if not lo <= value <= hi:
                continue
            enc = codec.encode(msg.name, {sig.name: value})
            assert enc.clipped == ()
            assert len(enc.data) == msg.length
            res = codec.decode(frame(enc), check_counter=False)
            assert res.ok, res.detail
            assert res.signals[sig.name] == pytest.approx(value, abs=abs(sig.scale) / 2 + 1e-9)
            checked += 1
    assert checked >= 3 * 13


def test_choice_signals_encode_by_name(codec):
    enc = codec.encode('RigStatus', {'RigState': 'ESTOP', 'RigErrorCode': 'PUMP_FAULT'})
    res = codec.decode(frame(enc))
    assert res.choices == {'RigState': 'ESTOP', 'RigErrorCode': 'PUMP_FAULT'}
    assert res.signals['RigState'] == 4.0
    with pytest.raises(ValueError, match='allowed values: INIT, OK'):
        codec.encode('RigStatus', {'RigState': 'ON_FIRE'})


@pytest.mark.parametrize('factor', [1.0001, 1.5, 10.0, 1.0e+6])
def test_out_of_range_values_are_clipped_never_wrapped(codec, factor):
    for msg, sig in data_signals(codec):
        lo, hi = signal_range(sig)
        span = hi - lo
        for value, limit in ((hi + factor * span, hi), (lo - factor * span, lo),
                             (math.copysign(1.0e+12, hi), hi)):
            enc = codec.encode(msg.name, {sig.name: value})
            assert sig.name in enc.clipped
            res = codec.decode(frame(enc), check_counter=False)
            assert res.signals[sig.name] == pytest.approx(limit, abs=abs(sig.scale) / 2 + 1e-9)


def test_valve_command_saturates_at_full_scale(codec):
    for value, expected in ((1.2, 1.0), (-7.0, -1.0), (0.5, 0.5)):
        enc = codec.encode('ValveCmdCompression', {'ValvePwmCompression': value})
        res = codec.decode(frame(enc), check_counter=False)
        assert res.signals['ValvePwmCompression'] == pytest.approx(expected, abs=2e-5)


def test_encode_rejects_non_finite_unknown_and_e2e_signals(codec):
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match='not finite'):
            codec.encode('ValveCmdTraction', {'ValvePwmTraction': bad})
    with pytest.raises(ValueError, match='no signal'):
        codec.encode('ValveCmdTraction', {'ValvePwmCompression': 0.1})
    with pytest.raises(ValueError, match='set by the codec'):
        codec.encode('ValveCmdTraction', {'Counter': 3})
    with pytest.raises(KeyError, match='no message'):
        codec.encode('NoSuchFrame', {})


# -- checksum ----------------------------------------------------------------------------------

def test_checksum_algorithms_match_reference_values():
    assert crc8_sae_j1850(b'123456789') == 0x4B
    assert crc8_sae_j1850(b'') == 0x00
    assert sum_complement(b'\x01\x02\x03') == 0xF9
    crccheck = pytest.importorskip('crccheck.crc')
    for data in (b'\x00', b'\xff' * 7, bytes(range(9))):
        assert crc8_sae_j1850(data) == crccheck.Crc8SaeJ1850.calc(data)


def test_checksum_covers_id_and_payload(codec):
    enc = codec.encode('AxisCompression', {'CompressionPosition': 0.2,
                                           'CompressionBottomPressure': 3.0e+6,
                                           'CompressionRodPressure': 2.0e+6})
    expected = crc8_sae_j1850(bytes((0x00, 0x02)) + enc.data[:7])
    assert enc.data[7] == expected
    assert codec.decode(frame(enc), check_counter=False).ok
    # every single-bit error in any byte is detected
    for byte in range(len(enc.data)):
        for bit in range(8):
            data = bytearray(enc.data)
            data[byte] ^= 1 << bit
            res = codec.decode(frame(enc, data=bytes(data)), check_counter=False)
            assert res.status is FrameStatus.BAD_CHECKSUM, (byte, bit)
            assert not res.ok and res.signals == {}
    # the same payload under another id of the same length is rejected
    res = codec.decode(frame(enc, arbitration_id=codec.frame_id('AxisTraction')),
                       check_counter=False)
    assert res.status is FrameStatus.BAD_CHECKSUM


def test_sum_complement_variant(codec):
    alt = FrameCodec(codec.db, E2EParams(checksum_algorithm='sum_complement',
                                         checksum_includes_frame_id=False))
    enc = alt.encode('ValveCmdCompression', {'ValvePwmCompression': -0.25})
    assert enc.data[3] == sum_complement(enc.data[:3])
    assert alt.decode(frame(enc)).ok
    assert codec.decode(frame(enc)).status is FrameStatus.BAD_CHECKSUM


# -- counter -----------------------------------------------------------------------------------

def test_counter_rolls_over_and_detects_repeats_and_stale_frames(codec):
    rx = FrameCodec(codec.db)
    frames = [codec.encode('ValveCmdCompression', {'ValvePwmCompression': 0.1})
              for _ in range(40)]
    assert [f.counter for f in frames[:18]] == list(range(16)) + [0, 1]
    for f in frames[:20]:
        res = rx.decode(frame(f))
        assert res.ok and res.lost == 0
    last = frames[19]
    res = rx.decode(frame(last))
    assert res.status is FrameStatus.COUNTER_REPEATED
    old = frames[16]                       # three frames back: stale
    res = rx.decode(frame(old))
    assert res.status is FrameStatus.COUNTER_STALE and res.signals == {}
    # the reference stays: the next frame of the sender is accepted
    res = rx.decode(frame(frames[20]))
    assert res.ok and res.lost == 0
    # a forward jump within max_counter_delta (2) is accepted and reports the lost frame
    res = rx.decode(frame(frames[22]))
    assert res.ok and res.lost == 1
    # a forward jump beyond max_counter_delta is out of sequence
    res = rx.decode(frame(frames[25]))
    assert res.status is FrameStatus.COUNTER_STALE
    # ... and the frame after it resynchronises (a long reception gap costs one frame)
    res = rx.decode(frame(frames[26]))
    assert res.ok and res.counter == 10
    assert rx.decode(frame(frames[27])).ok
    rx.reset_counters()
    assert rx.decode(frame(frames[5])).ok


def test_explicit_counter_value(codec):
    enc = codec.encode('RigStatus', {'RigState': 'OK'}, counter=21)
    assert enc.counter == 5
    assert codec.decode(frame(enc)).counter == 5


# -- frame checks ------------------------------------------------------------------------------

def test_wrong_dlc_unknown_id_and_special_frames_are_flagged(codec):
    enc = codec.encode('LoadsPump', {'PumpPressure': 1.0e+7})
    short = codec.decode(frame(enc, data=enc.data[:7]))
    assert short.status is FrameStatus.BAD_DLC and short.message == 'LoadsPump'
    long = codec.decode(frame(enc, data=enc.data + b'\x00'))
    assert long.status is FrameStatus.BAD_DLC
    assert codec.decode(frame(enc, arbitration_id=0x7FF)).status is FrameStatus.UNKNOWN_ID
    ext = codec.decode(frame(enc, is_extended_id=True))
    assert ext.status is FrameStatus.UNKNOWN_ID
    err = can.Message(arbitration_id=0x40, is_error_frame=True, is_extended_id=False)
    assert codec.decode(err).status is FrameStatus.ERROR_FRAME
    rtr = can.Message(arbitration_id=enc.frame_id, is_remote_frame=True, dlc=8,
                      is_extended_id=False)
    assert codec.decode(rtr).status is FrameStatus.REMOTE_FRAME


# -- layout checks on other DBCs ---------------------------------------------------------------

ODD_DBC = """VERSION ""
BS_:
BU_: A
BO_ 16 Odd: 3 A
 SG_ Value : 0|12@1+ (1,0) [0|4095] "" A
 SG_ Counter : 12|4@1+ (1,0) [0|15] "" A
 SG_ Checksum : 16|8@1+ (0.5,0) [0|127] "" A
BO_ 17 Shifted: 3 A
 SG_ Value : 0|4@1+ (1,0) [0|15] "" A
 SG_ Checksum : 4|8@1+ (1,0) [0|255] "" A
 SG_ Counter : 12|4@1+ (1,0) [0|15] "" A
"""


def test_unusable_e2e_signals_are_reported():
    codec = FrameCodec(cantools.database.load_string(ODD_DBC, 'dbc'))
    with pytest.raises(ParameterError, match='scale 1 and offset 0'):
        codec.layout('Odd')
    with pytest.raises(ParameterError, match='one whole payload byte'):
        codec.layout('Shifted')


# -- mapping and parameter validation ----------------------------------------------------------

def replace_mapping(params: BridgeParams, axis: str, quantity: str, **ref) -> BridgeParams:
    mapping = params.mapping
    axis_map = dataclasses.replace(getattr(mapping, axis),
                                   **{quantity: dataclasses.replace(
                                       getattr(getattr(mapping, axis), quantity), **ref)})
    return dataclasses.replace(params, mapping=dataclasses.replace(mapping, **{axis: axis_map}))


def test_shipped_mapping_fits_the_dbc():
    params = load_bridge_params(CONFIG / 'can_bridge.yaml')
    db = load_database(DBC)
    params.mapping.check_against(db, params.e2e)
    assert params.mapping.used_messages() == ['ValveCmdCompression', 'ValveCmdTraction',
                                              'AxisCompression', 'LoadsPump', 'AxisTraction',
                                              'RigStatus']
    assert params == BridgeParams()


def test_mapping_errors_name_key_value_and_allowed_values():
    params = BridgeParams()
    db = load_database(DBC)
    bad = replace_mapping(params, 'traction', 'position', signal='TractionPos')
    with pytest.raises(ParameterError) as exc:
        bad.mapping.check_against(db, params.e2e)
    text = str(exc.value)
    assert "mapping.traction.position.signal = 'TractionPos'" in text
    assert 'TractionPosition' in text and 'allowed values' in text
    bad = replace_mapping(params, 'compression', 'command', message='ValveCmd')
    with pytest.raises(ParameterError, match=r'mapping.compression.command.message = '
                                             r"'ValveCmd'.*allowed values: AxisCompression"):
        bad.mapping.check_against(db, params.e2e)
    bad = replace_mapping(params, 'compression', 'load_force', message='LoadsPump',
                          signal='Counter')
    with pytest.raises(ParameterError, match='E2E signal'):
        bad.mapping.check_against(db, params.e2e)
    bad = replace_mapping(params, 'traction', 'load_force', signal='CompressionLoadForce')
    with pytest.raises(ParameterError, match='already mapped'):
        bad.mapping.check_against(db, params.e2e)
    bad = dataclasses.replace(params, mapping=dataclasses.replace(
        params.mapping, pump_pressure=SignalRef('ValveCmdTraction', 'ValvePwmTraction')))
    with pytest.raises(ParameterError, match='already mapped|both as a valve command'):
        bad.mapping.check_against(db, params.e2e)
    with pytest.raises(ParameterError, match="e2e.counter_signal = 'Seq'"):
        params.mapping.check_against(db, E2EParams(counter_signal='Seq'))
    params.mapping.check_against(db, E2EParams(counter_signal='Seq', required=False))


def write_params(tmp_path: Path, body: str) -> Path:
    path = tmp_path / 'can_bridge.yaml'
    path.write_text('can_bridge:\n  ros__parameters:\n' + body)
    return path


def test_parameter_file_errors_are_explicit(tmp_path):
    path = write_params(tmp_path, '    command_timeout: 1.0e5\n')
    with pytest.raises(ParameterError, match=r'command_timeout = 100000\.0 outside .*0\.001, 1'):
        load_bridge_params(path)
    path = write_params(tmp_path, '    command_timout: 0.1\n')
    with pytest.raises(ParameterError, match='unknown parameter.*command_timout'):
        load_bridge_params(path)
    path = write_params(tmp_path, '    e2e:\n      checksum_algorithm: crc32\n')
    with pytest.raises(ParameterError, match="crc32.*'crc8_sae_j1850', 'sum_complement'"):
        load_bridge_params(path)
    path = write_params(tmp_path, '    interface: vcan\n')
    with pytest.raises(ParameterError, match="interface = 'vcan' not allowed.*'socketcan'"):
        load_bridge_params(path)
    path = write_params(tmp_path, '    command_rate_hz: 100.0\n    command_timeout: 0.005\n')
    with pytest.raises(ParameterError, match='at least one command period'):
        load_bridge_params(path)
    path = write_params(tmp_path, '    raw_log_file: frames.pcap\n')
    with pytest.raises(ParameterError, match="'.pcap'.*.asc, .blf"):
        load_bridge_params(path)
    path = write_params(tmp_path, '    reconnect:\n      initial_backoff: 0.5\n'
                                  '      max_backoff: 0.2\n')
    with pytest.raises(ParameterError, match='max_backoff'):
        load_bridge_params(path)
    path = write_params(tmp_path, '    mapping:\n      traction:\n        position:\n'
                                  '          signal: TractionPos\n')
    params = load_bridge_params(path)      # names are only checked against a DBC
    assert params.mapping.traction.position == SignalRef('AxisTraction', 'TractionPos')
    assert params.mapping.compression == BridgeParams().mapping.compression


def test_missing_or_broken_dbc_is_a_parameter_error(tmp_path):
    with pytest.raises(ParameterError, match='file not found'):
        load_database(tmp_path / 'nope.dbc')
    broken = tmp_path / 'broken.dbc'
    broken.write_text('BO_ this is not a dbc')
    with pytest.raises(ParameterError, match='cannot load'):
        load_database(broken)
