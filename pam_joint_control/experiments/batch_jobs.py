"""Batch-loop jobs as plain data, run in this process, on every core (joblib) or on Dask.

A Job names parameter files, overrides and a measurement; run_job runs its closed loop in the
ROS-free batch loop (pam_joint_sim.batch) and returns one row of plain numbers; run_jobs runs a
list of them in this process, in joblib's loky processes on every core, or on a Dask
distributed cluster (``scheduler``), and returns the rows in job order. The same rows whatever
the engine: a job depends on nothing but its own data (seeded noise included).
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from pam_joint_control.analysis.metrics import joint_metrics
from pam_joint_control.analysis.run_metrics import PWM_PERIOD_S, SETTLE_S
from pam_joint_control.core.kernels import KERNEL_CACHE_DIR, WARM_MARKER
from pam_joint_control.schema.config_file import parameters_for
from pam_joint_control.tooling.kernel_warmup import ensure_compiled
from pam_joint_sim.air import normal_litres
from pam_joint_sim.batch import run_from_config
from pam_joint_sim.plant import plant_state_dtype
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR, plant_parameters_from


def sine_run_s(
    frequency_hz: float, settle_s: float, min_measure_s: float, min_periods: int
) -> float:
    """Return a sine run's length [s]: ``settle_s``, then whole periods of ``frequency_hz``.

    As many as make at least ``min_measure_s`` and at least ``min_periods``.
    """
    period_s = 1.0 / frequency_hz
    return settle_s + max(min_periods, math.ceil(min_measure_s / period_s)) * period_s


@dataclass(frozen=True)
class Job:
    """One closed-loop run, as plain data (what a worker needs, picklable, JSON-able by asdict).

    ``configs``: the parameter YAMLs, read in order; ``overrides``: {node: {param: value}} on
    top; ``tags``: plain values copied into the job's row (which plant, controller, map);
    ``measure``: the name in MEASUREMENTS of what the row measures, with ``measure_args``.
    """

    label: str
    configs: tuple
    overrides: dict
    duration_s: float
    settle_s: float = SETTLE_S
    tags: dict = field(default_factory=dict)
    measure: str = "tracking"
    measure_args: dict = field(default_factory=dict)


def _plain(row: dict) -> dict:
    """Return ``row`` with every value a str, int or float (numpy scalars converted)."""
    plain = {}
    for key, value in row.items():
        if isinstance(value, (bool, np.bool_)):
            plain[key] = int(value)
        elif isinstance(value, (int, np.integer)):
            plain[key] = int(value)
        elif isinstance(value, (float, np.floating)):
            plain[key] = float(value)
        elif isinstance(value, str):
            plain[key] = value
        else:
            raise TypeError(f"row value {key}={value!r} is not a str, int or float")
    return plain


_KERNELS_READY = False
_WARM_LAYOUTS: set = set()
_PLANT_BASES: dict = {}
_JOBS_IN_PROCESS = 0


def state_layout(job: Job) -> str:
    """Return the layout (dtype) of ``job``'s plant state, which numba compiles the loop for.

    Its buffers are sized by the longest valve delay (pneumatics.buffer_sizes), so plants with
    long opening delays have another layout than kernel_warmup's plant, and another machine code.
    """
    base = _PLANT_BASES.get(job.configs)
    if base is None:  # the files' values, read once per process (the job reads them itself)
        base = parameters_for("plant_simulator", PLANT_SIMULATOR, list(job.configs))
        _PLANT_BASES[job.configs] = base
    values = PLANT_SIMULATOR.resolve({**base, **job.overrides.get("plant_simulator", {})})
    return str(plant_state_dtype(plant_parameters_from(values)))


def _warm(job: Job) -> None:
    """Have the kernels compiled for ``job``'s plant once per install, under the compile lock.

    kernel_warmup compiles for the configured plant; a layout it did not cover (state_layout) is
    compiled by the first process that meets it, in a two-step run, while every other process
    waits for the lock and then loads the machine code from the cache instead of compiling too.
    """
    global _KERNELS_READY
    if not _KERNELS_READY:
        ensure_compiled()
        _KERNELS_READY = True
    if KERNEL_CACHE_DIR is None:  # no JIT, or no cache: nothing to share
        return
    layout = state_layout(job)
    if layout in _WARM_LAYOUTS:
        return
    digest = hashlib.sha1(layout.encode()).hexdigest()[:12]
    marker = KERNEL_CACHE_DIR / f"{WARM_MARKER}-layout-{digest}"
    if not marker.exists():
        import fcntl

        with open(KERNEL_CACHE_DIR / "compile.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not marker.exists():
                period_s = PLANT_SIMULATOR.resolve(
                    {**_PLANT_BASES[job.configs], **job.overrides.get("plant_simulator", {})}
                )["control_period_s"]
                run_from_config(list(job.configs), 2 * period_s, job.overrides)
                marker.touch()
    _WARM_LAYOUTS.add(layout)


def valve_wear_and_air(result, settle_s: float) -> dict:
    """Return the valves' switchings per second and the air drawn [NL/min] after ``settle_s``.

    Switchings: physical transitions of all four valves, either way (a valve's life is counted
    in them). Air: normal litres (air.normal_litres, ISO 8778) per minute; NaN on the ideal
    plant, whose eq 4 has no mass.
    """
    time_s, columns = result.time_s, result.columns
    first = int(np.searchsorted(time_s, settle_s - 1e-12))
    span_s = time_s[-1] - time_s[first]
    if not span_s > 0.0:
        return {"valve_switchings_per_s": math.nan, "air_normal_litres_per_min": math.nan}
    switchings = columns["valve_switchings"][-1] - columns["valve_switchings"][first]
    air_kg = columns["supply_air_kg"][-1] - columns["supply_air_kg"][first]
    return {
        "valve_switchings_per_s": float(switchings / span_s),
        "air_normal_litres_per_min": float(normal_litres(air_kg) / span_s * 60.0),
    }


def tracking(result, job: Job) -> dict:
    """Measure torque and stiffness tracking (joint_metrics) and what the run cost.

    joint_metrics: RMS errors, true, measured and closed-valve, over whole PWM periods
    (measure_args' ``pwm_period_s``, else the configured 2.5 ms); the highest true muscle pressure
    [kPa], the allocator's projected steps, valve switchings and air (valve_wear_and_air).
    """
    columns = result.columns
    pwm_period_s = job.measure_args.get("pwm_period_s", PWM_PERIOD_S)
    return {
        **joint_metrics(result, job.settle_s, pwm_period_s),
        "max_pressure_kpa": max(float(np.max(columns["p1"])), float(np.max(columns["p2"]))) / 1e3,
        "projected_steps": result.projected_steps,
        **valve_wear_and_air(result, job.settle_s),
    }


def dynamic_stiffness(result, job: Job) -> dict:
    """Measure the joint's dynamic stiffness on the test rig at measure_args' frequency_hz.

    From the true angle (the rig's own encoder) and the torque of the load cells, as a rig
    measures it, over whole periods after the settling time (stiffness_at_frequency); beside it
    the mean eq 6 stiffness of the true pressures (what the controller believes it gives) and the
    plant's closed-valve stiffness over the same window.
    """
    from pam_joint_control.analysis.dynamic_stiffness import stiffness_at_frequency

    columns, frequency_hz = result.columns, job.measure_args["frequency_hz"]
    estimate = stiffness_at_frequency(
        result.time_s,
        columns["angle"],
        columns["measured_torque_nm"],
        frequency_hz,
        start_s=job.settle_s,
    )
    window = result.time_s >= job.settle_s
    return {
        "stiffness_magnitude_nm_per_rad": estimate.magnitude_nm_per_rad,
        "stiffness_phase_deg": estimate.phase_deg,
        "storage_stiffness_nm_per_rad": estimate.storage_nm_per_rad,
        "loss_stiffness_nm_per_rad": estimate.loss_nm_per_rad,
        "angle_amplitude_rad": estimate.angle_amplitude_rad,
        "torque_amplitude_nm": estimate.torque_amplitude_nm,
        "eq6_stiffness_nm_per_rad": float(np.mean(columns["true_stiffness_nm_per_rad"][window])),
        "closed_valve_stiffness_nm_per_rad": float(
            np.mean(columns["true_closed_valve_stiffness_nm_per_rad"][window])
        ),
        "projected_steps": result.projected_steps,
    }


def step_stiffness(result, job: Job) -> dict:
    """Measure -delta T / delta theta after the rig's angle steps, at a few delays.

    From the true angle and the load cells' torque after the settling time
    (dynamic_stiffness.stiffness_from_steps): the median over the steps at each delay of
    STEP_DELAYS_S, as ``stiffness_after_<ms>ms_nm_per_rad``, and how many steps were found.
    """
    from pam_joint_control.analysis.dynamic_stiffness import STEP_DELAYS_S, stiffness_from_steps

    window = result.time_s >= job.settle_s
    steps = stiffness_from_steps(
        result.time_s[window],
        result.columns["angle"][window],
        result.columns["measured_torque_nm"][window],
    )
    row = {"steps": int(steps.step_time_s.size), "projected_steps": result.projected_steps}
    for delay_s, value in zip(STEP_DELAYS_S, steps.median_nm_per_rad(), strict=True):
        row[f"stiffness_after_{delay_s * 1e3:g}ms_nm_per_rad"] = float(value)
    return row


def frequency_response(result, job: Job) -> dict:
    """Measure the gain and phase of one column against its reference at one frequency.

    measure_args: ``frequency_hz``, ``reference`` and ``response`` (column names, e.g.
    torque_ref and true_torque_nm), over whole periods after the settling time; also the RMS
    error of the response in % of the reference's amplitude (metrics.tracking_metrics).
    """
    from pam_joint_control.analysis.frequency_response import gain_phase_at
    from pam_joint_control.analysis.metrics import tracking_metrics

    args, columns = job.measure_args, result.columns
    reference, response = columns[args["reference"]], columns[args["response"]]
    measured = gain_phase_at(
        result.time_s, reference, response, args["frequency_hz"], start_s=job.settle_s
    )
    error = tracking_metrics(
        "tracking", "abs", result.time_s, reference, response, job.settle_s, PWM_PERIOD_S
    )
    return {
        "gain": measured.gain,
        "phase_deg": measured.phase_deg,
        "rms_error_pct": error["tracking_rms_error_pct"],
        "projected_steps": result.projected_steps,
    }


# What a job's row measures, by name (Job.measure): f(BatchResult, Job) -> {name: number}.
MEASUREMENTS = {
    "tracking": tracking,
    "dynamic_stiffness": dynamic_stiffness,
    "step_stiffness": step_stiffness,
    "frequency_response": frequency_response,
}


def _run(job: Job) -> tuple:
    """Run ``job``; return (its row, the batch loop's own wall time [s])."""
    _warm(job)
    result = run_from_config(list(job.configs), job.duration_s, job.overrides)
    row = {
        "label": job.label,
        **job.tags,
        **MEASUREMENTS[job.measure](result, job),
        "samples": result.time_s.size,
        "duration_s": job.duration_s,
        "settle_s": job.settle_s,
    }
    return _plain(row), result.wall_s


def run_job(job: Job) -> dict:
    """Run one job's closed loop in the batch loop; return its row.

    The row: the job's label and tags, what its measurement gives (MEASUREMENTS) and the sample
    count; only str, int and float, so rows compare exactly.
    """
    return _run(job)[0]


def kernel_compilations() -> int:
    """Return how many kernel compilations this process has done (numba cache misses)."""
    try:
        from numba.core.dispatcher import Dispatcher
    except ImportError:
        return 0
    seen, misses = set(), 0
    for name, module in list(sys.modules.items()):
        if not name.startswith(("pam_joint_control", "pam_joint_sim")) or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher) and id(value) not in seen:
                seen.add(id(value))
                misses += sum(value.stats.cache_misses.values())
    return misses


def run_job_timed(job: Job) -> tuple:
    """Run one job; return (its row, how it ran: wall times, process, compilations, rclpy)."""
    global _JOBS_IN_PROCESS
    before = kernel_compilations()
    started = time.perf_counter()
    row, loop_wall_s = _run(job)
    _JOBS_IN_PROCESS += 1
    return row, {
        "label": job.label,
        "wall_s": time.perf_counter() - started,
        "loop_wall_s": loop_wall_s,
        "pid": os.getpid(),
        "job_in_process": _JOBS_IN_PROCESS,
        "kernel_compilations": kernel_compilations() - before,
        "kernel_cache": KERNEL_CACHE_DIR.name if KERNEL_CACHE_DIR else "",
        "rclpy_loaded": int("rclpy" in sys.modules),
    }


def _dask_client(address: str):
    """Return a distributed.Client connected to ``address``; a one-line error without it."""
    try:
        import distributed
    except ImportError:
        raise RuntimeError(
            "a Dask scheduler needs dask's distributed: pip install 'dask[distributed]' "
            "(requirements-dev.txt)"
        ) from None
    return distributed.Client(address)


def run_jobs_timed(jobs, scheduler: str | None = None, n_jobs: int = -1) -> tuple:
    """Run ``jobs`` as run_jobs does; return (rows, run_job_timed's timings), both in job order."""
    jobs = list(jobs)
    if scheduler is not None:
        client = _dask_client(scheduler)
    ensure_compiled()  # here, so that workers on this machine load the kernels, not compile them
    if scheduler is not None:
        with client:
            pairs = client.gather(client.map(run_job_timed, jobs, pure=False))
    elif n_jobs == 1:
        pairs = [run_job_timed(job) for job in jobs]
    else:
        from joblib import Parallel, delayed

        pairs = Parallel(n_jobs=n_jobs, backend="loky")(delayed(run_job_timed)(j) for j in jobs)
    return [row for row, _ in pairs], [timing for _, timing in pairs]


def run_jobs(jobs, scheduler: str | None = None, n_jobs: int = -1) -> list:
    """Run every job (run_job); return the rows in job order.

    ``scheduler`` None: joblib's loky processes, ``n_jobs`` of them (-1: every core; 1: in this
    process). Else the address of a Dask scheduler, whose workers run the same run_job (they need
    this package and numba, not ROS); ``n_jobs`` is then ignored.
    """
    return run_jobs_timed(jobs, scheduler, n_jobs)[0]
