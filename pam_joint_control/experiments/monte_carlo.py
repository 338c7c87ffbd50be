"""Monte Carlo over plants: stated plant distributions, a seeded Latin hypercube, batch-loop jobs.

    python -m pam_joint_control.experiments.monte_carlo --plants 64 --seed 1 --duration 5
        [--config FILE] [--params-file FILE ...] [--law LAW ...] [--duty-map MAP ...]
        [--scheduler tcp://HOST:PORT | --n-jobs N] --out results.json

DISTRIBUTIONS states how each varied plant_simulator parameter spreads around the configured
value, and why; sample_plants draws plants from it (the physical plant model, where valves,
air and braid friction exist), job_grid crosses them with controller settings and duty maps,
run_jobs runs every job's closed loop in the ROS-free batch loop (pam_joint_sim.batch), in
this process, on every core with joblib (loky) or on a Dask cluster, and returns one row of
plain numbers per job, in job order. The statistics over the rows (medians, intervals,
sensitivity to the normalised factors) are analysis/statistics.py's.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_joint_control.analysis.run_metrics import PWM_PERIOD_S, SETTLE_S
from pam_joint_control.core.duty_maps import DUTY_MAPS
from pam_joint_control.experiments.batch_jobs import Job, run_jobs_timed
from pam_joint_control.schema.config_file import (
    add_parameter_file_arguments,
    parameter_files_from,
    parameters_for,
)
from pam_joint_control.schema.node_parameters import CONTROL_LAWS, SMC
from pam_joint_sim.batch import resolved_parameters
from pam_joint_sim.plant import plant_constants
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR, plant_parameters_from

# Every sampled plant is the physical model: the ideal one has no valve conductances and no braid
# friction, so half the factors below would do nothing there.
PLANT_MODEL = "physical"
# Reference modes without a torque and stiffness setpoint, which the rows score.
UNSCORED_MODES = ("muscle_force", "open_loop")
# How a Distribution maps a uniform u in [0, 1) to a value (``nominal``: the configured value).
KINDS = {
    "relative": "uniform in nominal * [1 + low, 1 + high]",
    "uniform": "uniform in [low, high]",
    "log_factor": "nominal * low^(1 - u) * high^u: log-uniform in nominal * [low, high]",
    "distinct_integer": "a different integer in [low, high] per plant (not a factor)",
}


@dataclass(frozen=True)
class Distribution:
    """How one plant_simulator parameter varies across plants (KINDS: what low and high mean)."""

    name: str
    kind: str
    low: float
    high: float
    why: str

    def value(self, nominal: float, u: float) -> float:
        """Return the parameter value at the normalised factor ``u`` in [0, 1)."""
        if self.kind == "relative":
            return float(nominal * (1.0 + self.low + u * (self.high - self.low)))
        if self.kind == "uniform":
            return float(self.low + u * (self.high - self.low))
        if self.kind == "log_factor":
            return float(nominal * self.low ** (1.0 - u) * self.high**u)
        raise ValueError(f"{self.name}: a {self.kind} distribution has no factor")

    def nominal_factor(self, nominal: float) -> float:
        """Return the factor u at which the distribution gives ``nominal`` (maybe outside 0-1).

        The plant the controller's model was identified on sits there.
        """
        if self.kind == "relative":
            return float(-self.low / (self.high - self.low))
        if self.kind == "uniform":
            return float((nominal - self.low) / (self.high - self.low))
        if self.kind == "log_factor":
            return float(math.log(1.0 / self.low) / math.log(self.high / self.low))
        raise ValueError(f"{self.name}: a {self.kind} distribution has no factor")

    def value_range(self, nominal: float) -> tuple:
        """Return the (lowest, highest) value the distribution gives for ``nominal``."""
        if self.kind == "distinct_integer":
            return int(self.low), int(self.high)
        ends = (self.value(nominal, 0.0), self.value(nominal, 1.0))
        return min(ends), max(ends)


# The stated plant distributions; the controller keeps its configured model of all of them.
DISTRIBUTIONS = (
    Distribution(
        "plant_braid_length_m",
        "relative",
        -0.02,
        0.02,
        "strand length b, a measured part (not +-10 %: with b below L0 + r (0.6 + 0.1) rad the "
        "plant refuses a muscle with no air left; +-2 % on b and L0 keeps >= 14 cm^3 of 59)",
    ),
    Distribution(
        "plant_braid_turns",
        "relative",
        -0.10,
        0.10,
        "braid turns n, not easily measured on a sleeve; phi(L) goes as 1/n^2, so +-19 %",
    ),
    Distribution(
        "plant_working_length_m",
        "relative",
        -0.02,
        0.02,
        "working length L0 at theta 0, set by the mounting (bounded with b, as above); +-2 % "
        "moves phi(L0) by about +-8 %",
    ),
    Distribution(
        "plant_inlet_conductance_m3_per_s_pa",
        "relative",
        -0.30,
        0.30,
        "inlet sonic conductance C: assumed, not measured (valve datasheets spread this much)",
    ),
    Distribution(
        "plant_exhaust_conductance_m3_per_s_pa",
        "relative",
        -0.30,
        0.30,
        "exhaust C, drawn apart from the inlet's: fill and vent rates then differ",
    ),
    Distribution(
        "plant_valve_open_delay_s",
        "uniform",
        0.2e-3,
        1.5e-3,
        "opening delay, apart from the closing one: the pulse's dead time opening - closing "
        "then varies apart from the pure delay (paper: 0.45 ms boosted)",
    ),
    Distribution(
        "plant_valve_close_delay_s",
        "uniform",
        0.1e-3,
        1.0e-3,
        "closing delay (paper: 0.2 ms); unboosted valves close slower",
    ),
    Distribution(
        "plant_friction_ratio",
        "uniform",
        0.0,
        0.06,
        "braid friction h from none to twice the assumed 0.03 (a loop up to 12 % of the force)",
    ),
    Distribution(
        "plant_friction_slip_length_m",
        "log_factor",
        0.5,
        2.0,
        "hysteresis width, the contraction over which friction builds up: x/ 2 of the "
        "assumed 1 mm",
    ),
    Distribution(
        "plant_supply_pressure_pa",
        "relative",
        -0.10,
        0.10,
        "supply pressure: a regulator's setting and droop (the allocator keeps 400 kPa)",
    ),
    Distribution(
        "seed",
        "distinct_integer",
        0,
        2**31 - 1,
        "sensor noise seed: each plant its own noise, so no plant shares another's luck",
    ),
)


def nominal_factors(config, table=DISTRIBUTIONS) -> list:
    """Return, per factor (factor_names' order), the u of the configured (nominal) plant."""
    nominal = nominal_plant(config)
    return [d.nominal_factor(nominal[d.name]) for d in table if d.kind != "distinct_integer"]


def factor_names(table=DISTRIBUTIONS) -> tuple:
    """Return the names of the table's factors (every entry but the seed), in column order."""
    return tuple(d.name for d in table if d.kind != "distinct_integer")


FACTOR_NAMES = factor_names()


def nominal_plant(config) -> dict:
    """Return the plant_simulator values of ``config`` (one YAML or several), physical model."""
    return parameters_for("plant_simulator", PLANT_SIMULATOR, config, {"plant_model": PLANT_MODEL})


def _table_error(entry, problem: str) -> ValueError:
    return ValueError(f"distribution table: {entry}: {problem}")


def _check_plant(values: dict, where: str) -> None:
    """Raise a table error unless the simulator accepts and builds the plant of ``values``."""
    try:
        plant_constants(plant_parameters_from(PLANT_SIMULATOR.resolve(values)))
    except ValueError as error:
        raise _table_error(where, str(error)) from None


def check_distributions(config, table=DISTRIBUTIONS) -> dict:
    """Check ``table`` against the parameter declarations and ``config``; return the nominal plant.

    Each entry must name a numeric plant_simulator parameter once, with a known kind, an absolute
    range that holds the configured value, and values within the declared bounds; every corner of
    the table's box (2^10 for DISTRIBUTIONS' 10 factors) must be a plant the simulator builds
    (the air volume and the valve delay checks are monotone in each factor, so the corners bound
    the box). A failure is an error in the table (ValueError), never clipped.
    """
    nominal = nominal_plant(config)
    names = [d.name for d in table]
    if len(set(names)) != len(names):
        raise _table_error("names", "a parameter appears twice")
    for d in table:
        spec = PLANT_SIMULATOR.specs.get(d.name)
        if spec is None:
            raise _table_error(d.name, "not a plant_simulator parameter")
        if d.kind not in KINDS:
            raise _table_error(d.name, f"kind {d.kind!r} not in {sorted(KINDS)}")
        if spec.value_type not in ((int,) if d.kind == "distinct_integer" else (float,)):
            raise _table_error(d.name, f"a {d.kind} distribution on a {spec.value_type.__name__}")
        if not d.low < d.high or (d.kind == "log_factor" and d.low <= 0.0):
            raise _table_error(d.name, f"empty or invalid range [{d.low}, {d.high}]")
        low, high = d.value_range(nominal[d.name])
        if (spec.minimum is not None and low < spec.minimum) or (
            spec.maximum is not None and high > spec.maximum
        ):
            raise _table_error(
                d.name, f"[{low:g}, {high:g}] leaves the declared {spec.allowed()} {spec.unit}"
            )
        if d.kind == "uniform" and not d.low <= nominal[d.name] <= d.high:
            raise _table_error(
                d.name, f"the configured {nominal[d.name]:g} is outside [{d.low:g}, {d.high:g}]"
            )
    factors = [d for d in table if d.kind != "distinct_integer"]
    for corner in itertools.product((0.0, 1.0), repeat=len(factors)):
        values = dict(nominal)
        values.update({d.name: d.value(nominal[d.name], u) for d, u in zip(factors, corner)})
        where = ", ".join(f"{d.name}={values[d.name]:g}" for d in factors)
        _check_plant(values, f"the corner {where}")
    return nominal


def distribution_table(config, table=DISTRIBUTIONS) -> list:
    """Return the table as rows of plain values (for a report): name, nominal, kind, range, why."""
    nominal = nominal_plant(config)
    rows = []
    for d in table:
        low, high = d.value_range(nominal[d.name])
        rows.append(
            {
                "parameter": d.name,
                "nominal": nominal[d.name],
                "kind": d.kind,
                "low": d.low,
                "high": d.high,
                "min_value": low,
                "max_value": high,
                "why": d.why,
            }
        )
    return rows


def latin_hypercube(count: int, dimensions: int, rng: np.random.Generator) -> np.ndarray:
    """Return ``count`` points in [0, 1)^dimensions, each column hitting each 1/count stratum once.

    Column j of row i is (perm_j[i] + uniform) / count, for an independent permutation perm_j
    per column.
    """
    strata = np.stack([rng.permutation(count) for _ in range(dimensions)], axis=1)
    points = (strata + rng.random((count, dimensions))) / count
    return np.minimum(points, np.nextafter(1.0, 0.0))  # (count - 1 + u) / count may round to 1


def sample_plants(count: int, seed: int, config, table=DISTRIBUTIONS) -> tuple:
    """Draw ``count`` plants from ``table`` around ``config``'s plant, with a seeded hypercube.

    Return (a list of plant_simulator override dicts, physical model, each with its own sensor
    noise seed; float64[count, len(factor_names(table))] of the normalised factors in [0, 1)).
    The same seed gives the same plants.
    """
    if count < 1:
        raise ValueError(f"sample_plants: count must be >= 1, not {count}")
    nominal = check_distributions(config, table)
    rng = np.random.default_rng(seed)
    factors_table = [d for d in table if d.kind != "distinct_integer"]
    factors = latin_hypercube(count, len(factors_table), rng)
    plants = [{"plant_model": PLANT_MODEL} for _ in range(count)]
    for j, d in enumerate(factors_table):
        for plant, u in zip(plants, factors[:, j]):
            plant[d.name] = d.value(nominal[d.name], float(u))
    for d in table:
        if d.kind == "distinct_integer":
            draws = rng.choice(int(d.high) - int(d.low) + 1, size=count, replace=False)
            for plant, draw in zip(plants, draws):
                plant[d.name] = int(d.low) + int(draw)
    for i, plant in enumerate(plants):
        _check_plant({**nominal, **plant}, f"plant {i}")
    return plants, factors


def job_grid(
    plants,
    controllers: dict,
    duty_maps,
    config,
    duration_s: float,
    settle_s: float = SETTLE_S,
    reference: dict | None = None,
) -> list:
    """Return plants x controllers x duty maps as Jobs (plant outermost, duty map innermost).

    ``plants``: plant_simulator override dicts (sample_plants); ``controllers``: name -> smc_1
    overrides (e.g. {"sliding_mode": {"control_law": "sliding_mode"}}); ``duty_maps``: names,
    each set as the controller's duty_map; ``reference``: reference_generator overrides.
    """
    paths = config if isinstance(config, (list, tuple)) else [config]
    configs = tuple(str(path) for path in paths)
    if not duration_s >= settle_s + PWM_PERIOD_S:
        raise ValueError(
            f"job_grid: {duration_s} s leaves no PWM period to score after the {settle_s} s settle"
        )
    for duty_map in duty_maps:
        if duty_map not in DUTY_MAPS:
            raise ValueError(f"job_grid: duty map {duty_map!r} not in {sorted(DUTY_MAPS)}")
    jobs = []
    for (index, plant), (name, controller), duty_map in itertools.product(
        enumerate(plants), controllers.items(), duty_maps
    ):
        overrides = {
            "plant_simulator": dict(plant),
            "smc_1": {**controller, "duty_map": duty_map},
            "reference_generator": dict(reference or {}),
        }
        if index == 0:  # every plant alike, so once per controller and map: fail before running
            generator, smc, _ = resolved_parameters(list(configs), overrides)
            if generator["mode"] in UNSCORED_MODES or smc["control_law"] == "open_loop":
                raise ValueError(
                    "job_grid: the rows are torque and stiffness errors: the reference mode must "
                    f"set them (not {generator['mode']}) and the law be closed loop (is "
                    f"{smc['control_law']})"
                )
        jobs.append(
            Job(
                label=f"plant {index} / {name} / {duty_map}",
                configs=configs,
                overrides=overrides,
                duration_s=float(duration_s),
                settle_s=float(settle_s),
                tags={"plant": index, "controller": name, "duty_map": duty_map},
            )
        )
    return jobs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=16, help="plants to sample (default 16)")
    parser.add_argument("--seed", type=int, default=1, help="sampling seed (default 1)")
    parser.add_argument(
        "--duration", type=float, default=5.0, help="simulated seconds per run (default 5)"
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=SETTLE_S,
        help=f"seconds left out before scoring (default {SETTLE_S})",
    )
    add_parameter_file_arguments(parser)
    parser.add_argument(
        "--law",
        action="append",
        choices=[law for law in CONTROL_LAWS if law != "open_loop"],
        help="control law to run, repeatable (default: the configured one), with its gains "
        "from the parameter files",
    )
    parser.add_argument(
        "--duty-map",
        action="append",
        choices=sorted(DUTY_MAPS),
        help="duty map to run, repeatable (default: both)",
    )
    parser.add_argument("--scheduler", help="Dask scheduler address (default: joblib here)")
    parser.add_argument(
        "--n-jobs", type=int, default=-1, help="joblib processes (default -1: every core)"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/monte_carlo/results.json"))
    arguments = parser.parse_args(argv)
    configs = [str(path) for path in parameter_files_from(arguments)]
    started = time.monotonic()
    try:
        plants, factors = sample_plants(arguments.plants, arguments.seed, configs)
        laws = arguments.law or [parameters_for("smc_1", SMC, configs)["control_law"]]
        controllers = {law: {"control_law": law} for law in laws}
        duty_maps = arguments.duty_map or ["averaging", "paper"]
        jobs = job_grid(
            plants, controllers, duty_maps, configs, arguments.duration, arguments.settle
        )
        print(
            f"monte_carlo: {len(jobs)} runs ({len(plants)} plants x {len(controllers)} law(s) x "
            f"{len(duty_maps)} map(s), {arguments.duration:g} s each) on "
            f"{arguments.scheduler or f'joblib, n_jobs={arguments.n_jobs}'}",
            flush=True,
        )
        rows, timings = run_jobs_timed(jobs, arguments.scheduler, arguments.n_jobs)
    except (RuntimeError, ValueError, OSError) as error:
        print(f"monte_carlo: {error}", file=sys.stderr)
        return 1
    total_s = time.monotonic() - started
    results = {
        "configs": configs,
        "seed": arguments.seed,
        "plants_count": arguments.plants,
        "duration_s": arguments.duration,
        "settle_s": arguments.settle,
        "controllers": controllers,
        "duty_maps": duty_maps,
        "engine": arguments.scheduler or f"joblib loky n_jobs={arguments.n_jobs}",
        "distributions": distribution_table(configs),
        "factor_names": list(FACTOR_NAMES),
        "plants": plants,
        "factors": factors.tolist(),
        "rows": rows,
        "timings": timings,
        "total_wall_s": total_s,
    }
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text(json.dumps(results, indent=2) + "\n")
    walls = [t["wall_s"] for t in timings]
    print(
        f"monte_carlo: wrote {len(rows)} rows to {arguments.out} in {total_s:.1f} s "
        f"(per run median {np.median(walls) * 1e3:.0f} ms, max {max(walls) * 1e3:.0f} ms)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
