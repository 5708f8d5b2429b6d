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

"""The command line: --help, experiment end to end, errors."""

import json
import subprocess
import sys

from hydroservo_ros import topics
from hydroservo_ros.__main__ import main
import numpy as np
import pytest
from rosbags.highlevel import AnyReader


def test_help_lists_the_commands(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for command in ('experiment', 'report', 'bench'):
        assert command in out


def test_module_entry_point_runs():
    out = subprocess.run([sys.executable, '-m', 'hydroservo_ros', '--help'],
                         capture_output=True, text=True, check=True).stdout
    assert 'experiment' in out


def test_experiment_writes_bag_metrics_and_figure(tmp_path, capsys):
    out = tmp_path / 'run'
    assert main(['experiment', '--controller', 'proportional', '--duration', '3',
                 '--axes', 'both', '--out', str(out)]) == 0
    assert (out / 'run.png').stat().st_size > 10000
    metrics = json.loads((out / 'metrics.json').read_text())
    assert set(metrics['metrics']) == {'compression', 'traction'}
    assert 0.0 < metrics['metrics']['compression']['max_abs_error_m'] < 0.05
    with AnyReader([out / 'bag']) as reader:
        found = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert found == topics.all_topics()
    assert counts['/compression/position'] == 3000
    assert counts['/hydroservo/config'] == 1


@pytest.mark.slow
def test_report_of_an_experiment_bag_reproduces_its_metrics(tmp_path, capsys):
    out = tmp_path / 'run'
    assert main(['experiment', '--controller', 'proportional', '--profile', 'sine',
                 '--frequency', '1', '--duration', '3', '--out', str(out)]) == 0
    written = json.loads((out / 'metrics.json').read_text())
    assert written['metadata']['t_start_s'] == 2.0   # start delay 1 s + first sine period
    assert main(['report', str(out / 'bag'), '--out', str(tmp_path / 'rep')]) == 0
    reported = json.loads((tmp_path / 'rep' / 'metrics.json').read_text())
    assert reported['metadata']['t_start_s'] == 2.0
    assert reported['metrics'] == written['metrics']
    assert main(['report', str(out / 'bag'), '--out', str(tmp_path / 'rep0'),
                 '--t-start', '0']) == 0
    whole = json.loads((tmp_path / 'rep0' / 'metrics.json').read_text())
    assert (whole['metrics']['compression']['max_abs_error_m']
            > written['metrics']['compression']['max_abs_error_m'])


def test_experiment_rejects_bad_options(tmp_path, capsys):
    assert main(['experiment', '--amplitude', '9', '--out', str(tmp_path / 'x')]) == 2
    assert '--amplitude' in capsys.readouterr().err
    # Within the option's range, but past the 0.4 m stroke: refused, not clamped silently.
    assert main(['experiment', '--amplitude', '0.5', '--duration', '3',
                 '--out', str(tmp_path / 'past')]) == 2
    err = capsys.readouterr().err
    assert 'the sine reference leaves the stroke [0, 0.4] m' in err and '--amplitude 0.5' in err
    assert not (tmp_path / 'past').exists()
    bad = tmp_path / 'bench.yaml'
    bad.write_text('plant_sim:\n  ros__parameters:\n    fluid:\n      density: 1.0e3x\n')
    assert main(['experiment', '--bench', str(bad), '--out', str(tmp_path / 'y')]) == 2
    assert 'fluid.density' in capsys.readouterr().err


@pytest.mark.parametrize('argv, option', [
    (['experiment', '--duration', '-5'], '--duration'),
    (['experiment', '--period', '0'], '--period'),
    (['compare', '--duration', '-1'], '--duration'),
    (['smc-bounds', '--vary', '--n', '0'], '--n'),
    (['sweep', '--n', '-3'], '--n'),
])
def test_bad_counts_and_times_refused_first_by_their_option(argv, option, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main([*argv, '--out', str(tmp_path / 'o')] if argv[0] != 'smc-bounds' else argv)
    captured = capsys.readouterr()
    assert info.value.code == 2
    assert f'argument {option}: ' in captured.err, captured.err
    assert captured.out == ''          # nothing computed or printed before the check
    assert not (tmp_path / 'o').exists()


def test_report_of_missing_bag_fails_clearly(tmp_path, capsys):
    assert main(['report', str(tmp_path / 'nothing')]) == 2
    assert 'nothing' in capsys.readouterr().err


def test_unknown_command_fails():
    with pytest.raises(SystemExit) as info:
        main(['no-such-command'])
    assert info.value.code == 2


def _bag_with_a_bad_tail(path):
    """Write a bag: 3 s tracked within 1 mm, then 1 s whose error is 50 mm (controller off)."""
    from hydroservo_ros.experiment.bag import write_bag
    from hydroservo_ros.experiment.record import AxisRecord, RunRecord
    t = np.arange(4000) * 1e-3
    ref = np.full(t.size, 0.2)
    x = np.where(t < 3.0, 0.2 - 1e-3 * np.sin(2 * np.pi * t), 0.15)
    n = t.size
    meas = np.column_stack([x, np.full(n, 5e6), np.full(n, 4e6), np.full(n, 1.01e7),
                            np.zeros(n)])
    state = np.column_stack([x, np.zeros(n), meas[:, 1], meas[:, 2]])
    rec = AxisRecord(name='compression', controller='smc_ff_sigmoid', t=t, state=state,
                     measurement=meas, reference_position=ref, reference_velocity=np.zeros(n),
                     command=np.where(t < 3.0, 0.1, 0.0), fault=np.zeros(n, dtype=bool))
    write_bag(RunRecord(axes={'compression': rec}, control_period=1e-3), path)
    return path


def test_report_t_end_leaves_out_the_tail_of_the_bag(tmp_path, capsys):
    bag = _bag_with_a_bad_tail(tmp_path / 'bag')
    assert main(['report', str(bag), '--out', str(tmp_path / 'all')]) == 0
    whole = json.loads((tmp_path / 'all' / 'metrics.json').read_text())
    assert whole['metrics']['compression']['max_abs_error_m'] == pytest.approx(0.05)
    assert 't_end_s' not in whole['metadata']
    assert main(['report', str(bag), '--out', str(tmp_path / 'cut'), '--t-start', '0.5',
                 '--t-end', '2.999']) == 0
    cut = json.loads((tmp_path / 'cut' / 'metrics.json').read_text())
    m = cut['metrics']['compression']
    assert m['max_abs_error_m'] == pytest.approx(1e-3, rel=1e-3)
    assert m['t_start_s'] == pytest.approx(0.5) and m['t_end_s'] == pytest.approx(2.999)
    assert m['samples'] == 2500
    assert cut['metadata']['t_end_s'] == 2.999 and cut['metadata']['t_start_s'] == 0.5


@pytest.mark.parametrize('args, message', [
    (['--t-start', '2', '--t-end', '1'], '--t-end 1 s must be greater than --t-start 2 s'),
    (['--t-start', '2', '--t-end', '2'], '--t-end 2 s must be greater than --t-start 2 s'),
    (['--t-end', '9'], '--t-end 9 s is outside the bag: the bag spans [0, 3.999] s'),
    (['--t-end', '-1'], '--t-end -1 s must be greater than --t-start 0 s'),
    (['--t-end', 'nan'], '--t-end nan is not a finite number'),
    (['--t-start', '-5'], '--t-start -5 s is negative'),
    (['--t-start', '100'], '--t-start 100 s leaves no sample to analyse: the bag spans [0, '
                           '3.999] s'),
])
def test_report_t_end_is_validated(tmp_path, capsys, args, message):
    bag = _bag_with_a_bad_tail(tmp_path / 'bag')
    assert main(['report', str(bag), '--out', str(tmp_path / 'rep'), *args]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not (tmp_path / 'rep' / 'metrics.json').exists()


def test_report_t_end_must_be_a_number(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(['report', str(tmp_path / 'bag'), '--t-end', 'soon'])
    assert info.value.code == 2
    assert '--t-end' in capsys.readouterr().err


def test_a_missing_file_is_named_once(tmp_path, capsys):
    missing = tmp_path / 'nope.yaml'
    assert main(['experiment', '--bench', str(missing), '--out', str(tmp_path / 'x')]) == 2
    err = capsys.readouterr().err
    assert err.count(str(missing)) == 1 and 'No such file or directory' in err, err


def test_tune_gains_lists_only_numeric_parameters(tmp_path, capsys):
    assert main(['tune', '--gains', 'variant', '--out', str(tmp_path / 'tuned')]) == 2
    choices = capsys.readouterr().err.split('choose among ')[1].strip().split(', ')
    assert 'kp' in choices and 'epsilon' in choices
    assert not {'variant', 'h_ratio', 'deadzone', 'st_discretization'} & set(choices), choices


@pytest.mark.parametrize('command', ['bench', 'compare'])
def test_help_names_every_default(command):
    """Each option with a default value says it in its help text (issue 11: bench --help)."""
    import argparse
    import importlib
    from hydroservo_ros.__main__ import COMMANDS
    parser = argparse.ArgumentParser()
    importlib.import_module(COMMANDS[command][0]).add_arguments(parser)
    silent = [a.option_strings[0] for a in parser._actions
              if a.option_strings and a.default not in (None, False, argparse.SUPPRESS)
              and 'default' not in (a.help or '')]
    assert not silent, f'{command} --help gives no default for {silent}'
