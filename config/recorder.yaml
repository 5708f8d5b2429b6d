# Parameters of the recorder node (hydroservo_ros.nodes.recorder.RecorderParams): records
# bench topics to a rosbag2 bag with rosbags, where rosbag2 is not installed:
#   ros2 run hydroservo_ros recorder --ros-args --params-file config/recorder.yaml
#     -p output:=runs/my_run
# output, storage and topics are read-only (set at start-up).
recorder:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # output (the bag directory to create, must not exist; default '': hydroservo_<date>_<time>
    # in the working directory) is deliberately not set here, so `-p output:=runs/my_run`
    # works with this file, before or after it on the command line.
    # mcap (rosbag2 Jazzy default) or sqlite3
    storage: mcap
    # topics of the table (hydroservo_ros/topics.py), separated by commas or spaces;
    # empty: every topic of the table for both axes
    topics: ''
    # period of the /diagnostics status; allowed [0.1, 60] s
    diagnostics_period: 1.0
    # await_publishers (default ''): recorded topics, not the positions, on which a publisher
    # must be matched before the recorder subscribes to the positions. sim.launch.py sets the
    # controlled axes' valve commands and references for clock:=lockstep, and plant_sim's
    # sample 0 waits for the recorder's position subscription (lockstep_wait_for: recorder),
    # so the bag holds the run from sample 0; '': subscribe to every topic at once. Not set
    # here, so that `-p await_publishers:=...` works with this file.
    # longest wait for those publishers; then the positions anyway, with a warning;
    # allowed [0.1, 3600] s
    await_timeout: 30.0
