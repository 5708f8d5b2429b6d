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

"""Write the parameter tables of the ROS nodes (docs/ros.md) from the parameter specs.

    python tools/ros_param_table.py            # print the tables (Markdown)
    python tools/ros_param_table.py --write docs/ros.md

With ``--write`` the text between the ``<!-- BEGIN PARAMETER TABLES -->`` and
``<!-- END PARAMETER TABLES -->`` markers of the file is replaced. Needs no ROS: every table
comes from :func:`hydroservo_ros.params.iter_specs` over the dataclasses each node declares.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hydroservo_ros.can.bridge import BridgeParams  # noqa: E402
from hydroservo_ros.control.linear import LinearParams  # noqa: E402
from hydroservo_ros.control.smc import SmcParams  # noqa: E402
from hydroservo_ros.model.parameters import BenchParams  # noqa: E402
from hydroservo_ros.nodes import options  # noqa: E402
from hydroservo_ros.params import format_number, iter_specs  # noqa: E402

BEGIN = '<!-- BEGIN PARAMETER TABLES -->'
END = '<!-- END PARAMETER TABLES -->'

#: (node, parameter file(s), dataclasses, read-only names or prefixes)
NODES = (
    ('plant_sim', 'config/plant_sim.yaml (node keys) + config/bench.yaml (bench model)',
     (options.PlantSimOptions, BenchParams), options.PLANT_SIM_READ_ONLY),
    ('reference', 'config/reference.yaml', (options.ReferenceNodeParams,),
     options.REFERENCE_READ_ONLY),
    ('linear_controller', 'config/linear_controller.yaml',
     (options.ControllerNodeOptions, LinearParams), options.CONTROLLER_READ_ONLY),
    ('smc_controller', 'config/smc_controller.yaml',
     (options.ControllerNodeOptions, SmcParams), options.CONTROLLER_READ_ONLY),
    ('recorder', 'config/recorder.yaml', (options.RecorderParams,),
     options.RECORDER_READ_ONLY),
    ('can_bridge', 'config/can_bridge.yaml (changes only while unconfigured)',
     (BridgeParams, options.BridgeNodeOptions), ('',)),
)


def _read_only(name: str, read_only: tuple[str, ...]) -> bool:
    return any(name == r or (r.endswith('.') and name.startswith(r)) or r == ''
               for r in read_only)


def _default(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return format_number(value)
    if value == '':
        return "''"
    return str(value)


def node_table(node: str, files: str, classes: tuple, read_only: tuple[str, ...]) -> str:
    """Return the Markdown table of one node's parameters."""
    lines = [f'#### {node}', '', f'Parameter file: {files}.', '',
             '| parameter | type | default | unit | allowed | set at run time | description |',
             '|---|---|---|---|---|---|---|']
    # every node also has its spin options (ParameterGroups adds them, read-only)
    read_only = tuple(read_only) + options.SPIN_READ_ONLY
    for cls in tuple(classes) + (options.spin_options_for(node),):
        for name, kind, spec, default in iter_specs(cls):
            unit = '' if spec.unit in ('', '-') else spec.unit
            allowed = spec.range_text()
            if unit and allowed.endswith(' ' + unit):
                allowed = allowed[:-len(unit) - 1]
            if kind is bool:
                allowed = 'true, false'
            elif kind is str and spec.choices is None and not spec.allowed:
                allowed = 'any string'
            runtime = 'no (read-only)' if _read_only(name, read_only) else 'yes'
            text = spec.description.replace('|', '\\|')
            lines.append(f'| `{name}` | {kind.__name__} | {_default(default)} | {unit} | '
                         f'{allowed} | {runtime} | {text} |')
    return '\n'.join(lines) + '\n'


def tables() -> str:
    """Return every node's table."""
    return '\n'.join(node_table(*entry) for entry in NODES)


def main(argv: list[str] | None = None) -> int:
    """Print the tables, or write them into a Markdown file between the markers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--write', type=Path, help='Markdown file with the markers')
    args = parser.parse_args(argv)
    text = tables()
    if args.write is None:
        sys.stdout.write(text)
        return 0
    doc = args.write.read_text()
    if BEGIN not in doc or END not in doc:
        sys.stderr.write(f'{args.write}: markers {BEGIN} / {END} not found\n')
        return 1
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    args.write.write_text(f'{head}{BEGIN}\n\n{text}\n{END}{tail}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
