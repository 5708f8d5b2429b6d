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

"""plant_sim node: both simulated axes in real time, publishing every sensor topic.

    ros2 run hydroservo_ros plant_sim --ros-args
        --params-file config/bench.yaml --params-file config/plant_sim.yaml

Parameters
    The bench model (every field of :class:`hydroservo_ros.model.parameters.BenchParams`,
    dotted: ``compression.valve.k1_pos``) comes from config/bench.yaml, the single copy of the
    bench numbers, and is read-only (the plant is built once). config/plant_sim.yaml holds only
    the node's own keys (:class:`PlantSimOptions`), changeable at run time. The sampling and
    publishing rate is the bench's ``simulation.sensor_rate`` (1 kHz by default), not a second
    rate parameter.

Timing
    A wall timer at the sensor rate integrates the elapsed clock time in fixed substeps of one
    sample period (``BenchPlant.step``, RK4 inside), so simulated time tracks the clock: a late
    tick integrates every period it missed (catch-up) and then publishes the newest sample,
    stamped with its simulated instant on the clock's time line: sample k at the instant the
    timer's k-th call was due at, so that a sample is as old, when published, as the timer
    is late (not half a period more, as before: the delays measured from the stamps were
    0.5 ms longer than the graph's, and a call late by more than half a period had two
    samples to integrate, the next one none to publish). A stall longer than
    ``max_catch_up`` is not integrated (simulated time then falls behind by the excess, which
    is reported). /diagnostics (every ``diagnostics_period``) reports the achieved rate, the
    late ticks (ticks that had to integrate more than one period) and the worst lag (how late
    the oldest missed sample was), per window and in total.

Publishing
    Each sensor topic's message is published as its serialized bytes, filled in place
    (:class:`~hydroservo_ros.nodes.common.SerializedSensor`: only the stamp and the value
    change from sample to sample), which spares rclpy converting nine Python messages a
    sample; subscribers receive the same messages.

Lockstep (``clock_mode: lockstep``; launch argument ``clock:=lockstep``)
    No sensor-rate timer: the node publishes sample k (every sensor topic, stamped with its
    simulated instant k T from 0) and /clock (rosgraph_msgs/Clock at k T), and integrates the
    period after it only when the command stamped k T has arrived from every axis of
    ``lockstep_axes`` (the others hold neutral). The rules of waiting (the first sample
    published again until the controllers answer it; later a resend, then a neutral period
    after ``lockstep_timeout`` of wall time, counted and reported) are those of
    :class:`hydroservo_ros.experiment.lockstep.LockstepGate`. Every node of the graph runs with
    use_sim_time, the controllers and the reference with ``clock_mode: lockstep``; the bag is
    then the in-process run (:mod:`hydroservo_ros.experiment.runner`), sample for sample, at
    whatever speed the machine allows (/diagnostics, on the wall clock, gives it as
    ``real_time_factor``). ``command_timeout`` and ``max_catch_up`` do not apply.

Valve commands
    /<axis>/valve_cmd (sensor_msgs/JointState, ``effort[0]``, best effort) are held (zero-order
    hold) until the next one; a command older than ``command_timeout`` or not finite means
    neutral (0.0). A command is as old as the sample it answers: its stamp echoes that
    sample's stamp, which this node gave it on its own clock (:class:`~hydroservo_ros.nodes.\
common.CommandClock`), so commands that queued up behind a stalled controller are stale when
    they arrive. A command stamped 0 is aged from its receipt (warned once); one stamped more
    than ``command_timeout`` after its receipt is refused (neutral, counted).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable

from hydroservo_ros import messages, topics
from hydroservo_ros.experiment.lockstep import LockstepGate, NEUTRAL, RESEND
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.nodes.common import (BenchNode, CLOCK_QOS, COMMAND_QOS, CommandClock,
                                         ConfigPublisher, DiagnosticsPublisher,
                                         fill_sensor_message, now_ns, NS_PER_S,
                                         ParameterGroups, PLANT_SIM, run,
                                         sensor_outputs, SENSOR_QOS, SerializedSensor,
                                         set_stamp)
from hydroservo_ros.nodes.options import LoopSpinOptions, PLANT_SIM_READ_ONLY, PlantSimOptions
from hydroservo_ros.scheduling import describe_current

NODE_NAME = PLANT_SIM


class _Window:
    """Timing statistics of one diagnostics window (and of the whole run)."""

    def __init__(self) -> None:
        self.ticks = 0
        self.late_ticks = 0
        self.worst_lag_ns = 0
        self.skipped_ns = 0

    def add(self, late: bool, lag_ns: int, skipped_ns: int) -> None:
        self.ticks += 1
        self.late_ticks += int(late)
        self.worst_lag_ns = max(self.worst_lag_ns, lag_ns)
        self.skipped_ns += skipped_ns


class LockstepDriver:
    """plant_sim's lockstep mode: /clock, one sample per complete answer (see the module).

    The rule is :class:`~hydroservo_ros.experiment.lockstep.LockstepGate`'s; this adapter
    publishes, integrates and reports. Wall-clock waits run on a steady clock, not on the
    simulated time the node may itself follow (use_sim_time).
    """

    def __init__(self, node: PlantSimNode, options: PlantSimOptions) -> None:
        from rclpy.clock import Clock, ClockType
        from rosgraph_msgs.msg import Clock as ClockMsg
        self.node = node
        self.axes = AXES if options.lockstep_axes == 'both' else (options.lockstep_axes,)
        self.timeout_ns = int(options.lockstep_timeout * NS_PER_S)
        self.gate = LockstepGate(self.axes, self.timeout_ns)
        period = 1.0 / node.bench.simulation.sensor_rate
        self.last_step = (int(round(options.lockstep_end_time / period))
                          if options.lockstep_end_time > 0.0 else None)
        self._first_answer_ns: int | None = None
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock_msg = ClockMsg()
        self._clock_pub = node.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self._sample: dict[str, Any] = {}
        rank = {axis: i for i, axis in enumerate(self.axes)}
        self._order = sorted(range(len(node._out)), key=lambda i: (
            node._out[i][3] != 'pump', rank.get(node._out[i][2], len(rank))))
        self._window = (0, 0)          # (wall ns, steps) at the last diagnostics
        self._wait_for = {name.strip() for name in options.lockstep_wait_for.split(',')
                          if name.strip()}
        self._waiting = bool(self._wait_for)

    def _wall_ns(self) -> int:
        return self.wall.now().nanoseconds

    def start(self) -> Any:
        """Publish sample 0 (or wait for ``lockstep_wait_for``); return the wall timer."""
        self._window = (self._wall_ns(), 0)
        if not self._waiting:
            self._open(self.node.plant.measure())
        else:
            self.node.get_logger().info(
                f'lockstep: sample 0 waits for {", ".join(sorted(self._wait_for))} to '
                'subscribe to the positions')
        return self.node.create_timer(max(1.0e-3, self.timeout_ns / NS_PER_S / 10.0),
                                      self._on_wall, clock=self.wall)

    def _subscribed(self) -> bool:
        """Whether every node of ``lockstep_wait_for`` subscribes to each controlled position."""
        for axis in self.axes:
            names = {info.node_name for info in
                     self.node.get_subscriptions_info_by_topic(topics.position(axis))}
            if not self._wait_for <= names:
                return False
        return True

    def _stamp_ns(self) -> int:
        return self.node._steps * self.node._period_ns

    def _open(self, measurement: dict[str, Any]) -> None:
        self._sample = measurement
        stamp = self._stamp_ns()
        self._send(stamp)
        self.gate.open_sample(stamp, self._wall_ns())

    def _send(self, stamp_ns: int) -> None:
        # What a controller waits for goes first: the shared pump sensor, then the controlled
        # axes; /clock last (the nodes' sample matching does not need it).
        self.node.publish_sample(self._sample, stamp_ns, self._order)
        set_stamp(self._clock_msg.clock, stamp_ns)
        self._clock_pub.publish(self._clock_msg)

    def command_callback(self, axis: str):
        """Return the /<axis>/valve_cmd callback: an answer to the open sample, or not."""
        def callback(msg: Any) -> None:
            stamp, value = messages.read_valve_command(msg, axis)
            if self.gate.answer(axis, stamp, value):
                self._advance()
        return callback

    def _advance(self) -> None:
        node = self.node
        if self.last_step is not None and node._steps >= self.last_step:
            return                      # the end of the run: hold the last sample
        if self._first_answer_ns is None:
            self._first_answer_ns = self._wall_ns()
        commands = self.gate.commands()
        node._held.update(commands)
        node.plant.step(node._period, commands)
        node._steps += 1
        self._open(node.plant.measure())
        if self.last_step is not None and node._steps >= self.last_step:
            wall = (self._wall_ns() - self._first_answer_ns) / NS_PER_S
            sim = node._steps * node._period
            node.get_logger().info(
                f'lockstep: end of run at {sim:.3f} s simulated, {wall:.3f} s of wall time '
                f'from the first answer (real-time factor {sim / wall:.3f}); holding')

    def _on_wall(self) -> None:
        if self._waiting:
            if self._subscribed():
                self._waiting = False
                self.node.get_logger().info(
                    f'lockstep: {", ".join(sorted(self._wait_for))} subscribed: sample 0')
                self._open(self.node.plant.measure())
            return
        if self.last_step is not None and self.node._steps >= self.last_step:
            return
        action = self.gate.on_wall(self._wall_ns())
        if action == RESEND:
            self._send(self.gate.sample_ns)
            if self.gate.started:
                self.node.warn_throttled(
                    'lockstep resend', f'lockstep: no command from '
                    f'{", ".join(self.gate.missing())} for sample '
                    f'{self.gate.sample_ns / NS_PER_S:.3f} s within '
                    f'{self.timeout_ns / NS_PER_S:g} s: sample published again')
        elif action == NEUTRAL:
            missing = self.gate.missing()
            self.node.warn_throttled(
                'lockstep neutral', f'lockstep: still no command from {", ".join(missing)} '
                f'for sample {self.gate.sample_ns / NS_PER_S:.3f} s: neutral for that period')
            self._advance()

    def publish_diagnostics(self) -> None:
        """Report the simulated time, the speed against the wall clock and what was counted."""
        node, counts = self.node, self.gate.counts
        wall, steps = self._wall_ns(), node._steps
        elapsed = (wall - self._window[0]) / NS_PER_S
        speed = (steps - self._window[1]) * node._period / elapsed if elapsed > 0 else 0.0
        self._window = (wall, steps)
        neutral = sum(counts.neutral.values())
        level, message = messages.OK, 'lockstep'
        if not self.gate.started:
            level = messages.WARN
            message = f'lockstep: waiting for the first commands of {", ".join(self.axes)}'
        elif neutral:
            level = messages.WARN
            message = (f'lockstep: {neutral} periods neutral for want of a command (the run '
                       'differs from offline)')
        values = {'clock_mode': 'lockstep', 'simulated_time_s': f'{steps * node._period:.3f}',
                  'real_time_factor': f'{speed:.3f}', 'samples_resent': str(counts.resent),
                  'lockstep_axes': ','.join(self.axes)}
        for axis in self.axes:
            values[f'neutral_periods.{axis}'] = str(counts.neutral[axis])
            values[f'late_commands.{axis}'] = str(counts.late[axis])
            values[f'invalid_commands.{axis}'] = str(counts.invalid[axis])
        statuses = [messages.DiagnosticStatusData(
            level=level, name=f'{node.get_name()}: simulation', message=message,
            hardware_id='plant_sim', values=values)]
        for axis in AXES:
            statuses.append(messages.DiagnosticStatusData(
                level=messages.OK, name=f'{node.get_name()}: {axis}',
                message='commanded' if axis in self.axes else 'not controlled: neutral',
                hardware_id=axis, values={
                    'command': f'{node._held[axis]:.6g}',
                    'position_m': f'{node.plant.axes[axis].state[0]:.6f}'}))
        node._diagnostics.publish(statuses)


class PlantSimNode(BenchNode):
    """Real-time simulation of both axes (see the module docstring).

    Raises:
        ParameterError: invalid or unknown parameters (the message names the parameter).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._diag_timer = None
        self.param_groups = ParameterGroups(self, [PlantSimOptions, BenchParams],
                                            read_only=PLANT_SIM_READ_ONLY,
                                            on_change=self._on_change, spin=LoopSpinOptions)
        options, bench = self.param_groups.objects
        self.bench: BenchParams = bench
        # Compile (numba) or load the cached kernels now, not in the first timer tick (under
        # SCHED_FIFO the sensors' compile there ran 0.3-0.5 s without blocking); on a plant of
        # its own, so that the noise sequence of the run starts at its seed.
        warm_up = BenchPlant(bench)
        warm_up.step(1.0 / bench.simulation.sensor_rate, {})
        warm_up.measure()
        self.plant = BenchPlant(bench)
        self._options = options
        self._timeout_ns = int(options.command_timeout * NS_PER_S)
        self._period = 1.0 / bench.simulation.sensor_rate
        self._period_ns = max(1, int(round(self._period * NS_PER_S)))
        self._max_steps = max(1, int(options.max_catch_up / self._period))

        self._t0_ns: int | None = None   # clock time of simulated time 0
        self._steps = 0                  # sample periods integrated so far
        self._window = _Window()
        self._total = _Window()
        self._window_start_ns: int | None = None
        self._commands = dict.fromkeys(AXES, 0.0)
        self._command_ns = dict.fromkeys(AXES, -(2 ** 62))
        self._held = dict.fromkeys(AXES, 0.0)
        self._timeouts = dict.fromkeys(AXES, 0)
        self._invalid = dict.fromkeys(AXES, 0)

        from sensor_msgs.msg import JointState
        self._command_clock = CommandClock(self.get_logger(), options.command_timeout)
        # (publisher, payload of an AxisMeasurement and a stamp, axis, kind)
        self._out: list[tuple[Any, Callable[[Any, int], Any], str, str]] = []
        for msg_type, topic, axis, kind, msg in sensor_outputs():
            self._out.append((self.create_bytes_publisher(msg_type, topic, SENSOR_QOS),
                              self._payload(msg, kind, axis), axis, kind))
        self._lockstep = (LockstepDriver(self, options)
                          if options.clock_mode == 'lockstep' else None)
        for axis in AXES:
            callback = (self._lockstep.command_callback(axis) if self._lockstep is not None
                        else self._command_callback(axis))
            self.create_decoded_subscription(JointState, topics.valve_cmd(axis), callback,
                                             COMMAND_QOS)
        self._diagnostics = DiagnosticsPublisher(self)
        self._config = ConfigPublisher(self)
        self._config.publish(self.param_groups.flat(),
                             sensor_rate=bench.simulation.sensor_rate)
        if self._lockstep is None:
            self._timer = self.create_timer(self._period, self._on_tick)
        else:
            self._timer = self._lockstep.start()
        self._make_diag_timer()
        self.get_logger().info(
            f'simulating {", ".join(AXES)} at {bench.simulation.sensor_rate:g} Hz '
            f'(RK4 step <= {bench.simulation.max_step:g} s), '
            + ('real time' if self._lockstep is None else
               f'lockstep on /clock, waiting for the commands of '
               f'{", ".join(self._lockstep.axes)}'))

    def _payload(self, msg: Any, kind: str, axis: str) -> Callable[[Any, int], Any]:
        """Return what builds one sensor topic's payload: its CDR bytes, else its message."""
        try:
            return SerializedSensor(msg, kind, axis).fill
        except ValueError as exc:   # not a fixed CDR layout: publish the message itself
            self.warn_throttled('serialized', f'publishing messages, not bytes: {exc}')

        def fill(measurement: Any, stamp_ns: int) -> Any:
            fill_sensor_message(msg, kind, measurement, stamp_ns)
            return msg
        return fill

    def _make_diag_timer(self) -> None:
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
        if self._lockstep is None:
            self._diag_timer = self.create_timer(self._options.diagnostics_period,
                                                 self._publish_diagnostics)
        else:   # on the wall clock: a graph that stopped answering is still reported
            self._diag_timer = self.create_timer(self._options.diagnostics_period,
                                                 self._lockstep.publish_diagnostics,
                                                 clock=self._lockstep.wall)

    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        options = new[0]
        self._options = options
        self._timeout_ns = int(options.command_timeout * NS_PER_S)
        self._command_clock.max_ahead_ns = self._timeout_ns
        if self._lockstep is not None:
            self._lockstep.timeout_ns = int(options.lockstep_timeout * NS_PER_S)
        self._max_steps = max(1, int(options.max_catch_up / self._period))
        if options.diagnostics_period != old[0].diagnostics_period:
            self._make_diag_timer()
        flat = dict(self.param_groups.flat())
        from hydroservo_ros.params import flatten
        flat.update(flatten(options))
        self._config.publish(flat, sensor_rate=self.bench.simulation.sensor_rate)

    # -- valve commands ------------------------------------------------------------------------
    def _command_callback(self, axis: str):
        def callback(msg: Any) -> None:
            received = now_ns(self)
            t, value = self._command_clock.time_ns(axis, msg, received)
            if t is None:
                t, value = received, 0.0
            elif not math.isfinite(value):
                self._invalid[axis] += 1
                self.warn_throttled(f'nonfinite {axis}',
                                    f'{topics.valve_cmd(axis)}: non-finite command {value!r} '
                                    'taken as neutral')
                value = 0.0
            self._commands[axis] = value
            self._command_ns[axis] = t
        return callback

    def _held_commands(self, t_ns: int) -> dict[str, float]:
        for axis in AXES:
            if t_ns - self._command_ns[axis] > self._timeout_ns:
                if self._held[axis] != 0.0:
                    self._timeouts[axis] += 1
                    self.warn_throttled(f'timeout {axis}',
                                        f'{topics.valve_cmd(axis)}: no command for '
                                        f'{self._options.command_timeout:g} s, neutral')
                self._held[axis] = 0.0
            else:
                self._held[axis] = self._commands[axis]
        return self._held

    # -- the simulation tick ----------------------------------------------------------------
    def _on_tick(self) -> None:
        t = now_ns(self)
        try:
            self._tick(t)
        except Exception as exc:
            self.get_logger().error(f'exception in the simulation tick: {exc!r}')
            raise

    def _scheduled_ns(self, t: int) -> int:
        """Return the instant the sensor timer's current call was due at (<= ``t``), else t.

        rcl advances a timer's next call by whole periods, so the next call minus one period
        is this one's due instant; read after ``t``, it errs early, never late.
        """
        until = self._timer.time_until_next_call() if self._timer is not None else None
        if until is None:
            return t
        due = t + until - self._period_ns
        return due if t - self._period_ns < due <= t else t

    def _tick(self, t: int) -> None:
        period_ns = self._period_ns
        if self._t0_ns is None:
            # Sample k is due at t0 + k T, the timer's k-th call after this one, scheduled on
            # the timer's own grid (a call is late by its jitter, never early), and stamped
            # with that instant, as a sensor stamps its own sample. (Ticks used to fall T/2
            # after their sample: the same simulation, but every sample looked T/2 older.)
            self._t0_ns = self._scheduled_ns(t)
            self._window_start_ns = t
            self._publish(self.plant.measure(), self._t0_ns)
            return
        due = (t - self._t0_ns) // period_ns        # samples due by now
        n = due - self._steps
        if n <= 0:
            return
        # How late this tick is for the oldest sample it integrates (0 when punctual).
        lag_ns = max(0, t - (self._t0_ns + (self._steps + 1) * period_ns))
        skipped_ns = 0
        if n > self._max_steps:
            skipped_ns = (n - self._max_steps) * period_ns
            self._t0_ns += skipped_ns
            n = self._max_steps
            self.warn_throttled('stall', f'stall of {lag_ns * 1e-9:.3f} s: simulated time skips '
                                f'{skipped_ns * 1e-9:.3f} s (max_catch_up '
                                f'{self._options.max_catch_up:g} s)')
        commands = self._held_commands(t)
        step = self.plant.step
        period = self._period
        for _ in range(n):
            step(period, commands)
        self._steps += n
        late = n > 1 or skipped_ns > 0
        self._window.add(late, lag_ns, skipped_ns)
        self._total.add(late, lag_ns, skipped_ns)
        self._publish(self.plant.measure(), self._t0_ns + self._steps * period_ns)

    def publish_sample(self, measurement: dict[str, Any], stamp_ns: int,
                       order: Iterable[int]) -> None:
        """Publish every sensor topic of ``measurement``, stamped ``stamp_ns``, in ``order``."""
        out = self._out
        for i in order:
            pub, payload, axis, _ = out[i]
            pub.publish(payload(measurement[axis], stamp_ns))

    def _publish(self, measurement: dict[str, Any], stamp_ns: int) -> None:
        self.publish_sample(measurement, stamp_ns, range(len(self._out)))

    # -- diagnostics -------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        t = now_ns(self)
        w, total = self._window, self._total
        elapsed = (t - self._window_start_ns) * 1e-9 if self._window_start_ns else 0.0
        rate = w.ticks / elapsed if elapsed > 0.0 else 0.0
        wanted = self.bench.simulation.sensor_rate
        level = messages.OK
        message = 'real time'
        if w.skipped_ns:
            level, message = messages.WARN, 'stalled: simulated time skipped'
        elif w.late_ticks:
            level, message = messages.WARN, f'{w.late_ticks} late ticks (caught up)'
        if self._t0_ns is None:
            level, message = messages.WARN, 'not started'
        sim_time = self._steps * self._period
        statuses = [messages.DiagnosticStatusData(
            level=level, name=f'{self.get_name()}: simulation', message=message,
            hardware_id='plant_sim', values={
                'configured_rate_hz': f'{wanted:g}', 'achieved_rate_hz': f'{rate:.1f}',
                'late_ticks': str(w.late_ticks), 'late_ticks_total': str(total.late_ticks),
                'worst_lag_s': f'{w.worst_lag_ns * 1e-9:.6f}',
                'worst_lag_total_s': f'{total.worst_lag_ns * 1e-9:.6f}',
                'skipped_time_total_s': f'{total.skipped_ns * 1e-9:.6f}',
                'simulated_time_s': f'{sim_time:.3f}', 'scheduling': describe_current(),
                **{k: str(v) for k, v in self._command_clock.counts.items()}})]
        for axis in AXES:
            age = (t - self._command_ns[axis]) * 1e-9
            fresh = age <= self._options.command_timeout
            statuses.append(messages.DiagnosticStatusData(
                level=messages.OK if fresh else messages.WARN,
                name=f'{self.get_name()}: {axis}',
                message='commanded' if fresh else 'no valve command: neutral',
                hardware_id=axis, values={
                    'command': f'{self._held[axis]:.6g}',
                    'command_age_s': f'{age:.3f}' if age < 1.0e9 else 'never',
                    'timeouts': str(self._timeouts[axis]),
                    'invalid_commands': str(self._invalid[axis]),
                    'position_m': f'{self.plant.axes[axis].state[0]:.6f}'}))
        self._diagnostics.publish(statuses)
        self._window = _Window()
        self._window_start_ns = t

    def on_shutdown(self) -> None:
        """Log the run's timing statistics."""
        total = self._total
        self.get_logger().info(
            f'stopped after {self._steps * self._period:.3f} s simulated; '
            f'{total.late_ticks} late ticks, worst lag {total.worst_lag_ns * 1e-9:.4f} s')


def main(args: list[str] | None = None) -> int:
    """Run the plant_sim node until SIGINT/SIGTERM."""
    return run(PlantSimNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
