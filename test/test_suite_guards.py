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

"""The suite cannot vanish: no test module skips at import.

launch_testing's pytest plugin imports every test module while the test directory is
collected; a module-level ``pytest.importorskip`` or ``pytest.skip`` there skips the whole
directory ("1 skipped", exit code 5). Optional packages are skipped per test or with a
``pytestmark`` (test/requires.py).
"""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

TEST_DIR = Path(__file__).resolve().parent
SKIPS = ('importorskip', 'skip')


def module_level_skips(source: str) -> list[int]:
    """Return the lines of the importorskip / skip calls that run when the module is imported.

    Function and class bodies run later (a class body runs at import, so it counts);
    if, try, with and loops at module level run at import.
    """
    found: list[int] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                for default in child.args.defaults + child.args.kw_defaults:
                    if default is not None:
                        visit(default)
                for decorator in getattr(child, 'decorator_list', []):
                    visit(decorator)
                continue
            if isinstance(child, ast.Call):
                func = child.func
                name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
                if name in SKIPS:
                    found.append(child.lineno)
            visit(child)
    visit(ast.parse(source))
    return sorted(found)


def test_the_check_finds_module_level_skips():
    source = ('import pytest\n'
              "pytest.importorskip('x')\n"
              'if True:\n'
              "    pytest.skip('y', allow_module_level=True)\n"
              'from pytest import importorskip\n'
              "np = importorskip('numpy')\n"
              'def test_a():\n'
              "    pytest.importorskip('x')\n"
              'class TestB:\n'
              "    pytest.skip('z')\n"
              '    def test_c(self):\n'
              "        pytest.skip('w')\n")
    assert module_level_skips(source) == [2, 4, 6, 10]


def test_no_test_module_skips_at_import():
    offenders = {path.name: lines for path in sorted(TEST_DIR.glob('*.py'))
                 if (lines := module_level_skips(path.read_text()))}
    assert not offenders, ('skip inside the tests or with pytestmark (test/requires.py): '
                           f'{offenders}')


@pytest.mark.slow
def test_directory_collects_without_an_optional_extra(tmp_path):
    # As with pip install '.[test,fast,ros]' (no distributed) and launch_testing installed: a
    # directory of test_distributed.py and another module is collected, and the other runs.
    directory = tmp_path / 'test'
    directory.mkdir()
    for name in ('conftest.py', 'requires.py', 'test_distributed.py', 'test_progress.py'):
        (directory / name).write_text((TEST_DIR / name).read_text())
    code = ('import sys; sys.modules["distributed"] = None; import pytest; '
            f'sys.exit(pytest.main(["-q", "-p", "no:cacheprovider", "-rs", "{directory}"]))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=tmp_path, timeout=600)
    tail = result.stdout.strip().splitlines()[-1]
    assert result.returncode == 0, result.stdout[-3000:]
    assert ' passed' in tail and ' skipped' in tail, tail
    assert 'needs dask.distributed' in result.stdout
