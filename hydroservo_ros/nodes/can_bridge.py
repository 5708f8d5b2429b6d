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

"""can_bridge lifecycle node: the real rig's CAN bus behind the simulator's topics.

    ros2 run hydroservo_ros can_bridge --ros-args --params-file config/can_bridge.yaml
    ros2 lifecycle set /can_bridge configure
    ros2 lifecycle set /can_bridge activate

    can_bridge --ros-args --params-file config/can_bridge.yaml -p autostart:=true  # pip only

A managed node (``rclpy.lifecycle.LifecycleNode``) over
:class:`hydroservo_ros.can.bridge.BridgeCore`, organised as ros2_socketcan's lifecycle
bridge nodes are: nothing touches the bus before ``configure``, nothing is forwarded to the
valves before ``activate``.

Transitions
    * ``configure``: load the DBC and check the mapping against it, open the bus and start
      receiving (``BridgeCore.configure``); create the lifecycle publishers of exactly the
      simulator's sensor topics (same names, types, units and QoS as plant_sim), the
      /<axis>/valve_cmd subscriptions (best effort, as the controllers publish), /diagnostics
      (1 Hz) and the latched /hydroservo/config, and the timer that calls
      ``BridgeCore.tick`` at ``command_rate_hz``. A DBC or bus error fails the transition
      (the node stays unconfigured, the reason is logged).
    * ``activate``: sensor topics are published and valve commands forwarded from now on.
      Commands received while not active are ignored (counted): the valves stay neutral.
    * ``deactivate``: one neutral frame per axis, forwarding stops; the bus stays open and
      /diagnostics keeps reporting (the rig's own command timeout holds the valves neutral).
    * ``cleanup``: neutral, close the bus, destroy every publisher, subscription and timer
      (back to unconfigured; ``configure`` reads the parameters again).
    * ``shutdown`` (from any primary state) and process exit: neutral, then close. On
      SIGINT or SIGTERM, ``main()`` (the shared :func:`hydroservo_ros.nodes.common.run`)
      stops spinning, takes the ``shutdown`` transition while the ROS context is still
      valid, and exits with code 0.
    * ``on_error`` (a transition callback raised): neutral, close, back to unconfigured.

Parameters
    Every field of :class:`~hydroservo_ros.can.bridge.BridgeParams` (dotted names for the
    groups: ``reconnect.initial_backoff``, ``e2e.checksum_algorithm``,
    ``mapping.compression.position.signal``...), declared with ParameterDescriptors from
    their specs and read from config/can_bridge.yaml (section ``can_bridge``). The values
    are validated at start-up (ranges, choices, cross-field checks, unknown keys, and the DBC
    file and signal mapping): the node refuses to start with an error naming the parameter.
    They take effect at ``configure``; changing one while configured is refused (``cleanup``
    first). ``autostart`` (:class:`~hydroservo_ros.nodes.options.BridgeNodeOptions`, off by
    default) configures and activates the node as it starts, where neither ``ros2
    lifecycle`` nor launch is at hand; a failed transition then ends the node (exit code 1).
    A relative ``dbc_file`` is resolved against the directory of the last ``--params-file``,
    then the working directory, then the package's config/.

Threads and timing
    With ``threaded_rx`` (the default) python-can's Notifier thread decodes the sensor
    frames and calls ``on_measurement``; that hook only appends the immutable
    :class:`~hydroservo_ros.model.measurement.AxisMeasurement` to a bounded
    ``collections.deque`` (append and popleft are atomic in CPython), and the node's tick
    timer, on the executor thread, drains it and publishes. So rclpy is only ever called
    from the executor thread, no sample is lost or reordered, and a sample waits at most one
    command period (2 ms at 500 Hz) before it is published (log lines may come from either
    thread: rclpy's logging is thread-safe). Its header stamp is its receive
    instant, carried from the bridge's steady clock onto the node's ROS clock. The bridge
    clock is a steady clock (``ClockType.STEADY_TIME``): the watchdog and ages do not jump
    with the wall clock. Valve commands are sent by the same timer, the latest value per
    axis once per period; one older than ``command_timeout`` (or none) is sent as neutral.
    With ``send_on_command`` (off by default) a command also goes on the bus when it
    arrives (in ``BridgeCore.set_command``) and the timer sends only the frames no command
    did, staying the watchdog. The sample queue
    holds 4 s (:data:`QUEUE_LENGTH`), the bus socket a 32 MiB kernel buffer
    (``receive_buffer``), and the process's GIL switch interval is 0.2 ms
    (:data:`SWITCH_INTERVAL`): docs/can.md, "Rate and bursts".

Valve command age
    /<axis>/valve_cmd is a sensor_msgs/JointState whose stamp echoes the stamp of the sensor
    sample the controller answered, which this node gave that sample on its ROS clock. The
    command's age therefore runs from that sample's receipt on the bus, carried back onto
    the steady bridge clock (:meth:`BridgeCore.set_command` ``stamp``): commands queued
    behind a stalled or killed controller arrive already old and are sent as neutral. A
    command stamped 0 is aged from its receipt (warned once, ``commands_unstamped``); one
    stamped more than ``command_timeout`` after its receipt is refused, i.e. neutral
    (``commands_ahead``).

Logging
    The core's reports (watchdog timeouts, invalid commands, bus failures, reconnects, state
    changes) go to the node's logger, hence to the console and /rosout: the core gets a
    ``logging.Logger`` that forwards to it (:func:`hydroservo_ros.nodes.common.ros_python_logger`).

Topics: see :mod:`hydroservo_ros.topics` (SI units: m, Pa absolute, N).
"""

from __future__ import annotations

import collections
import functools
from pathlib import Path
import sys
from typing import Any, Callable, Sequence

from hydroservo_ros import messages, topics
from hydroservo_ros.can.bridge import (BridgeCore, BridgeError, BridgeParams,
                                       resolve_config_file)
from hydroservo_ros.can.codec import FrameCodec, load_database
from hydroservo_ros.model.measurement import AXES, AxisMeasurement
from hydroservo_ros.nodes.common import (COMMAND_QOS, CommandClock, config_text,
                                         DIAGNOSTICS_QOS,
                                         fill_sensor_message, LATCHED_QOS, now_ns, NS_PER_S,
                                         ParameterGroups, ros_python_logger, run,
                                         sensor_outputs, SENSOR_QOS)
from hydroservo_ros.nodes.options import BRIDGE_READ_ONLY, BridgeNodeOptions
from hydroservo_ros.params import flatten, ParameterError
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

NODE_NAME = 'can_bridge'
#: Period of the /diagnostics status [s] (diagnostic_msgs convention).
DIAGNOSTICS_PERIOD = 1.0
#: Samples buffered between the receive thread and the tick timer: 4 s of both axes at 500 Hz,
#: so that a stalled executor (100 ms stalls measured on 2 cores, issue 15) loses none.
QUEUE_LENGTH = 4096
#: GIL switch interval of the can_bridge process [s] (CPython's default: 5 ms). While the
#: receive thread works off a burst of frames, the executor thread waits up to one switch
#: interval for each GIL acquisition (the receive thread takes the GIL back after every
#: recv); 5 ms per acquisition cost the 2 ms command frames tens of ms (issue 15).
SWITCH_INTERVAL = 2.0e-4
_LEVELS = {'OK': messages.OK, 'WARN': messages.WARN, 'ERROR': messages.ERROR}


def check_bridge_params(params: BridgeParams, base_dir: str | Path | None = None) -> Path:
    """Check the DBC file and the signal mapping of ``params`` without opening the bus.

    Args:
        params: Validated bridge parameters.
        base_dir: Directory a relative ``dbc_file`` is resolved against first.

    Returns:
        The resolved DBC path.

    Raises:
        ParameterError: naming the parameter, its value and the allowed values.
    """
    path = resolve_config_file(params.dbc_file, base_dir)
    db = load_database(path)
    params.mapping.check_against(db, params.e2e)
    codec = FrameCodec(db, params.e2e)
    for name in params.mapping.used_messages():
        codec.layout(name)
    return path


def params_file_dir(args: Sequence[str] | None) -> Path | None:
    """Return the directory of the last ``--params-file`` of ``args`` (None if there is none).

    Args:
        args: Command-line arguments; None for ``sys.argv``.
    """
    args = list(sys.argv if args is None else args)
    found = None
    for flag, value in zip(args, args[1:]):
        if flag == '--params-file':
            found = value
    return Path(found).expanduser().resolve().parent if found else None


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def _logs_failure(callback: Callable[[Any, LifecycleState], TransitionCallbackReturn]
                  ) -> Callable[[Any, LifecycleState], TransitionCallbackReturn]:
    """Log an exception of a transition callback, then return ERROR (on_error goes neutral).

    rclpy turns such an exception into ERROR too, but without a word in the log.
    """
    @functools.wraps(callback)
    def transition(self: Any, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            return callback(self, state)
        except Exception as exc:  # noqa: B902 - any failure: report, then error processing
            self.get_logger().error(f'{callback.__name__} (from {state.label}) failed: '
                                    f'{exc!r}')
            return TransitionCallbackReturn.ERROR
    return transition


class CanBridgeNode(LifecycleNode):
    """The ``can_bridge`` lifecycle node (see the module docstring).

    Args:
        threaded_rx: Receive on python-can's Notifier thread (True, the rig) or in the tick
            timer (False: lockstep, deterministic tests).
        base_dir: Directory a relative ``dbc_file`` / ``raw_log_file`` is resolved against.
        kwargs: Passed to ``LifecycleNode`` (e.g. ``context``).

    Raises:
        ParameterError: invalid or unknown parameters, missing DBC or a mapping that does
            not fit it (the message names the parameter).
    """

    def __init__(self, *, threaded_rx: bool = True, base_dir: str | Path | None = None,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._threaded_rx = threaded_rx
        self._base_dir = base_dir
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._core_log = ros_python_logger(self, 'hydroservo_ros.can.bridge')
        self.core: BridgeCore | None = None
        self._active = False
        self._lifecycle = 'unconfigured'
        self._queue: collections.deque[tuple[str, AxisMeasurement]] = collections.deque(
            maxlen=QUEUE_LENGTH)
        self._counts = {'commands_forwarded': 0, 'commands_ignored_inactive': 0,
                        'samples_published': 0, 'samples_dropped': 0}
        self._command_clock = CommandClock(self.get_logger(), 0.0)
        self._outputs: dict[str, list[tuple[Any, Any, str]]] = {a: [] for a in AXES}
        self._entities: list[tuple[Callable[[Any], Any], Any]] = []
        self._diag_pub: Any = None
        self._types: Any = None
        self._configure_error = ''
        try:
            self.param_groups = ParameterGroups(self, [BridgeParams, BridgeNodeOptions],
                                                read_only=BRIDGE_READ_ONLY,
                                                on_change=self._on_change)
            self.params: BridgeParams = self.param_groups.objects[0]
            self.dbc_path = check_bridge_params(self.params, base_dir)
            self.get_logger().info(
                f'{self.params.interface}:{self.params.channel}, DBC {self.dbc_path}, commands '
                f'at {self.params.command_rate_hz:g} Hz: unconfigured (configure opens the bus)')
            if self.param_groups.objects[1].autostart:
                self._autostart()
        except BaseException:
            self.destroy_node()     # now, not when Python collects it (see destroy_node)
            raise

    def _autostart(self) -> None:
        """Configure and activate now (``autostart``), for a start without ros2 lifecycle.

        Raises:
            ParameterError: a transition failed (naming ``autostart`` and the reason).
        """
        for transition, trigger in (('configure', self.trigger_configure),
                                    ('activate', self.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise ParameterError(f'parameter autostart = True: {transition} failed: '
                                     f'{self._configure_error or "see the log"}')

    # -- clocks -----------------------------------------------------------------------------
    def bridge_time(self) -> float:
        """Return the bridge clock [s] (steady; the core's ``clock``)."""
        return self._steady.now().nanoseconds / NS_PER_S

    # -- parameters -------------------------------------------------------------------------
    def _on_change(self, old: list[Any], new: list[Any]) -> None:
        if self._lifecycle != 'unconfigured':
            changed = sorted(k for k, v in flatten(new[0]).items() if flatten(old[0])[k] != v)
            raise ParameterError(
                f'parameter(s) {", ".join(changed)} of {NODE_NAME} take effect at configure: '
                f'the node is {self._lifecycle}; run "ros2 lifecycle set '
                f'{self.get_fully_qualified_name()} cleanup" first')
        self.dbc_path = check_bridge_params(new[0], self._base_dir)
        self.params = new[0]

    # -- lifecycle ----------------------------------------------------------------------------
    @_logs_failure
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus and create the publishers, subscriptions and timers."""
        params = self.params
        self._command_clock.max_ahead_ns = int(params.command_timeout * NS_PER_S)
        core = BridgeCore(params, base_dir=self._base_dir, clock=self.bridge_time,
                          threaded_rx=self._threaded_rx, on_measurement=self._on_measurement,
                          logger=self._core_log)
        try:
            core.configure()
        except (ParameterError, BridgeError) as exc:
            self._configure_error = str(exc)
            self.get_logger().error(f'configure failed: {exc}')
            core.stop()
            return TransitionCallbackReturn.FAILURE
        self.core = core
        self._queue.clear()
        try:
            self._create_entities(params)
        except Exception as exc:  # noqa: B902 - undo the partial configure, then report
            self.get_logger().error(f'configure failed: {exc!r}')
            self._close('configure failed', final=False)
            return TransitionCallbackReturn.FAILURE
        self._lifecycle = 'inactive'
        self.get_logger().info(f'configured: {params.interface}:{params.channel} open, '
                               'valves neutral until activate')
        return super().on_configure(state)

    @_logs_failure
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start publishing the sensor topics and forwarding valve commands."""
        if self.core is None:
            return TransitionCallbackReturn.FAILURE
        try:
            self.core.activate()
        except BridgeError as exc:
            self.get_logger().error(f'activate failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self._queue.clear()
        ret = super().on_activate(state)      # enables the lifecycle publishers
        self._active = True
        self._lifecycle = 'active'
        self.get_logger().info('active: publishing sensors, forwarding valve commands')
        return ret

    @_logs_failure
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send neutral and stop forwarding; the bus stays open."""
        self._active = False
        if self.core is not None:
            self.core.deactivate()
        self._lifecycle = 'inactive'
        self.get_logger().info('inactive: neutral sent, valve commands ignored')
        return super().on_deactivate(state)

    @_logs_failure
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send neutral, close the bus and destroy the node's entities."""
        self._close('cleanup', final=False)
        self.get_logger().info('unconfigured: neutral sent, bus closed')
        return super().on_cleanup(state)

    @_logs_failure
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send neutral, close the bus and destroy the node's entities (final)."""
        self._close('shutdown', final=True)
        self._lifecycle = 'finalized'
        self.get_logger().info('finalized: neutral sent, bus closed')
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send neutral and close the bus after a failed transition (back to unconfigured)."""
        self.get_logger().error(f'error processing (from {state.label}): neutral, bus closed')
        try:
            self._close('error', final=False)
        except Exception as exc:  # noqa: B902 - the node must still reach a safe state
            self.get_logger().fatal(f'error processing failed: {exc!r}')
            return TransitionCallbackReturn.FAILURE
        return super().on_error(state)

    def stop_bridge(self) -> None:
        """Send neutral and close the bus now (process exit; safe to call at any time)."""
        self._active = False
        core = self.core
        if core is not None:
            core.stop()

    def destroy_node(self) -> None:
        """Send neutral and close the bus (if still open), then destroy the node.

        rclpy 7.1's LifecycleNode leaves its state machine alive, and the state machine holds
        the rcl node: the node (and its /rosout entry, keyed by the node name) would only go
        away when Python collects the object. Destroying the state machine too lets the
        next node of the same name in this process log to /rosout (in-process tests,
        lockstep runs).
        """
        try:
            self.stop_bridge()
        finally:
            super().destroy_node()
            self._state_machine.destroy_when_not_in_use()

    def _close(self, reason: str, final: bool) -> None:
        self._active = False
        core, self.core = self.core, None
        try:
            if core is not None:
                if final:
                    core.stop()
                else:
                    core.cleanup()
        finally:
            self._destroy_entities()
            self._queue.clear()
            self._lifecycle = 'unconfigured'

    # -- entities -------------------------------------------------------------------------------
    def _create_entities(self, params: BridgeParams) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        self._types = messages.MessageTypes.from_ros()
        for msg_type, topic, axis, kind, msg in sensor_outputs():
            self._add_output(msg_type, topic, axis, kind, msg)
        for axis in AXES:
            sub = self.create_subscription(JointState, topics.valve_cmd(axis),
                                           self._command_callback(axis), COMMAND_QOS)
            self._entities.append((self.destroy_subscription, sub))
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               DIAGNOSTICS_QOS)
        self._entities.append((self.destroy_publisher, self._diag_pub))
        config = self.create_publisher(String, topics.CONFIG, LATCHED_QOS)
        self._entities.append((self.destroy_publisher, config))
        config.publish(String(data=config_text(
            self, self.param_groups.flat(),
            can_bus={'interface': params.interface, 'channel': params.channel,
                     'dbc_file': str(self.dbc_path)})))
        for period, callback in ((params.command_period, self._on_tick),
                                 (DIAGNOSTICS_PERIOD, self._publish_diagnostics)):
            self._entities.append((self.destroy_timer, self.create_timer(period, callback)))

    def _add_output(self, msg_type: Any, topic: str, axis: str, kind: str, msg: Any) -> None:
        pub = self.create_lifecycle_publisher(msg_type, topic, SENSOR_QOS)
        self._entities.append((self.destroy_lifecycle_publisher, pub))
        self._outputs[axis].append((pub, msg, kind))

    def _destroy_entities(self) -> None:
        entities, self._entities = self._entities, []
        for destroy, entity in reversed(entities):
            try:
                destroy(entity)
            except Exception as exc:  # noqa: B902 - destroy the rest regardless
                self.get_logger().warning(f'could not destroy {entity!r}: {exc!r}')
        self._outputs = {a: [] for a in AXES}
        self._diag_pub = None

    # -- valve commands -----------------------------------------------------------------------
    def _command_callback(self, axis: str) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            core = self.core
            if not self._active or core is None:
                self._counts['commands_ignored_inactive'] += 1
                return
            now = self.bridge_time()
            received_ns = now_ns(self)
            t_ns, value = self._command_clock.time_ns(axis, msg, received_ns)
            if t_ns is None:
                core.set_command(axis, 0.0, now)    # refused: neutral
                return
            # The stamp is on the node's ROS clock (that of the sensor samples' stamps):
            # carried onto the bridge's steady clock by the same offset as the samples.
            core.set_command(axis, value, now, now - (received_ns - t_ns) / NS_PER_S)
            self._counts['commands_forwarded'] += 1
        return callback

    # -- receive: Notifier thread -> executor thread --------------------------------------------
    def _on_measurement(self, axis: str, measurement: AxisMeasurement) -> None:
        """Queue one sample (runs on the Notifier thread, or in tick when lockstep)."""
        queue = self._queue
        if len(queue) == queue.maxlen:
            self._counts['samples_dropped'] += 1
        queue.append((axis, measurement))

    # -- the tick -------------------------------------------------------------------------------
    def _on_tick(self) -> None:
        core = self.core
        if core is None:
            return
        core.tick(self.bridge_time())
        self._publish_samples()

    def _publish_samples(self) -> None:
        queue = self._queue
        if not queue:
            return
        if not self._active:
            queue.clear()
            return
        steady = self.bridge_time()
        ros_ns = now_ns(self)
        while queue:
            try:
                axis, m = queue.popleft()
            except IndexError:
                break
            self._publish(axis, m, ros_ns - int(round((steady - m.stamp) * NS_PER_S)))

    def _publish(self, axis: str, m: AxisMeasurement, stamp_ns: int) -> None:
        for pub, msg, kind in self._outputs[axis]:
            fill_sensor_message(msg, kind, m, stamp_ns)
            pub.publish(msg)
        self._counts['samples_published'] += 1

    # -- diagnostics ------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        core, pub = self.core, self._diag_pub
        if core is None or pub is None:
            return
        diag = core.diagnostics(self.bridge_time())
        values = {k: _text(v) for k, v in diag['values'].items()}
        values['lifecycle_state'] = self._lifecycle
        values.update({k: str(v) for k, v in self._counts.items()})
        values.update({k: str(v) for k, v in self._command_clock.counts.items()})
        message = diag['message']
        if not self._active:
            message = f'{self._lifecycle}: valve commands not forwarded; {message}'
        p = self.params
        status = messages.DiagnosticStatusData(
            level=_LEVELS.get(diag['level'], messages.ERROR),
            name=f'{self.get_name()}: CAN bus', message=message,
            hardware_id=f'{p.interface}:{p.channel}', values=values)
        sec, nanosec = divmod(now_ns(self), NS_PER_S)
        pub.publish(self._types.diagnostic_array((sec, nanosec), [status]))


def main(args: list[str] | None = None) -> int:
    """Run the can_bridge lifecycle node until SIGINT/SIGTERM; neutral and close on exit.

    The shared shutdown path of the bench nodes (:func:`hydroservo_ros.nodes.common.run`):
    the signal stops the executor, the ``shutdown`` transition sends the neutral frames and
    closes the bus while the context is valid, then rclpy shuts down.

    The process's GIL switch interval is set to :data:`SWITCH_INTERVAL` first (see there).

    Returns:
        0 after a normal stop, 1 if the parameters are invalid.
    """
    sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
    return run(lambda: CanBridgeNode(base_dir=params_file_dir(args)), NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
