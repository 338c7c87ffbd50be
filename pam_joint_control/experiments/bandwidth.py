"""Bandwidth as a Bode plot: torque and force tracking out past the -3 dB point.

Two loops, each a sine reference at one frequency per run, scored by the gain and phase of the
true response at that frequency (analysis/frequency_response.py):

- the torque loop: T_d = 6.8 +- 1 N m (Fig. 7's offset and amplitude), S_d held at 5 N m/rad,
  the joint free against its load;
- the force loop: muscle 1's force 440 +- 50 N (Fig. 6's), the joint locked.
"""

from __future__ import annotations

import itertools
import math

from pam_joint_control.analysis.frequency_response import minus_3db_frequency
from pam_joint_control.experiments.batch_jobs import Job, sine_run_s

BODE_FREQUENCIES_HZ = (0.5, 1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 50.0)
BODE_SETTLE_S = 1.0
MIN_MEASURE_S, MIN_MEASURE_PERIODS = 1.0, 5
LOOPS = {
    "torque": {
        "reference_generator": {"stiffness_kind": "constant", "stiffness_offset": 5.0},
        "columns": ("torque_ref", "true_torque_nm"),
    },
    "force": {
        "reference_generator": {"mode": "muscle_force"},
        "allocator": {"mode": "muscle_force"},
        "plant_simulator": {"joint_locked": True, "locked_angle_rad": 0.0},
        "columns": ("f1_ref", "f1"),
    },
}
FREQUENCY_PARAMETER = {"torque": "torque_frequency_hz", "force": "force_1_frequency_hz"}


def bode_duration_s(frequency_hz: float) -> float:
    """Return a run's length [s]: the settling time, then >= 5 whole periods and >= 1 s."""
    return sine_run_s(frequency_hz, BODE_SETTLE_S, MIN_MEASURE_S, MIN_MEASURE_PERIODS)


def bode_jobs(configs, laws: dict, plant: dict, frequencies=BODE_FREQUENCIES_HZ) -> list:
    """Return one frequency_response Job per loop, law and frequency on the ``plant`` overrides.

    ``laws``: name -> smc_1 overrides.
    """
    jobs = []
    for (loop, spec), (law, settings), frequency in itertools.product(
        LOOPS.items(), laws.items(), frequencies
    ):
        reference_column, response_column = spec["columns"]
        overrides = {
            "reference_generator": {
                **spec.get("reference_generator", {}),
                FREQUENCY_PARAMETER[loop]: float(frequency),
            },
            "allocator": dict(spec.get("allocator", {})),
            "plant_simulator": {**plant, **spec.get("plant_simulator", {})},
            "smc_1": dict(settings),
        }
        jobs.append(
            Job(
                label=f"bode {loop} {law} {frequency:g} Hz",
                configs=tuple(str(path) for path in configs),
                overrides=overrides,
                duration_s=bode_duration_s(frequency),
                settle_s=BODE_SETTLE_S,
                tags={"loop": loop, "law": law, "frequency_hz": float(frequency)},
                measure="frequency_response",
                measure_args={
                    "frequency_hz": float(frequency),
                    "reference": reference_column,
                    "response": response_column,
                },
            )
        )
    return jobs


def corner_frequencies(rows: list) -> dict:
    """Return {"loop / law": the -3 dB frequency [Hz]} from bode rows.

    NaN if it is not reached, and also if a run has no gain (it diverged): then the corner is
    unknown, not somewhere else.
    """
    corners = {}
    for loop, law in dict.fromkeys((row["loop"], row["law"]) for row in rows):
        mine = [row for row in rows if row["loop"] == loop and row["law"] == law]
        gains = [row["gain"] for row in mine]
        corners[f"{loop} / {law}"] = (
            minus_3db_frequency([row["frequency_hz"] for row in mine], gains)
            if all(math.isfinite(gain) for gain in gains)
            else math.nan
        )
    return corners
