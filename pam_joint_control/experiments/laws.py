"""The force laws compared, and the one search that tunes each of them.

Six laws, so that each difference the report draws has one cause:

- sliding mode (eq 14'-19, the project's law) against the same law without tau dPd/dt: what the
  rate feed-forward is worth;
- PID with the static feed-forward Pd/Ps against PID with the sliding mode's model feed-forward
  (tau dPd/dt + P)/Ps: with the same feed-forward, sliding mode and PID differ in their feedback
  only;
- the paper's law exactly as printed (eq 14, 17, 19), in both readings of Table I's unitless
  Y = 0.01: per kPa and per Pa.

Every law is tuned by the same grid search on the same run (TUNING_GRIDS, minimising the
torque plus stiffness RMS error of the Fig. 7 profile), 50 points for sliding mode and for the
PID; the printed law keeps Table I's Y (that is the point of running it) and only its lambda is
searched.
"""

from __future__ import annotations

import itertools
import math

from pam_joint_control.experiments.batch_jobs import Job, run_jobs

LAWS = {
    "sliding mode": {"control_law": "sliding_mode"},
    "sliding mode without dPd/dt": {"control_law": "sliding_mode", "rate_feedforward": False},
    "PID": {"control_law": "pid"},
    "PID with model feed-forward": {"control_law": "pid", "pid_model_feedforward": True},
    "printed law, kPa": {"control_law": "paper_sliding_mode", "paper_pressure_unit_pa": 1e3},
    "printed law, Pa": {"control_law": "paper_sliding_mode", "paper_pressure_unit_pa": 1.0},
}
# Y [1/Pa], T_i [s] and lambda [duty]. Inside the boundary layer only lambda Y acts, but lambda
# also caps how far the switching term can pull u from the model's u_eq, which matters when the
# model is wrong (the PID's feedback has no such cap): Table I's 0.1 and three times it.
SLIDING_MODE_GRID = {
    "smoothing_factor_per_pa": (2.5e-5, 5e-5, 1e-4, 2e-4, 4e-4),
    "integral_time_s": (0.01, 0.02, 0.05, 0.1, 0.2),
    "switching_gain": (0.1, 0.3),
}
# Kp [duty/Pa], T_i [s], T_d [s].
PID_GRID = {
    "pid_proportional_gain_per_pa": (5e-6, 1e-5, 2e-5, 4e-5, 8e-5),
    "pid_integral_time_s": (0.002, 0.005, 0.01, 0.02, 0.05),
    "pid_derivative_time_s": (0.0, 0.002),
}
# lambda [duty], Table I's 0.1 among them.
PRINTED_LAW_GRID = {"switching_gain": (0.025, 0.05, 0.1, 0.2, 0.4)}
TUNING_GRIDS = {
    "sliding mode": SLIDING_MODE_GRID,
    "sliding mode without dPd/dt": SLIDING_MODE_GRID,
    "PID": PID_GRID,
    "PID with model feed-forward": PID_GRID,
    "printed law, kPa": PRINTED_LAW_GRID,
    "printed law, Pa": PRINTED_LAW_GRID,
}


def tracking_objective_pct(row: dict) -> float:
    """Return what the search minimises: torque plus stiffness RMS error [% of amplitude].

    A run that diverged (NaN) scores infinity.
    """
    score = row["torque_rms_error_pct"] + row["stiffness_rms_error_pct"]
    return score if math.isfinite(score) else math.inf


def grid_points(grid: dict) -> list:
    """Return every combination of a grid {parameter: values} as a list of {parameter: value}."""
    names = list(grid)
    return [dict(zip(names, values)) for values in itertools.product(*grid.values())]


def tuning_jobs(configs, laws: dict, grids: dict, duration_s: float, overrides: dict) -> list:
    """Return one Job per law and grid point: the law's smc settings + the point, on ``overrides``.

    ``configs``: parameter files; ``overrides``: {node: {param: value}} of the tuning run (the
    plant, the reference); the laws' settings go to both controllers (smc_1, which the batch loop
    reads).
    """
    jobs = []
    for name, settings in laws.items():
        for point in grid_points(grids[name]):
            smc = {**overrides.get("smc_1", {}), **settings, **point}
            jobs.append(
                Job(
                    label=f"tuning {name} {point}",
                    configs=tuple(str(path) for path in configs),
                    overrides={**overrides, "smc_1": smc},
                    duration_s=float(duration_s),
                    tags={"law": name, **{key: float(value) for key, value in point.items()}},
                )
            )
    return jobs


def tune_laws(
    configs,
    laws: dict,
    grids: dict,
    duration_s: float,
    overrides: dict,
    scheduler: str | None = None,
    n_jobs: int = -1,
) -> tuple:
    """Grid-search every law; return ({law: its settings with the best point}, every row).

    Each row has the law, the point and tracking_objective_pct as ``objective_pct``.
    """
    rows = run_jobs(tuning_jobs(configs, laws, grids, duration_s, overrides), scheduler, n_jobs)
    tuned = {}
    for row in rows:
        row["objective_pct"] = tracking_objective_pct(row)
    for name, settings in laws.items():
        candidates = [row for row in rows if row["law"] == name]
        best = min(candidates, key=lambda row: row["objective_pct"])
        tuned[name] = {**settings, **{key: best[key] for key in grids[name]}}
    return tuned, rows
