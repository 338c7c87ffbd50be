"""REPORT.md's sections on what the paper claims, measured: laws, stiffness, robustness and more.

The Markdown and figures of results.json's ``projection``, ``laws``, ``stiffness``,
``robustness``, ``pwm_sweep``, ``responses``, ``bode`` and ``conclusions`` (reproduce.py computes
them, report.py assembles the report).
"""

from __future__ import annotations

import math
from pathlib import Path

from pam_joint_control.analysis.experiment_figures import (
    figure_dynamic_stiffness,
    figure_frequency_response,
    figure_projection,
    figure_pwm_sweep,
    figure_robustness,
    figure_step_responses,
)
from pam_joint_control.experiments.report_markdown import pct, save, table


def _pair(row: dict) -> str:
    """Return 'torque / stiffness' RMS error [%] of a row."""
    return f"{row['torque_rms_error_pct']:.2f} / {row['stiffness_rms_error_pct']:.2f}"


def _stiffness_cell(row: dict) -> str:
    """Return '|K| (phase)' of a rig row."""
    return f"{row['stiffness_magnitude_nm_per_rad']:.2f} ({row['stiffness_phase_deg']:.0f})"


def _ci(entry: dict) -> str:
    return f"{entry['median']:.2f} ({entry['ci_low']:.2f}-{entry['ci_high']:.2f})"


def projection_section(out: Path, results: dict, data: dict, geometry, model: dict) -> list:
    projection = results["projection"]
    profile = projection["profile"]
    png = save(
        figure_projection(
            geometry,
            model["supply_pressure_pa"],
            data["angle_rad"],
            data["torque_ref"],
            data["stiffness_ref"],
            data["projected"],
        ),
        out / "projection.png",
    )
    return [
        "## 6. A partly infeasible profile on the Fig. 1 map",
        "",
        f"Torque 6.8 {profile['torque_amplitude']:+g} sin and stiffness 5 "
        f"{profile['stiffness_amplitude']:+g} sin at {profile['torque_frequency_hz']:g} Hz, in "
        "opposition: the high torque asks for a low stiffness, which the pressure box cannot "
        "give. The allocator projects onto the feasible set, torque first (docs/design.md 2.6); "
        f"it projected **{projection['projected_steps']}** of {projection['samples']} steps "
        "(batch loop, ideal plant), drawn in red at the references they were asked for.",
        "",
        f"![projection]({png})",
        "",
    ]


def laws_section(results: dict) -> list:
    laws = results["laws"]
    tuned, grids = laws["tuned"], laws["grids"]
    tuning_rows = []
    for law, grid in grids.items():
        mine = [row for row in laws["tuning_rows"] if row["law"] == law]
        best = min(row["objective_pct"] for row in mine)
        tuning_rows.append(
            (
                law,
                f"{len(mine)} sets of " + ", ".join(grid),
                ", ".join(f"{name} {tuned[law][name]:g}" for name in grid),
                pct(best),
            )
        )
    cells = {(r["controller"], r["duty_map"], r["plant"]): r for r in laws["nominal_rows"]}
    combos = list(dict.fromkeys((r["controller"], r["duty_map"]) for r in laws["nominal_rows"]))
    nominal_rows = []
    for controller, duty_map in combos:
        physical, ideal = (
            cells[(controller, duty_map, "physical")],
            cells[(controller, duty_map, "ideal")],
        )
        nominal_rows.append(
            (
                controller,
                duty_map,
                _pair(physical),
                _pair(ideal),
                f"{physical['valve_switchings_per_s']:.0f}",
                f"{physical['air_normal_litres_per_min']:.2f}",
            )
        )
    return [
        "## 7. The laws compared, each tuned by the same search",
        "",
        "Six laws, so that each difference has one cause (experiments/laws.py): sliding mode "
        "(eq 14'-19) and the same without tau dPd/dt; the PID with the static feed-forward Pd/Ps "
        "and with the sliding mode's model feed-forward (tau dPd/dt + P)/Ps, so that it differs "
        "from sliding mode in its feedback only; the paper's law exactly as printed (eq 14, 17, "
        "19: unweighted surface, no dPd/dt, Table I's Y = 0.01) with the pressures in kPa and "
        "in Pa, the two readings of the unitless Y. Each is tuned by a grid search on the "
        "physical plant with the identified controller (averaging map, Fig. 7 profile, "
        f"{laws['tuning_s']:g} s, minimising torque plus stiffness RMS error); the printed law "
        "keeps Table I's Y and only its lambda is searched.",
        "",
        table(("law", "grid", "chosen", "objective"), tuning_rows),
        "",
        f"The tuned laws on the nominal plants ({laws['nominal_s']:g} s of the Fig. 7 "
        "profile): torque / stiffness RMS error in %, and on the physical plant the four valves' "
        "switchings per second and the air drawn from the supply (normal litres per minute, "
        "ISO 8778). The ideal plant runs the config's own model, its truth, with the same gains.",
        "",
        table(
            (
                "law",
                "duty map",
                "physical, identified",
                "ideal",
                "switchings/s",
                "air NL/min",
            ),
            nominal_rows,
        ),
        "",
    ]


def stiffness_section(out: Path, results: dict) -> list:
    stiffness = results["stiffness"]
    rows, graph = stiffness["rows"], stiffness["graph"]
    png = save(figure_dynamic_stiffness(rows), out / "stiffness.png")
    frequencies = sorted({row["frequency_hz"] for row in rows})
    cases = list(
        dict.fromkeys(
            (row["plant"], row["mode"], row["commanded_stiffness_nm_per_rad"]) for row in rows
        )
    )
    cells = {
        (r["plant"], r["mode"], r["commanded_stiffness_nm_per_rad"], r["frequency_hz"]): r
        for r in rows
    }
    lines = [
        "## 8. Stiffness measured on the test rig",
        "",
        "The simulator's test rig imposes the joint angle through a stiff position servo "
        f"(2e4 N m/rad, 225 Hz), theta = {stiffness['amplitude_rad']:g} sin(2 pi f t) rad, and "
        "the joint torque is read from the load cells; the dynamic stiffness K(f) = -T/theta at "
        "f (a lock-in fit over whole periods, analysis/dynamic_stiffness.py) is what a rig on the "
        "bench measures. Torque mode commands T_d = 0 and S_d held: the allocator re-solves T_d "
        "at every measured angle. Impedance mode commands theta_d = 0 and S_d: the torque "
        "reference is S_d (theta_d - theta). Controller: sliding mode as tuned above.",
        "",
        f"![stiffness]({png})",
        "",
        "|K| [N m/rad] (phase [deg]):",
        "",
        table(
            ("plant", "mode", "S_d", *(f"{f:g} Hz" for f in frequencies)),
            [
                (
                    plant,
                    mode,
                    f"{commanded:g}",
                    *(_stiffness_cell(cells[(plant, mode, commanded, f)]) for f in frequencies),
                )
                for plant, mode, commanded in cases
            ],
        ),
        "",
    ]
    step_rows = stiffness["step_rows"]
    delays = (
        [key for key in step_rows[0] if key.startswith("stiffness_after_")] if step_rows else []
    )
    lines += [
        f"Steps of the imposed angle ({stiffness['step_rad']:g} rad, up and down every second, "
        "S_d 10 N m/rad): -delta T / delta theta a few delays after each step, the median over "
        "the steps (analysis/dynamic_stiffness.stiffness_from_steps), [N m/rad]:",
        "",
        table(
            (
                "plant",
                "mode",
                "steps",
                *(
                    key.removeprefix("stiffness_after_").removesuffix("_nm_per_rad")
                    for key in delays
                ),
            ),
            [
                (row["plant"], row["mode"], row["steps"], *(f"{row[key]:.2f}" for key in delays))
                for row in step_rows
            ],
        ),
        "",
    ]
    batch = cells.get(
        (
            "physical",
            "impedance",
            graph["commanded_stiffness_nm_per_rad"],
            graph["rig_frequency_hz"],
        )
    )
    lines += [
        f"Through the graph (scenario `stiffness_rig`, {graph['duration_s']:g} s, physical plant, "
        "identified controller, recorded): `pam_joint_inspect stiffness BAG` finds the frequency "
        f"in the encoder's angle ({graph['frequency_hz']:.4f} Hz) and measures |K| = "
        f"{graph['magnitude_nm_per_rad']:.2f} N m/rad at {graph['phase_deg']:.1f} deg over "
        f"{graph['periods']} periods, from the encoder and the load cells alone"
        + (
            f"; the batch loop's rig run of the same case gives "
            f"{batch['stiffness_magnitude_nm_per_rad']:.2f} N m/rad at "
            f"{batch['stiffness_phase_deg']:.1f} deg."
            if batch
            else "."
        ),
        "",
    ]
    return lines


def robustness_section(out: Path, results: dict) -> list:
    robustness = results["robustness"]
    summary = robustness["summary"]
    png = save(figure_robustness(robustness["rows"]), out / "robustness.png")
    lines = [
        "## 9. Robustness over a population of plants",
        "",
        f"{robustness['plant_count']} physical plants from a seeded Latin hypercube (seed "
        f"{robustness['seed']}) over the distributions below, each with its own sensor noise "
        "seed; every tuned law with both maps meets the same plants "
        f"({robustness['duration_s']:g} s of the Fig. 7 profile each). The controllers keep the "
        "model identified on the nominal plant, and 400 kPa whatever the supply.",
        "",
        table(
            ("parameter", "distribution", "range", "why"),
            [
                (
                    row["parameter"],
                    row["kind"],
                    f"{row['min_value']:.4g} to {row['max_value']:.4g}",
                    row["why"],
                )
                for row in robustness["distributions"]
            ],
        ),
        "",
        f"![robustness]({png})",
        "",
        "Torque + stiffness RMS error [%]: median (95 % bootstrap CI of the median), 5-95 % "
        "range; torque and stiffness medians; valve switchings and air, medians:",
        "",
        table(
            ("law", "map", "error", "5-95 %", "torque", "stiffness", "switchings/s", "NL/min"),
            [
                (
                    entry["controller"],
                    entry["duty_map"],
                    _ci(entry["objective_pct"]),
                    f"{entry['objective_pct']['p5']:.2f}-{entry['objective_pct']['p95']:.2f}",
                    f"{entry['torque_rms_error_pct']['median']:.2f}",
                    f"{entry['stiffness_rms_error_pct']['median']:.2f}",
                    f"{entry['median_valve_switchings_per_s']:.0f}",
                    f"{entry['median_air_normal_litres_per_min']:.2f}",
                )
                for entry in summary["by_controller"]
            ],
        ),
        "",
        "Paired, plant by plant: the median ratio of each law's error to sliding mode's on the "
        "same map (> 1: sliding mode is better), and of the paper's map to the averaging one "
        "(> 1: the averaging map is better), with 95 % bootstrap CIs:",
        "",
        table(
            ("comparison", "map", "median ratio", "95 % CI"),
            [
                (
                    f"{row['controller']} / sliding mode",
                    row["duty_map"],
                    f"{row['estimate']:.3f}",
                    f"{row['low']:.3f}-{row['high']:.3f}",
                )
                for row in summary["against_reference"]
            ]
            + [
                (
                    f"{row['controller']}: paper / averaging",
                    "-",
                    f"{row['estimate']:.3f}",
                    f"{row['low']:.3f}-{row['high']:.3f}",
                )
                for row in summary["map_ratio"]
            ],
        ),
        "",
    ]
    sensitivity = summary["sensitivity"]
    shown = [
        name for name in ("sliding mode", "PID with model feed-forward") if name in sensitivity
    ]
    if shown:
        ranked = sensitivity[shown[0]]["ranking"]

        def cell(controller, factor):
            entry = sensitivity[controller]["factors"][factor]
            return (
                f"{entry['standardized_coefficient']:+.2f} ({entry['spearman']:+.2f}) / "
                f"{entry['value_spearman']:+.2f}"
            )

        lines += [
            "Which factor matters (averaging map). The controller's model is the nominal "
            "plant's, so the error grows with a plant's distance from it either way: a "
            "regression of the error on every factor's distance from the nominal, "
            "|u - u_nominal| (u the factor in [0, 1)), standardised coefficients, with the "
            "distance's Spearman rank correlation in brackets; after the slash the Spearman "
            "correlation of the factor's own value (which way hurts more); R^2 is what the "
            "regression explains. Errors are in % of the references' amplitudes (1 N m, "
            "0.5 N m/rad), so a model that is 1 % off in the stiffness level, 0.05 N m/rad of "
            "5, costs 10 % of the amplitude.",
            "",
            table(
                ("factor", *(f"{name}: distance (Spearman) / value's Spearman" for name in shown)),
                [(factor, *(cell(name, factor) for name in shown)) for factor in ranked]
                + [("R^2", *(f"{sensitivity[name]['r_squared']:.2f}" for name in shown))],
            ),
            "",
        ]
    return lines


def pwm_section(out: Path, results: dict) -> list:
    rows = results["pwm_sweep"]
    png = save(figure_pwm_sweep(rows), out / "pwm_sweep.png")
    return [
        "## 10. PWM frequency, valve switchings and air",
        "",
        "The paper says its 400 Hz PWM bounds the tracking error and that a faster PWM shortens "
        "the valves' life. The same PWM frequency on the plant's valves and in the "
        "controller's compensation, the physical plant, the identified controller, the Fig. 7 "
        "profile:",
        "",
        f"![pwm]({png})",
        "",
        table(
            ("law", "map", "PWM", "torque / stiffness error", "switchings/s", "air NL/min"),
            [
                (
                    row["law"],
                    row["duty_map"],
                    f"{row['pwm_frequency_hz']:g} Hz",
                    _pair(row),
                    f"{row['valve_switchings_per_s']:.0f}",
                    f"{row['air_normal_litres_per_min']:.2f}",
                )
                for row in rows
            ],
        ),
        "",
    ]


def _metric_text(metrics: dict) -> str:
    parts = []
    for key, value in metrics.items():
        if isinstance(value, float):
            parts.append(f"{key} {value:.4g}")
    return ", ".join(parts)


def responses_section(out: Path, results: dict, data: dict) -> list:
    lines = [
        "## 11. Responses",
        "",
        "Sliding mode as tuned. Torque step 6.8 -> 7.8 N m (S_d 5 held) and stiffness step "
        "5 -> 7 N m/rad (T_d 6.8 held) at 1.5 s: 10-90 % rise, overshoot and 5 % settling of the "
        "true value, averaged over two PWM periods (the valves' ripple is no part of the step "
        "response). An external 1 N m torque step: the rig stands in for the load (its 20 N "
        "m/rad spring and 0.5 N m s/rad damper about its rest angle) and its anchor steps by "
        "0.05 rad; in torque mode the muscles' torque should not move, in impedance mode (S_d 10 "
        "N m/rad about 0) the joint should settle where the springs balance. A larger motion: "
        "the Fig. 7 profile against a 2 N m/rad spring and a constant 6.8 N m load, which swings "
        "the joint by about +-0.3 rad.",
        "",
    ]
    for plant, series in data.items():
        png = save(
            figure_step_responses(series, title=f"Responses, {plant} plant"),
            out / f"responses_{plant}.png",
        )
        lines += [f"![responses {plant}]({png})", ""]
    lines += [
        table(
            ("plant", "case", "measured"),
            [
                (plant, item["name"], _metric_text(item))
                for plant, items in results["responses"].items()
                for item in items
            ],
        ),
        "",
    ]
    return lines


def bode_section(out: Path, results: dict) -> list:
    bode = results["bode"]
    lines = [
        "## 12. Bandwidth",
        "",
        "Torque 6.8 +- 1 N m (S_d 5 held, joint free) and muscle 1's force 440 +- 50 N (joint "
        "locked), one run per frequency, gain and phase of the true response at the reference "
        "frequency; the -3 dB point is the first frequency where the gain falls below 1/sqrt(2) "
        "(log interpolation; '-' where it is not reached).",
        "",
    ]
    for plant, corners in bode["minus_3db_hz"].items():
        rows = [row for row in bode["rows"] if row["plant"] == plant]
        png = save(
            figure_frequency_response(
                rows, {tuple(key.split(" / ", 1)): value for key, value in corners.items()}
            ),
            out / f"bode_{plant}.png",
        )
        lines += [f"![bode {plant}]({png})", ""]
    lines += [
        table(
            ("plant", "loop / law", "-3 dB"),
            [
                (plant, key, "-" if not math.isfinite(value) else f"{value:.1f} Hz")
                for plant, corners in bode["minus_3db_hz"].items()
                for key, value in corners.items()
            ],
        ),
        "",
    ]
    return lines


def conclusions_section(results: dict) -> list:
    return [
        "## Conclusions",
        "",
        "Each conclusion, decided by the numbers beside it (experiments/conclusions.py); "
        "'not supported' means these data do not support it.",
        "",
        table(
            ("conclusion", "verdict", "evidence"),
            [
                (
                    item["statement"],
                    "supported" if item["supported"] else "**not supported**",
                    item["evidence"],
                )
                for item in results["conclusions"]
            ],
        ),
        "",
    ]


def claims_sections(out: Path, results: dict, figures_data: dict, geometry, model: dict) -> list:
    """Return sections 6-12 and the conclusions, drawing their figures into ``out``."""
    return [
        *projection_section(out, results, figures_data["projection"], geometry, model),
        *laws_section(results),
        *stiffness_section(out, results),
        *robustness_section(out, results),
        *pwm_section(out, results),
        *responses_section(out, results, figures_data["responses"]),
        *bode_section(out, results),
        *conclusions_section(results),
    ]
