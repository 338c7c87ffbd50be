"""make reproduce: the paper's experiments, and what it claims, measured into one report.

    python -m pam_joint_control.experiments.reproduce [--out runs/reproduce] [--quick]
        [--scheduler ADDRESS]

Writes ``<out>/REPORT.md`` (figures and tables), ``<out>/results.json`` (every number in the
tables) and the figures. Through the node graph, recorded, scored from the bags:

1. Fig. 7 torque and stiffness, 2. Fig. 6 force tracking, 3. Fig. 5 identification (ideal
   plant, the controller's own model), 4. the physical plant identified from its own recorded
   runs (static calibration, Fig. 5), then Fig. 6 and 7 on it, 5. the test rig's stiffness run,
   inspected from its bag.

In the ROS-free batch loop (the nodes' own kernels), on every core (joblib) or on a Dask cluster
(``--scheduler``), on the physical plant with the identified controller, the ideal plant beside:

6. Fig. 1 feasibility, and a partly infeasible profile's projections;
7. the laws compared (experiments/laws.py), each tuned by the same search;
8. stiffness measured on the test rig, torque mode against impedance mode (stiffness.py);
9. robustness over a population of plants (robustness.py, monte_carlo.py);
10. PWM frequency, valve switchings and air (pwm_sweep.py);
11. responses: steps, an external torque step, a large motion (responses.py);
12. the Bode plot of torque and force tracking (bandwidth.py).

``--quick`` shortens every experiment (for the test suite); its numbers are not the report's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.analysis.calibration import calibrate_runs
from pam_joint_control.analysis.dynamic_stiffness import stiffness_from_bag
from pam_joint_control.analysis.feasibility import check_profile
from pam_joint_control.analysis.identify_bag import identify_run, ramp_run_from_bag
from pam_joint_control.analysis.metrics import joint_metrics
from pam_joint_control.analysis.run_metrics import PWM_PERIOD_S, SETTLE_S, run_signals
from pam_joint_control.experiments.bandwidth import (
    BODE_FREQUENCIES_HZ,
    bode_jobs,
    corner_frequencies,
)
from pam_joint_control.experiments.batch_jobs import run_jobs
from pam_joint_control.experiments.conclusions import conclusions
from pam_joint_control.experiments.laws import (
    LAWS,
    TUNING_GRIDS,
    tracking_objective_pct,
    tune_laws,
)
from pam_joint_control.experiments.monte_carlo import job_grid
from pam_joint_control.experiments.pwm_sweep import PWM_FREQUENCIES_HZ, pwm_jobs
from pam_joint_control.experiments.responses import (
    INFEASIBLE_PROFILE,
    disturbance_rejection,
    large_motion,
    projection_run,
    reference_steps,
)
from pam_joint_control.experiments.robustness import run_population, summarize_population
from pam_joint_control.experiments.stiffness import (
    COMMANDED_STIFFNESSES_NM_PER_RAD,
    RIG_AMPLITUDE_RAD,
    RIG_SETTLE_S,
    RIG_STEP_RAD,
    STIFFNESS_FREQUENCIES_HZ,
    step_stiffness_jobs,
    stiffness_jobs,
)
from pam_joint_control.graph.bringup import GraphSpec, run_to_end
from pam_joint_control.graph.demo import run_and_score
from pam_joint_control.graph.plant_identification import (
    CALIBRATION_ANGLES_RAD,
    CALIBRATION_DURATION_S,
    IdentifiedPlant,
    comparison_rows,
    identify_response,
    response_duration_s,
    true_values,
    write_identified_parameters,
)
from pam_joint_control.schema.config_file import default_config, parameters_for
from pam_joint_control.schema.node_parameters import (
    ALLOCATOR,
    REFERENCE_GENERATOR,
    SMC,
    geometry_from,
)
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_sim.batch import run_from_config
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

PHYSICAL = {"plant_model": "physical"}
IDEAL = {"plant_model": "ideal"}
DUTY_MAPS = ("averaging", "paper")
# The laws the Bode plot and the PWM sweep compare: ours, and the strongest baseline (the PID with
# the same feed-forward).
BODE_LAWS = ("sliding mode", "PID with model feed-forward")
POPULATION_SEED = 1


def quick_grid(grid: dict) -> dict:
    """Return a grid cut to two values of its first parameter and the middle of the others."""
    cut = {}
    for index, (name, values) in enumerate(grid.items()):
        middle = len(values) // 2
        cut[name] = values[max(middle - 1, 0) : middle + 1] if index == 0 else values[middle:][:1]
    return cut


@dataclass(frozen=True)
class Plan:
    """How long each experiment runs [s of simulated time], how many plants, how fine its grids."""

    fig7_s: float = 10.0
    fig6_s: float = 5.0
    sweep: dict = None
    calibration_angles_rad: tuple = CALIBRATION_ANGLES_RAD
    calibration_s: float = CALIBRATION_DURATION_S
    physical_fig6: bool = True  # Fig. 6 through the graph on the physical plant too
    tuning_s: float = 4.0
    tuning_grids: dict = None
    nominal_s: float = 5.0
    plants: int = 200
    population_s: float = 4.0
    stiffness_hz: tuple = STIFFNESS_FREQUENCIES_HZ
    stiffnesses: tuple = COMMANDED_STIFFNESSES_NM_PER_RAD
    rig_graph_s: float = 4.0
    pwm_hz: tuple = PWM_FREQUENCIES_HZ
    pwm_s: float = 5.0
    bode_hz: tuple = BODE_FREQUENCIES_HZ


FULL = Plan(sweep={}, tuning_grids=TUNING_GRIDS)
QUICK = Plan(
    fig7_s=2.0,
    fig6_s=2.0,
    sweep={
        "excitation_1_frequency_hz": 0.5,
        "end_frequency_hz": 5.0,
        "sweep_steps": 3,
        "sweep_min_measure_s": 1.0,
    },
    calibration_angles_rad=(-0.3, 0.2),
    calibration_s=7.5,
    physical_fig6=False,
    tuning_s=2.0,
    tuning_grids={law: quick_grid(grid) for law, grid in TUNING_GRIDS.items()},
    nominal_s=3.0,
    plants=16,
    population_s=2.0,
    stiffness_hz=(0.2, 2.0, 5.0),
    stiffnesses=(10.0,),
    rig_graph_s=2.0,
    pwm_hz=(400.0, 1000.0),
    pwm_s=2.0,
    bode_hz=(1.0, 10.0, 30.0),
)


def feasibility(config: Path, fig7_run) -> dict:
    model = parameters_for("allocator", ALLOCATOR, config)
    geometry = geometry_from(model)
    s = fig7_run.signals
    check = check_profile(
        s["torque_ref"],
        s["stiffness_ref"],
        s["measured_angle_rad"],
        model["supply_pressure_pa"],
        geometry,
    )
    profile = {
        "torque_nm": s["torque_ref"],
        "stiffness_nm_per_rad": s["stiffness_ref"],
        "angle_rad": s["true_angle_rad"],
    }
    return (
        {
            "samples": check.samples,
            "projected_samples": check.projected_samples,
            "min_pressure_margin_kpa": check.min_pressure_margin_pa / 1e3,
            "angle_range_rad": [
                float(np.min(s["true_angle_rad"][fig7_run.time_s >= SETTLE_S])),
                float(np.max(s["true_angle_rad"][fig7_run.time_s >= SETTLE_S])),
            ],
        },
        profile,
        geometry,
        model,
    )


DELAY_FREE_VALVES = {
    "plant_simulator": {"plant_valve_open_delay_s": 0.0, "plant_valve_close_delay_s": 0.0},
    "smc_1": {"valve_open_delay_s": 0.0, "valve_close_delay_s": 0.0},
}


def configured_valve_delay_s(plant: dict, controller: dict) -> float:
    """Return the delay with which a duty change reaches the muscle through the valves [s].

    A duty change moves a pulse's closing edge, which the valve delays by its closing delay; the
    dead-time compensation lengthens every pulse by the controller's belief of (opening - closing)
    delay, which moves that edge as much. With matching beliefs: the opening delay.
    """
    compensation = (
        controller["valve_open_delay_s"] - controller["valve_close_delay_s"]
        if controller["compensate_valve_delays"]
        else 0.0
    )
    return plant["plant_valve_close_delay_s"] + compensation


def record_run(
    config: Path,
    run_dir: Path,
    scenario: str,
    duration_s: float,
    overrides: dict,
    params_files: tuple = (),
):
    """Run ``scenario`` through the graph, recorded to ``run_dir/bag`` (replaced); the bag."""
    spec = GraphSpec(
        config=config,
        params_files=tuple(params_files),
        duration_s=duration_s,
        scenario=scenario,
        record=run_dir / "bag",
        log_dir=run_dir / "logs",
        overrides=overrides,
    )
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_to_end(spec)
    return read_bag(spec.record)


def record_identification(config: Path, run_dir: Path, plan: Plan, plant: dict | None = None):
    """Record Fig. 5's open-loop run through the graph, identify it from the bag.

    ``plant``: simulator overrides. Returns (Identification, duration [s], reference values).
    """
    reference = parameters_for("reference_generator", REFERENCE_GENERATOR, config, plan.sweep)
    duration = response_duration_s([config], plan.sweep)
    overrides = {"reference_generator": dict(plan.sweep), "plant_simulator": dict(plant or {})}
    bag = record_run(config, run_dir, "fig5_identification", duration, overrides)
    return identify_run(bag, muscle=1), duration, reference


def record_calibration(
    config: Path, run_dir: Path, angle_rad: float, plant: dict, duration_s: float
):
    """Record one static calibration run at a locked angle through the graph; its RampRun.

    The ramps take ``duration_s`` for one and a half periods, up and down again (the scenario's
    0.1 Hz for CALIBRATION_DURATION_S).
    """
    ramp_hz = 1.5 / duration_s
    overrides = {
        "plant_simulator": {**plant, "locked_angle_rad": angle_rad},
        "reference_generator": {
            "excitation_1_frequency_hz": ramp_hz,
            "excitation_2_frequency_hz": ramp_hz,
        },
    }
    bag = record_run(config, run_dir, "static_calibration", duration_s, overrides)
    return ramp_run_from_bag(bag)


def physical_plant(config: Path, out: Path, plan: Plan) -> tuple:
    """Identify the physical plant from recorded runs, then track Fig. 6 and 7 on it.

    The static calibration (one bag per locked angle) and Fig. 5's run go through the graph and
    are fitted from the bags; the identified parameters go to a file that the Fig. 6 and 7 runs'
    controllers load. One batch run of Fig. 7 without braid friction measures what limits it.
    Return (the results, the identified parameter file).
    """
    root = out / "physical"
    model = parameters_for("allocator", ALLOCATOR, config)
    runs = [
        record_calibration(
            config, root / f"calibration_{angle:+.2f}rad", angle, PHYSICAL, plan.calibration_s
        )
        for angle in plan.calibration_angles_rad
    ]
    calibration = calibrate_runs(runs, model["working_length_m"], model["pulley_radius_m"])
    response, _, _ = record_identification(config, root / "fig5_identification", plan, PHYSICAL)
    identified = IdentifiedPlant(calibration, response)
    params = write_identified_parameters(
        root / "identified_controller.yaml", identified, "the physical plant's recorded runs"
    )
    results = {
        "identified": [
            dict(zip(("parameter", "identified", "plant", "error_pct"), row, strict=True))
            for row in comparison_rows(identified, true_values([config], PHYSICAL))
        ],
        "response": response.summary(),
        "calibration_angles_rad": list(plan.calibration_angles_rad),
        "calibration_samples": calibration.samples,
        "calibration_rms_residual_n": calibration.rms_residual_n,
    }
    graph_runs = [("fig7_torque_stiffness", plan.fig7_s, "torque_stiffness")]
    if plan.physical_fig6:
        graph_runs.append(("fig6_force", plan.fig6_s, "force_tracking"))
    for scenario, duration, key in graph_runs:
        spec = GraphSpec(
            config=config,
            params_files=(params,),
            duration_s=duration,
            scenario=scenario,
            overrides={"plant_simulator": dict(PHYSICAL)},
        )
        results[key], _, _ = run_and_score(spec, root / scenario, progress=False)
    without_friction = run_from_config(
        [config, params],
        plan.fig7_s,
        {"plant_simulator": {**PHYSICAL, "plant_friction_ratio": 0.0}},
    )
    results["torque_stiffness_without_friction"] = joint_metrics(
        without_friction, SETTLE_S, PWM_PERIOD_S
    )
    return results, params


def identification(config: Path, out: Path, plan: Plan) -> tuple[dict, object]:
    """Identify the Fig. 5 graph run from its bag.

    The result is set against the plant's configured tau and valve delay. The fitted delay also
    holds the loop's own share (PWM latching and the pulse's trailing edge), which depends on the
    control period, the PWM frequency and the excitation amplitude; a batch run of the same drive
    with delay-free valves measures it, and the valve delay is the difference.
    """
    started = time.monotonic()
    result, duration, reference = record_identification(config, out / "fig5_identification", plan)
    graph_wall_s = time.monotonic() - started
    batch = identify_response([config], {}, plan.sweep)
    loop_only = identify_response([config], {}, plan.sweep, DELAY_FREE_VALVES)
    plant = parameters_for("plant_simulator", PLANT_SIMULATOR, config)
    controller = parameters_for("smc_1", SMC, config, SCENARIOS["fig5_identification"]["smc_1"])
    summary = result.summary()
    summary.update(
        graph_wall_s=graph_wall_s,
        duration_s=duration,
        excitation_offset=reference["excitation_1_offset"],
        excitation_amplitude=reference["excitation_1_amplitude"],
        batch_equals_graph=batch.summary() == result.summary(),
    )
    fill, vent = plant["plant_fill_time_constant_s"], plant["plant_vent_time_constant_s"]
    summary["configured_time_constant_s"] = 0.5 * (
        fill + vent
    )  # the same when fill and vent are (default)
    summary["configured_valve_delay_s"] = configured_valve_delay_s(plant, controller)
    loop_fits = {"pressure": loop_only.pressure_fit, "force": loop_only.force_fit}
    for name in ("pressure", "force"):
        summary[f"{name}_loop_delay_s"] = loop_fits[name].delay_s
        summary[f"{name}_valve_delay_s"] = summary[f"{name}_delay_s"] - loop_fits[name].delay_s
        summary[f"{name}_time_constant_error_pct"] = 100.0 * (
            summary[f"{name}_time_constant_s"] / summary["configured_time_constant_s"] - 1
        )
        summary[f"{name}_valve_delay_error_pct"] = 100.0 * (
            summary[f"{name}_valve_delay_s"] / summary["configured_valve_delay_s"] - 1
        )
    return summary, result


def graph_experiment(
    config: Path, out: Path, scenario: str, duration_s: float
) -> tuple[dict, object]:
    run_dir = out / scenario
    metrics, _figures, wall_s = run_and_score(
        GraphSpec(config=config, duration_s=duration_s, scenario=scenario), run_dir, progress=False
    )
    metrics["graph_wall_s"] = wall_s
    return metrics, run_signals(read_bag(run_dir / "bag"))


def _configs(*paths) -> list:
    return [str(path) for path in paths]


def projection(config: Path) -> dict:
    """Run the partly infeasible profile on the ideal plant; which steps the allocator projected.

    The map is the allocator's own (the controller's model), so the plant that moves the joint
    matters little.
    """
    return projection_run(_configs(config), {}, IDEAL)


def compare_laws(config: Path, params: Path, plan: Plan, engine: dict) -> dict:
    """Tune every law (laws.py) on the identified physical plant; run each, both maps, both plants.

    The physical plant's controller loads ``params`` (identified); the ideal plant's is the
    config's own model, which is that plant's truth. The same gains on both.
    """
    physical = _configs(config, params)
    tuned, grid_rows = tune_laws(
        physical,
        LAWS,
        plan.tuning_grids,
        plan.tuning_s,
        {"plant_simulator": dict(PHYSICAL)},
        **engine,
    )
    jobs = [
        *_tagged(job_grid([PHYSICAL], tuned, DUTY_MAPS, physical, plan.nominal_s), "physical"),
        *_tagged(job_grid([IDEAL], tuned, DUTY_MAPS, _configs(config), plan.nominal_s), "ideal"),
    ]
    rows = run_jobs(jobs, **engine)
    for row in rows:
        row["objective_pct"] = tracking_objective_pct(row)
    return {
        "tuned": tuned,
        "tuning_rows": grid_rows,
        "tuning_s": plan.tuning_s,
        "grids": {
            law: {k: list(v) for k, v in grid.items()} for law, grid in plan.tuning_grids.items()
        },
        "nominal_rows": rows,
        "nominal_s": plan.nominal_s,
    }


def _tagged(jobs: list, plant: str) -> list:
    """Return ``jobs`` with their plant tag set to the plant's name (job_grid tags an index)."""
    return [replace(job, tags={**job.tags, "plant": plant}) for job in jobs]


def measured_stiffness(config: Path, params: Path, out: Path, plan: Plan, tuned: dict, engine):
    """Run the test rig in torque and impedance mode on both plants; and once through the graph.

    The graph run (scenario stiffness_rig, the physical plant, the identified controller) is
    estimated from its bag alone, as `pam_joint_inspect stiffness` does, and set against the
    batch loop's row for the same case.
    """
    controller = tuned["sliding mode"]
    jobs = stiffness_jobs(
        _configs(config),
        {"ideal": IDEAL},
        controller,
        stiffnesses=plan.stiffnesses,
        frequencies=plan.stiffness_hz,
    ) + stiffness_jobs(
        _configs(config, params),
        {"physical": PHYSICAL},
        controller,
        stiffnesses=plan.stiffnesses,
        frequencies=plan.stiffness_hz,
    )
    rows = run_jobs(jobs, **engine)
    step_rows = run_jobs(
        step_stiffness_jobs(_configs(config), {"ideal": IDEAL}, controller)
        + step_stiffness_jobs(_configs(config, params), {"physical": PHYSICAL}, controller),
        **engine,
    )
    scenario = SCENARIOS["stiffness_rig"]
    bag = record_run(
        config,
        out / "stiffness_rig",
        "stiffness_rig",
        plan.rig_graph_s,
        {"plant_simulator": dict(PHYSICAL), "smc_1": dict(controller), "smc_2": dict(controller)},
        params_files=(params,),
    )
    from_bag = stiffness_from_bag(bag, start_s=RIG_SETTLE_S)
    rig = scenario["plant_simulator"]
    return {
        "rows": rows,
        "step_rows": step_rows,
        "step_rad": RIG_STEP_RAD,
        "amplitude_rad": RIG_AMPLITUDE_RAD,
        "graph": {
            "frequency_hz": from_bag.frequency_hz,
            "rig_frequency_hz": rig["rig_frequency_hz"],
            "commanded_stiffness_nm_per_rad": scenario["reference_generator"]["stiffness_offset"],
            "magnitude_nm_per_rad": from_bag.magnitude_nm_per_rad,
            "phase_deg": from_bag.phase_deg,
            "periods": from_bag.periods,
            "duration_s": plan.rig_graph_s,
        },
    }


def robustness(config: Path, params: Path, plan: Plan, tuned: dict, engine: dict) -> dict:
    """Run every tuned law with both maps on ``plan.plants`` sampled physical plants; summarise."""
    population = run_population(
        _configs(config, params),
        tuned,
        DUTY_MAPS,
        plan.plants,
        POPULATION_SEED,
        plan.population_s,
        **engine,
    )
    return {**population, "summary": summarize_population(population)}


def pwm_sweep(config: Path, params: Path, plan: Plan, tuned: dict, engine: dict) -> list:
    laws = {name: tuned[name] for name in BODE_LAWS}
    jobs = pwm_jobs(_configs(config, params), laws, DUTY_MAPS, PHYSICAL, plan.pwm_s, plan.pwm_hz)
    rows = run_jobs(jobs, **engine)
    for row in rows:
        row["objective_pct"] = tracking_objective_pct(row)
    return rows


def responses(config: Path, params: Path, tuned: dict) -> dict:
    """Run the steps, the external torque step and the large motion on both plants."""
    controller = tuned["sliding mode"]
    results = {}
    for plant, configs, overrides in (
        ("physical", _configs(config, params), PHYSICAL),
        ("ideal", _configs(config), IDEAL),
    ):
        results[plant] = [
            *reference_steps(configs, controller, overrides),
            *disturbance_rejection(configs, controller, overrides),
            large_motion(configs, controller, overrides, SETTLE_S),
        ]
    return results


def bode(config: Path, params: Path, plan: Plan, tuned: dict, engine: dict) -> dict:
    laws = {name: tuned[name] for name in BODE_LAWS}
    rows = []
    for plant, configs, overrides in (
        ("physical", _configs(config, params), PHYSICAL),
        ("ideal", _configs(config), IDEAL),
    ):
        for row in run_jobs(bode_jobs(configs, laws, overrides, plan.bode_hz), **engine):
            rows.append({**row, "plant": plant})
    return {
        "rows": rows,
        "minus_3db_hz": {
            plant: corner_frequencies([row for row in rows if row["plant"] == plant])
            for plant in ("physical", "ideal")
        },
    }


def series_for_json(series: list) -> list:
    """Return response series without their arrays (results.json keeps the metrics)."""
    return [{"name": item["name"], "unit": item["unit"], **item["metrics"]} for item in series]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/reproduce"))
    parser.add_argument(
        "--config", type=Path, default=None, help="parameter YAML (default: the package's)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="shortened experiments (tests); not the report's numbers",
    )
    parser.add_argument(
        "--publish",
        type=Path,
        help="also copy REPORT.md, results.json and the figures it shows "
        "here (the README links the committed copy in docs/reproduce)",
    )
    parser.add_argument(
        "--scheduler",
        help="run the batch experiments on this Dask scheduler (default: joblib, every core)",
    )
    parser.add_argument(
        "--n-jobs", type=int, default=-1, help="joblib processes (default -1: every core)"
    )
    arguments = parser.parse_args(argv)
    from pam_joint_control.experiments.report import write_report

    plan = QUICK if arguments.quick else FULL
    out, config = arguments.out, arguments.config or default_config()
    engine = {"scheduler": arguments.scheduler, "n_jobs": arguments.n_jobs}
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    results, timings = {"plan": "quick" if arguments.quick else "full"}, {}
    figures_data = {}

    def step(name, work):
        print(f"reproduce: {name} ...", flush=True)
        begun = time.monotonic()
        value = work()
        timings[name] = time.monotonic() - begun
        print(f"reproduce: {name} done in {timings[name]:.1f} s", flush=True)
        return value

    try:
        results["torque_stiffness"], fig7_run = step(
            "Fig. 7 torque and stiffness (graph)",
            lambda: graph_experiment(config, out, "fig7_torque_stiffness", plan.fig7_s),
        )
        results["force_tracking"], _ = step(
            "Fig. 6 force tracking (graph)",
            lambda: graph_experiment(config, out, "fig6_force", plan.fig6_s),
        )
        results["identification"], identified = step(
            "Fig. 5 identification (graph)", lambda: identification(config, out, plan)
        )
        results["physical"], params = step(
            "physical plant: identified, then Fig. 6 and 7 (graph)",
            lambda: physical_plant(config, out, plan),
        )
        results["feasibility"], profile, geometry, model = step(
            "Fig. 1 feasibility", lambda: feasibility(config, fig7_run)
        )
        figures_data["projection"] = step(
            "projection of an infeasible profile (batch)", lambda: projection(config)
        )
        results["projection"] = {
            "samples": figures_data["projection"]["samples"],
            "projected_steps": figures_data["projection"]["projected_steps"],
            "profile": INFEASIBLE_PROFILE,
        }
        results["laws"] = step(
            "laws tuned and compared (batch)", lambda: compare_laws(config, params, plan, engine)
        )
        tuned = results["laws"]["tuned"]
        results["stiffness"] = step(
            "stiffness on the test rig (batch, and graph)",
            lambda: measured_stiffness(config, params, out, plan, tuned, engine),
        )
        results["robustness"] = step(
            "robustness over plants (batch)",
            lambda: robustness(config, params, plan, tuned, engine),
        )
        results["pwm_sweep"] = step(
            "PWM frequency sweep (batch)", lambda: pwm_sweep(config, params, plan, tuned, engine)
        )
        figures_data["responses"] = step(
            "responses (batch)", lambda: responses(config, params, tuned)
        )
        results["responses"] = {
            plant: series_for_json(series) for plant, series in figures_data["responses"].items()
        }
        results["bode"] = step(
            "Bode plot (batch)", lambda: bode(config, params, plan, tuned, engine)
        )
    except (RuntimeError, ValueError) as error:
        print(f"reproduce: {error}", file=sys.stderr)
        return 1
    results["settle_s"] = SETTLE_S
    results["plant"] = parameters_for("plant_simulator", PLANT_SIMULATOR, config)
    results["controller"] = parameters_for("smc_1", SMC, config)
    results["reference"] = parameters_for("reference_generator", REFERENCE_GENERATOR, config)
    results["conclusions"] = conclusions(results)
    results["timings_s"] = timings
    results["total_wall_s"] = time.monotonic() - started
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    report = write_report(out, results, identified, profile, geometry, model, figures_data)
    print(
        f"reproduce: wrote {report} and {out / 'results.json'} in {results['total_wall_s']:.0f} s"
    )
    if arguments.publish:
        publish(report, arguments.publish)
        print(f"reproduce: copied the report and its figures to {arguments.publish}")
    return 0


def publish(report: Path, destination: Path) -> None:
    """Copy a report with results.json and every image it links, keeping their relative paths."""
    import re

    source = report.parent
    for relative in [
        "REPORT.md",
        "results.json",
        *re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text()),
    ]:
        target = destination / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source / relative, target)


if __name__ == "__main__":
    raise SystemExit(main())
