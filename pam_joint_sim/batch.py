"""Closed loop without ROS: the same core kernels the nodes use, chained in one compiled loop.

For fast studies, tuning and tests. Each step: sample the sensors at t_k,
evaluate the setpoint at t_k, allocate, run both force loops, hold the duties
for one control period. The setpoints are evaluated ahead (they depend on time
only) and the sensor noise drawn ahead in one block from the plant's stream
(the same numbers the plant node draws four at a time); the loop itself is one
kernel (pam_joint_control.core.kernels) calling the plant, allocator and force-loop
kernels, so with numba it runs in machine code, without it in Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pam_joint_control.core.allocator import impedance_joint_values, target_inputs, target_values
from pam_joint_control.core.force_loop import force_loop_update
from pam_joint_control.core.kernels import kernel
from pam_joint_control.core.muscle import (
    joint_stiffness,
    joint_torque,
    muscle_lengths,
    muscle_stiffness,
)
from pam_joint_control.core.setpoint_generator import SetpointGenerator
from pam_joint_control.core.setpoints import SETPOINT_KIND_IMPEDANCE, SETPOINT_KIND_JOINT
from pam_joint_control.schema.node_parameters import force_loop_from, geometry_from
from pam_joint_sim.plant import (
    JointPlant,
    PlantParameters,
    plant_step,
    read_sensors,
    safe_valve_duties,
    true_state,
)

# The closed loop's columns, in the order closed_loop_steps records them.
CLOSED_LOOP_COLUMNS = (
    "torque_ref",
    "true_torque_nm",
    "measured_torque_nm",
    "stiffness_ref",
    "true_stiffness_nm_per_rad",
    "measured_stiffness_nm_per_rad",
    "p1",
    "p2",
    "p1_ref",
    "p2_ref",
    "f1",
    "f2",
    "f1_ref",
    "f2_ref",
    "angle",
    "inlet_1",
    "exhaust_1",
    "inlet_2",
    "exhaust_2",
    "true_closed_valve_stiffness_nm_per_rad",
    # Cumulative: physical valve transitions of all four valves, and the air drawn from the
    # supply [kg] (NaN on the ideal plant).
    "valve_switchings",
    "supply_air_kg",
    "projected",  # 1 where the allocator projected the setpoint onto the feasible set, else 0
)


@dataclass
class BatchResult:
    time_s: np.ndarray
    columns: dict
    wall_s: float
    projected_steps: int


@kernel
def closed_loop_steps(
    plant_state,
    plant_constants,
    setpoints,
    setpoint_kind: int,
    noise,
    supply_pa: float,
    geometry,
    force_loop_constants,
    law_states,
    time_s,
    columns,
) -> int:
    """Run the closed loop for len(time_s) samples; return how many steps the allocator projected.

    Each sample is recorded into ``time_s`` and ``columns`` (CLOSED_LOOP_COLUMNS by row).

    setpoints[k]: the six setpoint values at sample k (allocator.target_values; ``setpoint_kind``,
    a setpoints.SETPOINT_KIND_*, says which kind). An impedance setpoint becomes the joint
    setpoint at the sample's measured angle first, as in the allocator node, and its torque_ref and
    stiffness_ref are that joint setpoint's. noise[k]: the sensors' four standard normal draws;
    law_states[i]: muscle i's law state; force_loop_constants: both muscles'
    (muscle_controller.force_loop_constants).
    The duties of sample k are held over the period that follows it, then the plant steps.
    """
    samples = time_s.shape[0]
    dt = plant_constants[0].control_period_s
    projected_steps = 0
    for k in range(samples):
        sensors = read_sensors(plant_state, plant_constants, noise[k])
        truth = true_state(plant_state, plant_constants)
        # A joint setpoint (T_d, dT_d/dt, S_d, dS_d/dt) or the forces; an impedance command becomes
        # the joint setpoint at the measured angle first, as in the allocator node.
        kind = setpoint_kind
        first, second = setpoints[k, 0], setpoints[k, 1]
        third, fourth = setpoints[k, 2], setpoints[k, 3]
        if kind == SETPOINT_KIND_IMPEDANCE:
            first, second, third, fourth = impedance_joint_values(
                first, second, third, fourth, setpoints[k, 4], setpoints[k, 5], sensors.angle_rad
            )
            kind = SETPOINT_KIND_JOINT
        target_1, target_2, projected = target_values(
            kind, first, second, third, fourth, 0.0, 0.0, sensors.angle_rad, supply_pa, geometry
        )
        projected_steps += projected
        commands = (
            force_loop_update(
                force_loop_constants,
                law_states[0],
                dt if k else 0.0,
                target_1[0],
                target_1[1],
                target_1[2],
                target_1[3],
                sensors.pressures_pa[0],
                sensors.forces_n[0],
            ),
            force_loop_update(
                force_loop_constants,
                law_states[1],
                dt if k else 0.0,
                target_2[0],
                target_2[1],
                target_2[2],
                target_2[3],
                sensors.pressures_pa[1],
                sensors.forces_n[1],
            ),
        )
        duties = plant_state[0].duties
        for i in range(2):
            inlet, exhaust, _ = safe_valve_duties(commands[i].inlet_duty, commands[i].exhaust_duty)
            duties[i, 0], duties[i, 1] = inlet, exhaust
        lengths = muscle_lengths(sensors.angle_rad, geometry)
        time_s[k] = sensors.time_s
        row = (
            first if kind == SETPOINT_KIND_JOINT else 0.0,
            truth.torque_nm,
            joint_torque(sensors.forces_n[0], sensors.forces_n[1], geometry),
            third if kind == SETPOINT_KIND_JOINT else 0.0,
            truth.stiffness_nm_per_rad,
            joint_stiffness(
                muscle_stiffness(sensors.pressures_pa[0], lengths[0], geometry),
                muscle_stiffness(sensors.pressures_pa[1], lengths[1], geometry),
                geometry,
            ),
            truth.pressures_pa[0],
            truth.pressures_pa[1],
            target_1[1],
            target_2[1],
            truth.forces_n[0],
            truth.forces_n[1],
            target_1[0],
            target_2[0],
            truth.angle_rad,
            commands[0].inlet_duty,
            commands[0].exhaust_duty,
            commands[1].inlet_duty,
            commands[1].exhaust_duty,
            truth.closed_valve_stiffness_nm_per_rad,
            float(
                truth.valve_switchings[0]
                + truth.valve_switchings[1]
                + truth.valve_switchings[2]
                + truth.valve_switchings[3]
            ),
            truth.supply_air_kg,
            1.0 if projected else 0.0,
        )
        for j in range(len(row)):
            columns[j, k] = row[j]
        if k < samples - 1:
            plant_step(plant_state, plant_constants)
    return projected_steps


def setpoint_values(generator: SetpointGenerator, times_s) -> tuple[np.ndarray, int]:
    """Return the setpoints at ``times_s`` as allocator.target_values takes them.

    A tuple (float64[len(times_s), 6] of the setpoints at those times, their kind: a
    setpoints.SETPOINT_KIND_*).
    """
    inputs = [target_inputs(generator.at(t)) for t in times_s]
    # One array of them all: faster than filling its rows one by one.
    values = np.array([values for _, values in inputs], dtype=float).reshape(len(inputs), 6)
    return values, inputs[-1][0] if inputs else SETPOINT_KIND_JOINT


def run_closed_loop(
    plant_params: PlantParameters,
    controller: dict,
    generator: SetpointGenerator,
    duration_s: float,
) -> BatchResult:
    """Run the closed loop in the batch loop for ``duration_s``.

    ``controller``: the smc nodes' resolved parameters (node_parameters.SMC): law, gains, duty map,
    valve timing and the controller's model of the muscles, which the allocator shares.
    ``generator``: mode torque_stiffness, muscle_force or impedance (its torque_ref and
    stiffness_ref columns: the T_d and S_d allocated at each measured angle). ``wall_s`` is the
    loop's own time, setpoints and noise included.
    """
    if controller["control_law"] == "open_loop" or generator.mode == "open_loop":
        raise ValueError(
            "open loop is run_open_loop's; run_closed_loop needs a control law and setpoints"
        )
    geometry = geometry_from(controller)
    plant = JointPlant(plant_params)
    loop = force_loop_from(controller)
    steps = int(round(duration_s / plant_params.control_period_s))
    started = time.perf_counter()
    sample_times_s = [
        k * plant.step_ns * 1e-9 for k in range(steps + 1)
    ]  # the plant's clock, exactly
    setpoints, setpoint_kind = setpoint_values(generator, sample_times_s)
    noise = (
        plant.rng.standard_normal((steps + 1, 4))
        if plant_params.sensors.noise_enabled
        else np.zeros((steps + 1, 4))
    )
    time_s, columns = np.zeros(steps + 1), np.zeros((len(CLOSED_LOOP_COLUMNS), steps + 1))
    law_states = np.stack([loop.law.state, loop.law.state.copy()])
    projected_steps = closed_loop_steps(
        plant.state,
        plant.constants,
        setpoints,
        setpoint_kind,
        noise,
        float(controller["supply_pressure_pa"]),
        geometry,
        loop.constants,
        law_states,
        time_s,
        columns,
    )
    wall_s = time.perf_counter() - started
    return BatchResult(
        time_s, dict(zip(CLOSED_LOOP_COLUMNS, columns)), wall_s, int(projected_steps)
    )


def run_open_loop(
    plant_params: PlantParameters,
    controller: dict,
    generator: SetpointGenerator,
    duration_s: float,
) -> BatchResult:
    """Run the identification drive without ROS.

    Each muscle's excitation u goes through its loop's open_loop (the smc nodes in control_law
    open_loop). Columns per muscle i: u_i, frequency_i (what the sample measures), pressure_i,
    force_i (sensors); and the encoder's angle.
    """
    if generator.mode != "open_loop":
        raise ValueError("run_open_loop needs the reference generator's open_loop mode")
    plant = JointPlant(plant_params)
    loops = [force_loop_from(controller) for _ in range(2)]
    steps = int(round(duration_s / plant_params.control_period_s))
    columns = {
        f"{name}_{i}": np.zeros(steps + 1)
        for name in ("u", "frequency", "pressure", "force")
        for i in (1, 2)
    }
    columns["angle"] = np.zeros(steps + 1)
    time_s = np.zeros(steps + 1)
    start = time.perf_counter()
    for k in range(steps + 1):
        sensors = plant.read_sensors()
        excitation = generator.at(sensors.time_s)
        time_s[k] = sensors.time_s
        columns["angle"][k] = sensors.angle_rad
        for i, loop in enumerate(loops):
            command = loop.open_loop(excitation.control_inputs[i], sensors.pressures_pa[i])
            plant.set_duties(i, command.inlet_duty, command.exhaust_duty)
            columns[f"u_{i + 1}"][k] = excitation.control_inputs[i]
            columns[f"frequency_{i + 1}"][k] = excitation.frequencies_hz[i]
            columns[f"pressure_{i + 1}"][k] = sensors.pressures_pa[i]
            columns[f"force_{i + 1}"][k] = sensors.forces_n[i]
        if k < steps:
            plant.step()
    return BatchResult(time_s, columns, time.perf_counter() - start, 0)


def resolved_parameters(config_path, overrides: dict | None = None) -> tuple[dict, dict, dict]:
    """Return the (reference_generator, smc_1, plant_simulator) values the nodes would read.

    They are read from ``config_path`` (one YAML, or a list or tuple of them read in order, a
    later file winning, as several ``--params-file``), updated by {node: {param: value}}.
    """
    from pam_joint_control.schema.config_file import parameters_for
    from pam_joint_control.schema.node_parameters import REFERENCE_GENERATOR, SMC
    from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

    overrides = overrides or {}
    return (
        parameters_for(
            "reference_generator",
            REFERENCE_GENERATOR,
            config_path,
            overrides.get("reference_generator"),
        ),
        parameters_for("smc_1", SMC, config_path, overrides.get("smc_1")),
        parameters_for(
            "plant_simulator", PLANT_SIMULATOR, config_path, overrides.get("plant_simulator")
        ),
    )


def run_from_config(config_path, duration_s: float, overrides: dict | None = None) -> BatchResult:
    """Run the closed loop on the values the nodes would read from ``config_path``.

    For reference mode open_loop, run the open-loop drive instead. The values are those of
    ``config_path``, one YAML or a list or tuple of them (resolved_parameters), + {node: {param:
    value}}.
    """
    from pam_joint_sim.simulator_parameters import plant_parameters_from

    reference, controller, plant = resolved_parameters(config_path, overrides)
    if reference["mode"] == "open_loop":
        return run_open_loop(
            plant_parameters_from(plant),
            controller,
            SetpointGenerator("open_loop", reference),
            duration_s,
        )
    return run_closed_loop(
        plant_parameters_from(plant),
        controller,
        SetpointGenerator(reference["mode"], reference),
        duration_s,
    )
