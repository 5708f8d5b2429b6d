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

"""Controllers for the registry: linear, smc, smc_ff, smc_ff_sigmoid (each _adaptive), smc_st.

Each factory loads the law's parameters from a ROS parameter file (the shipped
config/linear_controller.yaml or config/smc_controller.yaml unless another path is given); the
four sliding-mode names share one file and differ only by ``variant``. The controllers use
their own plant constants from those files, never the bench's: the bench argument of the
factories is ignored on purpose.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, TypeVar

from hydroservo_ros.control import linear, smc
from hydroservo_ros.control.registry import ControllerEntry
from hydroservo_ros.model.parameters import BenchParams, default_config_path
from hydroservo_ros.nodes.options import ControllerNodeOptions, SpinOptions
from hydroservo_ros.params import from_mapping, ParameterError, read_ros_params, split_mapping

T = TypeVar('T')

LINEAR_CONFIG = 'linear_controller.yaml'
SMC_CONFIG = 'smc_controller.yaml'

#: Parameters every ROS node has, which may appear in any parameter file.
ROS_BUILTIN_KEYS = frozenset({'use_sim_time'})

#: Sliding-mode variant of each catalog name.
SMC_VARIANTS = {'smc': 'classic', 'smc_ff': 'feedforward', 'smc_ff_sigmoid': 'sigmoid',
                'smc_st': 'super_twisting'}


def load_law_params(cls: type[T], path: str | Path, node_name: str) -> T:
    """Load law parameters ``cls`` from the ``node_name`` section of a ROS parameter file.

    The controller nodes keep their own options (:class:`ControllerNodeOptions`: axis,
    timeouts; :class:`SpinOptions`: executor) in the same flat namespace; those are validated
    too, then left to the node.
    Any other unknown key is an error.

    Raises:
        ParameterError: naming the file and the offending parameter.
    """
    data = {k: v for k, v in read_ros_params(path, node_name).items()
            if k not in ROS_BUILTIN_KEYS}
    try:
        options, spin, law = split_mapping(data, ControllerNodeOptions, SpinOptions, cls)
        from_mapping(ControllerNodeOptions, options)
        from_mapping(SpinOptions, spin)
        return from_mapping(cls, law)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def linear_params(path: str | Path | None = None) -> linear.LinearParams:
    """Load the LinearParams of ``path`` (None: the shipped linear_controller.yaml)."""
    return load_law_params(linear.LinearParams, path or default_config_path(LINEAR_CONFIG),
                           linear.NODE_NAME)


def smc_params(path: str | Path | None = None, variant: str | None = None) -> smc.SmcParams:
    """Load the SmcParams of ``path`` (None: the shipped file), with ``variant`` if given."""
    params = load_law_params(smc.SmcParams, path or default_config_path(SMC_CONFIG),
                             smc.NODE_NAME)
    return params if variant is None else dataclasses.replace(params, variant=variant)


def _linear(bench: BenchParams, axis: str, path: Path | None,
            period: float) -> linear.LinearController:
    return linear.LinearController(linear_params(path), period)


def _linear_adaptive(bench: BenchParams, axis: str, path: Path | None,
                     period: float) -> linear.LinearController:
    params = dataclasses.replace(linear_params(path), deadzone='adaptive')
    params.validate('')
    return linear.LinearController(params, period)


def _smc_factory(name: str, adaptive: bool = False) -> Any:
    """Return the factory of entry ``name`` (its variant; the dead zone adaptive or fixed)."""
    def factory(bench: BenchParams, axis: str, path: Path | None,
                period: float) -> smc.SmcController:
        params = dataclasses.replace(smc_params(path, SMC_VARIANTS[name]),
                                     deadzone='adaptive' if adaptive else 'fixed')
        params.validate('')
        return smc.SmcController(params, period)
    return factory


def entries() -> list[ControllerEntry]:
    """Registry entries of the paper's four controllers."""
    return [
        ControllerEntry('linear', 'P-PI cascade with feed-forward and dead-zone compensation '
                        '(section 3.2)', _linear, LINEAR_CONFIG),
        ControllerEntry('linear_adaptive', 'P-PI cascade with adaptive dead-zone compensation '
                        '(section 6, ref. [23])', _linear_adaptive, LINEAR_CONFIG),
        ControllerEntry('smc', 'sliding mode nu = kp e + ks sign(e), eq (37)',
                        _smc_factory('smc'), SMC_CONFIG),
        ControllerEntry('smc_ff', 'sliding mode with model-based feed-forward, eqs (39)-(40)',
                        _smc_factory('smc_ff'), SMC_CONFIG),
        ControllerEntry('smc_ff_sigmoid', 'sliding mode with feed-forward and sigmoid, eqs (29), '
                        '(34)', _smc_factory('smc_ff_sigmoid'), SMC_CONFIG),
        ControllerEntry('smc_st', 'super-twisting (second-order) sliding mode with the '
                        'feed-forward of eqs (39)-(40), implicit discretization',
                        _smc_factory('smc_st'), SMC_CONFIG),
    ] + [
        ControllerEntry(f'{name}{smc.ADAPTIVE_SUFFIX}',
                        f'{name} with ks following the adaptive dead-zone estimate, (33) '
                        '(section 6, ref. [23])', _smc_factory(name, adaptive=True), SMC_CONFIG)
        for name in ('smc', 'smc_ff', 'smc_ff_sigmoid')
    ]
