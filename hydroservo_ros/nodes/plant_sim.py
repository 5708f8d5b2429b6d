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
    stamped with its simulated instant on the clock's time line. A stall longer than
    ``max_catch_up`` is not integrated (simulated time then falls behind by the excess, which
    is reported). /diagnostics (every ``diagnostics_period``) reports the achieved rate, the
    late ticks (ticks that had to integrate more than one period) and the worst lag (how late
    the oldest missed sample was), per window and in total.

Valve commands
    /<axis>/valve_cmd (sensor_msgs/JointState, ``effort[0]``, reliable) are held (zero-order
    hold) until the next one; a command older than ``command_timeout`` or not finite means
    neutral (0.0). A command is as old as the sample it answers: its stamp echoes that
    sample's stamp, which this node gave it on its own clock (:class:`~hydroservo_ros.nodes.\
common.CommandClock`), so commands that queued up behind a stalled controller are stale when
    they arrive. A command stamped 0 is aged from its receipt (warned once); one stamped more
    than ``command_timeout`` after its receipt is refused (neutral, counted).
"""

from __future__ import annotations

import math
from typing import Any

from hydroservo_ros import messages, topics
from hydroservo_ros.model.measurement import AXES
from hydroservo_ros.model.parameters import BenchParams
from hydroservo_ros.model.plant import BenchPlant
from hydroservo_ros.nodes.common import (BenchNode, COMMAND_QOS, CommandClock,
                                         ConfigPublisher, DiagnosticsPublisher,
                                         fill_sensor_message, now_ns, NS_PER_S,
                                         ParameterGroups, PLANT_SIM, run,
                                         sensor_outputs, SENSOR_QOS)
from hydroservo_ros.nodes.options import PLANT_SIM_READ_ONLY, PlantSimOptions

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
                                            on_change=self._on_change)
        options, bench = self.param_groups.objects
        self.bench: BenchParams = bench
        # Compile (numba) or load the cached kernels now, not in the first timer tick.
        BenchPlant(bench).step(1.0 / bench.simulation.sensor_rate, {})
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
        self._out: list[tuple[Any, Any, str, Any]] = []   # (publisher, message, axis, kind)
        for msg_type, topic, axis, kind, msg in sensor_outputs():
            self._out.append((self.create_publisher(msg_type, topic, SENSOR_QOS), msg, axis,
                              kind))
        for axis in AXES:
            self.create_subscription(JointState, topics.valve_cmd(axis),
                                     self._command_callback(axis), COMMAND_QOS)
        self._diagnostics = DiagnosticsPublisher(self)
        self._config = ConfigPublisher(self)
        self._config.publish(self.param_groups.flat(),
                             sensor_rate=bench.simulation.sensor_rate)
        self._timer = self.create_timer(self._period, self._on_tick)
        self._make_diag_timer()
        self.get_logger().info(
            f'simulating {", ".join(AXES)} at {bench.simulation.sensor_rate:g} Hz '
            f'(RK4 step <= {bench.simulation.max_step:g} s)')

    def _make_diag_timer(self) -> None:
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
        self._diag_timer = self.create_timer(self._options.diagnostics_period,
                                             self._publish_diagnostics)

    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        options = new[0]
        self._options = options
        self._timeout_ns = int(options.command_timeout * NS_PER_S)
        self._command_clock.max_ahead_ns = self._timeout_ns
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

    def _tick(self, t: int) -> None:
        period_ns = self._period_ns
        if self._t0_ns is None:
            # Sample k is due at t0 + k T; ticks fall half a period after their sample, so
            # timer jitter below T/2 never moves a sample to the neighbouring tick.
            self._t0_ns = t - period_ns // 2
            self._window_start_ns = t
            self._publish(self.plant.measure(), self._t0_ns)
            return
        due = (t - self._t0_ns) // period_ns        # samples due by now
        n = due - self._steps
        if n <= 0:
            return
        # How late this tick is for the oldest sample it integrates (0 when punctual).
        lag_ns = max(0, t - (self._t0_ns + (self._steps + 1) * period_ns) - period_ns // 2)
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

    def _publish(self, measurement: dict[str, Any], stamp_ns: int) -> None:
        for pub, msg, axis, kind in self._out:
            m = measurement[axis]
            fill_sensor_message(msg, kind, m, stamp_ns)
            pub.publish(msg)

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
                'simulated_time_s': f'{sim_time:.3f}',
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
