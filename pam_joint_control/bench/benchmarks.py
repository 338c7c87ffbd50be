"""Benchmarks that print figures (ratios against a baseline run in the same command).

They assert nothing.

    python -m pam_joint_control.bench.benchmarks recording [--duration 5] [--repeats 2]
    python -m pam_joint_control.bench.benchmarks plants [--duration 5] [--repeats 2]
    python -m pam_joint_control.bench.benchmarks all [--out runs/bench] [--publish DIR]
                                             (make bench: --publish docs/performance)

recording: lockstep real-time factor of the real graph (separate processes) with the
recorder on, against the same run with it off, alternated so drift hits both alike.
plants: the figures of both plant models alone (batch, composed lockstep, against solve_ivp).
all: every figure below in one invocation, a table, and <out>/bench.json:
  floor_laps_per_s       the bare floor (floor_ring.py, layout graph): the lockstep graph's
                         processes, hops, topics, loop and QoS with empty callbacks
  lockstep_steps_per_s   the real graph in lockstep, separate processes, no recorder
  lockstep_vs_floor      their ratio (1: the graph costs no more than its floor)
  ring3_laps_per_s       a smaller floor, head -> relay -> relay -> head (layout ring3), and
  lockstep_vs_ring3      lockstep_steps_per_s over it
  recording_ratio        lockstep RTF with the recorder over without
  lockstep_rtf_composed  the same graph composed in one process (bringup --composed)
  lockstep_rtf_composed_physical   the same on the physical plant (plant_model physical),
                         alternated with the ideal runs; composed_physical_vs_ideal their ratio
  timer_floor_*          a bare 1 kHz sleep loop: how often the machine itself wakes it too late
  realtime_*             wall clock at 1 kHz, separate processes: achieved rate, late periods,
                         latency
  realtime_composed_*    the same with each joint composed in one process
  realtime_controllers_composed_*   the controllers in one process, the simulator in another
  joints_realtime_1khz   most namespaced joints side by side in real time with < 1 % late periods
  deployment_*           the layout a robot runs (bringup --deployment): every joint's controllers
                         in one process, every plant in another; 1, 2, 4 joints: late periods,
                         latency, CPU per joint and period in each process (bench/deployment.py)
  cores_*                cores N joints would need at 1 kHz, from the measured CPU per period
  batch_rtf              the same core closed loop without ROS, simulated over wall seconds
  batch_rtf_physical     the same on the physical plant
  plant_speedup_vs_solve_ivp, plant_max_rel_error
                         exact pneumatics against solve_ivp (needs scipy)
  physical_plant_max_rel_error, physical_plant_speedup_vs_solve_ivp
                         the physical plant's RK4 against solve_ivp Radau rtol 1e-10 between its
                         own valve transitions: worst relative error of the absolute pressure at
                         any control period's end over plant_reference.PWM_SCENARIOS (needs scipy)
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pam_joint_control.bench.deployment import (
    deployment_figures,
    realtime_spec,
    simulator_timings,
)
from pam_joint_control.bench.floor_ring import FLOOR_LAYOUTS
from pam_joint_control.graph.bringup import GraphSpec, run_to_end
from pam_joint_control.ros.node_runtime import default_loopback_environment
from pam_joint_control.schema.config_file import default_config
from pam_joint_sim.command_timing import periods_elapsed


def lockstep_rtf(
    duration_s: float,
    record: bool,
    folder: Path,
    composed: bool = False,
    plant_model: str | None = None,
) -> float:
    """Return simulated seconds per stepping wall second of the real graph in lockstep.

    The figure comes from the simulator. ``plant_model``: the simulator's, if not the config's.
    """
    folder.mkdir(parents=True, exist_ok=True)
    summary = folder / "summary.json"
    simulator = {"summary_path": str(summary)}
    if plant_model is not None:
        simulator["plant_model"] = plant_model
    spec = GraphSpec(
        duration_s=duration_s,
        record=folder / "bag" if record else None,
        log_dir=folder / "logs",
        overrides={"plant_simulator": simulator},
        composed=composed,
    )
    run_to_end(spec)
    result = json.loads(summary.read_text())
    return result["simulated_s"] / result["stepping_wall_s"]


def bench_recording(duration_s: float, repeats: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="pam_joint_bench_") as scratch:
        off, on = [], []
        for k in range(repeats):
            off.append(lockstep_rtf(duration_s, False, Path(scratch) / f"off_{k}"))
            on.append(lockstep_rtf(duration_s, True, Path(scratch) / f"on_{k}"))
    result = {
        "duration_s": duration_s,
        "repeats": repeats,
        "rtf_recorder_off": off,
        "rtf_recorder_on": on,
        "ratio_on_over_off": statistics.median(on) / statistics.median(off),
    }
    return result


def floor_laps_per_s(duration_s: float, folder: Path, layout: str = "graph") -> float:
    """Return the laps per second of a bare floor (floor_ring.FLOOR_LAYOUTS).

    Each of its nodes runs in its own process.
    """
    default_loopback_environment()
    folder.mkdir(parents=True, exist_ok=True)
    summary = folder / "floor.json"
    processes = []
    try:
        for name, role, inputs, outputs in FLOOR_LAYOUTS[layout]:
            command = [
                sys.executable,
                "-m",
                "pam_joint_control.bench.floor_ring",
                "--ros-args",
                "-r",
                f"__node:=floor_{name}",
                "-p",
                f"role:={role}",
                "-p",
                f"inputs:=[{','.join(inputs)}]",
                "-p",
                f"outputs:=[{','.join(outputs)}]",
                "-p",
                f"duration_s:={float(duration_s)}",
                "-p",
                f"summary_path:={summary}",
            ]
            log = open(folder / f"floor_{name}.log", "w")
            processes.append(
                subprocess.Popen(
                    command, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ)
                )
            )
            log.close()
        head = processes[0]
        head.wait(timeout=duration_s + 90.0)
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    result = json.loads(summary.read_text())
    return result["laps"] / result["wall_s"]


def realtime_run(
    duration_s: float,
    folder: Path,
    joints: int = 1,
    composed: bool = False,
    controllers_composed: bool = False,
) -> list:
    """Run the graph on the wall clock at 1 kHz; return each simulator's timing.

    No recorder, separate processes (or composed, or the controllers composed beside the
    simulator).
    """
    run_to_end(
        realtime_spec(
            duration_s,
            folder,
            joints,
            composed=composed,
            controllers_composed=controllers_composed,
        )
    )
    return simulator_timings(folder)


REALTIME_LATE_LIMIT = 0.01  # the bound on late periods at 1 kHz
NEAR_FLOOR_MARGIN = (
    0.02  # late-period fraction allowed above the bare loop's for the "near floor" joint count
)


def timer_floor(duration_s: float, period_s: float = 1e-3) -> dict:
    """Measure the machine's own floor under the real-time figures.

    A bare loop that sleeps to each 1 kHz deadline and does nothing else, scored by the simulator's
    rule (periods_elapsed: a wake-up a whole period late leaves a period without a sample). On a
    virtual machine whose host takes the CPU away for milliseconds at a time, no program on it can
    do better.
    """
    period_ns = int(round(period_s * 1e9))
    periods = max(int(duration_s / period_s), 1)
    origin_ns = time.monotonic_ns() + period_ns
    sampled, latenesses = 0, []
    done = -1
    while done < periods - 1:
        due_ns = origin_ns + (done + 1) * period_ns
        time.sleep(max(due_ns - time.monotonic_ns(), 0) * 1e-9)
        now_ns = time.monotonic_ns()
        latenesses.append(now_ns - due_ns)
        done = min(max(periods_elapsed(now_ns, origin_ns, period_ns), done + 1), periods - 1)
        sampled += 1
    latenesses.sort()
    return {
        "timer_floor_missed_fraction": (periods - sampled) / periods,
        "timer_floor_wake_late_p99_ms": latenesses[int(0.99 * (len(latenesses) - 1))] * 1e-6,
    }


def worst_late_fraction_by_joints(
    duration_s: float, folder: Path, stop_at: float, max_joints: int = 4, composed: bool = False
) -> dict:
    """Return {joints: late fraction of the worst joint} for 1, 2, ... joints side by side.

    Each joint is a full graph, namespaced; the counts go up to the first whose worst joint reaches
    ``stop_at``.
    """
    tried = {}
    suffix = "_composed" if composed else ""
    for joints in range(1, max_joints + 1):
        timings = realtime_run(duration_s, folder / f"joints{suffix}_{joints}", joints, composed)
        tried[joints] = max(
            t["late_fraction"] if t["late_fraction"] is not None else 1.0 for t in timings
        )
        if tried[joints] >= stop_at:
            break
    return tried


def most_joints_under(tried: dict, late_limit: float) -> int:
    """Return the most joints whose run, and every smaller one's, stayed under ``late_limit``.

    ``late_limit`` is a fraction of late periods.
    """
    passed = 0
    for joints in sorted(tried):
        if tried[joints] >= late_limit:
            break
        passed = joints
    return passed


def _fraction(part: int, whole: int) -> float | None:
    return part / whole if whole else None


def batch_rtf(duration_s: float, plant_model: str = "ideal") -> float:
    """Return simulated seconds per wall second of the batch loop on a plant model."""
    from pam_joint_sim.batch import run_from_config

    overrides = {"plant_simulator": {"plant_model": plant_model}}
    # Compile the kernels or load them from the cache first: not the loop's cost.
    run_from_config(default_config(), 0.01, overrides)
    result = run_from_config(default_config(), duration_s, overrides)
    return duration_s / result.wall_s


def plant_comparison() -> dict:
    try:
        from pam_joint_control.bench.plant_reference import compare_with_solve_ivp

        comparison = compare_with_solve_ivp(1.0)
    except ImportError as error:
        return {"plant_speedup_vs_solve_ivp": None, "plant_max_rel_error": None, "why": str(error)}
    return {
        "plant_speedup_vs_solve_ivp": comparison.speedup,
        "plant_max_rel_error": comparison.max_relative_difference,
    }


def physical_plant_comparison() -> dict:
    """Return the physical plant against solve_ivp Radau over every plant_reference PWM scenario.

    The worst relative error of the absolute pressure at a control period's end, each
    scenario's, and the speed ratio over all of them.
    """
    keys = ("physical_plant_max_rel_error", "physical_plant_speedup_vs_solve_ivp")
    try:
        from pam_joint_control.bench.plant_reference import PWM_SCENARIOS, compare_pwm_scenario

        comparisons = {name: compare_pwm_scenario(name) for name in PWM_SCENARIOS}
    except ImportError as error:
        return {**dict.fromkeys(keys, None), "physical_plant_why": str(error)}
    plant_wall_s = sum(c.plant_wall_s for c in comparisons.values())
    solve_ivp_wall_s = sum(c.solve_ivp_wall_s for c in comparisons.values())
    return {
        keys[0]: max(c.max_relative_pressure_error for c in comparisons.values()),
        keys[1]: solve_ivp_wall_s / plant_wall_s,
        "physical_plant_rel_error_by_scenario": {
            name: c.max_relative_pressure_error for name, c in comparisons.items()
        },
        # Of each period alone, restarted from the plant's state (the segments' own error).
        "physical_plant_max_period_rel_error": max(
            c.max_period_pressure_error for c in comparisons.values()
        ),
    }


def plant_figures(duration_s: float, repeats: int, scratch: Path) -> dict:
    """Return both plant models' figures, each physical one beside the ideal one of this run.

    Batch RTF, composed lockstep RTF (ideal and physical runs alternated, so drift hits both
    alike) and each plant against solve_ivp; plant_bench_wall_s says what each piece took.
    """
    walls = dict.fromkeys(("ideal", "physical"), 0.0)

    def timed(model: str, measure, *args, **kwargs):
        started = time.perf_counter()
        result = measure(*args, **kwargs)
        walls[model] += time.perf_counter() - started
        return result

    ideal, physical = [], []
    for k in range(repeats):
        ideal.append(
            timed(
                "ideal",
                lockstep_rtf,
                duration_s,
                False,
                scratch / f"composed_{k}",
                True,
                plant_model="ideal",
            )
        )
        physical.append(
            timed(
                "physical",
                lockstep_rtf,
                duration_s,
                False,
                scratch / f"composed_physical_{k}",
                True,
                plant_model="physical",
            )
        )
    figures = {
        "lockstep_rtf_composed": statistics.median(ideal),
        "composed_runs": ideal,
        "lockstep_rtf_composed_physical": statistics.median(physical),
        "composed_physical_runs": physical,
        "batch_rtf": timed("ideal", batch_rtf, duration_s),
        "batch_rtf_physical": timed("physical", batch_rtf, duration_s, "physical"),
        **timed("ideal", plant_comparison),
        **timed("physical", physical_plant_comparison),
    }
    figures["composed_physical_vs_ideal"] = (
        figures["lockstep_rtf_composed_physical"] / figures["lockstep_rtf_composed"]
    )
    figures["plant_bench_wall_s"] = walls
    return figures


def realtime_layout_figures(duration_s: float, scratch: Path) -> dict:
    """Real time in the deployment layout beside its baselines from the same invocation.

    The bare 1 kHz sleep loop (timer_floor) and one joint all in one process.
    """
    floor_timer = timer_floor(duration_s)
    (all_in_one,) = realtime_run(duration_s, scratch / "realtime_all_in_one", composed=True)
    return {
        **floor_timer,
        "realtime_all_in_one_late_fraction": all_in_one["late_fraction"],
        "realtime_all_in_one_latency_p99_ms": all_in_one["latency_p99_ms"],
        **deployment_figures(
            duration_s, scratch / "deployment", floor_timer["timer_floor_missed_fraction"]
        ),
    }


def bench_all(duration_s: float, repeats: int, out: Path) -> dict:
    """Every figure, each machine-dependent one beside its baseline from this same invocation."""
    out.mkdir(parents=True, exist_ok=True)
    commit = source_commit()  # of the code measured: read before the run, not after
    with tempfile.TemporaryDirectory(prefix="pam_joint_bench_") as scratch:
        scratch = Path(scratch)
        floor, ring3 = [], []
        for k in range(repeats):  # alternated, so drift hits both alike
            floor.append(floor_laps_per_s(duration_s, scratch / f"floor_{k}"))
            ring3.append(floor_laps_per_s(duration_s, scratch / f"ring3_{k}", layout="ring3"))
        recording = bench_recording(duration_s, repeats)
        plants = plant_figures(duration_s, repeats, scratch)
        floor_timer = timer_floor(duration_s)
        realtime = realtime_run(duration_s, scratch / "realtime")[0]
        realtime_composed = realtime_run(duration_s, scratch / "realtime_composed", composed=True)[
            0
        ]
        realtime_controllers = realtime_run(
            duration_s, scratch / "realtime_controllers", controllers_composed=True
        )[0]
        deployment = deployment_figures(
            duration_s, scratch / "deployment", floor_timer["timer_floor_missed_fraction"]
        )
        separate = worst_late_fraction_by_joints(duration_s, scratch, stop_at=REALTIME_LATE_LIMIT)
        # Below the machine's own floor no count can pass 1 %: also how many composed joints stay
        # within two points of what a bare sleep loop achieves. One sweep to the wider limit
        # answers both.
        near_floor = max(
            floor_timer["timer_floor_missed_fraction"] + NEAR_FLOOR_MARGIN, REALTIME_LATE_LIMIT
        )
        composed_joints = worst_late_fraction_by_joints(
            duration_s, scratch, stop_at=near_floor, composed=True
        )
        joints = {
            "joints_realtime_1khz": most_joints_under(separate, REALTIME_LATE_LIMIT),
            "worst_late_fraction_by_joints": separate,
            "joints_realtime_1khz_composed": most_joints_under(
                composed_joints, REALTIME_LATE_LIMIT
            ),
            "joints_realtime_1khz_composed_near_floor": most_joints_under(
                composed_joints, near_floor
            ),
            "worst_late_fraction_by_joints_composed": composed_joints,
            "near_floor_late_limit": near_floor,
        }
    steps_per_s = [
        rtf / 1e-3 for rtf in recording["rtf_recorder_off"]
    ]  # 1 kHz: one step per simulated ms
    figures = {
        "commit": commit,
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "platform": sys.platform,
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        },
        "duration_s": duration_s,
        "repeats": repeats,
        "floor_laps_per_s": statistics.median(floor),
        "floor_runs": floor,
        "ring3_laps_per_s": statistics.median(ring3),
        "ring3_runs": ring3,
        "lockstep_steps_per_s": statistics.median(steps_per_s),
        "lockstep_runs": steps_per_s,
        "recording_rtf_off": recording["rtf_recorder_off"],
        "recording_rtf_on": recording["rtf_recorder_on"],
        "recording_ratio": recording["ratio_on_over_off"],
        **floor_timer,
        "realtime_achieved_rate_hz": realtime["achieved_rate_hz"],
        "realtime_skipped_fraction": _fraction(realtime["skipped_periods"], realtime["periods"]),
        "realtime_late_fraction": realtime["late_fraction"],
        "realtime_latency_p50_ms": realtime["latency_p50_ms"],
        "realtime_latency_p99_ms": realtime["latency_p99_ms"],
        "realtime_composed_achieved_rate_hz": realtime_composed["achieved_rate_hz"],
        "realtime_composed_late_fraction": realtime_composed["late_fraction"],
        "realtime_composed_skipped_fraction": _fraction(
            realtime_composed["skipped_periods"], realtime_composed["periods"]
        ),
        "realtime_composed_latency_p50_ms": realtime_composed["latency_p50_ms"],
        "realtime_composed_latency_p99_ms": realtime_composed["latency_p99_ms"],
        "realtime_controllers_composed_late_fraction": realtime_controllers["late_fraction"],
        "realtime_controllers_composed_skipped_fraction": _fraction(
            realtime_controllers["skipped_periods"], realtime_controllers["periods"]
        ),
        "realtime_controllers_composed_latency_p50_ms": realtime_controllers["latency_p50_ms"],
        "realtime_controllers_composed_latency_p99_ms": realtime_controllers["latency_p99_ms"],
        **joints,
        **deployment,
        **plants,
    }
    figures["lockstep_vs_floor"] = figures["lockstep_steps_per_s"] / figures["floor_laps_per_s"]
    figures["lockstep_vs_ring3"] = figures["lockstep_steps_per_s"] / figures["ring3_laps_per_s"]
    figures["lockstep_rtf"] = figures["lockstep_steps_per_s"] * 1e-3
    (out / "bench.json").write_text(json.dumps(figures, indent=2) + "\n")
    return figures


BENCH_ROWS = (
    ("floor_laps_per_s", "bare floor of the graph's layout, 5 processes, laps/s", "baseline", ""),
    ("ring3_laps_per_s", "bare ring of 3 processes, one message a hop, laps/s", "baseline", ""),
    ("lockstep_steps_per_s", "real graph, lockstep, steps/s", "", ""),
    (
        "lockstep_vs_floor",
        "graph / its floor",
        ">= 0.67",
        "lockstep_steps_per_s / floor_laps_per_s",
    ),
    ("lockstep_vs_ring3", "graph / 3-process ring", "", "lockstep_steps_per_s / ring3_laps_per_s"),
    ("lockstep_rtf", "lockstep real-time factor (1 kHz steps)", ">= 1.0", ""),
    (
        "recording_ratio",
        "lockstep RTF, recorder on / off",
        ">= 0.8",
        "same invocation, alternated",
    ),
    ("lockstep_rtf_composed", "lockstep, all nodes in one process and loop", ">= 10", ""),
    (
        "lockstep_rtf_composed_physical",
        "the same on the physical plant",
        "",
        "same invocation, alternated",
    ),
    (
        "composed_physical_vs_ideal",
        "composed lockstep RTF, physical / ideal plant",
        "",
        "lockstep_rtf_composed_physical / lockstep_rtf_composed",
    ),
    (
        "timer_floor_missed_fraction",
        "bare 1 kHz sleep loop: periods it woke too late for",
        "baseline",
        "",
    ),
    (
        "timer_floor_wake_late_p99_ms",
        "bare 1 kHz sleep loop: wake-up lateness p99 [ms]",
        "baseline",
        "",
    ),
    ("realtime_achieved_rate_hz", "real time, sampled control periods per second", "1000", ""),
    (
        "realtime_late_fraction",
        "real time, periods whose duty came > 1 ms late or never",
        "< 0.01",
        "",
    ),
    ("realtime_skipped_fraction", "real time, periods the simulator stepped unsampled", "", ""),
    ("realtime_latency_p50_ms", "real time, sensor-to-duty latency p50 [ms]", "", ""),
    ("realtime_latency_p99_ms", "real time, sensor-to-duty latency p99 [ms]", "< 2", ""),
    ("joints_realtime_1khz", "joints side by side at 1 kHz with < 1 % late", "", ""),
    (
        "realtime_composed_achieved_rate_hz",
        "real time composed: control periods per second",
        "1000",
        "",
    ),
    (
        "realtime_composed_late_fraction",
        "real time composed: periods with a late duty",
        "< 0.01",
        "",
    ),
    (
        "realtime_composed_skipped_fraction",
        "real time composed: periods stepped unsampled",
        "",
        "",
    ),
    ("realtime_composed_latency_p99_ms", "real time composed: latency p99 [ms]", "< 2", ""),
    (
        "realtime_controllers_composed_late_fraction",
        "real time, controllers in one process, simulator apart: late periods",
        "< 0.01",
        "",
    ),
    (
        "realtime_controllers_composed_skipped_fraction",
        "real time, controllers in one process: periods stepped unsampled",
        "",
        "",
    ),
    (
        "realtime_controllers_composed_latency_p99_ms",
        "real time, controllers in one process: latency p99 [ms]",
        "< 2",
        "",
    ),
    (
        "joints_realtime_1khz_composed",
        "composed joints side by side at 1 kHz with < 1 % late",
        "",
        "",
    ),
    (
        "joints_realtime_1khz_composed_near_floor",
        "composed joints with late periods < floor + 2 points",
        "",
        "",
    ),
    (
        "deployment_late_limit",
        "deployment layout (controllers | simulators): late limit, min(1 %, 2 x timer floor)",
        "baseline",
        "",
    ),
    *(
        row
        for joints in (1, 2, 4)
        for row in (
            (
                f"deployment_{joints}_late_fraction",
                f"deployment, {joints} joint(s): worst joint's late periods",
                "<= limit",
                "",
            ),
            (
                f"deployment_{joints}_latency_p50_ms",
                f"deployment, {joints} joint(s): latency p50 [ms]",
                "",
                "",
            ),
            (
                f"deployment_{joints}_latency_p99_ms",
                f"deployment, {joints} joint(s): latency p99 [ms]",
                "< 1",
                "",
            ),
            (
                f"deployment_{joints}_cpu_us_per_joint_period_controllers",
                f"deployment, {joints} joint(s): controller process CPU per joint per period [us]",
                "",
                "",
            ),
            (
                f"deployment_{joints}_cpu_us_per_joint_period_plant_simulators",
                f"deployment, {joints} joint(s): simulator process CPU per joint per period [us]",
                "",
                "",
            ),
        )
    ),
    (
        "joints_realtime_1khz_deployment",
        "most joints in the deployment layout within the late limit and p99 < 1 ms",
        "",
        "",
    ),
    (
        "five_process_cpu_us_per_joint_period",
        "one joint, a process per node: CPU per period of the five [us]",
        "",
        "",
    ),
    (
        "deployment_cpu_us_per_period_one_joint",
        "deployment, one joint: CPU per period, both processes [us]",
        "",
        "",
    ),
    (
        "deployment_cpu_us_per_added_joint",
        "deployment: CPU per period a second joint adds [us]",
        "",
        "",
    ),
    *(
        row
        for joints in (1, 2, 4, 8)
        for row in (
            (
                f"cores_five_process_{joints}_joints",
                f"cores {joints} joint(s) need at 1 kHz, a process per node (estimate)",
                "",
                "CPU per period, times the joints",
            ),
            (
                f"cores_deployment_{joints}_joints",
                f"cores {joints} joint(s) need at 1 kHz, deployment layout (estimate)",
                "",
                "CPU per period, times the joints",
            ),
        )
    ),
    ("batch_rtf", "batch loop, simulated s per wall s", ">= 100", ""),
    (
        "batch_rtf_physical",
        "batch loop on the physical plant, simulated s per wall s",
        ">= 100",
        "",
    ),
    (
        "plant_speedup_vs_solve_ivp",
        "exact pneumatics vs solve_ivp DOP853",
        ">= 20",
        "same process",
    ),
    ("plant_max_rel_error", "largest relative difference to solve_ivp", "<= 1e-6", ""),
    (
        "physical_plant_speedup_vs_solve_ivp",
        "physical plant (RK4) vs solve_ivp Radau",
        "",
        "same process",
    ),
    (
        "physical_plant_max_rel_error",
        "physical plant: largest relative pressure error to solve_ivp Radau",
        "<= 1e-6",
        "absolute pressure, rtol 1e-10, PWM runs off the end stops",
    ),
)


def format_bench(figures: dict, only_present: bool = False) -> str:
    """Return the figure table: every BENCH_ROWS row ("-" unmeasured), or only the measured."""
    lines = [f"{'figure':<28} {'value':>12}  {'target':<9} what"]
    for key, what, target, _ in BENCH_ROWS:
        value = figures.get(key)
        if only_present and key not in figures:
            continue
        shown = "-" if value is None else (f"{value:.3g}" if abs(value) < 1e-3 else f"{value:.3f}")
        lines.append(f"{key:<28} {shown:>12}  {target:<9} {what}")
    return "\n".join(lines)


def source_commit() -> str:
    """Return the checkout's commit, ``-dirty`` if it has uncommitted changes, or "unknown"."""
    root = Path(__file__).resolve().parents[2]

    def git(*args) -> str:
        result = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30
        )
        return result.stdout.strip() if result.returncode == 0 else ""

    commit = git("rev-parse", "--short=12", "HEAD")
    if not commit:
        return "unknown"
    return commit + ("-dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def performance_page(figures: dict) -> str:
    """Return docs/performance/latest.md for one run: machine, commit, the figure table."""
    machine = figures["machine"]
    return (
        "# Performance: the latest `make bench`\n\n"
        f"Written by `make bench` on {machine['time']}, commit `{figures['commit']}`, "
        f"{machine['cpus']} CPUs, Python {machine['python']} on {machine['platform']}; "
        f"{figures['duration_s']:g} s per run, {figures['repeats']} repeats. Every run's figures "
        "are in `runs/` (one JSON each); `history.md` keeps the runs from before this page was "
        "generated. Ratios compare runs of the same invocation: this machine is shared and noisy, "
        "so absolute rates move from run to run.\n\n"
        "```\n" + format_bench(figures) + "\n```\n" + cores_estimate(figures)
    )


def cores_estimate(figures: dict) -> str:
    """Return the page's estimate, in words, of the cores N joints need at 1 kHz in each layout.

    From the CPU per joint and period this run measured (deployment.cores_needed); "" without it.
    """
    if "cores_deployment_1_joints" not in figures:
        return ""
    joints = [key.split("_")[2] for key in figures if key.startswith("cores_deployment_")]

    def cores(layout: str) -> str:
        return ", ".join(f"{n}: {figures[f'cores_{layout}_{n}_joints']:.2f}" for n in joints)

    five = figures["five_process_cpu_us_per_period"]
    nodes = ", ".join(f"{name} {cpu_us:.0f}" for name, cpu_us in five.items())
    total = figures["five_process_cpu_us_per_joint_period"]
    return (
        "\n## Cores for N joints at 1 kHz (an estimate from this run's CPU figures)\n\n"
        f"One joint with a process per node used {total:.0f} us of CPU per 1 ms control period "
        f"({nodes}; every thread of each process, from /proc): N joints, each in five processes "
        "of its own, need N times that. The deployment layout used "
        f"{figures['deployment_cpu_us_per_period_one_joint']:.0f} us a period with one joint, and "
        f"a second joint added {figures['deployment_cpu_us_per_added_joint']:.0f} us (the two "
        "processes' own costs are shared): N joints need the first plus N - 1 times the second "
        "(at least: a run late in many periods skips samples, and does less work). "
        f"In cores: a process per node {cores('five_process')}; deployment {cores('deployment')} "
        f"(this machine has {figures['machine']['cpus']}). That is a floor, not a plan: it leaves "
        "no slack for the deadlines, and the late periods above show what loops near half a core "
        "per process already lose on two cores.\n"
    )


def publish(figures: dict, folder: Path) -> Path:
    """Write ``folder``/latest.md and ``folder``/runs/<time>-<commit>.json; return the JSON."""
    runs = folder / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path = runs / f"{stamp}-{figures['commit']}.json"
    path.write_text(json.dumps(figures, indent=2) + "\n")
    (folder / "latest.md").write_text(performance_page(figures))
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    recording = commands.add_parser("recording", help="lockstep RTF with the recorder on vs off")
    recording.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    recording.add_argument("--repeats", type=int, default=2)
    everything = commands.add_parser(
        "all", help="every figure, a table and bench.json (make bench)"
    )
    everything.add_argument("--duration", type=float, default=5.0, help="seconds per run")
    everything.add_argument("--repeats", type=int, default=2)
    everything.add_argument("--out", type=Path, default=Path("runs/bench"))
    everything.add_argument(
        "--publish",
        type=Path,
        default=None,
        help="also write latest.md and runs/<time>-<commit>.json here (make bench: "
        "docs/performance)",
    )
    plants = commands.add_parser(
        "plants", help="both plant models' figures alone (batch, composed lockstep, solve_ivp)"
    )
    plants.add_argument("--duration", type=float, default=5.0, help="seconds per run")
    plants.add_argument("--repeats", type=int, default=2)
    deployment = commands.add_parser(
        "deployment",
        help="real time in the deployment layout for 1, 2, 4, ... joints, beside the bare timer "
        "floor and the all-in-one process",
    )
    deployment.add_argument("--duration", type=float, default=5.0, help="seconds per run")
    arguments = parser.parse_args(argv)
    if arguments.command == "deployment":
        with tempfile.TemporaryDirectory(prefix="pam_joint_bench_") as scratch:
            figures = realtime_layout_figures(arguments.duration, Path(scratch))
        print(format_bench(figures, only_present=True))
        print(json.dumps(figures, indent=2))
        return 0
    if arguments.command == "plants":
        started = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="pam_joint_bench_") as scratch:
            figures = plant_figures(arguments.duration, arguments.repeats, Path(scratch))
        print(format_bench(figures, only_present=True))
        print(json.dumps(figures, indent=2))
        print(f"took {time.perf_counter() - started:.1f} s")
        return 0
    if arguments.command == "all":
        figures = bench_all(arguments.duration, arguments.repeats, arguments.out)
        print(format_bench(figures))
        print(f"wrote {arguments.out / 'bench.json'}")
        if arguments.publish:
            print(f"wrote {publish(figures, arguments.publish)} and latest.md beside it")
        return 0
    result = bench_recording(arguments.duration, arguments.repeats)
    print(
        f"lockstep RTF, recorder off: {', '.join(f'{x:.3f}' for x in result['rtf_recorder_off'])}"
    )
    print(
        f"lockstep RTF, recorder on:  {', '.join(f'{x:.3f}' for x in result['rtf_recorder_on'])}"
    )
    print(f"ratio on/off (medians):     {result['ratio_on_over_off']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
