# ROS 2 parameter file of the can_bridge node (hydroservo_ros.can.bridge.BridgeParams) and of
# the rig emulator (hydroservo_ros.can.emulator.EmulatorParams). Nested maps become dotted
# parameter names (mapping.compression.command.message). Units: s, Hz, bit/s.
# Frame layouts live only in the DBC; this file names messages and signals.
# Numbers are read as rcl reads them (1.0e5, 1.0e+5 and 1e-3 are floats).
can_bridge:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # SCHED_FIFO priority of every thread of the bridge (read-only; 0: the default scheduler).
    # Without the right to ask (root, CAP_SYS_NICE or an rtprio limit) a warning, and the
    # default scheduler: docs/can.md#scheduling.
    realtime_priority: 50
    interface: socketcan          # python-can interface; 'virtual' for in-process tests
    channel: can0
    bitrate: 500000               # bit/s (socketcan: set with ip link ... bitrate 500000)
    dbc_file: bench.dbc           # relative to this file's directory, then config/
    command_rate_hz: 500.0        # valve command frames per axis and second
    command_timeout: 0.05         # s; an older command is sent as neutral (0.0)
    sensor_timeout: 0.1           # s; an older sensor value: sensor loss, neutral, ERROR
    sensor_recovery_window: 0.2   # s of fresh sensors before commands pass again
    bus_state_poll_interval: 0.1  # s
    send_timeout: 1.0e-2          # s, per bus.send call
    raw_log_file: ''              # .asc or .blf raw frame log; empty = off
    send_on_command: false        # true: also a frame when a command arrives (docs/can.md)
    receive_buffer: 33554432      # bytes: SO_RCVBUF of the bus socket; 0 = the OS default
    reconnect:
      initial_backoff: 5.0e-2     # s after the immediate first attempt; doubled per failure
      max_backoff: 0.5            # s, short cap (safety bus)
    e2e:
      counter_signal: Counter
      checksum_signal: Checksum
      checksum_algorithm: crc8_sae_j1850   # or sum_complement
      checksum_includes_frame_id: true
      max_counter_delta: 2        # one lost frame tolerated (2 ms frames)
      required: true
      age_check: true             # resync after a gap of 14 cycle periods (28 ms)
    mapping:
      compression:
        command:
          message: ValveCmdCompression
          signal: ValvePwmCompression
        position:
          message: AxisCompression
          signal: CompressionPosition
        pressure_bottom:
          message: AxisCompression
          signal: CompressionBottomPressure
        pressure_rod:
          message: AxisCompression
          signal: CompressionRodPressure
        load_force:
          message: LoadsPump
          signal: CompressionLoadForce
      traction:
        command:
          message: ValveCmdTraction
          signal: ValvePwmTraction
        position:
          message: AxisTraction
          signal: TractionPosition
        pressure_bottom:
          message: AxisTraction
          signal: TractionBottomPressure
        pressure_rod:
          message: AxisTraction
          signal: TractionRodPressure
        load_force:
          message: LoadsPump
          signal: TractionLoadForce
      pump_pressure:
        message: LoadsPump
        signal: PumpPressure
      status:
        message: RigStatus
        state_signal: RigState
        error_code_signal: RigErrorCode

rig_emulator:
  ros__parameters:
    command_timeout: 0.1          # s; the emulated ECU drives both valves neutral after this
    step_dt: 1.0e-3               # s, plant step of the real-time loop
    sensor_rate_hz: 0.0           # Hz for every sensor frame; 0.0 = GenMsgCycleTime of the DBC
    status_rate_hz: 50.0          # Hz, rig status / heartbeat frame
    realtime_priority: 50         # SCHED_FIFO, as the bridge: the emulated ECU keeps its 2 ms
    cpu_affinity: ''              # CPUs (taskset -c form); '1': a core of its own, as the
                                  # rig's ECU has (docs/can.md#rate-of-the-loop)
