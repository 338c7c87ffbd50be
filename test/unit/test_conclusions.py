"""The population's statistics and the conclusions drawn from them, on synthetic rows.

Rows built so that every answer is known by hand: one law's error is exactly twice sliding
mode's on every plant, the paper's map exactly 1.5 times the averaging one.
"""

import math

import numpy as np
import pytest

from pam_joint_control.experiments.conclusions import conclusions
from pam_joint_control.experiments.robustness import summarize_population

FACTORS = ("a", "b")


def _population(plants: int = 30) -> dict:
    rng = np.random.default_rng(3)
    factors = rng.random((plants, len(FACTORS)))
    rows = []
    for plant in range(plants):
        base = 10.0 + 20.0 * abs(factors[plant, 0] - 0.5)  # grows away from a's nominal, 0.5
        for controller, scale in (("sliding mode", 1.0), ("PID with model feed-forward", 2.0)):
            for duty_map, map_scale in (("averaging", 1.0), ("paper", 1.5)):
                error = base * scale * map_scale
                rows.append(
                    {
                        "plant": plant,
                        "controller": controller,
                        "duty_map": duty_map,
                        "torque_rms_error_pct": 0.5 * error,
                        "stiffness_rms_error_pct": 0.5 * error,
                        "objective_pct": error,
                        "valve_switchings_per_s": 1600.0,
                        "air_normal_litres_per_min": 6.0,
                    }
                )
    return {
        "rows": rows,
        "factors": factors.tolist(),
        "factor_names": list(FACTORS),
        "nominal_factors": [0.5, 0.5],
    }


def test_paired_ratios_are_exact_when_every_plant_agrees():
    summary = summarize_population(_population())
    (pid,) = [
        row
        for row in summary["against_reference"]
        if row["controller"] == "PID with model feed-forward" and row["duty_map"] == "averaging"
    ]
    assert (pid["estimate"], pid["low"], pid["high"]) == pytest.approx((2.0, 2.0, 2.0))
    for row in summary["map_ratio"]:
        assert row["estimate"] == pytest.approx(1.5) and row["low"] == pytest.approx(1.5)


def test_the_distance_from_the_nominal_plant_is_what_the_sensitivity_finds():
    sensitivity = summarize_population(_population())["sensitivity"]["sliding mode"]
    assert sensitivity["ranking"][0] == "a"
    assert sensitivity["factors"]["a"]["spearman"] == pytest.approx(1.0)
    assert sensitivity["r_squared"] == pytest.approx(1.0)


def test_a_diverged_plant_counts_as_the_worst_not_as_absent():
    population = _population()
    for row in population["rows"]:
        if row["plant"] == 0 and row["controller"] == "PID with model feed-forward":
            row["objective_pct"] = math.inf
    summary = summarize_population(population)
    (entry,) = [
        e
        for e in summary["by_controller"]
        if e["controller"] == "PID with model feed-forward" and e["duty_map"] == "averaging"
    ]
    assert entry["objective_pct"]["n"] == 30


def _results(population) -> dict:
    summary = summarize_population(population)
    stiffness = [
        {
            "plant": plant,
            "mode": mode,
            "commanded_stiffness_nm_per_rad": 10.0,
            "frequency_hz": f,
            "stiffness_magnitude_nm_per_rad": 10.0 if mode == "impedance" else f,
        }
        for plant in ("ideal", "physical")
        for mode in ("torque", "impedance")
        for f in (0.1, 1.0, 10.0)
    ]
    nominal = [
        {"plant": plant, "controller": "sliding mode", "duty_map": m, "objective_pct": e}
        for plant in ("ideal", "physical")
        for m, e in (("averaging", 2.0), ("paper", 3.0))
    ]
    return {
        "stiffness": {"rows": stiffness},
        "robustness": {"summary": summary},
        "laws": {"nominal_rows": nominal},
        "pwm_sweep": [],
    }


def test_conclusions_follow_the_numbers():
    population = _population()
    with pytest.raises(ValueError, match="no comparison"):  # their comparisons are missing
        conclusions(_results(population))
    extra = []
    for row in population["rows"]:
        if row["controller"] == "sliding mode":
            for name, scale in (
                ("PID", 0.5),
                ("sliding mode without dPd/dt", 1.2),
                ("printed law, kPa", 3.0),
                ("printed law, Pa", 4.0),
            ):
                extra.append(
                    {**row, "controller": name, "objective_pct": row["objective_pct"] * scale}
                )
    population["rows"] += extra
    found = {item["key"]: item for item in conclusions(_results(population))}
    assert found["impedance_within_tolerance_ideal"]["supported"]
    assert found["torque_mode_soft_when_slow_ideal"]["supported"]  # |K| 0.1 of 10 at 0.1 Hz
    assert not found["sliding_mode_beats_PID"]["supported"]  # PID half the error
    assert found["sliding_mode_beats_PID_with_model_feed-forward"]["supported"]
    assert found["sliding_mode_beats_printed_law_kPa"]["supported"]
    assert found["averaging_map_beats_paper_sliding_mode"]["supported"]  # 1.5 x
    assert found["averaging_map_beats_paper_nominal_ideal"]["supported"]
    assert "pwm_bounds_the_error" not in found  # no sweep: undecided, not "not supported"
