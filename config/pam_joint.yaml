# pam_joint: the paper's Table I plus the working length and load we chose (README, "Model choices").
# Layout: node name -> ros__parameters. "/**" applies to every node in any namespace;
# "/**/<node>" to that node in any namespace, so one file serves several namespaced joints.
# Units are SI and in each parameter's name; `python -m pam_joint_control.schema.node_parameters` lists them all.

/**:
  ros__parameters:
    # The controller's model of the muscles (allocator, smc_1, smc_2).
    braid_length_m: 0.24        # b, Table I ("h")
    braid_turns: 1.4            # n, Table I
    pulley_radius_m: 0.024      # r, Table I
    working_length_m: 0.20      # L0 at theta = 0: Fig. 7 needs >= ~0.19 m with positive pressures
    supply_pressure_pa: 400000.0  # Ps, Table I (400 kPa)
    # Both force loops (smc_1, smc_2): Table I where it has a value, our choices where it has none.
    time_constant_s: 0.1            # tau, Table I
    switching_gain: 0.1             # lambda, Table I (duty units)
    smoothing_factor_per_pa: 0.0001 # Y: Table I's 0.01 has no unit; 1e-4 /Pa (0.1 /kPa) tuned, README
    integral_time_s: 0.02           # T_i of the weighted surface (not in the paper; tuned, make reproduce)
    control_law: sliding_mode       # or "pid": the baseline (pid.py), gains below, tuned the same way
    pid_proportional_gain_per_pa: 0.00002
    pid_integral_time_s: 0.005
    pid_derivative_time_s: 0.0
    duty_map: averaging             # or "paper" (eq 13)
    pwm_frequency_hz: 400.0
    valve_open_delay_s: 0.00045
    valve_close_delay_s: 0.0002
    compensate_valve_delays: true

/**/reference_generator:
  ros__parameters:
    mode: torque_stiffness      # Fig. 7: 6.8 +- 1 N m, 5 +- 0.5 N m/rad at 1.5 Hz
    torque_kind: sine
    torque_offset: 6.8
    torque_amplitude: 1.0
    torque_frequency_hz: 1.5
    stiffness_kind: sine
    stiffness_offset: 5.0
    stiffness_amplitude: 0.5
    stiffness_frequency_hz: 1.5
    force_1_kind: sine          # Fig. 6 (mode: muscle_force): 440 +- 50 N at 1.5 Hz on muscle 1
    force_1_offset: 440.0
    force_1_amplitude: 50.0
    force_1_frequency_hz: 1.5
    force_2_kind: constant
    force_2_offset: 0.0

/**/allocator:
  ros__parameters:
    mode: torque_stiffness

/**/smc_1:
  ros__parameters:
    muscle_index: 1
/**/smc_2:
  ros__parameters:
    muscle_index: 2

/**/plant_simulator:
  ros__parameters:
    clock_mode: lockstep
    control_period_s: 0.001
    plant_model: ideal        # or physical: ISO 6358 valves, polytropic air (pam_joint_sim/air.py)
    plant_supply_pressure_pa: 400000.0
    plant_fill_time_constant_s: 0.1
    plant_vent_time_constant_s: 0.1
    plant_valve_open_delay_s: 0.00045
    plant_valve_close_delay_s: 0.0002
    plant_pwm_frequency_hz: 400.0
    initial_angle_rad: -0.34
    load_inertia_kg_m2: 0.01
    load_viscous_friction_nm_s_per_rad: 0.5
    load_spring_stiffness_nm_per_rad: 20.0
    load_spring_rest_angle_rad: -0.34
    pressure_noise_std_pa: 300.0
    force_noise_std_n: 0.5
    sensor_noise: true
    seed: 1
