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

"""The controller protocol of the lockstep runner, and the base of compiled controllers.

Any object with ``reset()`` and ``update(t, measurement, reference) -> command`` can drive an
axis. Controllers whose law is a compiled kernel (see :mod:`hydroservo_ros.control.kernel`)
derive from :class:`KernelController`: the runner then runs the whole closed loop inside one
compiled function, about a hundred times faster than calling ``update`` every period, with
bit-identical results.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from hydroservo_ros.control.kinds import FAULT
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
import numpy as np


@runtime_checkable
class Controller(Protocol):
    """What the lockstep runner, the controller nodes and the CAN tests call."""

    def reset(self) -> None:
        """Forget all internal state (integrators, filters, faults)."""

    def update(self, t: float, measurement: AxisMeasurement, reference: Reference) -> float:
        """Return the valve command in [-1, 1] for the sample at time ``t`` [s]."""


class KernelController:
    """A controller whose law is compiled: a kind, a parameter vector and a state vector.

    Subclasses set ``kind`` and build ``params`` (float64 vector read by the law) and the
    initial ``state`` (float64 vector; element FAULT is the latched fault flag).

    Args:
        params: Parameter vector of the law.
        state_size: Length of the state vector (at least 1, for the fault flag).
    """

    kind: int = -1
    name: str = 'kernel'

    def __init__(self, params: np.ndarray, state_size: int) -> None:
        self.params = np.ascontiguousarray(params, dtype=float)
        self.state = np.zeros(max(1, state_size))
        self._meas = np.zeros(5)
        self.reset()

    def initial_state(self) -> np.ndarray:
        """State after ``reset()``; zeros unless a subclass needs otherwise."""
        return np.zeros_like(self.state)

    def reset(self) -> None:
        """Clear integrators, filters and the fault flag."""
        self.state[:] = self.initial_state()

    @property
    def fault(self) -> bool:
        """True after a non-finite input or output, until ``reset()``."""
        return bool(self.state[FAULT] != 0.0)

    def diagnostic_values(self) -> dict[str, str]:
        """Key/values of the law's own state for /diagnostics (none unless a law adds some)."""
        return {}

    def update(self, t: float, measurement: AxisMeasurement, reference: Reference) -> float:
        """Run the compiled law once (same code as the runner's compiled loop)."""
        from hydroservo_ros.control.kernel import controller_step  # laws import this module
        m = self._meas
        m[0] = measurement.position
        m[1] = measurement.pressure_bottom
        m[2] = measurement.pressure_rod
        m[3] = measurement.pressure_pump
        m[4] = measurement.load_force
        return float(controller_step(self.kind, self.params, self.state, t, m,
                                     reference.position, reference.velocity))
