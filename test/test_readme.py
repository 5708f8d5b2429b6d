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

"""The README's commands work as written, and the docs' generated tables are current.

Every ``python -m hydroservo_ros ...`` line of the README's shell blocks is parsed with the
command's real argument parser (a misspelt option or command fails here), the cheap ones run
for real, and no line relies on a bare ``python`` (absent on Ubuntu 24.04, and not the venv's).
"""

import argparse
import importlib
from pathlib import Path
import re
import shlex
import subprocess
import sys

from hydroservo_ros import __main__ as cli
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
DOCS = sorted((ROOT / 'docs').glob('*.md'))


def shell_commands(path: Path) -> list[str]:
    """Return the commands of a Markdown file's bash blocks (continuations joined)."""
    text = path.read_text()
    commands = []
    for block in re.findall(r'```bash\n(.*?)```', text, flags=re.S):
        block = block.replace('\\\n', ' ')
        for line in block.splitlines():
            line = line.strip()
            if not line or line.startswith('#'):
                continue
            for part in re.split(r'\s*&&\s*', line):
                commands.append(part)
    return commands


def cli_argv(command: str) -> list[str] | None:
    """Return the argv after ``-m hydroservo_ros`` of a command line, else None."""
    words = shlex.split(command, comments=True)
    for i in range(len(words) - 2):
        if words[i + 1] == '-m' and words[i + 2] == 'hydroservo_ros':
            return words[i + 3:]
    return None


README_CLI = [argv for argv in map(cli_argv, shell_commands(README)) if argv is not None]


def test_readme_has_the_two_commands_and_cli_examples():
    commands = shell_commands(README)
    assert any('pytest' in c for c in commands), 'README shows no test command'
    assert any(argv[:1] == ['experiment'] for argv in README_CLI)
    assert len(README_CLI) >= 10


@pytest.mark.parametrize('path', [README] + DOCS, ids=lambda p: p.name)
def test_no_bare_python(path):
    """``python`` is not on Ubuntu 24.04, and a bare one is not the venv's: say which."""
    bare = [c for c in shell_commands(path) if re.match(r'(sudo )?python\s', c)]
    assert not bare, f'{path.name}: use .venv/bin/python (or python3 for venv): {bare}'


@pytest.mark.parametrize('argv', README_CLI, ids=lambda a: ' '.join(a[:2]))
def test_readme_cli_lines_parse(argv):
    """Each README command line is accepted by its command's own parser."""
    if not argv or argv[0].startswith('-'):
        with pytest.raises(SystemExit) as stop:
            cli.build_parser().parse_args(argv)
        assert stop.value.code == 0
        return
    name = argv[0]
    assert name in cli.COMMANDS, f'README names an unknown command {name!r}'
    module = importlib.import_module(cli.COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=name)
    module.add_arguments(parser)
    parser.parse_args(argv[1:])


@pytest.mark.slow
def test_readme_step_experiment_runs_as_written(tmp_path):
    """The README's short experiment (10 s, both axes) runs and writes its outputs."""
    (argv,) = [a for a in README_CLI if a[:1] == ['experiment'] and '--out' in a
               and 'runs/linear_step' in a]
    argv = [str(tmp_path / 'linear_step') if a == 'runs/linear_step' else a for a in argv]
    run = subprocess.run([sys.executable, '-m', 'hydroservo_ros', *argv], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = tmp_path / 'linear_step'
    assert (out / 'metrics.json').is_file() and (out / 'run.png').is_file()
    report = subprocess.run([sys.executable, '-m', 'hydroservo_ros', 'report',
                             str(out / 'bag')], cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)
    assert report.returncode == 0, report.stderr


def test_parameter_tables_of_docs_ros_are_current():
    """docs/ros.md's tables are what tools/ros_param_table.py makes from the specs now."""
    sys.path.insert(0, str(ROOT / 'tools'))
    try:
        import ros_param_table
    finally:
        sys.path.pop(0)
    doc = (ROOT / 'docs' / 'ros.md').read_text()
    table = doc.split(ros_param_table.BEGIN, 1)[1].split(ros_param_table.END, 1)[0]
    assert table.strip() == ros_param_table.tables().strip(), \
        'run: .venv/bin/python tools/ros_param_table.py --write docs/ros.md'


def test_readme_says_which_ament_tests_skip_and_what_the_first_run_compiles():
    import inspect

    from hydroservo_ros import progress
    text = ' '.join(README.read_text().split())
    for name, package in (('test_flake8.py', 'ament_flake8'),
                          ('test_copyright.py', 'ament_copyright')):
        assert f'`{name}` ({package})' in text
        assert f"find_spec('{package}') is None" in (ROOT / 'test' / name).read_text()
    assert '`compiling kernels (first run only ...)`' in text
    assert "note('compiling kernels (first run only" in inspect.getsource(progress.compile_note)
