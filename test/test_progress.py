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

"""Progress on stderr: bars that end at the count reached, the compile note, one speed figure."""

import re

from hydroservo_ros.__main__ import main
from hydroservo_ros.model._jit import COMPILED
from hydroservo_ros.progress import compile_note, Progress
import pytest


def test_a_bar_ends_at_the_count_reached_not_one_short(capsys):
    # tune's total is an upper bound (the optimizer may stop early): 10 of at most 11.
    bar = Progress(11, 'tune', unit='candidate')
    for done in range(1, 11):
        bar(done)
    bar.close()
    out = capsys.readouterr()
    assert out.out == ''
    final = re.split(r'[\r\n]', out.err.strip())[-1]
    assert 'tune' in final and '10/10' in final, out.err


def test_a_disabled_bar_and_note_print_nothing(capsys):
    bar = Progress(5, 'sweep', enabled=False)
    bar(5)
    bar.close()
    assert compile_note('no_such_kernel', enabled=False) == COMPILED
    assert capsys.readouterr().err == ''


@pytest.mark.skipif(not COMPILED, reason='numba not installed: nothing is compiled')
def test_the_compile_note_says_when_a_kernel_is_not_cached(capsys):
    assert compile_note('no_such_kernel') is True
    assert 'compiling kernels (first run only' in capsys.readouterr().err


def test_experiment_prints_the_simulation_speed_and_the_kernel_time_apart(tmp_path, capsys):
    assert main(['experiment', '--controller', 'proportional', '--duration', '4',
                 '--axes', 'both', '--out', str(tmp_path / 'run')]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    found = re.search(r': 4 s of both axes simulated in ([\d.]+) s \((\d+)x real time, '
                      r'start-up excluded\); kernels (compiled|loaded) in ([\d.]+) s', first)
    assert found, first
    wall, factor = float(found[1]), int(found[2])
    assert factor == pytest.approx(8.0 / wall, rel=0.05, abs=1.0)
    if COMPILED:
        # Then the kernels are in the cache: a second run loads them.
        assert compile_note('closed_loop') is False
