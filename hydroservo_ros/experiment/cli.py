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

"""CLI of ``python -m hydroservo_ros experiment``: one lockstep run on the simulated bench.

Writes ``OUT/bag`` (rosbag2, MCAP by default), ``OUT/metrics.json`` and ``OUT/run.png``; an
OUT holding any of them is refused before the run unless ``--force`` (:mod:`hydroservo_ros.claim`).
"""

from __future__ import annotations

import argparse
from datetime import datetime
import json
from pathlib import Path
import sys
import time

from hydroservo_ros.analysis.metrics import format_table
from hydroservo_ros.claim import add_force_argument, claim, OutputExistsError
from hydroservo_ros.control.registry import best, entries, make_controller
from hydroservo_ros.experiment.bag import BagError
from hydroservo_ros.experiment.options import (add_profile_arguments, profile_from_args,
                                               window_start)
from hydroservo_ros.experiment.outputs import RUN_OUTPUTS, write_outputs
from hydroservo_ros.experiment.profiles import check_within_stroke
from hydroservo_ros.experiment.runner import run_experiment
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.params import ParameterError
from hydroservo_ros.progress import compile_note


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``experiment``."""
    names = sorted(entries())
    parser.add_argument('--controller', choices=names, default=best(),
                        help='controller (default: %(default)s, the best available)')
    parser.add_argument('--controller-config', type=Path, default=None,
                        help='controller parameter file (default: the shipped config/<file>)')
    add_profile_arguments(parser)
    parser.add_argument('--axes', choices=('compression', 'traction', 'both'),
                        default='compression', help='simulated axes (default: %(default)s)')
    parser.add_argument('--bench', type=Path, default=None,
                        help='bench parameter file (default: the shipped config/bench.yaml)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default: %(default)s)')
    parser.add_argument('--out', type=Path, default=None,
                        help='output directory (default: runs/<time>_<controller>_<profile>)')
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Run the experiment and write its outputs; returns the exit code."""
    try:
        bench = load_bench(args.bench)
        profile = profile_from_args(args)
        axes = AXES if args.axes == 'both' else (args.axes,)
        for axis in axes:
            check_within_stroke(profile, args.duration, bench.axis(axis).cylinder.stroke)
        controllers = {axis: make_controller(args.controller, bench, axis,
                                             args.controller_config, args.period)
                       for axis in axes}
        out = args.out or Path('runs') / (
            f'{datetime.now():%Y%m%d-%H%M%S}_{args.controller}_{args.profile}')
        claim(out, RUN_OUTPUTS, args.force)
        # Two periods first: they load (or compile) the kernels, so that the real-time
        # factor printed is the simulation's, as README and `bench` measure it.
        compiling = compile_note('closed_loop')
        t0 = time.perf_counter()
        run_experiment(bench, controllers, profile, 2 * args.period, args.period)
        t1 = time.perf_counter()
        record = run_experiment(bench, controllers, profile, args.duration, args.period)
        simulated = time.perf_counter() - t1
        record.config['cli'] = {k: (str(v) if isinstance(v, Path) else v)
                                for k, v in vars(args).items()}
        t_start = window_start(args, profile)
        paths = write_outputs(record, out, args.storage, t_start)
    except (ParameterError, BagError, OutputExistsError, ValueError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    metrics = json.loads(paths['metrics'].read_text())
    where = 'both axes' if len(axes) > 1 else f'the {axes[0]} axis'
    # three significant digits below 1 s: a short run takes milliseconds
    took = f'{simulated:.3g}' if simulated < 1.0 else f'{simulated:.2f}'
    print(f'{args.controller} on {profile.kind}: {args.duration:g} s of {where} '
          f'simulated in {took} s ({args.duration * len(axes) / simulated:.0f}x real '
          f'time, start-up excluded); kernels {"compiled" if compiling else "loaded"} in '
          f'{t1 - t0:.2f} s')
    print(format_table(metrics['metrics']))
    for kind, path in paths.items():
        print(f'{kind}: {path}')
    return 0


__all__ = ['add_arguments', 'run']
