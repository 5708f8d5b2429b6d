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

"""reference node: /<axis>/reference (position and velocity) at the control rate.

    ros2 run hydroservo_ros reference --ros-args --params-file config/reference.yaml
    ros2 param set /reference profile.kind step        # switch the profile at run time

The profile (hold, step, sine, trapezoid, excite: :class:`hydroservo_ros.experiment.profiles.
ProfileParams`, under ``profile.``) is evaluated by the core's ``profiles.evaluate_at`` at the
time since the profile started, clamped to the axis' stroke, which is read from the bench
parameter file (``bench_file``) so it is not a second copy of the number. With
``start_with_position`` (default) the profile time starts at the first /<axis>/position
message, so a plant that takes long to start (JIT compilation, a rig being powered) still sees
the whole profile, start delay included; until then the profile's value at time 0 is
published. In real time the node then keeps its position subscription only while it needs
it, for the excite profile's guard (below), and otherwise unsubscribes (and subscribes again
when the profile becomes excite): a 1 kHz subscription costs the process some 3-5 % of a
core, and in the composed graph its callback ran before the controller's on every sample
(issue 10). A NaN position is the controller's to refuse (neutral, ERROR). A valid profile
update takes effect at the next sample; with ``restart_on_change`` the profile time restarts
(its ``start_delay`` counts again from the update).

Lockstep (``clock_mode: lockstep``, launch argument ``clock:=lockstep``)
    No timer: one reference per /<axis>/position sample, stamped with that sample's stamp, at
    the profile time since the first sample (``rate`` and ``start_with_position`` are unused),
    so the controller can match the reference of each sample by its stamp, as the in-process
    runner evaluates the profile at each sample instant. From the second sample on, each
    sample's reference goes out when the sample before it arrives (its stamp: the last one
    plus the last interval), so the controller has it before the sample itself.

The excite profile (the identification experiment, docs/identification.md) has a position
guard: once a measured position leaves its band (``profiles.guard_band``) the node publishes a
NaN reference, so the controller latches a fault and holds the valve neutral, and reports ERROR
on /diagnostics until a new profile is set.
"""

from __future__ import annotations

import math
from typing import Any

from hydroservo_ros import messages, topics
from hydroservo_ros.experiment import bag
from hydroservo_ros.experiment.profiles import evaluate, evaluate_at, guarded
from hydroservo_ros.model.parameters import load_bench
from hydroservo_ros.nodes.common import (BenchNode, ConfigPublisher, DiagnosticsPublisher,
                                         fill_reference, message_payload, now_ns, NS_PER_S,
                                         ParameterGroups, REFERENCE, REFERENCE_QOS, run,
                                         SENSOR_QOS)
from hydroservo_ros.nodes.options import LoopSpinOptions, REFERENCE_READ_ONLY, ReferenceNodeParams
from hydroservo_ros.params import flatten, ParameterError

NODE_NAME = REFERENCE


class ReferenceNode(BenchNode):
    """Reference generator for one axis (see the module docstring).

    Raises:
        ParameterError: invalid or unknown parameters, or an unreadable bench file.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._timer = None
        self._diag_timer = None
        self.param_groups = ParameterGroups(self, [ReferenceNodeParams],
                                            read_only=REFERENCE_READ_ONLY,
                                            on_change=self._on_change, spin=LoopSpinOptions)
        params: ReferenceNodeParams = self.param_groups.objects[0]
        self.axis = params.axis
        bench = load_bench(params.bench_file or None)
        self.stroke = bench.axis(self.axis).cylinder.stroke
        self._params = params
        self._t0_ns: int | None = None
        self._plant_seen = False
        self._published = 0
        self._clamped = 0
        self._last = (math.nan, math.nan)
        self._guard_tripped = False
        self._lockstep = params.clock_mode == 'lockstep'
        self._t0_stamp: int | None = None     # lockstep: stamp of the first position sample
        self._last_stamp: int | None = None   # lockstep: stamp of the last position sample
        self._ahead: int | None = None        # lockstep: stamp of the reference sent ahead
        self._tau = 0.0                         # profile time of the last reference [s]

        from sensor_msgs.msg import JointState
        from std_msgs.msg import Header
        self._payload = message_payload(
            self, JointState(header=Header(frame_id=''), name=[self.axis], position=[0.0],
                             velocity=[0.0], effort=[]), bag.REFERENCE, self.axis, fill_reference)
        self._pub = self.create_bytes_publisher(JointState, topics.reference(self.axis),
                                                REFERENCE_QOS)
        self._position_sub = None
        self._update_position_subscription()
        self._diagnostics = DiagnosticsPublisher(self)
        self._config = ConfigPublisher(self)
        self._config.publish(flatten(params), stroke=self.stroke)
        self._make_timers(params, None)
        self.get_logger().info(
            f'{params.profile.kind} reference on {topics.reference(self.axis)} at '
            f'{params.rate:g} Hz, clamped to [0, {self.stroke:g}] m')

    def _make_timers(self, new: ReferenceNodeParams, old: ReferenceNodeParams | None) -> None:
        if (old is None or new.rate != old.rate) and not self._lockstep:
            if self._timer is not None:
                self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / new.rate, self._on_timer)
        if old is None or new.diagnostics_period != old.diagnostics_period:
            if self._diag_timer is not None:
                self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(new.diagnostics_period,
                                                 self._publish_diagnostics)

    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        params: ReferenceNodeParams = new[0]
        try:
            evaluate(params.profile, 0.0, self.stroke)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        previous = self._params
        self._params = params
        self._make_timers(params, previous)
        self._update_position_subscription()
        if params.profile != previous.profile:
            self._guard_tripped = False  # a new profile is the operator's restart
            if params.restart_on_change:
                self._t0_ns = None
                self._t0_stamp = self._last_stamp = self._ahead = None
            self.get_logger().info(f'profile now {params.profile}')
        self._config.publish(flatten(params), stroke=self.stroke)

    def _position_needed(self) -> bool:
        """Whether the node needs the positions: lockstep, the excite guard, the start."""
        return (self._lockstep or self._params.profile.kind == 'excite'
                or (self._params.start_with_position and not self._plant_seen))

    def _update_position_subscription(self) -> None:
        from sensor_msgs.msg import JointState
        needed = self._position_needed()
        if needed and self._position_sub is None:
            self._position_sub = self.create_decoded_subscription(
                JointState, topics.position(self.axis), self._on_position, SENSOR_QOS)
        elif not needed and self._position_sub is not None:
            self.destroy_subscription(self._position_sub)
            self._position_sub = None

    def _on_position(self, msg: Any) -> None:
        position = float(msg.position[0]) if len(msg.position) else math.nan
        if not self._guard_tripped and guarded(self._params.profile, position):
            # The excite guard: a NaN reference makes the controller latch a fault (neutral).
            self._guard_tripped = True
            self.get_logger().error(
                f'position guard: {position:.4f} m left the band of the '
                f'{self._params.profile.kind} profile; publishing NaN (controller neutral)')
        if not self._plant_seen:
            self._plant_seen = True
            self.get_logger().info(f'first {topics.position(self.axis)} message: profile '
                                   'time starts')
        if self._lockstep:
            self._lockstep_sample(msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec)

    def _lockstep_sample(self, stamp: int) -> None:
        """Publish the reference of sample ``stamp`` (unless sent already) and the next one's.

        The next sample's stamp is this one plus the last interval: sent ahead, the
        reference is at the controller before the sample is, so the loop does not wait for
        this node (one hop less per sample). A sample published again gets its reference
        again (the first one may have been lost).
        """
        if self._t0_stamp is None:
            self._t0_stamp = stamp
        last, self._last_stamp = self._last_stamp, stamp
        if stamp != self._ahead or stamp == last:
            self._publish_at(stamp, (stamp - self._t0_stamp) / NS_PER_S)
        if last is not None and stamp > last:
            self._ahead = stamp + (stamp - last)
            self._publish_at(self._ahead, (self._ahead - self._t0_stamp) / NS_PER_S)

    def _on_timer(self) -> None:
        t = now_ns(self)
        waiting = self._params.start_with_position and not self._plant_seen
        if self._t0_ns is None and not waiting:
            self._t0_ns = t
        self._publish_at(t, 0.0 if self._t0_ns is None else (t - self._t0_ns) / NS_PER_S)
        if self._position_sub is not None and self._plant_seen:
            self._update_position_subscription()   # (here: not in its own callback)

    def _publish_at(self, t: int, tau: float) -> None:
        """Publish the profile at its time ``tau`` [s], stamped ``t`` [ns]."""
        self._tau = tau
        pos, vel = evaluate_at(self._params.profile, tau, self.stroke)
        if self._guard_tripped:
            pos = vel = math.nan
        self._pub.publish(self._payload(t, pos, vel))
        self._published += 1
        self._clamped += pos <= 0.0 or pos >= self.stroke
        self._last = (pos, vel)

    def _publish_diagnostics(self) -> None:
        p = self._params
        # Real time: the profile time now; lockstep: that of the last sample's reference.
        elapsed = ((now_ns(self) - self._t0_ns) / NS_PER_S if self._t0_ns is not None
                   else self._tau)
        level = messages.WARN if self._clamped else messages.OK
        text = 'clamped to the stroke' if self._clamped else 'OK'
        if self._guard_tripped:
            level, text = messages.ERROR, 'position guard tripped: reference NaN'
        self._diagnostics.publish([messages.DiagnosticStatusData(
            level=level, name=f'{self.get_name()}: {self.axis}',
            message=text, hardware_id=self.axis,
            values={'profile': p.profile.kind, 'profile_time_s': f'{elapsed:.3f}',
                    'position_m': f'{self._last[0]:.6f}',
                    'velocity_m_s': f'{self._last[1]:.6f}',
                    'published': str(self._published), 'clamped_samples': str(self._clamped),
                    'stroke_m': f'{self.stroke:g}'})])
        self._clamped = 0


def main(args: list[str] | None = None) -> int:
    """Run the reference node until SIGINT/SIGTERM."""
    return run(ReferenceNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
