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

"""sim_graph: the simulated bench composed, plant_sim, reference(s), controller(s) in ONE process.

    ros2 run hydroservo_ros sim_graph --controller smc --variant sigmoid --axis compression
        --profile sine [--clock lockstep] [--config-dir DIR] [--controller-params FILE]
        [--executor events|single] [--realtime-priority N] [--cpu-affinity CPUS]
        [--ros-args --log-level warn ...]

    ros2 launch hydroservo_ros sim.launch.py process:=composed ...   # the same, from launch

Composition as rclpy does it (ros2/examples, ``examples_rclpy_executors/composed.py``): the
nodes are built in one context and spun by one executor
(:func:`hydroservo_ros.nodes.common.run_nodes`, with the shutdown of every node: each
controller's final neutral command, exit code 0 on SIGINT/SIGTERM). No model or control code
here: the nodes are the node classes of the separate processes.

Options
    Those of sim.launch.py, with the same names, choices and defaults: ``--controller``,
    ``--variant``, ``--axis`` (``both``: a reference and a controller per axis, suffixed
    ``_<axis>``), ``--profile``, ``--clock``, ``--config-dir`` (default: the shipped
    config/), ``--controller-params``; and ``--executor`` (default: the nodes' ``executor``
    parameter, ``events`` in the shipped files), which sets the ``executor`` parameter of
    every node: one process spins one executor; ``--realtime-priority`` and
    ``--cpu-affinity`` (e.g. ``1``: every thread on CPU 1) likewise set those parameters of
    every node (launch arguments ``realtime_priority``, ``cpu_affinity``).

Parameters and names
    Which nodes, named how, with which parameters is :mod:`hydroservo_ros.graph`, the
    description sim.launch.py starts as separate processes: so both give the same nodes,
    names, topics and parameter values. Each node gets them as its own command line
    (``cli_args``: ``--ros-args -r __node:=<name> --params-file ...``; a parameter dict is
    written to a temporary ``/**`` file of that node alone, as launch_ros does).
    ``--ros-args`` given to sim_graph are global: they reach every node of the process
    (``--log-level``, ``-r __ns:=/bench``, a ``--params-file`` whose sections name single
    nodes, ``plant_sim: ros__parameters: ...``). A parameter file or ``-p`` value a node
    does not know fails the start-up in one line naming the node and the parameter, exit
    code 1; a bad choice or a missing file is exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
from pathlib import Path
import sys
import tempfile
from typing import Any, Callable

from hydroservo_ros import graph
from hydroservo_ros.nodes import intra_process
from hydroservo_ros.nodes.common import NodeFactory, run_nodes
from hydroservo_ros.nodes.options import EXECUTORS
from hydroservo_ros.params import ParameterError
import yaml

PROG = 'sim_graph'
#: executable (hydroservo_ros.graph.NodeSpec) -> its node class in hydroservo_ros.nodes.<it>.
NODE_CLASSES = {'plant_sim': 'PlantSimNode', 'reference': 'ReferenceNode',
                'smc_controller': 'SmcControllerNode',
                'linear_controller': 'LinearControllerNode'}


def parser() -> argparse.ArgumentParser:
    """Return the argument parser: the launch arguments of sim.launch.py, and --executor."""
    p = argparse.ArgumentParser(
        prog=PROG, description='plant_sim, reference(s) and controller(s) of the simulated '
        'bench in one process on one executor; --ros-args after the options reach every node',
        epilog='Parameter files: those of sim.launch.py (--config-dir, default the shipped '
        'config/). Nodes, launch arguments and parameters: docs/ros.md of the package source.')
    p.add_argument('--controller', choices=graph.CONTROLLERS, default='smc',
                   help='position controller (default: %(default)s)')
    p.add_argument('--variant', choices=graph.VARIANTS, default='sigmoid',
                   help='sliding-mode variant, smc only (default: %(default)s)')
    p.add_argument('--axis', choices=graph.AXIS_CHOICES, default='compression',
                   help='axis driven by the reference and the controller; both: one of each '
                        'per axis (default: %(default)s)')
    p.add_argument('--profile', choices=graph.PROFILES, default='sine',
                   help='reference profile, profile.kind (default: %(default)s)')
    p.add_argument('--clock', choices=graph.CLOCKS, default='realtime',
                   help='lockstep: plant_sim advances one sample when the controllers '
                        'answered it and publishes /clock (default: %(default)s)')
    p.add_argument('--config-dir', type=Path, default=None,
                   help='directory of the parameter files (default: the shipped config/)')
    p.add_argument('--controller-params', type=Path, default=None,
                   help='controller parameter file (default: <config-dir>/'
                        '<controller>_controller.yaml)')
    p.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                   help="SCHED_FIFO priority of the process, 1-99, set as every node's "
                        'realtime_priority parameter; 0: the default scheduler (default: '
                        "the nodes' files and defaults, SCHED_FIFO 50)")
    p.add_argument('--cpu-affinity', default='', metavar='CPUS',
                   help='CPUs of every thread of the process in taskset -c form (1, 0-1), '
                        "set as every node's cpu_affinity parameter; '': every CPU (default)")
    p.add_argument('--lockstep-wait-for', default='', metavar='NODES',
                   help="lockstep: plant_sim's lockstep_wait_for, the nodes (e.g. recorder) "
                        'that must subscribe to the positions before sample 0 (default: none)')
    p.add_argument('--no-intra-process', action='store_true',
                   help='take every message through DDS, also between the nodes of the '
                        'process (default: the topics the process publishes are delivered '
                        'in-process, hydroservo_ros.nodes.intra_process, and written to '
                        'DDS by a thread of their own in real time, nodes.dds_writer)')
    p.add_argument('--executor', choices=EXECUTORS, default=None,
                   help="the process's executor, set as every node's executor parameter "
                        "(default: the nodes' parameter files, events if they say nothing)")
    return p


def default_config_dir() -> Path:
    """Return the shipped parameter files' directory (where config/bench.yaml is)."""
    from hydroservo_ros.model.parameters import default_config_path
    return default_config_path().parent


def specs(options: argparse.Namespace) -> list[graph.NodeSpec]:
    """Return the graph's nodes for the parsed ``options`` (hydroservo_ros.graph)."""
    directory = options.config_dir or default_config_dir()
    out = graph.sim_specs(directory, controller=options.controller, variant=options.variant,
                          axis=options.axis, profile=options.profile, clock=options.clock,
                          controller_params=options.controller_params or '',
                          wait_for=options.lockstep_wait_for)
    if options.executor is not None:
        out = [graph.NodeSpec(s.executable, s.name,
                              s.parameters + ({'executor': options.executor},)) for s in out]
    return graph.with_scheduling(out, options.realtime_priority, options.cpu_affinity)


def build_order(nodes: list[graph.NodeSpec]) -> list[graph.NodeSpec]:
    """Return ``nodes`` in the order they are built: plant_sim last.

    plant_sim publishes its first sample as it starts (in lockstep: sample 0, which it then
    holds until the controllers answer it, published again only after ``lockstep_timeout``);
    built last, the references and controllers already subscribe.
    """
    return ([s for s in nodes if s.executable != 'plant_sim']
            + [s for s in nodes if s.executable == 'plant_sim'])


def node_cli_args(spec: graph.NodeSpec, directory: Path) -> list[str]:
    """Return the node-local command line of ``spec`` (its name and parameters).

    A parameter dict is written to ``directory`` as a ``/**`` parameter file: as a node's
    own ``cli_args`` it reaches that node only.
    """
    args = ['--ros-args', '-r', f'__node:={spec.name}']
    for index, params in enumerate(spec.parameters):
        if isinstance(params, dict):
            path = directory / f'{spec.name}_{index}.yaml'
            path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}},
                                           default_flow_style=False))
            params = str(path)
        args += ['--params-file', os.fspath(params)]
    return args


def factory(spec: graph.NodeSpec, cli_args: list[str]) -> Callable[[], Any]:
    """Return the callable that builds the node of ``spec`` with ``cli_args``."""
    module = importlib.import_module(f'hydroservo_ros.nodes.{spec.executable}')
    cls = getattr(module, NODE_CLASSES[spec.executable])
    return lambda: cls(cli_args=cli_args)


def main(args: list[str] | None = None) -> int:
    """Run the composed graph until SIGINT/SIGTERM.

    Args:
        args: The command line without the program name (options, then ``--ros-args``);
            None for ``sys.argv[1:]``.

    Returns:
        0 after a normal stop, 1 if a node's parameters are invalid, 2 for a bad option or
        parameter file.
    """
    from rclpy.utilities import remove_ros_args
    argv = sys.argv[1:] if args is None else list(args)
    options = parser().parse_args(remove_ros_args([PROG, *argv])[1:])
    with tempfile.TemporaryDirectory(prefix='hydroservo_sim_graph_') as tmp:
        try:
            graph_specs = build_order(specs(options))
            nodes: list[NodeFactory] = [
                (spec.name, factory(spec, node_cli_args(spec, Path(tmp))))
                for spec in graph_specs]
        except (ParameterError, ValueError, OSError) as exc:
            print(f'{PROG}: {exc}', file=sys.stderr)
            return 2
        if not options.no_intra_process:
            # In lockstep the loop never idles: a writer thread would wait for the GIL
            # while its queue grew, and nothing is gained where no deadline is missed.
            intra_process.install(graph.published_topics(graph_specs),
                                  dds_thread=options.clock != 'lockstep')
        try:
            # args None: rclpy reads sys.argv (the global --ros-args) and run_nodes ignores
            # the second SIGINT at exit, as every node's main does.
            return run_nodes(nodes, None if args is None else [PROG, *argv])
        finally:
            intra_process.uninstall()


if __name__ == '__main__':
    raise SystemExit(main())
