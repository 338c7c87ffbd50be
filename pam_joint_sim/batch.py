"""Closed loop without ROS: the same core objects the nodes use, chained in one process.

For fast studies, tuning and tests. Each step: sample the sensors at t_k,
evaluate the setpoint at t_k, allocate, run both force loops, hold the duties
for one control period.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_joint_control.allocator import targets_for_setpoint
from pam_joint_control.metrics import joint_tracking_metrics
from pam_joint_control.muscle import joint_stiffness, joint_torque, muscle_lengths, muscle_stiffness
from pam_joint_control.node_parameters import force_loop_from, geometry_from
from pam_joint_control.setpoints import JointSetpoint, SetpointGenerator
from pam_joint_sim.plant import JointPlant, PlantParameters


@dataclass
class BatchResult:
    time_s: np.ndarray
    columns: dict
    wall_s: float
    projected_steps: int


def run_closed_loop(plant_params: PlantParameters, controller: dict, generator: SetpointGenerator,
                    duration_s: float) -> BatchResult:
    """``controller``: the smc nodes' resolved parameters (node_parameters.SMC): law, gains, duty map, valve
    timing and the controller's model of the muscles, which the allocator shares."""
    if controller["control_law"] == "open_loop" or generator.mode == "open_loop":
        raise ValueError("open loop is run_open_loop's; run_closed_loop needs a control law and setpoints")
    geometry = geometry_from(controller)
    supply_pa = controller["supply_pressure_pa"]
    plant = JointPlant(plant_params)
    loops = [force_loop_from(controller) for _ in range(2)]
    steps = int(round(duration_s / plant_params.control_period_s))
    names = ("torque_ref", "true_torque_nm", "measured_torque_nm", "stiffness_ref", "true_stiffness_nm_per_rad", "measured_stiffness_nm_per_rad",
             "p1", "p2", "p1_ref", "p2_ref", "f1", "f2", "f1_ref", "f2_ref", "angle",
             "inlet_1", "exhaust_1", "inlet_2", "exhaust_2")
    columns = {name: np.zeros(steps + 1) for name in names}
    time_s = np.zeros(steps + 1)
    projected_steps = 0
    dt = plant_params.control_period_s
    start = time.perf_counter()
    for k in range(steps + 1):
        sensors = plant.read_sensors()
        truth = plant.true_state()
        setpoint = generator.at(sensors.time_s)
        target_1, target_2, projected = targets_for_setpoint(setpoint, sensors.angle_rad, supply_pa, geometry)
        projected_steps += projected
        commands = [loop.update(dt if k else 0.0, target, sensors.pressures_pa[i], sensors.forces_n[i])
                    for i, (loop, target) in enumerate(zip(loops, (target_1, target_2)))]
        for i, command in enumerate(commands):
            plant.set_duties(i, command.inlet_duty, command.exhaust_duty)
        lengths = muscle_lengths(sensors.angle_rad, geometry)
        row = columns
        time_s[k] = sensors.time_s
        if isinstance(setpoint, JointSetpoint):
            row["torque_ref"][k] = setpoint.torque_nm
            row["stiffness_ref"][k] = setpoint.stiffness_nm_per_rad
        row["true_torque_nm"][k] = truth.torque_nm
        row["true_stiffness_nm_per_rad"][k] = truth.stiffness_nm_per_rad
        row["measured_torque_nm"][k] = joint_torque(sensors.forces_n[0], sensors.forces_n[1], geometry)
        row["measured_stiffness_nm_per_rad"][k] = joint_stiffness(muscle_stiffness(sensors.pressures_pa[0], lengths[0], geometry),
                                                   muscle_stiffness(sensors.pressures_pa[1], lengths[1], geometry),
                                                   geometry)
        row["p1"][k], row["p2"][k] = truth.pressures_pa
        row["f1"][k], row["f2"][k] = truth.forces_n
        row["p1_ref"][k], row["p2_ref"][k] = target_1.pressure_pa, target_2.pressure_pa
        row["f1_ref"][k], row["f2_ref"][k] = target_1.force_n, target_2.force_n
        row["angle"][k] = truth.angle_rad
        row["inlet_1"][k], row["exhaust_1"][k] = commands[0].inlet_duty, commands[0].exhaust_duty
        row["inlet_2"][k], row["exhaust_2"][k] = commands[1].inlet_duty, commands[1].exhaust_duty
        if k < steps:
            plant.step()
    return BatchResult(time_s, columns, time.perf_counter() - start, projected_steps)


def run_open_loop(plant_params: PlantParameters, controller: dict, generator: SetpointGenerator,
                  duration_s: float) -> BatchResult:
    """The identification drive without ROS: each muscle's excitation u through its loop's open_loop (the
    smc nodes in control_law open_loop). Columns per muscle i: u_i, frequency_i (what the sample measures),
    pressure_i, force_i (sensors)."""
    if generator.mode != "open_loop":
        raise ValueError("run_open_loop needs the reference generator's open_loop mode")
    plant = JointPlant(plant_params)
    loops = [force_loop_from(controller) for _ in range(2)]
    steps = int(round(duration_s / plant_params.control_period_s))
    columns = {f"{name}_{i}": np.zeros(steps + 1) for name in ("u", "frequency", "pressure", "force") for i in (1, 2)}
    time_s = np.zeros(steps + 1)
    start = time.perf_counter()
    for k in range(steps + 1):
        sensors = plant.read_sensors()
        excitation = generator.at(sensors.time_s)
        time_s[k] = sensors.time_s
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
    """(reference_generator, smc_1, plant_simulator) values the nodes would read from ``config_path``,
    updated by {node: {param: value}}."""
    from pam_joint_control.config_file import parameters_for
    from pam_joint_control.node_parameters import REFERENCE_GENERATOR, SMC
    from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR
    overrides = overrides or {}
    return (parameters_for("reference_generator", REFERENCE_GENERATOR, config_path,
                           overrides.get("reference_generator")),
            parameters_for("smc_1", SMC, config_path, overrides.get("smc_1")),
            parameters_for("plant_simulator", PLANT_SIMULATOR, config_path, overrides.get("plant_simulator")))


def run_from_config(config_path, duration_s: float, overrides: dict | None = None) -> BatchResult:
    """The closed loop (or, for reference mode open_loop, the open-loop drive) on the values the nodes
    would read from ``config_path`` (+ {node: {param: value}})."""
    from pam_joint_sim.simulator_parameters import plant_parameters_from
    reference, controller, plant = resolved_parameters(config_path, overrides)
    if reference["mode"] == "open_loop":
        return run_open_loop(plant_parameters_from(plant), controller, SetpointGenerator("open_loop", reference),
                             duration_s)
    return run_closed_loop(plant_parameters_from(plant), controller, SetpointGenerator(reference["mode"], reference),
                           duration_s)


def joint_metrics(result: BatchResult, settle_s: float, pwm_period_s: float) -> dict:
    """The torque and stiffness metrics of a batch run, computed as for a recorded run."""
    return joint_tracking_metrics(result.time_s, result.columns, settle_s, pwm_period_s)


def main(argv=None) -> int:
    from pam_joint_control.bringup import DEFAULT_CONFIG, SCENARIOS, parse_overrides
    parser = argparse.ArgumentParser(description="Closed loop without ROS, on the nodes' YAML parameters.")
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--scenario", choices=["fig7_torque_stiffness"], default="fig7_torque_stiffness")
    parser.add_argument("--duty-map", choices=("averaging", "paper"), default=None)
    parser.add_argument("--set", action="append", metavar="NODE:PARAM=VALUE", help="parameter override")
    arguments = parser.parse_args(argv)
    overrides = parse_overrides(arguments.set)
    for node, values in SCENARIOS[arguments.scenario].items():
        overrides.setdefault(node, {}).update(values)
    if arguments.duty_map:
        overrides.setdefault("smc_1", {})["duty_map"] = arguments.duty_map
    result = run_from_config(arguments.config, arguments.duration, overrides)
    metrics = joint_metrics(result, 1.0, 1.0 / 400.0)
    metrics["batch_rtf"] = arguments.duration / result.wall_s
    print(json.dumps(metrics, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
