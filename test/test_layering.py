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

"""Package layering: the control package does not depend on the experiment package.

Every module of hydroservo_ros/control is parsed with ast and each import found anywhere in
it, inside functions and classes included, is resolved to an absolute module name; so is a
literal module name given to importlib.import_module or __import__.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'hydroservo_ros'
FORBIDDEN = 'hydroservo_ros.experiment'


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> list[str]:
    """Return the absolute names of every module that ``source`` (``module``) imports."""
    package = module if is_package else module.rpartition('.')[0]
    names = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                prefix = '.'.join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            names.append(prefix)
            # from hydroservo_ros import experiment: the names may be modules
            names += [f'{prefix}.{alias.name}' for alias in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in ('import_module', '__import__') and node.args and isinstance(
                    node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.append(node.args[0].value)
    return names


def forbidden_imports(source: str, module: str, is_package: bool = False) -> list[str]:
    """Return the imports of ``source`` that reach into hydroservo_ros.experiment."""
    return sorted({n for n in imported_modules(source, module, is_package)
                   if n == FORBIDDEN or n.startswith(FORBIDDEN + '.')})


CONTROL_MODULES = sorted((PACKAGE / 'control').rglob('*.py'))


def test_control_package_is_found():
    names = {p.name for p in CONTROL_MODULES}
    assert {'__init__.py', 'bounds.py', 'smc.py', 'linear.py'} <= names


@pytest.mark.parametrize('path', CONTROL_MODULES, ids=lambda p: p.name)
def test_control_does_not_import_experiment(path):
    found = forbidden_imports(path.read_text(), _module_name(path), path.name == '__init__.py')
    assert not found, f'{path.relative_to(PACKAGE.parent)} imports {", ".join(found)}'


@pytest.mark.parametrize('source', [
    'from hydroservo_ros.experiment.batch import run_batch',
    'def f():\n    from hydroservo_ros.experiment.sweep import Progress\n',
    'class C:\n    def m(self):\n        import hydroservo_ros.experiment.tune as t\n',
    'def f():\n    from ..experiment import sweep\n',
    'from hydroservo_ros import experiment',
    'import importlib\nimportlib.import_module("hydroservo_ros.experiment.batch")',
])
def test_the_check_sees_every_form_of_import(source):
    assert forbidden_imports(source, 'hydroservo_ros.control.bounds')


def test_the_check_allows_model_imports():
    source = ('from hydroservo_ros.model import layout\nfrom . import smc\n'
              'def f():\n    import hydroservo_ros.experimental_x\n')
    assert not forbidden_imports(source, 'hydroservo_ros.control.bounds')
