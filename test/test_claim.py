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

"""One rule for existing outputs: every writing command refuses before any work, or --force.

Each command is run with an output of an earlier run in its way and the function that does
its work replaced by one that fails the test: it must exit 2 naming the file and --force, and
leave the file alone. With --force, exactly the command's own files go (a stale
``worst_linear.yaml`` of an earlier sweep included); a file the command does not write stays.
"""

import json

from hydroservo_ros.__main__ import main
from hydroservo_ros.claim import claim, claim_file, OutputExistsError
import pytest


def test_claim_refuses_names_the_files_and_force_deletes_only_owned(tmp_path):
    out = tmp_path / 'out'
    assert claim(out, ['a.json', 'runs', 'worst_*.yaml'], force=False) == out
    assert not out.exists()      # claiming creates nothing
    (out / 'runs').mkdir(parents=True)
    (out / 'runs' / 'x.txt').write_text('x')
    (out / 'worst_linear.yaml').write_text('old')
    (out / 'notes.txt').write_text('mine')
    with pytest.raises(OutputExistsError, match=r'runs/, worst_linear.yaml.*--force'):
        claim(out, ['a.json', 'runs', 'worst_*.yaml'], force=False)
    assert (out / 'worst_linear.yaml').exists()
    claim(out, ['a.json', 'runs', 'worst_*.yaml'], force=True)
    assert sorted(p.name for p in out.iterdir()) == ['notes.txt']


def test_claim_file(tmp_path):
    path = tmp_path / 'tuned.yaml'
    assert claim_file(path, force=False) == path
    path.write_text('old')
    with pytest.raises(OutputExistsError, match='tuned.yaml'):
        claim_file(path, force=False)
    claim_file(path, force=True)
    assert not path.exists()
    with pytest.raises(OutputExistsError, match='is a directory'):
        claim_file(tmp_path, force=True)
    with pytest.raises(OutputExistsError, match='is a file'):
        path.write_text('x')
        claim(path, ['a'], force=True)


def _forbid(monkeypatch, target):
    def work(*args, **kwargs):
        raise AssertionError(f'{target} ran although the output was in the way')
    monkeypatch.setattr(target, work)


@pytest.mark.parametrize('argv, stale, work', [
    (['experiment', '--duration', '1'], 'metrics.json',
     'hydroservo_ros.experiment.cli.run_experiment'),
    (['compare', '--no-bags'], 'summary_step.png',
     'hydroservo_ros.experiment.compare.run_comparison'),
    (['sweep', '--n', '2', '--no-progress'], 'worst_linear.yaml',
     'hydroservo_ros.experiment.sweep.run_sweep'),
    (['tune', '--maxiter', '1', '--no-progress'], 'tune.json',
     'hydroservo_ros.experiment.tune.optimize'),
])
def test_directory_commands_refuse_before_any_work(tmp_path, capsys, monkeypatch, argv,
                                                   stale, work):
    out = tmp_path / 'out'
    out.mkdir()
    (out / stale).write_text('earlier run')
    _forbid(monkeypatch, work)
    assert main([*argv, '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert stale in err and '--force' in err, err
    assert (out / stale).read_text() == 'earlier run'


def test_report_refuses_an_earlier_report(tmp_path, capsys, monkeypatch):
    out = tmp_path / 'rep'
    out.mkdir()
    (out / 'run.png').write_text('earlier')
    _forbid(monkeypatch, 'hydroservo_ros.experiment.outputs.report')
    assert main(['report', str(tmp_path / 'any_bag'), '--out', str(out)]) == 2
    assert 'run.png' in capsys.readouterr().err


@pytest.mark.parametrize('argv, work', [
    (['identify', 'bag'], 'hydroservo_ros.identification.cli.load_recordings'),
    (['tune-linear'], 'hydroservo_ros.control.tuning.linearize'),
])
def test_file_commands_refuse_before_any_work(tmp_path, capsys, monkeypatch, argv, work):
    if argv[0] == 'tune-linear':
        pytest.importorskip('control', reason='needs the tuning extra (python-control)')
    path = tmp_path / 'out.yaml'
    path.write_text('earlier run')
    _forbid(monkeypatch, work)
    assert main([*argv, '--out', str(path)]) == 2
    err = capsys.readouterr().err
    assert 'out.yaml' in err and '--force' in err, err
    assert path.read_text() == 'earlier run'


def test_experiment_force_replaces_its_outputs_and_keeps_the_rest(tmp_path, capsys):
    out = tmp_path / 'run'
    args = ['experiment', '--controller', 'proportional', '--duration', '1', '--start-delay', '0',
            '--out', str(out)]
    assert main(args) == 0
    (out / 'notes.txt').write_text('mine')
    first = json.loads((out / 'metrics.json').read_text())
    assert main(args) == 2
    assert main([*args, '--force', '--amplitude', '0.02']) == 0
    second = json.loads((out / 'metrics.json').read_text())
    assert (out / 'notes.txt').read_text() == 'mine'
    assert (out / 'bag' / 'metadata.yaml').exists() and (out / 'run.png').exists()
    assert (second['metrics']['compression']['max_abs_error_m']
            != first['metrics']['compression']['max_abs_error_m'])


def test_sweep_force_leaves_no_stale_file(tmp_path, capsys):
    out = tmp_path / 'sweep'
    out.mkdir()
    (out / 'worst_linear.yaml').write_text('from an earlier sweep of linear')
    assert main(['sweep', '--controller', 'proportional', '--n', '2', '--duration', '0.5',
                 '--no-progress', '--force', '--out', str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        'sweep.json', 'sweep.md', 'sweep.png', 'worst_proportional.yaml']
