"""Robustness, Monte Carlo: every law with each duty map on the same population of plants.

The controllers keep one model (identified on the nominal plant, as a user would identify their
rig once); the plants vary as monte_carlo.DISTRIBUTIONS states. Every law and map meets the very
same plants, so comparisons are paired: the ratio of two laws' errors is taken plant by plant,
and its median gets a bootstrap confidence interval. The sensitivity table regresses the error on
the standardised factors (which factor matters) and gives each factor's rank correlation.
"""

from __future__ import annotations

import numpy as np

from pam_joint_control.analysis.statistics import (
    bootstrap_ci,
    paired_ratio_ci,
    percentile_summary,
    sensitivity,
    spearman_correlation,
)
from pam_joint_control.experiments.batch_jobs import run_jobs
from pam_joint_control.experiments.laws import tracking_objective_pct
from pam_joint_control.experiments.monte_carlo import (
    FACTOR_NAMES,
    distribution_table,
    job_grid,
    nominal_factors,
    sample_plants,
)

REFERENCE_LAW = "sliding mode"
REFERENCE_MAP = "averaging"
# What results.json keeps of each of the population's rows (thousands of them): which plant, law
# and map, and what the summary and the report read.
POPULATION_ROW_KEYS = (
    "plant",
    "controller",
    "duty_map",
    "torque_rms_error_pct",
    "stiffness_rms_error_pct",
    "objective_pct",
    "max_pressure_kpa",
    "projected_steps",
    "valve_switchings_per_s",
    "air_normal_litres_per_min",
)


def run_population(
    configs,
    laws: dict,
    duty_maps,
    plant_count: int,
    seed: int,
    duration_s: float,
    scheduler: str | None = None,
    n_jobs: int = -1,
) -> dict:
    """Run every law x map on ``plant_count`` sampled plants; return plants, factors and rows.

    Each row gets ``objective_pct`` (torque + stiffness RMS error, laws.tracking_objective_pct)
    and keeps POPULATION_ROW_KEYS.
    """
    plants, factors = sample_plants(plant_count, seed, configs)
    jobs = job_grid(plants, laws, duty_maps, configs, duration_s)
    rows = []
    for row in run_jobs(jobs, scheduler, n_jobs):
        row["objective_pct"] = tracking_objective_pct(row)
        rows.append({key: row[key] for key in POPULATION_ROW_KEYS})
    return {
        "seed": seed,
        "plant_count": plant_count,
        "duration_s": duration_s,
        "distributions": distribution_table(configs),
        "factor_names": list(FACTOR_NAMES),
        "factors": factors.tolist(),
        "nominal_factors": nominal_factors(configs),
        "plants": plants,
        "rows": rows,
    }


def _errors(rows, controller: str, duty_map: str, key: str = "objective_pct") -> np.ndarray:
    """Return ``key`` per plant (in plant order) for one controller and map."""
    mine = sorted(
        (row for row in rows if row["controller"] == controller and row["duty_map"] == duty_map),
        key=lambda row: row["plant"],
    )
    return np.array([row[key] for row in mine], dtype=float)


def summarize_population(population: dict, confidence: float = 0.95) -> dict:
    """Return the report's statistics over a population's rows.

    - ``by_controller``: per controller and map, the torque, stiffness and combined errors'
      median, 5-95 % range and the median's bootstrap CI; air and valve switchings' medians;
    - ``against_reference``: per controller and map, the paired ratio of its combined error to
      sliding mode's on the same map (median and CI; > 1: sliding mode is better);
    - ``map_ratio``: per controller, the paired ratio paper map / averaging map;
    - ``sensitivity``: per controller on the averaging map, a regression of the combined error
      on every factor's distance from the nominal plant, |u - u_nominal| (the controller's model
      is the nominal plant's, so the error grows both ways from it, which the factor's own value
      cannot show): standardised coefficients, variance shares, the distance's Spearman rank
      correlation, and the factor's own (``value_spearman``: which way hurts more).
    """
    rows = population["rows"]
    controllers = list(dict.fromkeys(row["controller"] for row in rows))
    duty_maps = list(dict.fromkeys(row["duty_map"] for row in rows))
    factors = np.asarray(population["factors"], dtype=float)
    summary = {"by_controller": [], "against_reference": [], "map_ratio": [], "sensitivity": {}}
    for controller in controllers:
        for duty_map in duty_maps:
            entry = {"controller": controller, "duty_map": duty_map}
            for key in ("torque_rms_error_pct", "stiffness_rms_error_pct", "objective_pct"):
                values = _errors(rows, controller, duty_map, key)
                spread = percentile_summary(values)
                interval = bootstrap_ci(values, confidence=confidence)
                entry[key] = {
                    "median": spread.median,
                    "p5": spread.p5,
                    "p95": spread.p95,
                    "ci_low": interval.low,
                    "ci_high": interval.high,
                    "n": spread.n,
                }
            for key in ("valve_switchings_per_s", "air_normal_litres_per_min"):
                entry[f"median_{key}"] = float(
                    np.nanmedian(_errors(rows, controller, duty_map, key))
                )
            summary["by_controller"].append(entry)
            if REFERENCE_LAW in controllers and controller != REFERENCE_LAW:
                ratio = paired_ratio_ci(
                    _errors(rows, controller, duty_map),
                    _errors(rows, REFERENCE_LAW, duty_map),
                    confidence=confidence,
                )
                summary["against_reference"].append(
                    {"controller": controller, "duty_map": duty_map, **ratio._asdict()}
                )
        if {"paper", "averaging"} <= set(duty_maps):
            ratio = paired_ratio_ci(
                _errors(rows, controller, "paper"),
                _errors(rows, controller, "averaging"),
                confidence=confidence,
            )
            summary["map_ratio"].append({"controller": controller, **ratio._asdict()})
        if REFERENCE_MAP in duty_maps:
            values = _errors(rows, controller, REFERENCE_MAP)
            finite = np.isfinite(values)
            distances = {
                name: np.abs(factors[finite, j] - population["nominal_factors"][j])
                for j, name in enumerate(population["factor_names"])
            }
            result = sensitivity(distances, values[finite])
            summary["sensitivity"][controller] = {
                "r_squared": result.r_squared,
                "n": result.n,
                "factors": {
                    name: {
                        **value._asdict(),
                        "value_spearman": spearman_correlation(factors[finite, j], values[finite]),
                    }
                    for j, (name, value) in enumerate(result.factors.items())
                },
                "ranking": result.ranking(),
            }
    return summary
