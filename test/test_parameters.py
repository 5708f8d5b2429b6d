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

"""Loading and validation of the bench parameters (config/bench.yaml)."""

import dataclasses
from pathlib import Path

from hydroservo_ros.model.parameters import BenchParams, default_config_path, load_bench
from hydroservo_ros.params import (format_number, iter_specs, ParameterError,
                                   to_commented_yaml)
import pytest
import yaml

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'bench.yaml'


def write(tmp_path, text):
    path = tmp_path / 'bench.yaml'
    path.write_text(text)
    return path


def test_shipped_file_equals_defaults():
    assert default_config_path() == CONFIG
    assert load_bench() == BenchParams()
    assert load_bench(CONFIG) == BenchParams()


def test_file_regenerates_identically():
    text = CONFIG.read_text()
    header = text.split('plant_sim:')[0]
    assert header + to_commented_yaml(BenchParams(), 'plant_sim') == text


def test_every_parameter_has_unit_source_and_range():
    for name, kind, spec, default in iter_specs(BenchParams):
        assert spec.description and spec.source, name
        if kind is float:
            assert spec.low is not None and spec.high is not None, name
            assert spec.low <= default <= spec.high, name


@pytest.mark.parametrize('text, words', [
    ('plant_sim:\n  ros__parameters:\n    compression:\n      cylinder:\n        bore: -0.05\n',
     ['compression.cylinder.bore', '-0.05', '[0.005, 0.5] m']),
    ("plant_sim:\n  ros__parameters:\n    fluid:\n      bulk_modulus: '1.2e9'\n",
     ['fluid.bulk_modulus', "'1.2e9'", 'str', 'quoted number']),
    ('plant_sim:\n  ros__parameters:\n    fluid:\n      bulk_modulus:\n',
     ['fluid.bulk_modulus', 'no value']),
    ('', ['not a ROS parameter file', 'empty']),
    ('bulk_modulus: 1.2e9\n', ['not a ROS parameter file', 'bulk_modulus', 'ros__parameters']),
    ('plant_sim:\n  ros__parameters:\n    fluid:\n      bulk_modulus: true\n',
     ['fluid.bulk_modulus', 'True']),
    ('plant_sim:\n  ros__parameters:\n    traction:\n      valve:\n        k1_pozz: 0.05\n',
     ['traction.valve.k1_pozz', 'unknown']),
    ('plant_sim:\n  ros__parameters:\n    compression:\n      cylinder:\n        rod: 0.06\n',
     ['compression.cylinder.rod', 'smaller than', 'bore']),
    ('plant_sim:\n  ros__parameters:\n    compression:\n      load:\n        kind: sideways\n',
     ['compression.load.kind', "'sideways'", "'compression', 'traction'"]),
    ('plant_sim:\n  ros__parameters:\n    supply:\n      supply_pressure: 2.0e+7\n',
     ['relief_pressure', 'must exceed', 'supply_pressure']),
    ('plant_sim:\n  ros__parameters:\n    compression:\n      initial_position: 0.9\n',
     ['compression.initial_position', '0.9', 'stroke']),
    ('other_node:\n  ros__parameters:\n    fluid: {}\n', ['no section', 'plant_sim']),
    ('just a string\n', ['not a ROS parameter file']),
])
def test_invalid_parameters_rejected_with_clear_message(tmp_path, text, words):
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_bench(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, (word, message)


def test_partial_file_keeps_other_defaults(tmp_path):
    path = write(tmp_path, 'plant_sim:\n  ros__parameters:\n    compression:\n      load:\n'
                           '        mass: 300\n')
    bench = load_bench(path)
    assert bench.compression.load.mass == 300.0
    assert bench.compression.load.kind == 'compression'
    assert bench.traction == BenchParams().traction
    assert bench == dataclasses.replace(
        BenchParams(), compression=dataclasses.replace(
            BenchParams().compression, load=dataclasses.replace(
                BenchParams().compression.load, mass=300.0)))


def test_wildcard_section_is_read(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    supply:\n      tank_pressure: 2.0e+5\n')
    assert load_bench(path).supply.tank_pressure == 2.0e5


@pytest.mark.parametrize('value', [1.2e9, 3e-13, 860.0, 0.0, -0.25, 1e-4, 123456.789, 5.0])
def test_numbers_are_written_so_yaml_reads_floats(value):
    text = format_number(value)
    assert yaml.safe_load(text) == value and isinstance(yaml.safe_load(text), float)
