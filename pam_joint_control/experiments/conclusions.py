"""The report's conclusions, each decided from the measured results with its evidence.

Each conclusion is a statement a reader of the paper would take from it, the numbers that decide
it (with their confidence interval where there is one) and whether the data support it. The
report prints them; the test suite asserts the ones the data support robustly on every plan.
"""

from __future__ import annotations

import math

IMPEDANCE_TOLERANCE = 0.15  # within 15 % of S_d
IMPEDANCE_BAND_HZ = (0.1, 5.0)
TORQUE_MODE_SOFT = 0.2  # below 20 % of S_d at the lowest frequency


def _rows(rows, **match):
    return [row for row in rows if all(row.get(key) == value for key, value in match.items())]


def _impedance_band(rows, plant: str) -> dict:
    """Return the largest |K|/S_d - 1 of impedance mode over IMPEDANCE_BAND_HZ on ``plant``."""
    low, high = IMPEDANCE_BAND_HZ
    band = [
        row
        for row in _rows(rows, plant=plant, mode="impedance")
        if low <= row["frequency_hz"] <= high
    ]
    errors = [
        row["stiffness_magnitude_nm_per_rad"] / row["commanded_stiffness_nm_per_rad"] - 1.0
        for row in band
    ]
    worst = max(errors, key=abs) if errors else math.nan
    holds_to_hz = math.nan
    for row in sorted(_rows(rows, plant=plant, mode="impedance"), key=lambda r: r["frequency_hz"]):
        ratio = row["stiffness_magnitude_nm_per_rad"] / row["commanded_stiffness_nm_per_rad"]
        if abs(ratio - 1.0) > IMPEDANCE_TOLERANCE:
            break
        holds_to_hz = row["frequency_hz"]
    return {
        "frequencies_hz": sorted({row["frequency_hz"] for row in band}),
        "worst_relative_error": worst,
        "holds_to_hz": holds_to_hz,
    }


def _torque_mode_low(rows, plant: str) -> dict:
    """Return torque mode's |K|/S_d at the lowest and the highest frequency on ``plant``."""
    mine = _rows(rows, plant=plant, mode="torque")
    if not mine:
        return {"lowest": math.nan, "highest": math.nan}
    low = min(row["frequency_hz"] for row in mine)
    high = max(row["frequency_hz"] for row in mine)

    def ratio(frequency):
        picked = [row for row in mine if row["frequency_hz"] == frequency]
        return max(
            row["stiffness_magnitude_nm_per_rad"] / row["commanded_stiffness_nm_per_rad"]
            for row in picked
        )

    return {"lowest_hz": low, "lowest": ratio(low), "highest_hz": high, "highest": ratio(high)}


def _ratio(summary_rows, controller: str, duty_map: str | None = None) -> dict:
    """Return the summary row of ``controller`` (and ``duty_map``); a missing one is an error.

    (A comparison whose data are absent must not read as "not supported".)
    """
    for row in summary_rows:
        if row["controller"] == controller and duty_map in (None, row.get("duty_map")):
            return row
    raise ValueError(f"conclusions: no comparison of {controller!r} ({duty_map or 'any map'})")


def _decided(statement: str, supported: bool, evidence: str, **numbers) -> dict:
    return {"statement": statement, "supported": bool(supported), "evidence": evidence, **numbers}


def conclusions(results: dict) -> list:
    """Return the conclusions of ``results`` (reproduce's), each decided by its numbers."""
    found = []
    stiffness = results["stiffness"]["rows"]
    for plant in ("ideal", "physical"):
        band = _impedance_band(stiffness, plant)
        worst = band["worst_relative_error"]
        found.append(
            _decided(
                f"Impedance mode makes the joint a spring of S_d within "
                f"{IMPEDANCE_TOLERANCE:.0%} over {IMPEDANCE_BAND_HZ[0]:g}-"
                f"{IMPEDANCE_BAND_HZ[1]:g} Hz ({plant} plant)",
                abs(worst) <= IMPEDANCE_TOLERANCE,
                f"largest deviation of the measured |K| from S_d over "
                f"{', '.join(f'{f:g}' for f in band['frequencies_hz'])} Hz: {100 * worst:+.1f} %; "
                f"within {IMPEDANCE_TOLERANCE:.0%} from the lowest frequency up to "
                f"{band['holds_to_hz']:g} Hz",
                key=f"impedance_within_tolerance_{plant}",
                worst_relative_error=worst,
            )
        )
        low = _torque_mode_low(stiffness, plant)
        found.append(
            _decided(
                f"Under torque control the joint meets almost no stiffness to a slow push "
                f"({plant} plant)",
                low["lowest"] < TORQUE_MODE_SOFT,
                f"|K|/S_d = {low['lowest']:.3f} at {low.get('lowest_hz', math.nan):g} Hz, "
                f"{low['highest']:.2f} at {low.get('highest_hz', math.nan):g} Hz",
                key=f"torque_mode_soft_when_slow_{plant}",
                lowest_ratio=low["lowest"],
                highest_ratio=low["highest"],
            )
        )
    summary = results["robustness"]["summary"]
    for controller, statement in (
        ("PID with model feed-forward", "Sliding mode beats PID with the same feed-forward"),
        ("PID", "Sliding mode beats the PID of the earlier comparison (static feed-forward)"),
        ("sliding mode without dPd/dt", "The dPd/dt term of eq 17' improves sliding mode"),
        ("printed law, kPa", "Our sliding mode beats the paper's law as printed (Y per kPa)"),
        ("printed law, Pa", "Our sliding mode beats the paper's law as printed (Y per Pa)"),
    ):
        ratio = _ratio(summary["against_reference"], controller, "averaging")
        found.append(
            _decided(
                f"{statement}, over the population of plants (averaging map)",
                ratio["low"] > 1.0,
                f"median paired ratio of {controller}'s error to sliding mode's: "
                f"{ratio['estimate']:.3f} (95 % CI {ratio['low']:.3f}-{ratio['high']:.3f}); "
                "> 1 favours sliding mode",
                key=f"sliding_mode_beats_{controller.replace(' ', '_').replace(',', '')}",
                ratio=ratio["estimate"],
                ci_low=ratio["low"],
                ci_high=ratio["high"],
            )
        )
    for controller in ("sliding mode", "PID with model feed-forward"):
        ratio = _ratio(summary["map_ratio"], controller)
        found.append(
            _decided(
                f"The exact (averaging) duty map beats the paper's eq 13 ({controller}, over the "
                "population)",
                ratio["low"] > 1.0,
                f"median paired ratio paper / averaging: {ratio['estimate']:.3f} (95 % CI "
                f"{ratio['low']:.3f}-{ratio['high']:.3f})",
                key=f"averaging_map_beats_paper_{controller.replace(' ', '_')}",
                ratio=ratio["estimate"],
                ci_low=ratio["low"],
                ci_high=ratio["high"],
            )
        )
    for plant in ("ideal", "physical"):
        nominal = _rows(results["laws"]["nominal_rows"], plant=plant, controller="sliding mode")
        by_map = {row["duty_map"]: row["objective_pct"] for row in nominal}
        found.append(
            _decided(
                f"The exact duty map beats the paper's on the nominal {plant} plant (sliding "
                "mode)",
                by_map.get("averaging", math.inf) < by_map.get("paper", -math.inf),
                f"torque + stiffness error {by_map.get('averaging', math.nan):.2f} % (averaging) "
                f"against {by_map.get('paper', math.nan):.2f} % (paper)",
                key=f"averaging_map_beats_paper_nominal_{plant}",
            )
        )
    sweep = sorted(
        _rows(results["pwm_sweep"], law="sliding mode", duty_map="averaging"),
        key=lambda row: row["pwm_frequency_hz"],
    )
    at_400 = [row for row in sweep if row["pwm_frequency_hz"] == 400.0]
    faster = [row for row in sweep if row["pwm_frequency_hz"] > 400.0]
    if at_400 and faster:  # undecided without a faster PWM to compare with
        fastest = faster[-1]
        gain = at_400[0]["torque_rms_error_pct"] / fastest["torque_rms_error_pct"]
        found.append(
            _decided(
                "The 400 Hz PWM bounds the torque tracking error (a faster PWM lowers it by more "
                "than 10 %; sliding mode, averaging map, physical plant)",
                gain > 1.1,
                f"torque error at 400 Hz {at_400[0]['torque_rms_error_pct']:.2f} %, at "
                f"{fastest['pwm_frequency_hz']:g} Hz {fastest['torque_rms_error_pct']:.2f} % "
                f"(ratio {gain:.2f}); stiffness error {at_400[0]['stiffness_rms_error_pct']:.2f} "
                f"-> {fastest['stiffness_rms_error_pct']:.2f} %; valve switchings "
                f"{at_400[0]['valve_switchings_per_s']:.0f} -> "
                f"{fastest['valve_switchings_per_s']:.0f} per second",
                key="pwm_bounds_the_error",
                ratio=gain,
            )
        )
    return found
