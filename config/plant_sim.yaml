# Node-level parameters of the plant_sim node (hydroservo_ros.nodes.plant_sim.PlantSimOptions).
# The bench model itself is NOT here: config/bench.yaml is the one copy of the bench numbers
# and the plant_sim node's first parameter file. Pass both, bench first:
#   ros2 run hydroservo_ros plant_sim --ros-args
#     --params-file config/bench.yaml --params-file config/plant_sim.yaml
# (sim.launch.py does the same.) The sampling and publishing rate is bench.yaml's
# simulation.sensor_rate (1 kHz). These keys can be changed at run time with ros2 param set;
# the bench parameters are read-only. Units: s.
plant_sim:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # clock_mode (realtime | lockstep, read-only, default realtime) is not set here either:
    # `-p clock_mode:=lockstep -p use_sim_time:=true` (or sim.launch.py clock:=lockstep)
    # runs the node in the lockstep graph of docs/ros.md.
    # In lockstep plant_sim also takes lockstep_axes (compression | traction | both, default
    # both, read-only), lockstep_timeout (default 1.0 s of wall time, allowed [0.001, 60]),
    # lockstep_end_time and lockstep_wait_for (e.g. recorder: sample 0 waits until that node
    # subscribes to the positions, so that its bag starts at sample 0; read-only).
    # a valve command received longer ago than this is replaced by neutral (0.0);
    # allowed [0.001, 10] s
    command_timeout: 0.1
    # longest lag integrated after a late tick; a longer stall is skipped and reported;
    # allowed [0.001, 10] s
    max_catch_up: 0.1
    # period of the /diagnostics status (achieved rate, late ticks, worst lag);
    # allowed [0.1, 60] s
    diagnostics_period: 1.0
