# ROS 2 parameter file of the smc_controller node: the sliding-mode controllers of paper
# section 4, hydroservo_ros.control.smc.SmcParams. The catalog names smc, smc_ff,
# smc_ff_sigmoid and smc_st load this file and set `variant` to classic, feedforward, sigmoid
# and super_twisting.
# Units are SI; numbers are read as rcl reads them (1.0e5 and 1.0e+5 are floats).
smc_controller:
  ros__parameters:
    # executor (events | single, read-only, default events) is not set here, so that
    # `-p executor:=single` works before or after this file on the command line: events
    # spins rclpy's EventsExecutor (about 1/4 of the CPU at 1 kHz), single the
    # SingleThreadedExecutor.
    # clock_mode (realtime | lockstep, read-only, default realtime) is not set here either:
    # `-p clock_mode:=lockstep -p use_sim_time:=true` (or sim.launch.py clock:=lockstep)
    # runs the node in the lockstep graph of docs/ros.md.
    variant: sigmoid               # classic: eq (37); feedforward: eq (39); sigmoid: eq (29)+(34);
                                   # super_twisting: second-order SMC (section 6, ref. [22])
    h_ratio: approx                # approx: H0/H1 = A1/Phi1 (eq 40); exact: eq (21)
    kp: 4.5                        # 1/m, eq (38)
    ks: 6.7e-2                     # switching gain (units of nu = f(x_v)), eq (38)
    epsilon: 4000.0                # 1/m, sigmoid slope, eq (34)
    # The feed-forward's deliberate imperfection (docs/results.md): dx^0/dt is the filtered
    # derivative s/(tau s + 1) of the reference with tau = 0.12 s. With tau = 0 the model-based
    # feed-forward is nearly perfect on the simulated bench (max |e| about 0.5 mm on the sine,
    # far better than the rig's 3.3 mm).
    feedforward_filter_time: 0.12  # s
    # The controller's knowledge of the plant (nominal bench, config/bench.yaml):
    area_bottom: 1.9634954084936207e-3   # m^2, A1 (bore 50 mm)
    area_rod: 1.2566370614359172e-3      # m^2, A2 (rod 30 mm)
    orifice_diameter: 6.0e-3       # m, d
    density: 860.0                 # kg/m^3, rho
    k1_pos: 5.2e-2                 # eq (40)
    k1_neg: 4.5e-2                 # eq (40)
    k2_pos: 5.2e-2                 # exact H0/H1 only
    k2_neg: 4.5e-2                 # exact H0/H1 only
    tank_pressure: 1.0e+5          # Pa, P_t
    min_pressure_drop: 1.0e+5      # Pa, floor of the pressure drops inside Phi1, Phi2
    stroke: 0.4                    # m (exact H0/H1 only)
    dead_volume_bottom: 5.0e-5     # m^3 (exact H0/H1 only)
    dead_volume_rod: 5.0e-5        # m^3 (exact H0/H1 only)
    deadzone_pos: 0.23             # d_z+ (condition 33, smc-bounds)
    deadzone_neg: -0.25            # d_z- (condition 33, smc-bounds)
    command_limit: 1.0             # admissible valve command range [-1, 1]
    # Super-twisting (variant super_twisting, docs/controllers.md): nu = kp e + k1 |e|^(1/2)
    # sign(e) + v + (H0/H1) v_ff, dv/dt = k2 sign(e), implicit Euler step.
    st_k1: 1.0                     # nu per m^(1/2)
    st_k2: 0.7                     # nu per s
    st_integrator_limit: 0.5       # bound of |v| (units of nu)
    st_error_band: 1.5e-4          # m, v holds while |e| <= band (dead-zone handling)
    st_discretization: implicit    # implicit (Brogliato et al. 2020) | explicit (forward Euler)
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
