"""Real time in the layout a robot runs (``bringup --deployment``): lateness, latency and CPU.

Every joint's controller stack in one process, every joint's plant in another (the valve driver's
place), on the wall clock at 1 kHz, for 1, 2, 3, ... joints. For each run: the worst joint's late
periods and sensor-to-duty latency (the simulators' CommandTiming), and what each process spends
of the CPU per joint and control period, read from /proc over a window of the stepping run.

    python -m pam_joint_control.bench.benchmarks deployment
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from pam_joint_control.graph.bringup import Bringup, GraphSpec

CONTROL_PERIOD_S = 1e-3
# The run's edges are left out of the CPU window: the first periods after the start (the loops
# settle, the first messages cross) and the last (the simulators end and write their summaries).
WINDOW_MARGIN_S = 0.5
STEPPING_STARTED = "real-time stepping started"
LATE_LIMIT = 0.01  # at most 1 % of the periods late ...
FLOOR_FACTOR = 2.0  # ... and at most twice what a bare 1 kHz sleep loop misses in the same run
LATENCY_P99_LIMIT_MS = 1.0
MAX_JOINTS = 8


def process_cpu_s(pid: int) -> float:
    """Return the CPU time [s] (user + system, every thread) process ``pid`` has used so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    # after the command's ")": state is field 3 of proc(5), utime and stime fields 14 and 15
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_for_stepping(bringup: Bringup, timeout_s: float = 60.0) -> None:
    """Block until every simulating process logged that its grid started; raise if one did not."""
    deadline = time.monotonic() + timeout_s
    for simulators in bringup.simulators():
        while STEPPING_STARTED not in simulators.log_path.read_text(errors="replace"):
            if simulators.process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{simulators.label} never stepped: {bringup.tail(simulators)}")
            time.sleep(0.02)


def measured_realtime_run(spec: GraphSpec, folder: Path) -> dict:
    """Run ``spec`` (real time, fixed duration) to its end; return its timing and CPU.

    ``timings``: each simulator's CommandTiming summary (it must write them to
    ``folder``/summary_<joint>.json); ``cpu_us_per_period``: each process's CPU (by label) over a
    window of the stepping run, divided by the window's control periods.
    """
    if spec.duration_s <= 2 * WINDOW_MARGIN_S:
        raise ValueError(f"a run of {spec.duration_s} s leaves no window between its margins")
    bringup = Bringup(spec)
    try:
        bringup.start()
        _wait_for_stepping(bringup)
        time.sleep(WINDOW_MARGIN_S)
        start_s = time.monotonic()
        start_cpu = {p.label: process_cpu_s(p.process.pid) for p in bringup.processes}
        time.sleep(spec.duration_s - 2 * WINDOW_MARGIN_S)
        window_s = time.monotonic() - start_s
        cpu_s = {
            p.label: process_cpu_s(p.process.pid) - start_cpu[p.label] for p in bringup.processes
        }
        reason = bringup.wait()
    finally:
        codes = bringup.stop()
    if reason != "finished" or any(code not in (0, None) for code in codes.values()):
        raise RuntimeError(f"the real-time run did not finish cleanly: {reason}; {codes}")
    timings = simulator_timings(folder)
    if len(timings) != spec.joints:
        raise RuntimeError(f"{len(timings)} simulator summaries for {spec.joints} joints")
    periods = window_s / CONTROL_PERIOD_S
    return {
        "timings": timings,
        "cpu_us_per_period": {label: used / periods * 1e6 for label, used in cpu_s.items()},
    }


def simulator_timings(folder: Path) -> list:
    """Return each simulator's real-time CommandTiming summary a realtime_spec run wrote."""
    return [
        json.loads(path.read_text())["realtime"] for path in sorted(folder.glob("summary_*.json"))
    ]


def realtime_spec(duration_s: float, folder: Path, joints: int = 1, **layout) -> GraphSpec:
    """Return a real-time, unrecorded graph of ``joints`` whose simulators write their timing."""
    folder.mkdir(parents=True, exist_ok=True)
    return GraphSpec(
        clock_mode="realtime",
        duration_s=duration_s,
        joints=joints,
        log_dir=folder / "logs",
        overrides={"plant_simulator": {"summary_path": str(folder / "summary_{namespace}.json")}},
        **layout,
    )


def deployment_run(duration_s: float, folder: Path, joints: int) -> dict:
    """Run ``joints`` joints in the deployment layout for ``duration_s``; return what it cost.

    The worst joint's late and skipped fractions and latency p50/p99; ``cpu_us_per_joint_period``:
    each of the two processes' CPU per control period and joint.
    """
    run = measured_realtime_run(realtime_spec(duration_s, folder, joints, deployment=True), folder)
    timings = run["timings"]

    def worst(key: str) -> float:
        """Return the worst joint's figure; one that measured none (never commanded) is worst."""
        return max(math.inf if t[key] is None else t[key] for t in timings)

    return {
        "joints": joints,
        "worst_late_fraction": worst("late_fraction"),
        "worst_skipped_fraction": max(
            t["skipped_periods"] / t["periods"] if t["periods"] else math.inf for t in timings
        ),
        # the worst joint's of each
        "latency_p50_ms": worst("latency_p50_ms"),
        "latency_p99_ms": worst("latency_p99_ms"),
        "cpu_us_per_joint_period": {
            label.strip("/"): cpu_us / joints for label, cpu_us in run["cpu_us_per_period"].items()
        },
        "timings": timings,
    }


def five_process_cpu(duration_s: float, folder: Path) -> dict:
    """Return each node's CPU per control period [us]: one joint, each node in its own process."""
    run = measured_realtime_run(realtime_spec(duration_s, folder), folder)
    return {label.strip("/"): cpu_us for label, cpu_us in run["cpu_us_per_period"].items()}


def cores_needed(cpu_us_per_joint_period: float, joints: int) -> float:
    """Return the cores ``joints`` joints need at 1 kHz, at a measured CPU per joint and period.

    Linear in the joints: what each joint costs per period, summed, over the period.
    """
    return joints * cpu_us_per_joint_period * 1e-6 / CONTROL_PERIOD_S


def late_limit(floor_missed_fraction: float) -> float:
    """Return the late-period fraction the layout may reach: 1 %, and twice the bare floor."""
    return min(LATE_LIMIT, FLOOR_FACTOR * floor_missed_fraction)


def within_limit(run: dict, floor_missed_fraction: float) -> bool:
    """Whether a run kept 1 kHz: late periods within late_limit and the latency p99 under 1 ms."""
    return (
        run["worst_late_fraction"] <= late_limit(floor_missed_fraction)
        and run["latency_p99_ms"] < LATENCY_P99_LIMIT_MS
    )


ESTIMATED_JOINTS = (1, 2, 4, 8)


def deployment_figures(duration_s: float, folder: Path, floor_missed_fraction: float) -> dict:
    """Run 1, 2, 3, 4 joints, then more while within the limit; return the figures.

    ``floor_missed_fraction``: the bare sleep loop's missed fraction measured in this invocation
    (benchmarks.timer_floor). Beside them, one joint in five processes (a node each), and from
    both layouts' measured CPU the cores N joints would need (cores_needed).
    """
    runs = {}
    for joints in range(1, MAX_JOINTS + 1):
        runs[joints] = deployment_run(duration_s, folder / f"joints_{joints}", joints)
        if joints >= 4 and not within_limit(runs[joints], floor_missed_fraction):
            break
    largest = 0
    for joints in sorted(runs):
        if not within_limit(runs[joints], floor_missed_fraction):
            break
        largest = joints
    figures = {
        "deployment_late_limit": late_limit(floor_missed_fraction),
        "joints_realtime_1khz_deployment": largest,
        "deployment_runs": {str(joints): run for joints, run in runs.items()},
    }
    for joints in (1, 2, 4):
        run = runs[joints]
        figures[f"deployment_{joints}_late_fraction"] = run["worst_late_fraction"]
        figures[f"deployment_{joints}_latency_p50_ms"] = run["latency_p50_ms"]
        figures[f"deployment_{joints}_latency_p99_ms"] = run["latency_p99_ms"]
        for name, cpu_us in run["cpu_us_per_joint_period"].items():
            figures[f"deployment_{joints}_cpu_us_per_joint_period_{name}"] = cpu_us
    five = five_process_cpu(duration_s, folder / "five_processes")
    figures["five_process_cpu_us_per_period"] = five
    figures["five_process_cpu_us_per_joint_period"] = sum(five.values())
    # The deployment's cost: what its two processes used a period with one joint, and what a
    # second joint added (with more, two cores saturate and the CPU measured stops growing).
    one, two = (sum(runs[n]["cpu_us_per_joint_period"].values()) * n for n in (1, 2))
    figures["deployment_cpu_us_per_period_one_joint"] = one
    figures["deployment_cpu_us_per_added_joint"] = two - one
    for joints in ESTIMATED_JOINTS:
        figures[f"cores_five_process_{joints}_joints"] = cores_needed(
            figures["five_process_cpu_us_per_joint_period"], joints
        )
        figures[f"cores_deployment_{joints}_joints"] = (
            cores_needed(one, 1) + cores_needed(two - one, joints - 1)
        )
    return figures
