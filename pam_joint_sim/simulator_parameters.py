"""The plant simulator's parameters, declared once, and their conversion to PlantParameters.

Plant values carry a ``plant_`` prefix so that the controller's shared model
(``/**`` in the YAML) never sets the plant by accident: the two may differ.
"""

from __future__ import annotations

from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.schema.parameters import ParameterSchema
from pam_joint_control.schema.parameters import ParameterSpec as P
from pam_joint_sim.air import AirParameters
from pam_joint_sim.braid import BraidParameters
from pam_joint_sim.plant import (
    PLANT_MODELS,
    RIG_MOTIONS,
    LoadParameters,
    PlantParameters,
    RigParameters,
    SensorParameters,
    rig_check,
)

CLOCK_MODES = ("lockstep", "realtime")
_SENSORS = SensorParameters()

_RIG = RigParameters()
# The test rig (plant.RigParameters): a position-controlled motor that imposes the joint angle so
# that the joint's dynamic stiffness can be measured; off, the joint drives its load.
_RIG_PARAMETERS = (
    P(
        "rig_motion",
        _RIG.motion,
        "",
        "test rig: off (the joint drives its load), sine or steps (a position-controlled motor "
        "imposes the angle through rig_stiffness_nm_per_rad and rig_damping_nm_s_per_rad; the "
        "load's spring, friction, offset and gravity drop out, its end stops stay; the joint "
        "starts at the command, not at initial_angle_rad); not with joint_locked",
        choices=RIG_MOTIONS,
        read_only=True,
    ),
    P(
        "rig_stiffness_nm_per_rad",
        _RIG.stiffness_nm_per_rad,
        "N m/rad",
        "test rig: stiffness of the motor's position servo (2e4: natural frequency 225 Hz with "
        "the 0.01 kg m^2 inertia)",
        1.0,
        1e6,
        read_only=True,
    ),
    P(
        "rig_damping_nm_s_per_rad",
        _RIG.damping_nm_s_per_rad,
        "N m s/rad",
        "test rig: the servo's damping, on the velocity relative to the command's (20: damping "
        "ratio 0.71 with 2e4 N m/rad and 0.01 kg m^2)",
        0.0,
        1e4,
        read_only=True,
    ),
    P(
        "rig_damping_to_ground",
        _RIG.damping_to_ground,
        "",
        "test rig: damp the joint's own velocity instead (the rig as a spring-damper load whose "
        "anchor moves: an anchor step is a torque step, no impulse)",
        read_only=True,
    ),
    P(
        "rig_center_rad",
        _RIG.center_rad,
        "rad",
        "test rig: the command's centre (sine) or low level (steps)",
        -3.0,
        3.0,
        read_only=True,
    ),
    P(
        "rig_amplitude_rad",
        _RIG.amplitude_rad,
        "rad",
        "test rig, sine: amplitude of the commanded angle",
        0.0,
        3.0,
        read_only=True,
    ),
    P(
        "rig_frequency_hz",
        _RIG.frequency_hz,
        "Hz",
        "test rig, sine: frequency of the commanded angle",
        0.0,
        1000.0,
        read_only=True,
    ),
    P(
        "rig_step_rad",
        _RIG.step_rad,
        "rad",
        "test rig, steps: height of the square wave above rig_center_rad",
        -3.0,
        3.0,
        read_only=True,
    ),
    P(
        "rig_step_period_s",
        _RIG.step_period_s,
        "s",
        "test rig, steps: period of the square wave, the first step up at half of it",
        1e-3,
        1e4,
        read_only=True,
    ),
)

_AIR = AirParameters()
# The physical model's air path (plant_model physical), each with its source.
_AIR_PARAMETERS = (
    P(
        "plant_atmosphere_pa",
        _AIR.atmosphere_pa,
        "Pa",
        "ambient absolute pressure the exhaust vents to (textbook: standard atmosphere)",
        5e4,
        1.2e5,
        read_only=True,
    ),
    P(
        "plant_supply_temperature_k",
        _AIR.supply_temperature_k,
        "K",
        "temperature of the supplied air (assumption: room temperature)",
        200.0,
        400.0,
        read_only=True,
    ),
    P(
        "plant_inlet_conductance_m3_per_s_pa",
        _AIR.inlet_conductance_m3_per_s_pa,
        "m^3/(s Pa)",
        "ISO 6358 sonic conductance C of the inlet valve, 1e-8 = 1 dm^3/(s bar) (assumption: "
        "a small fast solenoid valve; with it, filling at 3 bar and 0.16 m is near tau 0.1 s)",
        1e-10,
        1e-6,
        read_only=True,
    ),
    P(
        "plant_exhaust_conductance_m3_per_s_pa",
        _AIR.exhaust_conductance_m3_per_s_pa,
        "m^3/(s Pa)",
        "ISO 6358 sonic conductance C of the exhaust valve (assumption: as the inlet)",
        1e-10,
        1e-6,
        read_only=True,
    ),
    P(
        "plant_critical_ratio",
        _AIR.critical_ratio,
        "-",
        "ISO 6358 critical pressure ratio b of both valves (assumption: ISO 6358's typical "
        "0.2-0.5)",
        0.0,
        0.99,
        read_only=True,
    ),
    P(
        "plant_polytropic_exponent",
        _AIR.polytropic_exponent,
        "-",
        "polytropic exponent of the air in the muscle: 1 isothermal, 1.4 adiabatic "
        "(assumption: between)",
        1.0,
        1.4,
        read_only=True,
    ),
    P(
        "plant_filler_length_m",
        _AIR.filler_length_m,
        "m",
        "length of the plastic filler inside the muscle (the paper: 0.115 m)",
        0.0,
        1.0,
        read_only=True,
    ),
    P(
        "plant_filler_diameter_m",
        _AIR.filler_diameter_m,
        "m",
        "diameter of the filler (the paper: 0.02 m)",
        0.0,
        0.1,
        read_only=True,
    ),
    P(
        "plant_tube_length_m",
        _AIR.tube_length_m,
        "m",
        "length of the tube from valve to muscle (the paper: 0.15 m)",
        0.0,
        5.0,
        read_only=True,
    ),
    P(
        "plant_tube_diameter_m",
        _AIR.tube_diameter_m,
        "m",
        "inner diameter of that tube (assumption: 4 mm; the paper does not give it)",
        1e-4,
        0.05,
        read_only=True,
    ),
    P(
        "plant_supply_pipe_length_m",
        _AIR.supply_pipe_length_m,
        "m",
        "length of the supply pipe from the source to the inlet valves, 0: none (the paper: "
        "1.5 m of PVC)",
        0.0,
        20.0,
        read_only=True,
    ),
    P(
        "plant_supply_pipe_diameter_m",
        _AIR.supply_pipe_diameter_m,
        "m",
        "inner diameter of the supply pipe (the paper: 6 mm)",
        1e-3,
        0.05,
        read_only=True,
    ),
    P(
        "plant_air_viscosity_pa_s",
        _AIR.air_viscosity_pa_s,
        "Pa s",
        "dynamic viscosity of the air, for the supply pipe's wall friction (textbook: 1.81e-5 "
        "at 20 C)",
        1e-6,
        1e-4,
        read_only=True,
    ),
    P(
        "plant_air_substep_s",
        1.25e-4,
        "s",
        "physical model: longest RK4 step of joint, air and supply pipe (8 per 1 ms; solve_ivp "
        "agreement: test_physical_integration.py)",
        1e-6,
        1e-3,
        read_only=True,
    ),
)

_BRAID = BraidParameters()
# The physical model's muscle force (braid.py): how it differs from eq 1, each with its source.
_BRAID_PARAMETERS = (
    P(
        "plant_rest_length_m",
        _BRAID.rest_length_m,
        "m",
        "muscle length at rest, from which the end correction counts contraction (the paper: "
        "0.17 m)",
        0.01,
        2.0,
        read_only=True,
    ),
    P(
        "plant_end_effect_factor",
        _BRAID.end_effect_factor,
        "-",
        "Tondu & Lopez's factor k on the contraction ratio for the muscle's ends; 1: eq 1 "
        "(assumption: 1.1, the paper gives none)",
        1.0,
        2.0,
        read_only=True,
    ),
    P(
        "plant_friction_ratio",
        _BRAID.friction_ratio,
        "-",
        "braid friction h: the tension is phi p (1 - h z), a loop 2 h wide (assumption: 0.03, "
        "a few percent)",
        0.0,
        0.5,
        read_only=True,
    ),
    P(
        "plant_friction_slip_length_m",
        _BRAID.friction_slip_length_m,
        "m",
        "contraction over which braid friction builds up (Dahl model; assumption: 1 mm)",
        1e-6,
        0.1,
        read_only=True,
    ),
    P(
        "plant_friction_slip_pressure_pa",
        _BRAID.friction_slip_pressure_pa,
        "Pa",
        "pressure change over which braid friction builds up (assumption: 10 kPa)",
        1.0,
        1e6,
        read_only=True,
    ),
)

PLANT_SIMULATOR = ParameterSchema(
    (
        P(
            "autostart",
            True,
            "",
            "configure and activate this managed node at start (plain ros2 run); false: it "
            "starts unconfigured and steps nothing until a supervisor (the bringup) activates it "
            "through its lifecycle services. Inactive (deactivated): every valve in "
            "safe_valve_state at once, duty commands ignored and counted, sensors still published",
            read_only=True,
        ),
        P(
            "clock_mode",
            "lockstep",
            "",
            "lockstep: own /clock, step when both duties arrived; realtime: wall clock",
            choices=CLOCK_MODES,
            read_only=True,
        ),
        P(
            "control_period_s",
            1e-3,
            "s",
            "control and sensor period (paper: 1 kHz)",
            1e-4,
            0.1,
            read_only=True,
        ),
        P(
            "duration_s",
            0.0,
            "s",
            "simulated time after which the simulator stops (0: run until stopped)",
            0.0,
            1e7,
            read_only=True,
        ),
        P(
            "lockstep_timeout_s",
            0.5,
            "s",
            "wall time to wait for a step's duties (re-sent once) before that "
            "muscle's valves go to the safe state and the simulator goes on without it",
            0.001,
            60.0,
            read_only=True,
        ),
        P(
            "clock_period_s",
            0.01,
            "s",
            "lockstep: simulated time between /clock messages (every node reads each one; the "
            "steps go by their messages' stamps, so only watchdogs and parameters look at this "
            "clock); at most 0.1 s: a node refuses stamps more than 0.5 s ahead of its clock, "
            "which lags by this plus however long its executor takes to bring a tick",
            1e-4,
            0.1,
            read_only=True,
        ),
        P(
            "command_timeout_s",
            0.05,
            "s",
            "real time: a muscle without a duty command for this long goes safe; a duty "
            "stamped longer ago than this (a backlog after a stall) is refused as stale",
            0.001,
            60.0,
            read_only=True,
        ),
        P(
            "safe_valve_state",
            "vent",
            "",
            "what the valve driver does to a muscle without commands, and to every muscle when "
            "told to stop: vent (exhaust open: the joint goes limp) or hold (both closed: it "
            "keeps its air and its stiffness)",
            choices=("hold", "vent"),
            read_only=True,
        ),
        P(
            "command_sources",
            "",
            "",
            "the node each muscle's valve_duty is accepted from, fully qualified, comma separated "
            "(muscle 1, muscle 2; empty: the first node seen on the topic); while any other node "
            "publishes there, every command on it is refused",
            read_only=True,
        ),
        P(
            "safe_stop_s",
            0.1,
            "s",
            "on a stop request the valves go to safe_valve_state and the plant runs this much "
            "longer, publishing, so that a recorder sees what the valves were left doing",
            0.0,
            10.0,
            read_only=True,
        ),
        P(
            "startup_timeout_s",
            60.0,
            "s",
            "wall time to wait for the controllers before the first step",
            0.1,
            3600.0,
            read_only=True,
        ),
        P(
            "min_subscribers",
            1,
            "-",
            "subscribers each sensor topic must have before the first step",
            0,
            100,
            read_only=True,
        ),
        P(
            "min_joint_states_subscribers",
            -1,
            "-",
            "subscribers joint_states must have before the first step (-1: min_subscribers; the "
            "bringup counts its readers: the allocator unless in open loop, a recorder, and in "
            "lockstep the reference generator)",
            -1,
            100,
            read_only=True,
        ),
        P(
            "min_analysis_subscribers",
            0,
            "-",
            "subscribers plant/true_state and plant/status must have before the first step (the "
            "bringup sets 1 with a recorder, so that the bag holds them from the first step)",
            0,
            100,
            read_only=True,
        ),
        P(
            "joint_name",
            "",
            "",
            "this joint's name in the sensor_msgs/JointState it publishes, and its hardware_id in "
            "diagnostics ('': the namespace's last part, 'joint' at the root)",
            read_only=True,
        ),
        P(
            "summary_path",
            "",
            "",
            "if set, write a JSON summary (steps, stepping wall time, counters; in real time "
            "also sensor-to-duty latency and late periods) here on exit ({namespace} is "
            "replaced by the bringup)",
            read_only=True,
        ),
        P("plant_braid_length_m", 0.24, "m", "braid strand length b", 0.01, 2.0, read_only=True),
        P("plant_braid_turns", 1.4, "-", "braid turns n", 0.1, 20.0, read_only=True),
        P("plant_pulley_radius_m", 0.024, "m", "pulley radius r", 1e-3, 1.0, read_only=True),
        P(
            "plant_working_length_m",
            0.20,
            "m",
            "muscle length at joint angle 0",
            0.01,
            2.0,
            read_only=True,
        ),
        P(
            "plant_model",
            "ideal",
            "",
            "ideal: eq 4 per valve segment, the controller's own model, integrated exactly; "
            "physical: ISO 6358 valves, polytropic air in a volume that moves with the joint "
            "(pam_joint_sim/air.py)",
            choices=PLANT_MODELS,
            read_only=True,
        ),
        P(
            "plant_supply_pressure_pa",
            400e3,
            "Pa",
            "supply pressure, gauge (the paper: dry air at 4 bar)",
            1e3,
            2e6,
            read_only=True,
        ),
        *_AIR_PARAMETERS,
        *_BRAID_PARAMETERS,
        P(
            "plant_fill_time_constant_s",
            0.1,
            "s",
            "tau while the inlet valve is open, eq 4",
            1e-3,
            10.0,
            read_only=True,
        ),
        P(
            "plant_vent_time_constant_s",
            0.1,
            "s",
            "tau while the exhaust valve is open, eq 4",
            1e-3,
            10.0,
            read_only=True,
        ),
        P(
            "plant_valve_open_delay_s",
            0.45e-3,
            "s",
            "delay from command to open (paper: 0.45 ms boost)",
            0.0,
            0.05,
            read_only=True,
        ),
        P(
            "plant_valve_close_delay_s",
            0.2e-3,
            "s",
            "delay from command to closed (paper: 0.2 ms)",
            0.0,
            0.05,
            read_only=True,
        ),
        P(
            "plant_valve_delay_spread_s",
            0.05e-3,
            "s",
            "physical model: the four valves' delays differ by up to +- this (inlet 1 +1, "
            "exhaust 1 -1/3, inlet 2 +1/3, exhaust 2 -1; assumption: 0.05 ms, one series)",
            0.0,
            0.01,
            read_only=True,
        ),
        P(
            "plant_pwm_frequency_hz",
            400.0,
            "Hz",
            "valve PWM frequency; duty latched per period",
            1.0,
            10000.0,
            read_only=True,
        ),
        P(
            "joint_substeps",
            4,
            "-",
            "RK4 substeps of the joint per control period",
            1,
            100,
            read_only=True,
        ),
        P(
            "initial_pressure_1_pa",
            0.0,
            "Pa",
            "muscle 1 pressure at t = 0",
            0.0,
            2e6,
            read_only=True,
        ),
        P(
            "initial_pressure_2_pa",
            0.0,
            "Pa",
            "muscle 2 pressure at t = 0",
            0.0,
            2e6,
            read_only=True,
        ),
        P(
            "initial_angle_rad",
            -0.34,
            "rad",
            "joint angle at t = 0 (the load spring's rest angle)",
            -3.0,
            3.0,
            read_only=True,
        ),
        P(
            "load_inertia_kg_m2",
            0.01,
            "kg m^2",
            "joint and load inertia",
            1e-6,
            100.0,
            read_only=True,
        ),
        P(
            "load_viscous_friction_nm_s_per_rad",
            0.5,
            "N m s/rad",
            "viscous friction",
            0.0,
            1e3,
            read_only=True,
        ),
        P(
            "load_spring_stiffness_nm_per_rad",
            20.0,
            "N m/rad",
            "spring from the joint to ground",
            0.0,
            1e4,
            read_only=True,
        ),
        P(
            "load_spring_rest_angle_rad",
            -0.34,
            "rad",
            "angle where the load spring is relaxed",
            -3.0,
            3.0,
            read_only=True,
        ),
        P(
            "load_offset_torque_nm",
            0.0,
            "N m",
            "constant torque opposing positive angles",
            -1e3,
            1e3,
            read_only=True,
        ),
        P(
            "load_gravity_torque_nm",
            0.0,
            "N m",
            "m g l of a pendulum load (torque -m g l sin theta)",
            -1e3,
            1e3,
            read_only=True,
        ),
        P("load_lower_limit_rad", -0.6, "rad", "lower end stop", -3.0, 3.0, read_only=True),
        P("load_upper_limit_rad", 0.6, "rad", "upper end stop", -3.0, 3.0, read_only=True),
        P(
            "load_end_stop_stiffness_nm_per_rad",
            2000.0,
            "N m/rad",
            "end stop stiffness",
            0.0,
            1e6,
            read_only=True,
        ),
        P(
            "load_end_stop_damping_nm_s_per_rad",
            5.0,
            "N m s/rad",
            "end stop damping",
            0.0,
            1e4,
            read_only=True,
        ),
        P("joint_locked", False, "", "clamp the joint (Fig. 6 force experiment)", read_only=True),
        P("locked_angle_rad", 0.0, "rad", "angle of the clamped joint", -3.0, 3.0, read_only=True),
        *_RIG_PARAMETERS,
        P(
            "encoder_counts_per_rev",
            8000,
            "counts",
            "incremental encoder resolution (quadrature)",
            1,
            10**9,
            read_only=True,
        ),
        P(
            "pressure_noise_std_pa",
            300.0,
            "Pa",
            "pressure sensor noise, standard deviation",
            0.0,
            1e5,
            read_only=True,
        ),
        P(
            "force_noise_std_n",
            0.5,
            "N",
            "load cell noise, standard deviation",
            0.0,
            1e3,
            read_only=True,
        ),
        P(
            "pressure_sensor_time_constant_s",
            _SENSORS.pressure_sensor_time_constant_s,
            "s",
            "physical model only (the ideal model's sensors stay ideal): each pressure sensor is "
            "a first-order low-pass of this time constant ahead of its noise, 0 ideal "
            "(assumption: the paper names no Honeywell series and no 40PC/ASDX figure was found; "
            "Honeywell's PX2 datasheet 50069942 gives a response time < 2 ms, its TruStability "
            "HSC datasheet an analog output updated at about 1 kHz; a 2 ms 10-90 % rise is tau "
            "0.9 ms; taken as 1 ms)",
            0.0,
            1.0,
            read_only=True,
        ),
        P(
            "load_cell_time_constant_s",
            _SENSORS.load_cell_time_constant_s,
            "s",
            "physical model only: each load cell is a first-order low-pass of this time constant "
            "ahead of its noise, 0 ideal (assumption: no natural frequency of the Burster 8417 "
            "was found; a load cell is usable to 1/5-1/10 of its natural frequency (Interface, "
            "Understanding Load Cell Frequency), which the mass mounted on it lowers "
            "(Strainsert, Load Cell Technical Information); taken as 1.6-3 kHz with the "
            "muscle's end fitting, so about 300 Hz, tau 0.5 ms)",
            0.0,
            1.0,
            read_only=True,
        ),
        P("sensor_noise", True, "", "add sensor noise", read_only=True),
        P("seed", 1, "-", "seed of the sensor noise", 0, 2**31 - 1, read_only=True),
    )
)


def plant_parameters_from(values: dict) -> PlantParameters:
    """PlantParameters from resolved simulator parameter values.

    Raise ValueError, with the reason, for a test rig that cannot run (plant.rig_check: with the
    joint locked, say).
    """
    geometry = MuscleGeometry(
        values["plant_braid_length_m"],
        values["plant_braid_turns"],
        values["plant_pulley_radius_m"],
        values["plant_working_length_m"],
    )
    load = LoadParameters(
        values["load_inertia_kg_m2"],
        values["load_viscous_friction_nm_s_per_rad"],
        values["load_spring_stiffness_nm_per_rad"],
        values["load_spring_rest_angle_rad"],
        values["load_offset_torque_nm"],
        values["load_gravity_torque_nm"],
        values["load_lower_limit_rad"],
        values["load_upper_limit_rad"],
        values["load_end_stop_stiffness_nm_per_rad"],
        values["load_end_stop_damping_nm_s_per_rad"],
        values["joint_locked"],
        values["locked_angle_rad"],
    )
    sensors = SensorParameters(
        values["encoder_counts_per_rev"],
        values["pressure_noise_std_pa"],
        values["force_noise_std_n"],
        values["sensor_noise"],
        values["seed"],
        values["pressure_sensor_time_constant_s"],
        values["load_cell_time_constant_s"],
    )
    rig = RigParameters(
        values["rig_motion"],
        values["rig_stiffness_nm_per_rad"],
        values["rig_damping_nm_s_per_rad"],
        values["rig_center_rad"],
        values["rig_amplitude_rad"],
        values["rig_frequency_hz"],
        values["rig_step_rad"],
        values["rig_step_period_s"],
        values["rig_damping_to_ground"],
    )
    params = PlantParameters(
        geometry=geometry,
        supply_pressure_pa=values["plant_supply_pressure_pa"],
        fill_time_constant_s=values["plant_fill_time_constant_s"],
        vent_time_constant_s=values["plant_vent_time_constant_s"],
        valve_open_delay_s=values["plant_valve_open_delay_s"],
        valve_close_delay_s=values["plant_valve_close_delay_s"],
        valve_delay_spread_s=values["plant_valve_delay_spread_s"],
        pwm_frequency_hz=values["plant_pwm_frequency_hz"],
        control_period_s=values["control_period_s"],
        joint_substeps=values["joint_substeps"],
        initial_pressures_pa=(values["initial_pressure_1_pa"], values["initial_pressure_2_pa"]),
        initial_angle_rad=values["initial_angle_rad"],
        load=load,
        sensors=sensors,
        model=values["plant_model"],
        air=AirParameters(**{name: values[f"plant_{name}"] for name in AirParameters._fields}),
        braid=BraidParameters(
            **{name: values[f"plant_{name}"] for name in BraidParameters._fields}
        ),
        air_substep_s=values["plant_air_substep_s"],
        rig=rig,
    )
    rig_check(params)
    return params
