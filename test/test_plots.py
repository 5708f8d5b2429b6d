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

"""Tests of the report figures (PNG files, their size and pixel dimensions)."""

from pathlib import Path
import struct

from hydroservo_ros.analysis import plots
from hydroservo_ros.analysis.plots import plot_comparison, plot_run
from hydroservo_ros.experiment.record import AxisRecord, RunRecord
import numpy as np
import pytest

DT = 1e-3


def axis(name, controller='smc', phase=0.0, nan_signals=False):
    n = 3000
    t = np.arange(n) * DT
    ref = 0.2 + 0.02 * np.sin(2 * np.pi * 0.5 * t + phase)
    pos = ref - 1e-3 * (1.0 + phase) * np.sin(2 * np.pi * t + phase)
    meas = np.column_stack([pos, 6e6 + 1e5 * np.sin(t), 3e6 + 1e5 * np.cos(t),
                            np.full(n, 1.6e7), 500.0 * np.sin(t)])
    if nan_signals:
        meas[:, 1:] = np.nan
        ref = np.full(n, np.nan)
    fault = np.zeros(n, dtype=bool)
    fault[1000:1200] = True
    return AxisRecord(name=name, controller=controller, t=t,
                      state=np.column_stack([pos, np.zeros(n), meas[:, 1], meas[:, 2]]),
                      measurement=meas, reference_position=ref, reference_velocity=np.zeros(n),
                      command=np.clip(np.sign(np.sin(40 * t)) * 0.6 + 0.1 * np.sin(t), -1, 1),
                      fault=fault)


def png_size(path: Path) -> tuple:
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and data[12:16] == b'IHDR'
    return struct.unpack('>II', data[16:24])


def test_plot_run_two_axes(tmp_path):
    rec = RunRecord(axes={'compression': axis('compression'),
                          'traction': axis('traction', 'ppi', 1.0)}, control_period=DT,
                    config={'bench': {'compression': {'valve': {'deadzone_pos': 0.23,
                                                                'deadzone_neg': -0.25}}}})
    path = plot_run(rec, tmp_path / 'sub' / 'run.png', title='two axes')
    assert path == tmp_path / 'sub' / 'run.png'
    width = round(plots.COLUMN_SIZE[0] * plots.DPI) * 2
    assert png_size(path) == (width, round(plots.COLUMN_SIZE[1] * plots.DPI))
    assert path.stat().st_size > 50_000


def test_plot_run_one_axis_and_missing_signals(tmp_path):
    rec = RunRecord(axes={'compression': axis('compression', nan_signals=True),
                          'traction': axis('traction')}, control_period=DT)
    path = plot_run(rec, tmp_path / 'one.png', axes=['compression'],
                    deadzones={'compression': (-0.2, 0.2)})
    assert png_size(path) == (round(plots.COLUMN_SIZE[0] * plots.DPI),
                              round(plots.COLUMN_SIZE[1] * plots.DPI))
    assert path.stat().st_size > 20_000
    with pytest.raises(ValueError, match='unknown axis'):
        plot_run(rec, tmp_path / 'bad.png', axes=['lateral'])


def test_deadzone_lookup():
    cfg = {'bench': {'traction': {'valve': {'deadzone_pos': 0.2, 'deadzone_neg': -0.3}}}}
    assert plots._find_deadzone(cfg, 'traction') == (-0.3, 0.2)
    assert plots._find_deadzone(cfg, 'compression') is None
    flat = {'plant_sim': {'compression.valve.deadzone_pos': 0.1,
                          'compression.valve.deadzone_neg': -0.1}}
    assert plots._find_deadzone(flat, 'compression') == (-0.1, 0.1)


def test_plot_comparison(tmp_path):
    records = {'smc': axis('compression'), 'ppi': axis('compression', 'ppi', 0.3),
               'p': axis('compression', 'p', 0.6)}
    path = plot_comparison(records, tmp_path / 'cmp.png')
    # An error row (3.2 in), one command row per run (1.6 in), 0.8 in of title: 9.6 x 8.8 in.
    assert png_size(path) == (round(9.6 * plots.DPI), round(8.8 * plots.DPI))
    assert path.stat().st_size > 30_000
    zoomed = plot_comparison(records, tmp_path / 'zoom.png', t_start=0.5, zoom_after=1.0)
    assert png_size(zoomed) == (round(9.6 * plots.DPI), round(12.0 * plots.DPI))
    with pytest.raises(ValueError):
        plot_comparison({}, tmp_path / 'none.png')
