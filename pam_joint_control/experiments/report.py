"""REPORT.md of ``make reproduce``: the figures and tables of results.json, in Markdown."""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

from pam_joint_control.analysis.report_figures import figure_bode, figure_feasibility
from pam_joint_control.experiments.report_claims import claims_sections
from pam_joint_control.experiments.report_markdown import pct as _pct
from pam_joint_control.experiments.report_markdown import save as _save
from pam_joint_control.experiments.report_markdown import table as _table


def _physical_section(physical: dict, fig7: dict, fig6: dict) -> list:
    """Return the report's lines on the physical plant, beside the ideal plant's runs."""
    alone = physical["torque_stiffness_without_friction"]
    p7, p6 = physical["torque_stiffness"], physical.get("force_tracking")
    rows = [
        ("Fig. 7 torque RMS error", "torque_rms_error_pct"),
        (
            "Fig. 7 stiffness RMS error, at fixed pressures (eq 6 of the plant's own muscles)",
            "stiffness_rms_error_pct",
        ),
        (
            "Fig. 7 stiffness RMS error, the plant's closed-valve stiffness",
            "stiffness_rms_error_pct_closed_valves",
        ),
    ]
    table = [(label, _pct(fig7[key]), _pct(p7[key])) for label, key in rows]
    table.append(
        (
            "air spring's share of the closed-valve stiffness",
            f"{fig7['stiffness_air_spring_share']:.3f}",
            f"{p7['stiffness_air_spring_share']:.3f}",
        )
    )
    table.append(
        (
            "Fig. 6 force RMS error",
            _pct(fig6["force_1_rms_error_pct"]),
            _pct(p6["force_1_rms_error_pct"]) if p6 else "- (not run in this plan)",
        )
    )
    response = physical["response"]
    return [
        "## 5. The physical plant",
        "",
        "The sections above run the ideal plant, the controller's own eq 4. Here the simulator "
        "is the physical plant (ISO 6358 valves, polytropic air in a volume that moves with the "
        "joint, end-corrected muscles with braid friction; docs/design.md 2.7), and the "
        "controller runs on parameters identified from it, not on its true values: a static "
        f"calibration (joint locked at {len(physical['calibration_angles_rad'])} angles, slow "
        f"pressure ramps, {physical['calibration_samples']} samples, through the graph, fitted "
        "from the bags by the same code as `pam_joint_inspect calibrate`) and Fig. 5's "
        "identification on the physical plant "
        f"(pressure tau {response['pressure_time_constant_s'] * 1e3:.1f} ms, delay "
        f"{response['pressure_delay_s'] * 1e3:.2f} ms from the bag).",
        "",
        _table(
            ("parameter", "identified", "plant's equivalent", "error"),
            [
                (
                    row["parameter"],
                    f"{row['identified']:.5g}",
                    f"{row['plant']:.5g}",
                    "-" if row["error_pct"] != row["error_pct"] else _pct(row["error_pct"]),
                )
                for row in physical["identified"]
            ],
        ),
        "",
        "The plant's equivalent of b, n and L0 is eq 1 fitted to its end correction exactly "
        "(b/k, n/k, L0 - (k - 1) l0 / k); its tau has no single value (the fill and vent rates "
        "vary with pressure and length).",
        "",
        _table(("metric", "ideal plant, nominal model", "physical plant, identified"), table),
        "",
        "What limits the physical plant's tracking: the same Fig. 7 run in the batch loop with "
        f"the braid friction off gives torque {_pct(alone['torque_rms_error_pct'])} and "
        f"stiffness {_pct(alone['stiffness_rms_error_pct'])} (eq 6): the friction loop, which "
        "the controller does not model, is most of the error. The closed-valve stiffness is "
        "several times what eq 6 commands: the air spring that eq 3 and 6 leave out.",
        "",
    ]


def write_report(
    out: Path, results: dict, identified, profile: dict, geometry, model: dict, figures_data: dict
) -> Path:
    """Draw the report's own figures into ``out`` and write ``out/REPORT.md``; return its path."""
    feasibility_png = _save(
        figure_feasibility(
            geometry, model["supply_pressure_pa"], np.linspace(-0.6, 0.6, 121), profile
        ),
        out / "feasibility.png",
    )
    ident = results["identification"]
    bode_png = _save(
        figure_bode(
            identified,
            f"Identification of muscle 1 (Fig. 5): open-loop stepped-sine u = "
            f"{ident['excitation_offset']:g} +- {ident['excitation_amplitude']:g}, joint locked "
            "at 0 rad, from the bag",
        ),
        out / "identification_bode.png",
    )
    fig7, fig6 = results["torque_stiffness"], results["force_tracking"]
    feasible = results["feasibility"]
    plant, reference = results["plant"], results["reference"]
    lines = [
        "# pam_joint: the paper's experiments, reproduced",
        "",
        "Generated by `make reproduce` (`python -m pam_joint_control.experiments.reproduce`, "
        f"plan: {results['plan']}) in {results['total_wall_s']:.0f} s on {platform.node()} "
        f"({platform.machine()}, Python {platform.python_version()}). Every number below is in "
        "`results.json`. Tracking errors are RMS over whole PWM periods after "
        f"{results['settle_s']:g} s of settling, from the simulator's true state, in % of the "
        "reference's amplitude. Plant (config/pam_joint.yaml): PWM "
        f"{plant['plant_pwm_frequency_hz']:g} Hz, valve delays "
        f"{plant['plant_valve_open_delay_s'] * 1e3:g}/{plant['plant_valve_close_delay_s'] * 1e3:g}"
        " ms (open/close), tau "
        f"{plant['plant_fill_time_constant_s']:g}/{plant['plant_vent_time_constant_s']:g} s "
        f"(fill/vent), sensor noise {'on' if plant['sensor_noise'] else 'off'}.",
        "",
        "## 1. Feasibility map (Fig. 1)",
        "",
        f"![feasibility]({feasibility_png})",
        "",
        "Top: the torque and stiffness one muscle gives alone, against joint angle, at 25-100 % "
        "of the supply (eq 1, 3, 5, 6). Bottom left: the pair's torque range against angle with "
        "the Fig. 7 run's torque at the angles the joint went through; bottom right: the pair's "
        "(torque, stiffness) set at three angles, the image of the pressure box under eq 9, with "
        "the Fig. 7 reference on it. The same functions as the allocator's; the check runs the "
        "allocator itself on every sample of the Fig. 7 run:",
        "",
        _table(
            (
                "samples",
                "projected by the allocator",
                "closest pressure to 0 or Ps",
                "joint angle range",
            ),
            [
                (
                    feasible["samples"],
                    feasible["projected_samples"],
                    f"{feasible['min_pressure_margin_kpa']:.1f} kPa",
                    f"{feasible['angle_range_rad'][0]:+.3f} to "
                    f"{feasible['angle_range_rad'][1]:+.3f} rad",
                )
            ],
        ),
        "",
        "## 2. Identification (Fig. 5)",
        "",
        f"![bode]({bode_png})",
        "",
        "The node graph in the `fig5_identification` scenario: the reference generator (mode "
        f"`open_loop`) drives muscle 1 with a stepped sine u = {ident['excitation_offset']:g} +- "
        f"{ident['excitation_amplitude']:g} (eq 12's input) at {len(ident['frequencies_hz'])} "
        "log-spaced frequencies "
        f"{min(ident['frequencies_hz']):g}-{max(ident['frequencies_hz']):g} Hz, through the "
        "controller node's averaging duty map and dead-time compensation (`control_law: "
        "open_loop`). Open loop means no pressure or force setpoint: the map itself uses the "
        "measured pressure to realise eq 12. Recorded, then `pam_joint_inspect identify BAG` "
        "fits K exp(-theta s)/(tau s + 1) to the measured pressure and force from the bag alone "
        "(closed-form start, then Gauss-Newton on all three together).",
        "",
        "The fitted delay is what the loop sees. Part of it is the loop's own: a command waits "
        "for the next PWM period start and acts through the pulse's closing edge. The same drive "
        "in the batch loop with delay-free valves measures that share; the valve delay is the "
        "difference, compared with the delay the configuration gives a duty change (closing "
        f"delay + the compensation's lengthening = {ident['configured_valve_delay_s'] * 1e3:.3f} "
        "ms). The batch run of the nominal drive gives "
        f"{'exactly the same fit as' if ident['batch_equals_graph'] else 'a different fit from'} "
        "the graph.",
        "",
        _table(
            (
                "output",
                "gain K",
                "tau fitted",
                "tau configured",
                "error",
                "delay fitted",
                "loop's share",
                "valve delay",
                "configured",
                "error",
                "fit RMS error",
            ),
            [
                (
                    name,
                    f"{ident[f'{name}_gain']:.4g} {unit}",
                    f"{ident[f'{name}_time_constant_s'] * 1e3:.2f} ms",
                    f"{ident['configured_time_constant_s'] * 1e3:.2f} ms",
                    _pct(ident[f"{name}_time_constant_error_pct"]),
                    f"{ident[f'{name}_delay_s'] * 1e3:.3f} ms",
                    f"{ident[f'{name}_loop_delay_s'] * 1e3:.3f} ms",
                    f"{ident[f'{name}_valve_delay_s'] * 1e3:.3f} ms",
                    f"{ident['configured_valve_delay_s'] * 1e3:.3f} ms",
                    _pct(ident[f"{name}_valve_delay_error_pct"]),
                    _pct(100 * ident[f"{name}_fit_rms_relative_error"]),
                )
                for name, unit in (("pressure", "Pa"), ("force", "N"))
            ],
        ),
        "",
        "Limits: the loop's share grows with the excitation amplitude (a larger duty moves the "
        "closing edge further into the period) and with the PWM period, so measure it with the "
        "same drive; and the identification is only as good as the duty map's realisation of eq "
        "12, which needs the compensation to match the valves: with compensation off, or with "
        "valves much slower than the controller believes (3 ms against 0.45 ms), the identified "
        "tau is not the plant's.",
        "",
        "## 3. Force tracking (Fig. 6)",
        "",
        f"Muscle 1, joint locked, {reference['force_1_offset']:g} +- "
        f"{reference['force_1_amplitude']:g} N at {reference['force_1_frequency_hz']:g} Hz, the "
        f"node graph recorded ({fig6['duration_s']:.0f} s simulated): force RMS error "
        f"**{fig6['force_1_rms_error_n']:.3f} N** ({_pct(fig6['force_1_rms_error_pct'])} of "
        f"{reference['force_1_amplitude']:g} N); from the load cell "
        f"{fig6['force_1_rms_error_n_measured']:.3f} N.",
        "",
        "![forces](fig6_force/forces.png)",
        "",
        "![duties](fig6_force/valve_duties.png)",
        "",
        "## 4. Torque and stiffness tracking (Fig. 7)",
        "",
        f"The `make demo` run ({fig7['duration_s']:.0f} s simulated, joint free against the "
        f"spring load): torque **{_pct(fig7['torque_rms_error_pct'])}**, stiffness "
        f"**{_pct(fig7['stiffness_rms_error_pct'])}** (measured: "
        f"{_pct(fig7['torque_rms_error_pct_measured'])}, "
        f"{_pct(fig7['stiffness_rms_error_pct_measured'])}); max pressure "
        f"{fig7['max_pressure_kpa']:.1f} kPa, {fig7['valves_both_open_steps']} steps with both "
        "valves of a muscle open.",
        "",
        "![torque and stiffness](fig7_torque_stiffness/torque_stiffness.png)",
        "",
        *_physical_section(results["physical"], fig7, fig6),
        *claims_sections(out, results, figures_data, geometry, model),
        "## Timings",
        "",
        _table(
            ("step", "wall time"),
            [(name, f"{seconds:.1f} s") for name, seconds in results["timings_s"].items()],
        ),
        "",
    ]
    path = out / "REPORT.md"
    path.write_text("\n".join(lines))
    return path
