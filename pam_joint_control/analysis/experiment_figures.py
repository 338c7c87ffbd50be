"""Figures of the experiments: rig stiffness, bandwidth, robustness, PWM sweep, steps, projection.

Each function takes the experiment's rows (plain dicts; keys it does not use are ignored) and
returns a Figure; the caller saves it. Agg backend, as report_figures.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from matplotlib import cbook  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from pam_joint_control.analysis.feasibility import pair_region_corners  # noqa: E402
from pam_joint_control.analysis.report_figures import DPI  # noqa: E402

PAPER_PWM_FREQUENCY_HZ = 400.0  # the valves' PWM frequency in the paper
MODE_STYLES = {"impedance": "-", "torque": "--"}  # other modes: dash-dot


def _in_order(rows: list, key: str) -> list:
    """Return the distinct values of ``key`` in ``rows``, in order of appearance."""
    return list(dict.fromkeys(row[key] for row in rows))


def _sorted_by(rows: list, key: str) -> list:
    return sorted(rows, key=lambda row: row[key])


def _column(rows: list, key: str) -> np.ndarray:
    return np.array([row[key] for row in rows], dtype=float)


def figure_dynamic_stiffness(rows: list):
    """Draw the joint's dynamic stiffness |K| and its phase against frequency, per plant.

    ``rows``: dicts with plant, mode ("torque" / "impedance"), commanded_stiffness_nm_per_rad,
    frequency_hz, stiffness_magnitude_nm_per_rad, stiffness_phase_deg and
    closed_valve_stiffness_nm_per_rad. One column per plant; a line per (mode, S_d), one colour per
    S_d, solid for impedance, dashed for torque mode; S_d as a dotted line and the mean stiffness
    with the valves closed as a marker at the right edge.
    """
    plants = _in_order(rows, "plant")
    stiffnesses = sorted(dict.fromkeys(row["commanded_stiffness_nm_per_rad"] for row in rows))
    colors = {s: f"C{i % 10}" for i, s in enumerate(stiffnesses)}
    modes = _in_order(rows, "mode")
    figure, axes = plt.subplots(
        2,
        len(plants),
        figsize=(5.5 * len(plants), 7.5),
        dpi=DPI,
        sharex="col",
        squeeze=False,
    )
    figure.suptitle(
        "Joint stiffness measured on the test rig (angle imposed, torque from the load cells)",
        fontsize=10,
    )
    for column, plant in enumerate(plants):
        magnitude, phase = axes[0, column], axes[1, column]
        mine = [row for row in rows if row["plant"] == plant]
        right_edge = max(row["frequency_hz"] for row in mine)
        closed_labelled = False
        for stiffness in stiffnesses:
            color = colors[stiffness]
            at_stiffness = [
                row for row in mine if row["commanded_stiffness_nm_per_rad"] == stiffness
            ]
            if not at_stiffness:
                continue
            for mode in modes:
                line = _sorted_by(
                    [row for row in at_stiffness if row["mode"] == mode], "frequency_hz"
                )
                if not line:
                    continue
                style = MODE_STYLES.get(mode, "-.")
                label = f"{mode}, S_d {stiffness:g} N m/rad"
                frequencies = _column(line, "frequency_hz")
                magnitude.plot(
                    frequencies,
                    _column(line, "stiffness_magnitude_nm_per_rad"),
                    style,
                    marker="o",
                    ms=3,
                    color=color,
                    label=label,
                )
                phase.plot(
                    frequencies,
                    _column(line, "stiffness_phase_deg"),
                    style,
                    marker="o",
                    ms=3,
                    color=color,
                    label=label,
                )
            magnitude.axhline(stiffness, ls=":", lw=0.8, color=color)
            closed = _column(at_stiffness, "closed_valve_stiffness_nm_per_rad")
            closed = closed[np.isfinite(closed)]
            if closed.size:
                magnitude.plot(
                    [right_edge],
                    [closed.mean()],
                    marker="<",
                    ms=8,
                    ls="none",
                    color=color,
                    markeredgecolor="k",
                    label=None if closed_labelled else "valves closed",
                )
                closed_labelled = True
        magnitude.set_xscale("log")
        magnitude.set_yscale("log")
        magnitude.set_title(f"plant: {plant}", fontsize=9)
        magnitude.set_ylabel("|K| [N m/rad]")
        phase.set_xscale("log")
        phase.set_ylabel("phase of K [deg]")
        phase.set_xlabel("frequency of the imposed angle [Hz]")
        for axis in (magnitude, phase):
            axis.grid(alpha=0.3, which="both")
        magnitude.legend(fontsize=7)
    figure.tight_layout()
    return figure


def figure_frequency_response(rows: list, minus_3db_hz: dict):
    """Draw the closed-loop Bode plot of each loop, one line per law.

    ``rows``: dicts with loop ("torque" / "force"), law, frequency_hz, gain (magnitude, not dB) and
    phase_deg. ``minus_3db_hz``: {(loop, law): -3 dB frequency [Hz], NaN when not reached}; each
    finite one is marked by a vertical tick on the -3 dB line and given in the legend.
    """
    loops = _in_order(rows, "loop")
    laws = _in_order(rows, "law")
    colors = {law: f"C{i % 10}" for i, law in enumerate(laws)}
    figure, axes = plt.subplots(
        2, len(loops), figsize=(5.5 * len(loops), 7.0), dpi=DPI, sharex="col", squeeze=False
    )
    figure.suptitle("Closed-loop frequency response of the torque and force loops", fontsize=10)
    for column, loop in enumerate(loops):
        magnitude, phase = axes[0, column], axes[1, column]
        magnitude.axhline(-3.0, ls=":", lw=0.8, color="0.4", label="-3 dB")
        for law in laws:
            line = _sorted_by(
                [row for row in rows if row["loop"] == loop and row["law"] == law], "frequency_hz"
            )
            if not line:
                continue
            color = colors[law]
            corner = float(minus_3db_hz.get((loop, law), math.nan))
            finite = math.isfinite(corner)
            label = f"{law}: -3 dB at {corner:.3g} Hz" if finite else f"{law}: -3 dB not reached"
            frequencies = _column(line, "frequency_hz")
            magnitude.plot(
                frequencies,
                20.0 * np.log10(_column(line, "gain")),
                "o-",
                ms=3,
                color=color,
                label=label,
            )
            phase.plot(frequencies, _column(line, "phase_deg"), "o-", ms=3, color=color, label=law)
            if finite:
                magnitude.plot([corner], [-3.0], marker="|", ms=14, mew=2, ls="none", color=color)
        magnitude.set_xscale("log")
        magnitude.set_title(f"{loop} loop", fontsize=9)
        magnitude.set_ylabel("|G| [dB]")
        phase.set_xscale("log")
        phase.set_ylabel("phase [deg]")
        phase.set_xlabel("frequency [Hz]")
        for axis in (magnitude, phase):
            axis.grid(alpha=0.3, which="both")
        magnitude.legend(fontsize=7)
    figure.tight_layout()
    return figure


def _plant_count_text(counts) -> str:
    counts = sorted(set(counts))
    if not counts:
        return "no plants"
    if len(counts) == 1:
        return f"{counts[0]} plant{'s' if counts[0] != 1 else ''}"
    return f"{counts[0]}-{counts[-1]} plants"


def figure_robustness(rows: list):
    """Draw box plots of the torque and stiffness errors over sampled plants.

    ``rows``: dicts with controller, duty_map, torque_rms_error_pct and stiffness_rms_error_pct,
    one per plant. A box per (controller, map), grouped by controller, one colour per map; whiskers
    exactly at the 5th and 95th percentiles, every plant as a lightly jittered point; log y.
    """
    controllers = _in_order(rows, "controller")
    maps = _in_order(rows, "duty_map")
    colors = {duty_map: f"C{i % 10}" for i, duty_map in enumerate(maps)}
    groups = {
        (controller, duty_map): [
            row for row in rows if row["controller"] == controller and row["duty_map"] == duty_map
        ]
        for controller in controllers
        for duty_map in maps
    }
    groups = {key: mine for key, mine in groups.items() if mine}
    figure, axes = plt.subplots(
        1, 2, figsize=(max(8.0, 1.2 * len(groups) + 4.0), 5.0), dpi=DPI, squeeze=False
    )
    figure.suptitle(
        "Tracking error over sampled plants "
        f"({_plant_count_text(len(mine) for mine in groups.values())} per controller and map)",
        fontsize=10,
    )
    rng = np.random.default_rng(0)  # the jitter only; fixed so that a figure is reproducible
    width = 0.7
    for axis, key, label in (
        (axes[0, 0], "torque_rms_error_pct", "torque RMS error [%]"),
        (axes[0, 1], "stiffness_rms_error_pct", "stiffness RMS error [%]"),
    ):
        centres = {}
        for c, controller in enumerate(controllers):
            positions = []
            for m, duty_map in enumerate(maps):
                mine = groups.get((controller, duty_map))
                if not mine:
                    continue
                values = _column(mine, key)
                values = values[np.isfinite(values)]
                if not values.size:
                    continue
                position = c * (len(maps) + 1) + m
                positions.append(position)
                color = colors[duty_map]
                stats = cbook.boxplot_stats(values)[0]
                stats["whislo"], stats["whishi"] = np.percentile(values, (5.0, 95.0))
                box = axis.bxp(
                    [stats],
                    positions=[position],
                    widths=width,
                    showfliers=False,
                    patch_artist=True,
                    manage_ticks=False,
                )
                for patch in box["boxes"]:
                    patch.set_facecolor(color)
                    patch.set_alpha(0.35)
                for median in box["medians"]:
                    median.set_color("k")
                jitter = rng.uniform(-0.15, 0.15, values.size) * width
                axis.scatter(position + jitter, values, s=6, color=color, alpha=0.6, zorder=3)
            if positions:
                centres[controller] = float(np.mean(positions))
        axis.set_yscale("log")
        axis.set_ylabel(label)
        axis.set_xticks(list(centres.values()), list(centres.keys()), fontsize=8)
        axis.set_xlabel("controller")
        axis.grid(alpha=0.3, which="both", axis="y")
    axes[0, 0].legend(
        handles=[Patch(facecolor=colors[m], alpha=0.35, label=f"map: {m}") for m in maps],
        fontsize=7,
    )
    figure.tight_layout()
    return figure


def figure_pwm_sweep(rows: list, paper_pwm_hz: float = PAPER_PWM_FREQUENCY_HZ):
    """Draw the tracking errors, valve switchings and air consumption against PWM frequency.

    ``rows``: dicts with law, duty_map, pwm_frequency_hz, torque_rms_error_pct,
    stiffness_rms_error_pct, valve_switchings_per_s and air_normal_litres_per_min (NaN where not
    measured). A line per (law, map) in each panel (torque error solid, stiffness error dashed);
    the paper's PWM frequency as a dotted vertical line.
    """
    keys = list(dict.fromkeys((row["law"], row["duty_map"]) for row in rows))
    figure, (error, switching, air) = plt.subplots(3, 1, figsize=(9.0, 9.5), dpi=DPI, sharex=True)
    figure.suptitle(
        "Tracking error, valve switching and air consumption against the valves' PWM frequency",
        fontsize=10,
    )
    any_air = False
    for k, (law, duty_map) in enumerate(keys):
        color = f"C{k % 10}"
        label = f"{law}, {duty_map}"
        line = _sorted_by(
            [row for row in rows if row["law"] == law and row["duty_map"] == duty_map],
            "pwm_frequency_hz",
        )
        frequencies = _column(line, "pwm_frequency_hz")
        error.plot(
            frequencies,
            _column(line, "torque_rms_error_pct"),
            "o-",
            ms=3,
            color=color,
            label=label,
        )
        error.plot(frequencies, _column(line, "stiffness_rms_error_pct"), "s--", ms=3, color=color)
        switching.plot(
            frequencies,
            _column(line, "valve_switchings_per_s"),
            "o-",
            ms=3,
            color=color,
            label=label,
        )
        litres = _column(line, "air_normal_litres_per_min")
        if np.isfinite(litres).any():
            any_air = True
            measured = np.isfinite(litres)
            air.plot(frequencies[measured], litres[measured], "o-", ms=3, color=color, label=label)
    for axis in (error, switching, air):
        axis.axvline(paper_pwm_hz, ls=":", color="0.3", label="paper")
        axis.set_xscale("log")
        axis.grid(alpha=0.3, which="both")
    if not any_air:
        air.text(
            0.5,
            0.5,
            "air consumption not measured",
            transform=air.transAxes,
            ha="center",
            va="center",
            fontsize=8,
        )
    error.set_ylabel("RMS error [%]")
    switching.set_ylabel("valve switchings [1/s]")
    air.set_ylabel("air consumption [NL/min]")
    air.set_xlabel("PWM frequency [Hz]")
    handles, _ = error.get_legend_handles_labels()
    error.legend(
        handles=handles
        + [
            Line2D([], [], ls="-", marker="o", ms=3, color="0.3", label="torque error"),
            Line2D([], [], ls="--", marker="s", ms=3, color="0.3", label="stiffness error"),
        ],
        fontsize=7,
    )
    switching.legend(fontsize=7)
    if any_air:
        air.legend(fontsize=7)
    figure.tight_layout()
    return figure


def _metrics_text(metrics) -> str:
    if hasattr(metrics, "_asdict"):  # step_response.StepResponseMetrics
        metrics = metrics._asdict()
    lines = []
    for key, name, unit in (
        ("rise_time_s", "rise time", "s"),
        ("overshoot_pct", "overshoot", "%"),
        ("settling_time_s", "settling time", "s"),
    ):
        if key not in metrics:
            continue
        value = float(metrics[key])
        lines.append(f"{name} {value:.3g} {unit}" if math.isfinite(value) else f"{name}: none")
    return "\n".join(lines)


def figure_step_responses(series: list, title: str = "Step responses"):
    """Draw one panel per step response: the reference dashed, the response solid.

    ``series``: dicts with name, time_s, reference, response (arrays), unit and optionally
    metrics (rise_time_s, overshoot_pct, settling_time_s; a dict or a StepResponseMetrics),
    shown as a small text box. Up to two columns of panels.
    """
    columns = min(2, max(1, len(series)))
    rows = max(1, math.ceil(len(series) / columns))
    figure, axes = plt.subplots(
        rows, columns, figsize=(5.5 * columns, 3.2 * rows + 0.6), dpi=DPI, squeeze=False
    )
    figure.suptitle(title, fontsize=10)
    flat = list(axes.flat)
    for axis, one in zip(flat, series):
        axis.plot(one["time_s"], one["reference"], "--", color="0.3", label="reference")
        axis.plot(one["time_s"], one["response"], "-", color="C0", label="response")
        axis.set_title(one["name"], fontsize=9)
        axis.set_xlabel("time [s]")
        axis.set_ylabel(f"{one['name']} [{one['unit']}]")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7, loc="upper left")
        text = _metrics_text(one["metrics"]) if one.get("metrics") is not None else ""
        if text:
            axis.text(
                0.98,
                0.04,
                text,
                transform=axis.transAxes,
                ha="right",
                va="bottom",
                fontsize=7,
                bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.8},
            )
    for axis in flat[len(series) :]:
        figure.delaxes(axis)
    figure.tight_layout()
    return figure


def figure_projection(geometry, supply_pa: float, angle_rad, torque_ref, stiffness_ref, projected):
    """Draw a (T, S) reference profile on the pair's feasible region, projected samples in red.

    The region (pressure box 0 <= P1, P2 <= Ps through eq 9, feasibility.pair_region_corners) is
    drawn at the profile's median angle, with the outlines at its smallest and largest angles when
    these differ. ``projected``: per sample, whether the allocator had to project it.
    """
    angles = np.asarray(angle_rad, dtype=float)
    torques = np.asarray(torque_ref, dtype=float)
    stiffnesses = np.asarray(stiffness_ref, dtype=float)
    clipped = np.asarray(projected, dtype=bool)
    if not (angles.shape == torques.shape == stiffnesses.shape == clipped.shape):
        raise ValueError("angle, torque, stiffness and projected must have one shape")
    figure, axis = plt.subplots(1, 1, figsize=(7.5, 6.0), dpi=DPI)
    count = int(clipped.sum())
    figure.suptitle(
        f"Reference on the feasibility map: {count} of {clipped.size} samples projected "
        f"(Ps {supply_pa / 1e3:.0f} kPa)",
        fontsize=10,
    )
    median = round(float(np.median(angles)), 9) + 0.0  # + 0.0: no "-0.00 rad" in the legend
    corners = pair_region_corners(median, supply_pa, geometry)
    closed = np.vstack([corners, corners[:1]])
    axis.fill(closed[:, 0], closed[:, 1], color="C0", alpha=0.15)
    axis.plot(
        closed[:, 0], closed[:, 1], color="C0", lw=1.2, label=f"pair at {median:+.2f} rad (median)"
    )
    low, high = float(angles.min()), float(angles.max())
    if high - low > 1e-9:
        for angle, style in ((low, "--"), (high, ":")):
            corners = pair_region_corners(angle, supply_pa, geometry)
            closed = np.vstack([corners, corners[:1]])
            axis.plot(
                closed[:, 0],
                closed[:, 1],
                style,
                color="C0",
                lw=0.8,
                label=f"pair at {angle:+.2f} rad",
            )
    axis.scatter(
        torques[~clipped],
        stiffnesses[~clipped],
        s=6,
        color="C2",
        label=f"feasible ({clipped.size - count})",
    )
    axis.scatter(
        torques[clipped], stiffnesses[clipped], s=8, color="red", label=f"projected ({count})"
    )
    axis.set_xlabel("joint torque [N m]")
    axis.set_ylabel("joint stiffness [N m/rad]")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)
    figure.tight_layout()
    return figure
