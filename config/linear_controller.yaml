# ROS 2 parameter file of the linear_controller node: the P-PI cascade of paper section 3.2
# (Figure 1), hydroservo_ros.control.linear.LinearParams. The lockstep runner, the compare
# command and the ROS node all read this file. Units are SI; numbers are
# read as rcl reads them (1.0e5 and 1.0e+5 are floats).
linear_controller:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # clock_mode (realtime | lockstep, read-only, default realtime) is not set here either:
    # `-p clock_mode:=lockstep -p use_sim_time:=true` (or sim.launch.py clock:=lockstep)
    # runs the node in the lockstep graph of docs/ros.md.
    # Gains of eq (36). T = 0.002 s is read as the integral time of kv (1 + 1/(Ti s)).
    kp: 1.0                        # 1/s, outer P: velocity reference per metre of error
    kv: 0.108                      # s/m, inner PI proportional gain (command per m/s)
    integral_time: 2.0e-3          # s, Ti of the inner PI
    eta: 50.0                      # slope of the dead-zone compensation sig(u), eq (9)
    # Open constants of Figure 1 (not given by the paper; docs/results.md):
    velocity_filter_time: 1.0e-2   # s, filtered derivative of the measured position
    feedforward_filter_time: 5.0e-2  # s, filtered derivative of the reference
    feedforward_gain: 1.0          # velocity feed-forward on
    # The compensator's dead-zone estimate. The bench's valve has d_z+ = 0.23 and
    # d_z- = -0.25; the paper reports that on the rig the compensation "was not completely
    # accurate", represented here by a deliberately rounded, too small estimate of +-0.20.
    deadzone_pos: 0.2
    deadzone_neg: -0.2
    command_limit: 1.0             # admissible valve command range [-1, 1]
    # -- Node-level keys of the ROS node (hydroservo_ros.nodes.options.ControllerNodeOptions;
    # the lockstep loaders skip them). The node's other options (control_period,
    # recovery_time, auto_reset, diagnostics_period) keep their defaults unless set with -p;
    # see docs/ros.md.
    # axis (compression | traction, read-only, default compression) is deliberately not set
    # here, so `-p axis:=traction` works with this file, before or after it on the
    # command line.
    # a measurement or reference older than this gives the neutral command;
    # allowed [0.001, 10] s
    stale_timeout: 5.0e-2
