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

"""The controller node shared by linear_controller and smc_controller (they differ in the law).

One node instance drives one axis (parameter ``axis``; the topics are the absolute names of
the table, /<axis>/..., so no namespace is needed and the parameter file's section is simply
the node name).

When it computes
    On every position message (the potentiometer sample), not on a timer: the sample period
    of the measurements *is* the control period (1 kHz from plant_sim, the frame period on
    the rig), the command leaves with the smallest latency, and there is no beat between a
    control timer and the sensor stream (a timer would sometimes use a sample twice and
    skip the next one). ``control_period`` is the nominal sample period; the law's filters,
    integrators and derivatives step by the real interval between the position samples'
    header stamps (the nominal period where a sample has no stamp, or the interval equals it
    within rounding: :func:`hydroservo_ros.control.filters.sample_interval`), so a late or
    bunched sample is integrated over the time that really passed. A watchdog timer
    publishes neutral when position messages stop.

Inputs and safety
    The node subscribes to the sensors its law reads, and only to those: the position for
    every law, the chamber and pump pressures for the sliding-mode feed-forward variants
    (:meth:`ControllerNode.required_channels`), and the reference. No law reads the load
    cell, and the P-PI law no pressure: each subscription of a 1 kHz topic costs the process
    3-5 % of a core (take, deserialisation, callback; issue 10), so a channel the law
    does not read is neither subscribed nor taken, and goes into the law's measurement
    vector as 0.0. A gain update that changes the channels (``variant``) subscribes or
    unsubscribes them; a newly subscribed one is stale until its first sample (neutral,
    then ``recovery_time``). The channels the law reads and the reference must be fresh
    (received within ``stale_timeout``, receive time of the node clock) and finite, else
    the node publishes neutral (0.0), logs a warning and reports WARN (stale) or ERROR (not
    finite, controller fault) on /diagnostics. Each distinct reason is logged once per
    neutral episode (until control resumes), whatever order the reasons come in, and in a
    later episode again at most once per ``REASON_LOG_PERIOD``.

Lockstep (``clock_mode: lockstep``, with use_sim_time; launch argument ``clock:=lockstep``)
    The law is computed once per sample, when the position, the other channels the law reads
    and the reference stamped with that sample's stamp have all arrived, whatever order DDS
    delivers them in, and from the first complete sample on (the in-process runner's
    sequence); the command carries that stamp, which tells plant_sim the
    sample it answers (:mod:`hydroservo_ros.experiment.lockstep`). Staleness is judged on
    simulated time; the timing monitor is off (simulated timing is regular by construction).

Timing
    With ``timing_monitor`` true (the default) a :class:`~hydroservo_ros.control.timing.\
TimingMonitor` watches the receive times of the position samples and the sensor-to-command
    delay (command time minus the sample's header stamp; samples stamped 0 are not counted).
    When the p95 interval over ``timing_window`` periods exceeds ``timing_max_interval`` control
    periods, one interval exceeds ``timing_max_gap`` periods, or the p95 delay exceeds
    ``timing_max_delay`` periods, the node publishes neutral, logs and reports ERROR with
    the measured figures ("timing: ..."), and resumes (after ``recovery_time``, like any
    neutral period) only when the timing has stayed inside the envelope for
    ``timing_recovery`` s. The loop the law was discretized for is a regular one at
    ``control_period``; a loop that cannot keep it is stopped, never run silently unstable.
    A regular loop at another period (the rig's 2 ms frames under plant_sim's 1 ms) stays
    inside that envelope: when the median of the last samples' stamp intervals is more than
    20 % off ``control_period``, the node warns (every 10 s) and /diagnostics carries
    ``period_mismatch``.

Fault latch and its reset
    The core controller latches a fault on any non-finite input or output
    (``KernelController.fault``) and then returns neutral until ``reset()``. The node resets
    it, and with it the law's integrator and filters, when the inputs have been fresh and
    finite for ``recovery_time`` seconds without interruption after any neutral period
    (stale, not finite or fault), if ``auto_reset`` is true. So a sensor glitch costs
    ``recovery_time`` of neutral and the loop restarts bumplessly from the fresh data (the
    filters re-initialise from the first sample); the valve is never driven from bad data.
    With ``auto_reset`` false the node stays neutral until ``ros2 param set <node>
    auto_reset true``.

Parameters
    The node options (:class:`ControllerNodeOptions`) and the law's gains share the node's
    flat namespace (``ros2 param set /smc_controller kp 5.0``). A gain update is validated by
    rebuilding the law's parameter dataclass; a valid one takes effect at the next sample and
    keeps the controller's state (integrator, filters).

Shutdown: neutral is published before the context is shut down, and the node keeps its
publisher 0.2 s more, so that subscribers in other processes read it (best effort: no
acknowledgment to wait for); an exception in a callback publishes neutral, is logged and
re-raised (the node then stops).
"""

from __future__ import annotations

from collections import deque
import math
import time
from typing import Any

from hydroservo_ros import messages, topics
from hydroservo_ros.control.base import KernelController
from hydroservo_ros.control.neutral_log import (describe_neutral, is_timing_reason,
                                                NeutralEpisode, TIMING_REMEDY)
from hydroservo_ros.control.timing import (DelayHistogram, period_mismatch, PERIOD_SAMPLES,
                                           TimingLimits, TimingMonitor)
from hydroservo_ros.experiment import bag
from hydroservo_ros.model.measurement import AxisMeasurement, Reference
from hydroservo_ros.nodes.common import (BenchNode, command_message, COMMAND_QOS,
                                         ConfigPublisher, DiagnosticsPublisher, fill_command,
                                         message_payload, now_ns, NS_PER_S, ParameterGroups,
                                         REFERENCE_QOS, SENSOR_QOS)
from hydroservo_ros.nodes.options import (CONTROLLER_READ_ONLY, ControllerNodeOptions,
                                          LoopSpinOptions)
from hydroservo_ros.scheduling import describe_current
from sensor_msgs.msg import JointState

#: Indices of the measurement channels (the order of AxisMeasurement after its stamp).
POSITION, PRESSURE_BOTTOM, PRESSURE_ROD, PRESSURE_PUMP, LOAD_FORCE = range(5)
CHANNEL_NAMES = ('position', 'pressure_bottom', 'pressure_rod', 'pressure_pump', 'load_force')
#: Lockstep: references kept by stamp (the reference node sends one sample ahead).
LOCKSTEP_REFERENCES = 8

#: Shortest time between two log lines of one neutral reason, over episodes [s].
REASON_LOG_PERIOD = 1.0
#: Shortest time between two warnings that the samples come at another period than the
#: law's (``control_period``; hydroservo_ros.control.timing.period_mismatch) [s].
PERIOD_WARN_PERIOD = 10.0

#: How long the final neutral command's publisher is kept before the node goes [s]
#: (:meth:`ControllerNode.on_shutdown`).
SHUTDOWN_HOLD = 0.2

#: States of the node, as reported on /diagnostics.
RUNNING = 'running'
WAITING = 'waiting for fresh data'


def joint_value(msg: Any, axis: str, field: str = 'position') -> float:
    """Value of joint ``axis`` (or of the first joint) in a JointState field, NaN if absent."""
    values = getattr(msg, field)
    names = msg.name
    index = names.index(axis) if axis in names else 0
    return float(values[index]) if index < len(values) else math.nan


class ControllerNode(BenchNode):
    """Base of the controller nodes: subscriptions, safety, parameters, diagnostics.

    Subclasses set :attr:`NODE_NAME` and :attr:`LAW_PARAMS` and implement
    :meth:`make_controller` and :meth:`required_channels`.

    Raises:
        ParameterError: invalid or unknown parameters (the message names the parameter).
    """

    NODE_NAME = 'controller'
    LAW_PARAMS: type = object

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self._diag_timer = None
        self._watchdog = None
        self.param_groups = ParameterGroups(
            self, [ControllerNodeOptions, self.LAW_PARAMS], read_only=CONTROLLER_READ_ONLY,
            on_change=self._on_change, spin=LoopSpinOptions)
        options, law = self.param_groups.objects
        self.axis = options.axis
        self.controller = self.make_controller(law, options.control_period)
        # Compile (numba) or load the cached law now, not at the first control step.
        self.make_controller(law, options.control_period).update(
            0.0, AxisMeasurement(0.0, 0.1, 2.0e6, 2.0e6, 1.0e7, 0.0), Reference(0.1, 0.0))
        self._required = self.required_channels(law)
        self._lockstep = options.clock_mode == 'lockstep'
        self._cache_options(options)

        self._meas = [math.nan] * 5
        self._stamps = [-1] * 5          # lockstep: header stamps of the 5 channels
        self._refs: dict[int, tuple[float, float]] = {}   # lockstep: references by stamp
        self._done_stamp = -1            # lockstep: the last sample computed
        self._meas_ns = [-(2 ** 62)] * 5
        self._ref_pos = math.nan
        self._ref_vel = math.nan
        self._ref_ns = -(2 ** 62)
        # Neutral until fresh data have arrived for recovery_time; in lockstep from the first
        # complete sample, as the in-process run (after a neutral period the wait holds).
        self._blocked = not self._lockstep
        self._good_since: int | None = None
        self._sample_s: float | None = None   # time of the last sample the law saw [s]
        self._epoch_ns: int | None = None     # the law's time 0: the first sample
        self._state = RUNNING if self._lockstep else WAITING
        self._reason = '' if self._lockstep else 'no data yet'
        self._episode_reasons: set[str] = set()   # logged since control last resumed
        self._episode = NeutralEpisode()          # the loud neutral's reminders
        if self._blocked:
            self._episode.neutral(now_ns(self))
        self._level = messages.WARN
        self._last_command = 0.0
        self._counts = {'computed': 0, 'neutral': 0, 'resets': 0, 'faults': 0, 'resent': 0}
        self._answer = (-1, 0.0)     # (stamp, value) of the last command published

        axis = self.axis
        self._command = message_payload(
            self, command_message(axis), bag.COMMAND, axis,
            lambda msg, stamp_ns, u: fill_command(msg, u, stamp_ns))
        self._cmd_pub = self.create_bytes_publisher(JointState, topics.valve_cmd(axis),
                                                    COMMAND_QOS)
        self.create_decoded_subscription(JointState, topics.position(axis), self._on_position,
                                         SENSOR_QOS)
        self._channel_subscriptions: dict[int, Any] = {}
        self._matched_slots: tuple[int, ...] = (POSITION,)
        self._subscribe_channels()
        self.create_decoded_subscription(JointState, topics.reference(axis),
                                         self._on_reference, REFERENCE_QOS)
        self._diagnostics = DiagnosticsPublisher(self)
        self._config = ConfigPublisher(self)
        self._make_timers()
        self._publish_config()
        self.get_logger().info(
            f'{self.controller.name} controller on axis {axis}: computes on every '
            f'{topics.position(axis)} sample, publishes {topics.valve_cmd(axis)}')

    # -- to be provided by the subclasses ----------------------------------------------------
    def make_controller(self, law: Any, control_period: float) -> KernelController:
        """Build the core controller for the law parameters ``law``."""
        raise NotImplementedError

    def required_channels(self, law: Any) -> tuple[int, ...]:
        """Measurement channels (indices) the law reads: subscribed, needed fresh and finite."""
        return (POSITION,)

    # -- parameters ----------------------------------------------------------------------------
    def _cache_options(self, options: ControllerNodeOptions) -> None:
        self._period = options.control_period
        self._stale_ns = int(options.stale_timeout * NS_PER_S)
        self._recovery_ns = int(options.recovery_time * NS_PER_S)
        self._auto_reset = options.auto_reset
        self._options = options
        period = options.control_period
        limits = TimingLimits(window=options.timing_window * period,
                              max_interval=options.timing_max_interval * period,
                              max_gap=options.timing_max_gap * period,
                              max_delay=options.timing_max_delay * period,
                              recovery=options.timing_recovery)
        old = getattr(self, '_timing', None)
        if old is None or old.limits != limits:
            self._timing = TimingMonitor(limits)
        if getattr(self, '_delays', None) is None:
            self._delays = DelayHistogram()   # between two /diagnostics reports: delay_p99_ms
            self._all_delays = DelayHistogram()   # since the start: delay_p99_total_ms
            # Intervals between the stamps of the samples received, since the start: a lost
            # or skipped sample shows as a longer one (stamp_interval_p99_total_ms).
            self._stamp_intervals = DelayHistogram()
            self._recent_intervals: deque[int] = deque(maxlen=PERIOD_SAMPLES)  # [ns]
            self._last_stamp_ns = 0
        # In lockstep the samples' timing is simulated time: regular by construction.
        self._timing_on = options.timing_monitor and not self._lockstep

    def _make_timers(self) -> None:
        options = self._options
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
        if self._watchdog is not None:
            self.destroy_timer(self._watchdog)
        self._diag_timer = self.create_timer(options.diagnostics_period,
                                             self._publish_diagnostics)
        self._watchdog = self.create_timer(max(1.0e-3, min(0.05, options.stale_timeout / 2.0)),
                                           self._on_watchdog)

    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        options, law = new
        controller = self.controller
        if law != old[1] or options.control_period != old[0].control_period:
            controller = self.make_controller(law, options.control_period)
            controller.state[:] = self.controller.state
        timers = (options.stale_timeout != old[0].stale_timeout
                  or options.diagnostics_period != old[0].diagnostics_period)
        # Validated: apply (rclpy stores the values right after this callback succeeds).
        self.controller = controller
        self._required = self.required_channels(law)
        self._subscribe_channels()
        self._cache_options(options)
        if timers:
            self._make_timers()
        changed = sorted(k for k, v in self._flat(new).items() if self._flat(old).get(k) != v)
        self.get_logger().info(f'parameters updated: {", ".join(changed)}')
        self._publish_config(new)

    @staticmethod
    def _flat(objects: list[Any]) -> dict[str, Any]:
        from hydroservo_ros.params import flatten
        out: dict[str, Any] = {}
        for obj in objects:
            out.update(flatten(obj))
        return out

    def _publish_config(self, objects: list[Any] | None = None) -> None:
        flat = self._flat(objects if objects is not None else self.param_groups.objects)
        self._config.publish(flat, control_period=self._period,
                             controllers={self.axis: self.controller.name})

    # -- subscriptions -------------------------------------------------------------------------
    def _subscribe_channels(self) -> None:
        """Subscribe to the channels the law reads besides the position; drop the others."""
        wanted = set(self._required) - {POSITION}
        for channel in sorted(set(self._channel_subscriptions) - wanted):
            self.destroy_subscription(self._channel_subscriptions.pop(channel))
            self._meas[channel] = math.nan
            self._meas_ns[channel] = -(2 ** 62)
            self._stamps[channel] = -1
        for channel in sorted(wanted - set(self._channel_subscriptions)):
            self._channel_subscriptions[channel] = self._channel_subscription(channel)
        self._matched_slots = (POSITION, *sorted(self._channel_subscriptions))

    def _channel_subscription(self, channel: int) -> Any:
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import FluidPressure
        axis = self.axis
        if channel == LOAD_FORCE:
            return self.create_decoded_subscription(WrenchStamped, topics.load_cell(axis),
                                                    self._on_load_cell, SENSOR_QOS)
        topic = {PRESSURE_BOTTOM: topics.pressure_bottom(axis),
                 PRESSURE_ROD: topics.pressure_rod(axis),
                 PRESSURE_PUMP: topics.PUMP_PRESSURE}[channel]
        return self.create_decoded_subscription(FluidPressure, topic,
                                                self._pressure_callback(channel), SENSOR_QOS)

    def _pressure_callback(self, channel: int):
        def callback(msg: Any) -> None:
            self._meas[channel] = msg.fluid_pressure
            self._meas_ns[channel] = now_ns(self)
            if self._lockstep:
                self._lockstep_input(channel, msg)
        return callback

    def _on_load_cell(self, msg: Any) -> None:
        self._meas[LOAD_FORCE] = msg.wrench.force.z
        self._meas_ns[LOAD_FORCE] = now_ns(self)
        if self._lockstep:
            self._lockstep_input(LOAD_FORCE, msg)

    def _on_reference(self, msg: Any) -> None:
        position = joint_value(msg, self.axis)
        velocity = joint_value(msg, self.axis, 'velocity')
        velocity = 0.0 if math.isnan(velocity) and len(msg.velocity) == 0 else velocity
        self._ref_ns = now_ns(self)
        if not self._lockstep:
            self._ref_pos, self._ref_vel = position, velocity
            return
        # Lockstep: the reference node sends the next sample's reference ahead of it.
        refs = self._refs
        refs[msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec] = (position, velocity)
        while len(refs) > LOCKSTEP_REFERENCES:
            del refs[next(iter(refs))]
        self._lockstep_input(None, msg)

    def _on_position(self, msg: Any) -> None:
        try:
            t = now_ns(self)
            previous = self._meas_ns[POSITION]
            if previous < 0:       # (a start-up with no positions shows here)
                self.get_logger().info(f'first {topics.position(self.axis)} sample received')
            self._meas[POSITION] = joint_value(msg, self.axis)
            self._meas_ns[POSITION] = t
            if self._lockstep:
                self._matched(POSITION, msg)
                return
            stamp = msg.header.stamp
            stamp_ns = stamp.sec * NS_PER_S + stamp.nanosec
            if self._last_stamp_ns > 0 and stamp_ns > self._last_stamp_ns:
                self._stamp_intervals.add(stamp_ns - self._last_stamp_ns)
                self._recent_intervals.append(stamp_ns - self._last_stamp_ns)
            self._last_stamp_ns = stamp_ns
            if previous >= 0 and t - previous > self._stale_ns:
                # The positions paused (this process stopped, or they stopped coming) for
                # longer than stale_timeout, and this sample came before the watchdog saw it
                # (the fault suite's SIGSTOP, 3 of 13 runs): the watchdog's case, not a timing
                # fault. The timing monitor's sample gap tripped here and held the valve
                # for timing_recovery plus a window (1.12 s) instead of recovery_time.
                self._timing.reset()
                self._neutral(t, self._no_position_reason(), messages.WARN, stamp_ns)
                return
            self._step(t, stamp_ns)
        except Exception as exc:
            self._fail(exc)
            raise

    def _matched(self, slot: int | None, msg: Any) -> None:
        """Lockstep: compute once every input of one sample, matched by stamp, is in."""
        if slot is not None:
            stamp = msg.header.stamp
            self._stamps[slot] = stamp.sec * NS_PER_S + stamp.nanosec
        stamps = self._stamps
        sample = stamps[POSITION]
        if sample == self._done_stamp:
            # plant_sim published this sample again: its command (best effort) was lost.
            if slot == POSITION and self._answer[0] == sample:
                self._cmd_pub.publish(self._command(sample, self._answer[1]))
                self._counts['resent'] += 1
            return
        if any(stamps[c] != sample for c in self._matched_slots):
            return
        reference = self._refs.get(sample)
        if reference is None:
            return
        self._ref_pos, self._ref_vel = reference
        self._done_stamp = sample
        self._step(now_ns(self), sample)

    def _lockstep_input(self, slot: int | None, msg: Any) -> None:
        try:
            self._matched(slot, msg)
        except Exception as exc:
            self._fail(exc)
            raise

    def _fail(self, exc: Exception) -> None:
        self._publish(0.0, self._unsolicited_stamp(now_ns(self)))
        self.get_logger().error(f'exception in the control step, neutral published: {exc!r}')

    def _on_watchdog(self) -> None:
        if self._lockstep and self._done_stamp < 0:
            return   # lockstep before its first sample: the plant waits, nothing to guard
        t = now_ns(self)
        if t - self._meas_ns[POSITION] > self._stale_ns:
            self._timing.reset()     # the samples stopped: the next one starts a new window
            self._neutral(t, self._no_position_reason(), messages.WARN)
        if self._blocked and self._episode.due(t):
            self.get_logger().warning(describe_neutral(self._episode.duration(t),
                                                       self._neutral_reason()))

    def _neutral_reason(self) -> str:
        """Why the valve is neutral now (the recovery wait included)."""
        if self._good_since is not None:
            return (f'{self._reason}, then recovering: inputs good, waiting recovery_time '
                    f'({self._options.recovery_time:g} s)' if self._reason else 'recovering')
        return self._reason

    def _no_position_reason(self) -> str:
        return f'no {CHANNEL_NAMES[POSITION]} for more than {self._options.stale_timeout:g} s'

    # -- the control step ----------------------------------------------------------------------
    def _bad_input(self, t: int) -> tuple[str, int] | None:
        """Reason and level if an input the law needs is stale or not finite, else None."""
        stale = self._stale_ns
        for channel in self._required:
            if t - self._meas_ns[channel] > stale:
                return f'{CHANNEL_NAMES[channel]} stale', messages.WARN
            if not math.isfinite(self._meas[channel]):
                return f'{CHANNEL_NAMES[channel]} not finite', messages.ERROR
        if t - self._ref_ns > stale:
            return 'reference stale', messages.WARN
        if not (math.isfinite(self._ref_pos) and math.isfinite(self._ref_vel)):
            return 'reference not finite', messages.ERROR
        return None

    def _value(self, channel: int) -> float:
        # A channel the law does not read is not subscribed (module docstring): 0.0.
        return self._meas[channel] if channel in self._required else 0.0

    def _step(self, t: int, stamp_ns: int = 0) -> None:
        bad = self._bad_input(t)
        if bad is not None:
            self._timing.reset()     # a pause of the inputs is the watchdog's, not a timing
            self._neutral(t, *bad, stamp_ns)
            return
        if self._timing_on and self._timing.sample(t):
            self._neutral(t, f'timing: {self._timing.reason}', messages.ERROR, stamp_ns)
            return
        if self._blocked:
            if self._good_since is None:
                self._good_since = t
            if not self._auto_reset or t - self._good_since < self._recovery_ns:
                self._publish(0.0, stamp_ns)
                self._counts['neutral'] += 1
                self._episode.neutral(t)
                return
            self.controller.reset()
            self._episode.resumed()
            self._counts['resets'] += 1
            self._blocked = False
            self._episode_reasons.clear()
            self._state = RUNNING
            self._reason = ''
            self._level = messages.OK
            self.get_logger().info(f'inputs fresh and finite for '
                                   f'{self._options.recovery_time:g} s: controller reset, '
                                   'control resumed')
        # The law's time is the sample's stamp (its instant on the plant or rig), so that its
        # filters use the real interval between samples (control.filters.sample_interval);
        # staleness and timing are judged on receive times above. An unstamped sample (stamp
        # 0) carries no timing: the law then steps by the nominal period. Seconds since the
        # node's first sample, not since the epoch: a double near 1.8e9 s resolves 0.24 us,
        # 0.024 % of a 1 ms period.
        if self._epoch_ns is None:
            self._epoch_ns = stamp_ns or t
        if stamp_ns:
            sample_s = (stamp_ns - self._epoch_ns) * 1e-9
        elif self._sample_s is not None:
            sample_s = self._sample_s + self._period
        else:
            sample_s = (t - self._epoch_ns) * 1e-9
        self._sample_s = sample_s
        measurement = AxisMeasurement(sample_s, self._meas[POSITION],
                                      self._value(PRESSURE_BOTTOM), self._value(PRESSURE_ROD),
                                      self._value(PRESSURE_PUMP), self._value(LOAD_FORCE))
        u = self.controller.update(sample_s, measurement,
                                   Reference(self._ref_pos, self._ref_vel))
        if self.controller.fault or not math.isfinite(u):
            self._counts['faults'] += 1
            self._neutral(t, 'controller fault (non-finite input or output)', messages.ERROR,
                          stamp_ns)
            return
        self._counts['computed'] += 1
        self._publish(u, stamp_ns)
        if stamp_ns:
            sent = now_ns(self)
            self._timing.delay(sent, sent - stamp_ns)
            self._delays.add(sent - stamp_ns)
            self._all_delays.add(sent - stamp_ns)

    def _neutral(self, t: int, reason: str, level: int, stamp_ns: int | None = None) -> None:
        self._publish(0.0, self._unsolicited_stamp(t) if stamp_ns is None else stamp_ns)
        self._counts['neutral'] += 1
        self._good_since = None
        self._episode.neutral(t)
        # Each distinct reason once per neutral episode, whatever order the reasons come in
        # (two alternating reasons used to log at every switch); a reason that comes back
        # in a later episode is logged again, at most once per REASON_LOG_PERIOD.
        if reason not in self._episode_reasons and self.warn_throttled(
                f'neutral: {reason}', f'neutral command: {reason}', REASON_LOG_PERIOD):
            self._episode_reasons.add(reason)
        self._blocked = True
        self._state = 'neutral'
        self._reason = reason
        self._level = level

    def _unsolicited_stamp(self, t: int) -> int:
        """Stamp of a command that answers no computed sample (watchdog, exception, shutdown).

        In real time ``t``, now. In lockstep the sample the plant waits for: the newest
        position sample if it is not answered yet, else the one after the last answered; never
        an answered sample's stamp. The node clock (/clock) can lag the positions under load,
        and a shutdown neutral stamped with it once took the stamp of a sample answered
        before, so that the bag held two commands for it.
        """
        newest = self._stamps[POSITION]
        if not self._lockstep or newest < 0:
            return t
        if newest > self._done_stamp:
            return newest
        return self._done_stamp + int(round(self._period * NS_PER_S))

    def _publish(self, u: float, stamp_ns: int) -> None:
        """Publish ``u`` stamped ``stamp_ns``: the stamp of the sample it answers, else now."""
        self._last_command = u
        self._answer = (stamp_ns, float(u))
        self._cmd_pub.publish(self._command(stamp_ns, float(u)))

    # -- diagnostics and shutdown ---------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        level = messages.OK if not self._blocked else self._level
        neutral_for = self._episode.duration(now_ns(self)) if self._blocked else 0.0
        if self._blocked and self._good_since is not None:
            level, message = messages.WARN, 'recovering: inputs good, waiting recovery_time'
        elif self._blocked:
            message = f'neutral for {neutral_for:.1f} s: {self._reason}'
        else:
            message = 'running'
        values = {'controller': self.controller.name, 'axis': self.axis,
                  'neutral_for_s': f'{neutral_for:.3f}', 'scheduling': describe_current(),
                  'fault_latched': str(self.controller.fault),
                  'last_command': f'{self._last_command:.6g}'}
        if self._blocked and is_timing_reason(self._reason):
            values['remedy'] = TIMING_REMEDY
        values.update({k: str(v) for k, v in self._counts.items()})
        figures = self._timing.figures()
        values.update({'timing_monitor': str(self._timing_on),
                       'timing_trips': str(self._timing.trips),
                       'interval_p95_ms': f'{figures["interval_p95"] * 1e3:.3f}',
                       'interval_max_ms': f'{figures["interval_max"] * 1e3:.3f}',
                       'delay_p50_ms': f'{figures["delay_p50"] * 1e3:.3f}',
                       'delay_p95_ms': f'{figures["delay_p95"] * 1e3:.3f}',
                       # over every command since the last report, not the window
                       'delay_p99_ms': f'{self._delays.quantile(0.99) * 1e3:.3f}',
                       'delays_counted': str(self._delays.count),
                       'delay_p99_total_ms': f'{self._all_delays.quantile(0.99) * 1e3:.3f}',
                       'delays_counted_total': str(self._all_delays.count),
                       'stamp_interval_p99_total_ms':
                           f'{self._stamp_intervals.quantile(0.99) * 1e3:.3f}',
                       'stamp_intervals_counted_total': str(self._stamp_intervals.count)})
        mismatch = period_mismatch(self._recent_intervals, self._period)
        if mismatch:
            values['period_mismatch'] = mismatch
            self.warn_throttled('period', mismatch, period=PERIOD_WARN_PERIOD)
        self._delays.reset()
        self._diagnostics.publish([messages.DiagnosticStatusData(
            level=level, name=f'{self.get_name()}: {self.axis}', message=message,
            hardware_id=self.axis, values=values)] + self.extra_statuses())

    def extra_statuses(self) -> list[messages.DiagnosticStatusData]:
        """With ``deadzone: adaptive``, the dead-zone estimates in use as a second status."""
        values_of = getattr(self.controller, 'diagnostic_values', None)
        values = values_of() if values_of is not None else {}
        if values.get('deadzone_mode') != 'adaptive':
            return []
        return [messages.DiagnosticStatusData(
            level=messages.OK, name=f'{self.get_name()}: {self.axis} dead zone',
            message='adaptive dead-zone estimates', hardware_id=self.axis, values=values)]

    def on_shutdown(self) -> None:
        """Publish the neutral valve command (before the context is shut down).

        Then keeps the publisher for ``SHUTDOWN_HOLD`` s: the node is destroyed right after,
        and a subscriber in another process reads a best-effort message from this process's
        shared memory, which the writer's destruction invalidates (a subscriber missed this
        last sample when the publisher went away at once: on a loaded machine when the
        command was reliable and not acknowledged yet, and in CI once it was best effort).
        """
        self._publish(0.0, self._unsolicited_stamp(now_ns(self)))
        time.sleep(SHUTDOWN_HOLD)
        self.get_logger().info(f'shutdown: neutral published on {topics.valve_cmd(self.axis)}')
