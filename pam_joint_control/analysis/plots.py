"""Figures of a recorded run (matplotlib, Agg backend: no display needed).

Each ``figure_*`` returns a Figure drawn from RunSignals, so a caller (or a
test) can inspect the plotted data before ``write_figures`` saves PNGs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from pam_joint_control.analysis.run_metrics import SETTLE_S, RunSignals  # noqa: E402

FIGURE_SIZE_IN = (10.0, 7.0)
DPI = 100


def _title(run: RunSignals, what: str) -> str:
    d = run.description
    return (
        f"{what}: {d.get('scenario', '?')}, duty map {d.get('duty_map', '?')}, "
        f"{d.get('clock_mode', '?')}, "
        f"Ps {d['model']['supply_pressure_pa'] / 1e3:.0f} kPa, "
        f"L0 {d['model']['working_length_m']:.3f} m"
    )


def _new(rows: int, run: RunSignals, what: str):
    figure, axes = plt.subplots(
        rows, 1, figsize=FIGURE_SIZE_IN, dpi=DPI, sharex=True, squeeze=False
    )
    figure.suptitle(_title(run, what), fontsize=10)
    axes = axes[:, 0]
    axes[-1].set_xlabel("time [s]")
    return figure, axes


def _focus_after_settling(axis, time_s, *series) -> None:
    """Shade the settling time and scale the axis to the settled part.

    The start-up transient is far larger.
    """
    _focus_lines_after_settling(axis, [(time_s, values) for values in series])


def _focus_lines_after_settling(axis, lines) -> None:
    """Do _focus_after_settling for lines of (time_s, values) that need not share their time axis.

    Runs on the wall clock have as many samples as their simulator took.
    """
    lines = [(t, v) for t, v in lines if len(t)]
    if not lines:
        return
    start = min(float(np.asarray(t)[0]) for t, _ in lines)
    axis.axvspan(
        start, SETTLE_S, color="0.93", zorder=0, label=f"settling ({SETTLE_S:g} s, not scored)"
    )
    settled = [np.asarray(v)[np.asarray(t) >= SETTLE_S] for t, v in lines]
    if any(part.size for part in settled):
        values = np.concatenate(settled)
        low, high = float(values.min()), float(values.max())
        margin = 0.1 * (high - low) or 1e-3
        axis.set_ylim(low - margin, high + margin)


def figure_torque_stiffness(run: RunSignals):
    """As the paper's Fig. 7: torque and stiffness, reference vs true vs measured, errors below."""
    s, t = run.signals, run.time_s
    figure, axes = _new(4, run, "Torque and stiffness")
    for row, (name, unit, label) in enumerate(
        (("torque", "nm", "torque [N m]"), ("stiffness", "nm_per_rad", "stiffness [N m/rad]"))
    ):
        reference, true, measured = (
            s[f"{name}_ref"],
            s[f"true_{name}_{unit}"],
            s[f"measured_{name}_{unit}"],
        )
        axes[row].plot(t, measured, color="0.7", lw=0.6, label="measured (sensors)")
        axes[row].plot(t, reference, "k--", lw=1.0, label="reference")
        axes[row].plot(t, true, "C0", lw=1.0, label="true (plant)")
        axes[row].set_ylabel(label)
        axes[row].legend(loc="upper right", fontsize=8)
        axes[row + 2].plot(
            t, measured - reference, color="0.7", lw=0.6, label="measured - reference"
        )
        axes[row + 2].plot(t, true - reference, "C3", lw=1.0, label="true - reference")
        _focus_after_settling(axes[row + 2], t, measured - reference, true - reference)
        axes[row + 2].set_ylabel(f"{name} error [{label.split('[')[1]}")
        axes[row + 2].legend(loc="upper right", fontsize=8)
    return figure


def _per_muscle(run: RunSignals, what: str, quantity: str, unit: str, scale: float, sensor: str):
    """One panel per muscle: sensor (grey), allocator target (dashed), plant truth (blue)."""
    s, t = run.signals, run.time_s
    figure, axes = _new(2, run, what)
    signal_unit = "pa" if quantity == "pressure" else "n"
    for i, axis in zip((1, 2), axes):
        axis.plot(
            t,
            s[f"measured_{quantity}_{i}_{signal_unit}"] / scale,
            color="0.7",
            lw=0.6,
            label=sensor,
        )
        axis.plot(
            t, s[f"target_{quantity}_{i}"] / scale, "k--", lw=1.0, label="target (allocator)"
        )
        axis.plot(
            t, s[f"true_{quantity}_{i}_{signal_unit}"] / scale, "C0", lw=1.0, label="true (plant)"
        )
        axis.set_ylabel(f"muscle {i} {quantity} [{unit}]")
        axis.legend(loc="upper right", fontsize=8)
    return figure


def figure_forces(run: RunSignals):
    """As the paper's Fig. 6: each muscle's force, target vs true vs load cell."""
    return _per_muscle(run, "Muscle forces", "force", "N", 1.0, "load cell")


def figure_pressures(run: RunSignals):
    return _per_muscle(run, "Muscle pressures", "pressure", "kPa", 1e3, "pressure sensor")


def figure_duties(run: RunSignals):
    """Commanded duty cycle of both valves of each muscle (as Fig. 6 c, d)."""
    s, t = run.signals, run.time_s
    figure, axes = _new(2, run, "Valve duty cycles")
    for i, axis in zip((1, 2), axes):
        axis.plot(t, s[f"inlet_duty_{i}"], "C2", lw=0.6, label="inlet (pressurize)")
        axis.plot(t, -s[f"exhaust_duty_{i}"], "C1", lw=0.6, label="exhaust (vent), drawn negative")
        axis.set_ylabel(f"muscle {i} duty [-]")
        axis.set_ylim(-1.05, 1.05)
        axis.legend(loc="upper right", fontsize=8)
    return figure


def figure_angle(run: RunSignals):
    s, t = run.signals, run.time_s
    figure, axes = _new(1, run, "Joint angle")
    axes[0].plot(t, s["measured_angle_rad"], color="0.7", lw=0.8, label="encoder")
    axes[0].plot(t, s["true_angle_rad"], "C0", lw=1.0, label="true")
    axes[0].set_ylabel("joint angle [rad]")
    axes[0].legend(loc="upper right", fontsize=8)
    return figure


def run_figures(run: RunSignals) -> dict:
    """File stem -> figure, for what this run has."""
    figures = {}
    if run.joint_mode:
        figures["torque_stiffness"] = figure_torque_stiffness
    figures.update(
        {
            "forces": figure_forces,
            "pressures": figure_pressures,
            "valve_duties": figure_duties,
            "joint_angle": figure_angle,
        }
    )
    return figures


def write_figures(run: RunSignals, out_dir, progress=None) -> list:
    """Draw and save every figure of the run as ``<out_dir>/<name>.png``; return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, draw in run_figures(run).items():
        figure = draw(run)
        path = out_dir / f"{name}.png"
        figure.savefig(path, dpi=DPI)
        plt.close(figure)
        paths.append(path)
        if progress is not None:
            progress.update(1)
    return paths


def figure_comparison(runs: dict):
    """Overlay of several runs: torque and stiffness error (joint runs) or muscle 1 force error."""
    names = list(runs)
    first = runs[names[0]]
    joint = all(run.joint_mode for run in runs.values())
    figure, axes = _new(2 if joint else 1, first, "Comparison of " + " vs ".join(names))
    for order, (name, run) in enumerate(runs.items()):  # the first run listed is drawn on top
        s, t = run.signals, run.time_s
        style = {"lw": 0.8, "label": name, "zorder": len(runs) - order}
        if joint:
            axes[0].plot(t, s["true_torque_nm"] - s["torque_ref"], **style)
            axes[1].plot(t, s["true_stiffness_nm_per_rad"] - s["stiffness_ref"], **style)
        else:
            reference = s.get("force_1_ref", s["target_force_1"])
            axes[0].plot(t, s["true_force_1_n"] - reference, **style)
    for axis in axes:
        _focus_lines_after_settling(
            axis, [(line.get_xdata(), line.get_ydata()) for line in axis.get_lines()]
        )
    if joint:
        axes[0].set_ylabel("torque error [N m]")
        axes[1].set_ylabel("stiffness error [N m/rad]")
    else:
        axes[0].set_ylabel("muscle 1 force error [N]")
    for axis in axes:
        axis.legend(loc="upper right", fontsize=8)
    return figure
