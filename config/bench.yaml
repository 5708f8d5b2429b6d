# Parameters of the simulated hydraulic bench (the model of docs/model.md), and the ROS
# parameter file of the plant_sim node:
#   ros2 run hydroservo_ros plant_sim --ros-args --params-file config/bench.yaml
# Units are SI (m, m/s, Pa absolute, N, s). Numbers are read as rcl reads them, by the
# node and offline alike: 1.2e9 and 1.0e+5 are floats, an int is taken where a float is.
# Regenerate with: python tools/write_bench_yaml.py
plant_sim:
  ros__parameters:
    fluid:
      # effective bulk modulus beta of eq (1); allowed [1e+07, 3e+09] Pa; source: assumed (mineral
      # oil with some air)
      bulk_modulus: 1.2e+9
      # oil density rho of eqs (2)-(3); allowed [500, 1200] kg/m^3; source: assumed (ISO VG 46
      # oil)
      density: 860.0
      # below about this absolute pressure the effective bulk modulus falls to zero (dissolved
      # air), which keeps chamber pressures positive; allowed [100, 100000] Pa; source: assumed
      # (deviation: not in the paper)
      air_release_pressure: 20000.0
    supply:
      # pump pressure P_p (pump_relief: at zero delivered flow); allowed [200000, 3.5e+07] Pa;
      # source: assumed (100 bar gauge)
      supply_pressure: 1.01e+7
      # tank pressure P_t; allowed [0, 1e+06] Pa; source: assumed (atmospheric)
      tank_pressure: 1.0e+5
      # constant: P_s = supply_pressure; pump_relief: fixed-displacement pump and relief valve,
      # P_s falling with the delivered flow; allowed one of 'constant', 'pump_relief'; source:
      # assumed (deviation: the paper does not model it)
      model: constant
      # pump_relief: pump delivery Q_p; allowed [1e-06, 0.1] m^3/s; source: assumed (24 L/min)
      pump_flow: 4.0e-4
      # pump_relief: relief flow per Pa above its cracking pressure K_r; allowed [1e-13, 1e-06]
      # m^3/(s Pa); source: assumed (10 bar override at full pump flow)
      relief_conductance: 4.0e-10
      # pump_relief: pressure falls by 1/pump_leakage per m^3/s demanded beyond pump_flow; allowed
      # [1e-14, 1e-06] m^3/(s Pa); source: assumed
      pump_leakage: 1.0e-11
    compression:
      load:
        # compression: load on a plate above the cylinder, gravity retracts; traction: load
        # hanging below the cylinder, gravity extends; allowed one of 'compression', 'traction';
        # source: paper section 5.1
        kind: compression
        # moving mass M (load, plate and rod); allowed [1, 5000] kg; source: paper section 5.2
        # (compression axis)
        mass: 282.0
        # gravitational acceleration g; allowed [0, 20] m/s^2; source: standard gravity
        gravity: 9.81
      cylinder:
        # piston diameter; allowed [0.005, 0.5] m; source: assumed
        bore: 0.05
        # rod diameter (must be smaller than the bore); allowed [0.001, 0.5] m; source: assumed
        rod: 0.03
        # stroke; x_p runs from 0 (retracted) to stroke; allowed [0.01, 5] m; source: assumed
        stroke: 0.4
        # V1_0: bottom chamber and line volume at x_p = 0; allowed [1e-07, 0.01] m^3; source:
        # assumed (deviation from eq 4)
        dead_volume_bottom: 5.0e-5
        # V2_0: rod chamber and line volume at x_p = stroke; allowed [1e-07, 0.01] m^3; source:
        # assumed (deviation from eq 4)
        dead_volume_rod: 5.0e-5
        # contact stiffness of the end stops; allowed [100000, 1e+10] N/m; source: assumed
        end_stop_stiffness: 1.0e+8
        # contact damping of the end stops; allowed [0, 1e+07] N s/m; source: assumed
        end_stop_damping: 1.0e+5
      friction:
        # Coulomb friction level of f_r; allowed [0, 100000] N; source: assumed
        coulomb: 250.0
        # f_r = coulomb tanh(v / coulomb_velocity), a smooth sign for integration; allowed [1e-06,
        # 1] m/s; source: assumed (deviation: smoothing)
        coulomb_velocity: 0.001
        # viscous coefficient D; allowed [0, 1e+07] N s/m; source: assumed
        viscous: 2000.0
        # dynamic loss zeta (force zeta v|v|); allowed [0, 1e+07] N s^2/m^2; source: assumed
        zeta: 1000.0
      valve:
        # orifice diameter d; allowed [0.0001, 0.05] m; source: assumed
        orifice_diameter: 0.006
        # k1+: P->A opening coefficient; allowed [0.0001, 1]; source: paper eq (40)
        k1_pos: 0.052
        # k1-: A->T opening coefficient; allowed [0.0001, 1]; source: paper eq (40)
        k1_neg: 0.045
        # k2+: B->T opening coefficient; allowed [0.0001, 1]; source: assumed equal to k1+
        k2_pos: 0.052
        # k2-: P->B opening coefficient; allowed [0.0001, 1]; source: assumed equal to k1-
        k2_neg: 0.045
        # d_z+: positive dead-zone edge of x_v; allowed [0, 0.9]; source: assumed
        deadzone_pos: 0.23
        # d_z-: negative dead-zone edge of x_v; allowed [-0.9, 0]; source: assumed
        deadzone_neg: -0.25
        # leakage P->A in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c1: 3.0e-13
        # leakage A->T in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c2: 3.0e-13
        # leakage P->B in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c3: 3.0e-13
        # leakage B->T in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c4: 3.0e-13
        # commands beyond +-xv_max are clipped; allowed [0.5, 0.995]; source: assumed (deviation:
        # eq 2 is unbounded at |x_v| = 1)
        xv_max: 0.95
        # pressure drop below which orifice flow turns laminar; allowed [100, 1e+06] Pa; source:
        # assumed (deviation: regularized root)
        laminar_dp: 50000.0
        # cracking pressure of the chamber relief valves; allowed [1e+06, 5e+07] Pa; source:
        # assumed (relief valves, paper section 5.1)
        relief_pressure: 1.2e+7
        # relief flow per Pa above the cracking pressure; allowed [1e-12, 1e-08] m^3/(s Pa);
        # source: assumed
        relief_conductance: 5.0e-9
        # check-valve flow from tank per Pa below tank pressure; allowed [0, 1e-08] m^3/(s Pa);
        # source: assumed
        anticavitation_conductance: 5.0e-10
      sensors:
        position:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        pressure_bottom:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        pressure_rod:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        load_cell:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
      # start position, at rest in static equilibrium; allowed [0, 5] m; source: assumed (mid-
      # stroke)
      initial_position: 0.2
    traction:
      load:
        # compression: load on a plate above the cylinder, gravity retracts; traction: load
        # hanging below the cylinder, gravity extends; allowed one of 'compression', 'traction';
        # source: paper section 5.1
        kind: traction
        # moving mass M (load, plate and rod); allowed [1, 5000] kg; source: paper section 5.2
        # (compression axis)
        mass: 150.0
        # gravitational acceleration g; allowed [0, 20] m/s^2; source: standard gravity
        gravity: 9.81
      cylinder:
        # piston diameter; allowed [0.005, 0.5] m; source: assumed
        bore: 0.05
        # rod diameter (must be smaller than the bore); allowed [0.001, 0.5] m; source: assumed
        rod: 0.03
        # stroke; x_p runs from 0 (retracted) to stroke; allowed [0.01, 5] m; source: assumed
        stroke: 0.4
        # V1_0: bottom chamber and line volume at x_p = 0; allowed [1e-07, 0.01] m^3; source:
        # assumed (deviation from eq 4)
        dead_volume_bottom: 5.0e-5
        # V2_0: rod chamber and line volume at x_p = stroke; allowed [1e-07, 0.01] m^3; source:
        # assumed (deviation from eq 4)
        dead_volume_rod: 5.0e-5
        # contact stiffness of the end stops; allowed [100000, 1e+10] N/m; source: assumed
        end_stop_stiffness: 1.0e+8
        # contact damping of the end stops; allowed [0, 1e+07] N s/m; source: assumed
        end_stop_damping: 1.0e+5
      friction:
        # Coulomb friction level of f_r; allowed [0, 100000] N; source: assumed
        coulomb: 250.0
        # f_r = coulomb tanh(v / coulomb_velocity), a smooth sign for integration; allowed [1e-06,
        # 1] m/s; source: assumed (deviation: smoothing)
        coulomb_velocity: 0.001
        # viscous coefficient D; allowed [0, 1e+07] N s/m; source: assumed
        viscous: 2000.0
        # dynamic loss zeta (force zeta v|v|); allowed [0, 1e+07] N s^2/m^2; source: assumed
        zeta: 1000.0
      valve:
        # orifice diameter d; allowed [0.0001, 0.05] m; source: assumed
        orifice_diameter: 0.006
        # k1+: P->A opening coefficient; allowed [0.0001, 1]; source: paper eq (40)
        k1_pos: 0.052
        # k1-: A->T opening coefficient; allowed [0.0001, 1]; source: paper eq (40)
        k1_neg: 0.045
        # k2+: B->T opening coefficient; allowed [0.0001, 1]; source: assumed equal to k1+
        k2_pos: 0.052
        # k2-: P->B opening coefficient; allowed [0.0001, 1]; source: assumed equal to k1-
        k2_neg: 0.045
        # d_z+: positive dead-zone edge of x_v; allowed [0, 0.9]; source: assumed
        deadzone_pos: 0.23
        # d_z-: negative dead-zone edge of x_v; allowed [-0.9, 0]; source: assumed
        deadzone_neg: -0.25
        # leakage P->A in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c1: 3.0e-13
        # leakage A->T in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c2: 3.0e-13
        # leakage P->B in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c3: 3.0e-13
        # leakage B->T in the dead zone; allowed [0, 1e-09] m^3/(s Pa); source: assumed
        c4: 3.0e-13
        # commands beyond +-xv_max are clipped; allowed [0.5, 0.995]; source: assumed (deviation:
        # eq 2 is unbounded at |x_v| = 1)
        xv_max: 0.95
        # pressure drop below which orifice flow turns laminar; allowed [100, 1e+06] Pa; source:
        # assumed (deviation: regularized root)
        laminar_dp: 50000.0
        # cracking pressure of the chamber relief valves; allowed [1e+06, 5e+07] Pa; source:
        # assumed (relief valves, paper section 5.1)
        relief_pressure: 1.2e+7
        # relief flow per Pa above the cracking pressure; allowed [1e-12, 1e-08] m^3/(s Pa);
        # source: assumed
        relief_conductance: 5.0e-9
        # check-valve flow from tank per Pa below tank pressure; allowed [0, 1e-08] m^3/(s Pa);
        # source: assumed
        anticavitation_conductance: 5.0e-10
      sensors:
        position:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        pressure_bottom:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        pressure_rod:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
        load_cell:
          # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of
          # the channel; source: assumed
          noise_std: 0.0
          # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source:
          # assumed
          resolution: 0.0
          # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
          offset: 0.0
      # start position, at rest in static equilibrium; allowed [0, 5] m; source: assumed (mid-
      # stroke)
      initial_position: 0.2
    pump_sensor:
      # standard deviation of white Gaussian noise (0 = off); allowed [0, 1e+07] SI unit of the
      # channel; source: assumed
      noise_std: 0.0
      # quantization step (0 = none); allowed [0, 1e+07] SI unit of the channel; source: assumed
      resolution: 0.0
      # constant bias; allowed [-1e+07, 1e+07] SI unit of the channel; source: assumed
      offset: 0.0
    simulation:
      # longest RK4 step; stiff states take shorter steps chosen from their stability limit;
      # allowed [1e-06, 0.001] s; source: accuracy against Radau (test_integrator.py)
      max_step: 5.0e-4
      # sensor sampling and publishing rate; allowed [1, 10000] Hz; source: assumed
      sensor_rate: 1000.0
      # seed of the sensor noise generator; allowed [0, 2.14748e+09]; source: assumed
      seed: 0
