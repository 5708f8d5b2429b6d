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

"""The simulated bench's graph: which nodes, named how, with which parameters.

One description for both ways of running it: launch/sim.launch.py turns each
:class:`NodeSpec` into a ``launch_ros`` ``Node`` (one process per node), and
:mod:`hydroservo_ros.nodes.sim_graph` builds the same nodes in one process (``cli_args``).
So the composed graph has the nodes, names, topics and parameters of the separate one.

plant_sim gets config/bench.yaml (the bench model) and then config/plant_sim.yaml (its node
keys), so the bench numbers exist once; with ``clock='lockstep'`` a dict after them
(use_sim_time, clock_mode, lockstep_axes: keys in neither file). For the other nodes the
node's section of its parameter file is read and the choices are applied to it
(:func:`node_parameters`), and the result is passed as one parameter dict: rcl lets a node's
own section of a parameter file win over ``/**`` overrides whatever their order, so a file
plus an override dict could silently ignore the choice.

No rclpy and no launch here: the launch file imports it, and so may any tool.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from typing import Any, Union

from hydroservo_ros import topics
from hydroservo_ros.model.measurement import AXES

CONTROLLERS = ('linear', 'smc')
VARIANTS = ('classic', 'feedforward', 'sigmoid')
PROFILES = ('hold', 'step', 'sine', 'trapezoid', 'excite')
CLOCKS = ('realtime', 'lockstep')
#: ``axis`` choices: one axis, or a reference and a controller per axis.
AXIS_CHOICES = AXES + ('both',)
#: How the nodes of the graph run: one process each, or all in one (sim_graph).
PROCESSES = ('separate', 'composed')

#: A node's parameters as launch_ros takes them: a parameter file path or a dict.
Parameters = Union[str, dict]


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Attributes:
        executable: Its console script and module (``hydroservo_ros.nodes.<executable>``).
        name: Its node name (the executable's, or suffixed ``_<axis>`` with two axes).
        parameters: Parameter files and dicts, in the order they apply (launch_ros order).
    """

    executable: str
    name: str
    parameters: tuple[Parameters, ...]


def check(name: str, value: str, allowed: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``allowed``.

    Raises:
        ValueError: naming the choice, its value and the allowed values.
    """
    if value not in allowed:
        raise ValueError(f'{name} {value!r} not allowed; allowed: {", ".join(allowed)}')
    return value


def node_parameters(path: str | os.PathLike, node_name: str, overrides: dict) -> dict:
    """Return the ``node_name`` section of parameter file ``path`` with ``overrides`` applied.

    Nested maps are merged key by key (``{'profile': {'kind': 'step'}}`` changes only
    ``profile.kind``).
    """
    from hydroservo_ros.params import read_ros_params

    def merge(base: dict, extra: dict) -> dict:
        out = dict(base)
        for key, value in extra.items():
            if isinstance(value, dict) and isinstance(out.get(key), dict):
                out[key] = merge(out[key], value)
            else:
                out[key] = value
        return out
    return merge(read_ros_params(path, node_name), overrides)


def clock_parameters(clock: str, clock_mode: bool = True) -> dict[str, Any]:
    """Return the parameters of ``clock='lockstep'`` (use_sim_time, clock_mode), or none.

    Args:
        clock: realtime | lockstep.
        clock_mode: Include ``clock_mode`` (the recorder has no such parameter).
    """
    if check('clock', clock, CLOCKS) == 'realtime':
        return {}
    return {'use_sim_time': True, **({'clock_mode': 'lockstep'} if clock_mode else {})}


def plant_spec(directory: str | os.PathLike, clock: str = 'realtime',
               axis: str = 'compression', wait_for: str = '') -> NodeSpec:
    """Return plant_sim: bench.yaml, then plant_sim.yaml (and the lockstep dict).

    With ``clock='lockstep'`` it waits for the commands of ``axis`` (or both), the axes the
    controllers drive, and sample 0 for the nodes named in ``wait_for``
    (``lockstep_wait_for``, e.g. ``recorder``; ignored in real time).
    """
    extra = clock_parameters(clock)
    if extra:
        extra['lockstep_axes'] = check('axis', axis, AXIS_CHOICES)
        if wait_for:
            extra['lockstep_wait_for'] = wait_for
    return NodeSpec('plant_sim', 'plant_sim',
                    (os.path.join(directory, 'bench.yaml'),
                     os.path.join(directory, 'plant_sim.yaml')) + ((extra,) if extra else ()))


def controller_specs(directory: str | os.PathLike, controller: str = 'smc',
                     variant: str = 'sigmoid', axis: str = 'compression',
                     profile: str = 'sine', clock: str = 'realtime',
                     controller_params: str | os.PathLike = '') -> list[NodeSpec]:
    """Return the reference and controller nodes for the axis, controller, profile.

    With ``axis='both'`` one reference and one controller per axis, their node names
    suffixed with the axis (the parameters come as one dict, so the file's section name
    still fits).

    Args:
        directory: Directory of the parameter files.
        controller: linear | smc.
        variant: classic | feedforward | sigmoid (smc only).
        axis: compression | traction | both.
        profile: hold | step | sine | trapezoid | excite (``profile.kind``).
        clock: realtime | lockstep.
        controller_params: Controller parameter file ('': the directory's
            ``<controller>_controller.yaml``).
    """
    check('controller', controller, CONTROLLERS)
    check('axis', axis, AXIS_CHOICES)
    check('profile', profile, PROFILES)
    params_file = (str(controller_params) if str(controller_params)
                   else os.path.join(directory, f'{controller}_controller.yaml'))
    executable = f'{controller}_controller'
    specs = []
    for one in AXES if axis == 'both' else (axis,):
        suffix = f'_{one}' if axis == 'both' else ''
        overrides: dict[str, Any] = {'axis': one, **clock_parameters(clock)}
        if controller == 'smc':
            overrides['variant'] = check('variant', variant, VARIANTS)
        reference = node_parameters(os.path.join(directory, 'reference.yaml'), 'reference',
                                    {'axis': one, 'profile': {'kind': profile},
                                     **clock_parameters(clock)})
        specs += [
            NodeSpec('reference', f'reference{suffix}', (reference,)),
            NodeSpec(executable, f'{executable}{suffix}',
                     (node_parameters(params_file, executable, overrides),)),
        ]
    return specs


def recorder_awaits(axis: str = 'compression') -> str:
    """Return the recorder's ``await_publishers`` for a lockstep run of ``axis`` (or both).

    The valve commands and references of the controlled axes: with plant_sim's
    ``lockstep_wait_for: recorder``, sample 0 then waits until the recorder has matched the
    controllers' and references' publishers as well as the plant's, and the bag holds the
    whole run (in CI the recorder once matched a controller 1.6 s of simulated time late).
    """
    axes = AXES if check('axis', axis, AXIS_CHOICES) == 'both' else (axis,)
    return ','.join(t for one in axes for t in (topics.valve_cmd(one), topics.reference(one)))


def with_scheduling(specs: list[NodeSpec], priority: int | None = None,
                    cpu_affinity: str = '') -> list[NodeSpec]:
    """Return ``specs`` with ``realtime_priority`` and ``cpu_affinity`` set last where given.

    Args:
        specs: The nodes.
        priority: SCHED_FIFO priority (1-99), 0 for the default scheduler; None: as the files
            and the nodes' defaults say (SCHED_FIFO 50 for the loop's nodes).
        cpu_affinity: CPU list in ``taskset -c`` form; '': as the files say.

    Raises:
        ValueError: a priority outside 0-99, or a CPU list this machine cannot run
            (:mod:`hydroservo_ros.scheduling`).
    """
    from hydroservo_ros.scheduling import check_realtime_priority, parse_cpu_list
    extra: dict[str, Any] = {}
    if priority is not None:
        extra['realtime_priority'] = check_realtime_priority(priority)
    if parse_cpu_list(cpu_affinity):
        extra['cpu_affinity'] = cpu_affinity
    if not extra:
        return specs
    return [NodeSpec(s.executable, s.name, s.parameters + (extra,)) for s in specs]


def published_topics(specs: list[NodeSpec]) -> frozenset[str]:
    """Return the 1 kHz topics the nodes of ``specs`` publish: what a composed process serves.

    plant_sim every sensor topic of both axes, a reference its axis's reference, a controller
    its axis's valve command (the axis is its parameter dict's ``axis``).
    """
    out: set[str] = set()
    for spec in specs:
        axis = next((p['axis'] for p in spec.parameters
                     if isinstance(p, dict) and 'axis' in p), 'compression')
        if spec.executable == 'plant_sim':
            out.update(topics.sensor_topics(AXES))
        elif spec.executable == 'reference':
            out.add(topics.reference(axis))
        elif spec.executable.endswith('_controller'):
            out.add(topics.valve_cmd(axis))
    return frozenset(out)


def at_sample_period(specs: list[NodeSpec], period: float) -> list[NodeSpec]:
    """Return ``specs`` with the controllers discretized at ``period`` and references at 1/it.

    The rig's samples come at the bridge's frame period (:mod:`hydroservo_ros.can.period`),
    whatever the controller files say (their 1 ms is plant_sim's): set last, it wins.

    Raises:
        ValueError: a period that is not positive.
    """
    if not period > 0.0:
        raise ValueError(f'sample period {period!r} s: must be positive')
    extra = {'reference': {'rate': 1.0 / period}}
    extra.update({f'{c}_controller': {'control_period': period} for c in CONTROLLERS})
    return [NodeSpec(s.executable, s.name, s.parameters + (extra[s.executable],))
            if s.executable in extra else s for s in specs]


def sim_specs(directory: str | os.PathLike, controller: str = 'smc', variant: str = 'sigmoid',
              axis: str = 'compression', profile: str = 'sine', clock: str = 'realtime',
              controller_params: str | os.PathLike = '', wait_for: str = '') -> list[NodeSpec]:
    """Return the simulated bench without recorder: plant_sim, then reference(s), controller(s).

    The arguments are those of :func:`controller_specs`, and ``wait_for``, plant_sim's
    (:func:`plant_spec`).
    """
    return [plant_spec(directory, clock, axis, wait_for)] + controller_specs(
        directory, controller, variant, axis, profile, clock, controller_params)
