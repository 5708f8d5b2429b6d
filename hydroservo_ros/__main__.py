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

"""Command-line interface: ``python -m hydroservo_ros COMMAND ...``.

Each command lives in its own module, which provides ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so ``--help`` is fast
and a command's optional dependencies do not burden the others.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

import hydroservo_ros

#: command -> (module, help); the module provides add_arguments(parser) and run(args).
COMMANDS: dict[str, tuple[str, str]] = {
    'experiment': ('hydroservo_ros.experiment.cli',
                   'run an experiment on the simulated bench: bag, metrics.json, figure'),
    'report': ('hydroservo_ros.experiment.report_cli',
               'metrics and figure from any bag with the bench topics'),
    'bench': ('hydroservo_ros.experiment.benchmark',
              'measure simulation speed (real-time factor) and accuracy'),
    'linearize': ('hydroservo_ros.control.linearization',
                  'linearized model of eqs (4)-(8) at an operating point'),
    'tune-linear': ('hydroservo_ros.control.tuning',
                    'Bode-criterion tuning of the P-PI cascade (needs the tuning extra)'),
    'smc-bounds': ('hydroservo_ros.experiment.smc_bounds',
                   'check the sliding-mode gain conditions (31) and (33)'),
    'compare': ('hydroservo_ros.experiment.compare',
                "reproduce the paper's controller comparison"),
    'rig-emulator': ('hydroservo_ros.can.emulator',
                     'the bench model behind the CAN protocol (virtual or socketcan bus)'),
    'sweep': ('hydroservo_ros.experiment.sweep',
              'Monte Carlo robustness sweep under parametric uncertainty'),
    'tune': ('hydroservo_ros.experiment.tune', 'optimize controller gains by simulation'),
    'identify': ('hydroservo_ros.identification.cli',
                 'fit the bench model to recorded bags: an identified bench file'),
}


def _available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def build_parser() -> argparse.ArgumentParser:
    """Parser with a subcommand for every command whose module is installed."""
    parser = argparse.ArgumentParser(
        prog='python -m hydroservo_ros',
        description='Simulation, control and analysis of the hydraulic test bench.')
    parser.add_argument('--version', action='version',
                        version=f'hydroservo_ros {hydroservo_ros.__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, (module, help_text) in COMMANDS.items():
        if _available(module):
            sub.add_parser(name, help=help_text, description=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] in COMMANDS and _available(COMMANDS[argv[0]][0]):
        name = argv[0]
        module = importlib.import_module(COMMANDS[name][0])
        sub = argparse.ArgumentParser(prog=f'python -m hydroservo_ros {name}',
                                      description=COMMANDS[name][1])
        module.add_arguments(sub)
        args = sub.parse_args(argv[1:])
        return int(module.run(args) or 0)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return 2


if __name__ == '__main__':
    sys.exit(main())
