# Parameters of the reference node (hydroservo_ros.nodes.reference.ReferenceNodeParams):
#   ros2 run hydroservo_ros reference --ros-args --params-file config/reference.yaml
# The profile keys (profile.*) can be changed at run time, e.g.
#   ros2 param set /reference profile.kind step
# Units: m, m/s, Hz, s.
reference:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # clock_mode (realtime | lockstep, read-only, default realtime) is not set here either:
    # `-p clock_mode:=lockstep -p use_sim_time:=true` (or sim.launch.py clock:=lockstep)
    # runs the node in the lockstep graph of docs/ros.md.
    # axis (compression | traction, read-only, default compression) is deliberately not set
    # here, so `-p axis:=traction` works with this file, before or after it on the
    # command line.
    # publishing rate = control rate; allowed [1, 10000] Hz
    rate: 1000.0
    # bench parameter file whose cylinder stroke clamps the profile; empty: the shipped
    # config/bench.yaml (read-only)
    bench_file: ''
    # restart the profile time (start_delay counts again) when a profile key changes
    restart_on_change: true
    # start the profile time at the first /<axis>/position message (plant or rig running);
    # false: at the node start. Until then the profile's value at time 0 is published.
    start_with_position: true
    # period of the /diagnostics status; allowed [0.1, 60] s
    diagnostics_period: 1.0
    profile:
      # hold, step, sine, trapezoid or excite (identification, docs/identification.md)
      kind: sine
      # step size, sine amplitude or trapezoid height; allowed [-5, 5] m
      amplitude: 0.05
      # start (and centre) position; allowed [0, 5] m
      offset: 0.2
      # sine frequency; allowed [0, 50] Hz
      frequency: 0.2
      # trapezoid ramp duration; allowed [0.001, 1000] s
      ramp_time: 1.0
      # trapezoid hold duration; allowed [0, 1000] s
      hold_time: 2.0
      # time before the profile starts; allowed [0, 10000] s
      start_delay: 1.0
      # excite: length of the whole sequence (multisine, steps, ramps); allowed [0.3, 10000] s
      excite_duration: 30.0
      # excite: highest multisine frequency; allowed [0.01, 50] Hz
      excite_bandwidth: 1.0
      # excite: size of the small steps; allowed [0, 1] m
      excite_step: 0.003
      # excite: the reference stays within [position_min, position_max]; allowed [0, 5] m
      position_min: 0.02
      position_max: 0.38
      # excite: measured position beyond the band by more than this stops the run (NaN
      # reference: the controller goes neutral); allowed [0, 1] m
      guard_margin: 0.01
