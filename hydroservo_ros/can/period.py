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

"""The rig's sample period: the DBC cycle time of the position frames the bridge maps.

On the rig the controller computes on every position sample, and the bridge publishes one
per position frame, so the law must be discretized with that frame's ``GenMsgCycleTime``
(config/bench.dbc: 2 ms), not with plant_sim's 1 ms. rig.launch.py and the CAN fault suite
take the controllers' ``control_period`` and the reference's ``rate`` from here. No rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hydroservo_ros.can.bridge import load_bridge_params, resolve_config_file
from hydroservo_ros.can.codec import load_database
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.params import ParameterError


@dataclass(frozen=True)
class RigPeriod:
    """The sample period of the rig and where it comes from.

    Attributes:
        period: Cycle time of the position frames [s].
        dbc_file: The DBC it was read from.
        messages: The position messages of the mapping (one per axis, or one for both).
        command_period: The bridge's command frame period, ``1 / command_rate_hz`` [s].
    """

    period: float
    dbc_file: Path
    messages: tuple[str, ...]
    command_period: float

    @property
    def rate(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.period

    def describe(self) -> str:
        """Return one log line: the period, its source and the bridge's command period."""
        return (f'control period {self.period * 1e3:g} ms: GenMsgCycleTime of '
                f'{", ".join(self.messages)} in {self.dbc_file} (the bridge sends commands '
                f'every {self.command_period * 1e3:g} ms)')


def rig_period(bridge_file: str | Path) -> RigPeriod:
    """Return the sample period of the bridge parameter file ``bridge_file`` and its DBC.

    Raises:
        ParameterError: a position message without a cycle time, or the axes' position
            messages at different cycle times (one control period serves both), naming them.
    """
    bridge_file = Path(bridge_file)
    params = load_bridge_params(bridge_file)
    dbc_file = resolve_config_file(params.dbc_file, bridge_file.parent)
    db = load_database(dbc_file)
    names = tuple(dict.fromkeys(params.mapping.axis(a).position.message for a in AXES))
    cycles = {}
    for name in names:
        try:
            cycles[name] = db.get_message_by_name(name).cycle_time
        except KeyError:
            raise ParameterError(f'{dbc_file}: no position message {name!r} (mapping of '
                                 f'{bridge_file})') from None
    missing = [name for name, cycle in cycles.items() if not cycle]
    if missing:
        raise ParameterError(f'{dbc_file}: position message {", ".join(missing)} has no '
                             'GenMsgCycleTime: the control period of the controllers cannot '
                             'follow it')
    if len(set(cycles.values())) > 1:
        raise ParameterError(f'{dbc_file}: the position messages have different cycle times '
                             f'({", ".join(f"{n} {c} ms" for n, c in cycles.items())}); one '
                             'control period serves both axes')
    return RigPeriod(cycles[names[0]] / 1000.0, dbc_file, names, params.command_period)
