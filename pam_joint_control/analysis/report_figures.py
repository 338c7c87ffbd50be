"""Figures of the reproduction report that are not a single run's.

Feasibility map (Fig. 1), Bode plot of the identification (Fig. 5), closed-loop bandwidth. Agg
backend; each function returns a Figure.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from pam_joint_control.analysis.feasibility import (
    joint_range,
    muscle_torque_and_stiffness,
    pair_region_corners,
)  # noqa: E402
from pam_joint_control.analysis.identification import Identification  # noqa: E402

DPI = 100


def figure_feasibility(
    geometry, supply_pa: float, angles_rad, profile: dict, region_angles_rad=(-0.3, 0.0, 0.3)
):
    """Draw Fig. 1: the torque and stiffness each muscle and the pair can apply.

    Each muscle's torque and stiffness against angle and pressure; the pair's (T, S) region at a
    few angles with the Fig. 7 profile (``profile``: torque_nm, stiffness_nm_per_rad, angle_rad
    arrays).
    """
    figure, axes = plt.subplots(2, 2, figsize=(11.0, 8.0), dpi=DPI)
    figure.suptitle(
        f"Feasible torque and stiffness (Fig. 1): Ps {supply_pa / 1e3:.0f} kPa, "
        f"L0 {geometry.working_length_m:.3f} m, r {geometry.pulley_radius_m * 1e3:.0f} mm",
        fontsize=10,
    )
    angles = np.asarray(angles_rad, dtype=float)
    for fraction, shade in ((0.25, "0.75"), (0.5, "0.55"), (0.75, "0.35"), (1.0, "0.0")):
        pressure = fraction * supply_pa
        for muscle, style in ((1, "-"), (2, "--")):
            values = np.array(
                [muscle_torque_and_stiffness(muscle, a, pressure, geometry) for a in angles]
            )
            label = f"muscle {muscle}, {pressure / 1e3:.0f} kPa"
            axes[0, 0].plot(angles, values[:, 0], style, color=shade, label=label)
            axes[0, 1].plot(angles, values[:, 1], style, color=shade, label=label)
    axes[0, 0].set_ylabel("torque of one muscle [N m]")
    axes[0, 1].set_ylabel("stiffness of one muscle [N m/rad]")
    for axis in axes[0]:
        axis.set_xlabel("joint angle [rad]")
        axis.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)

    span = joint_range(angles, supply_pa, geometry)
    axis = axes[1, 0]
    axis.fill_between(
        angles,
        span.torque_min_nm,
        span.torque_max_nm,
        color="C0",
        alpha=0.2,
        label="pair: torque range (0 <= P <= Ps)",
    )
    axis.plot(
        profile["angle_rad"],
        profile["torque_nm"],
        ".",
        ms=1.5,
        color="C3",
        label="Fig. 7 run: torque vs angle",
    )
    axis.set_xlabel("joint angle [rad]")
    axis.set_ylabel("joint torque [N m]")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)

    axis = axes[1, 1]
    for angle, color in zip(region_angles_rad, ("C0", "C1", "C2")):
        corners = pair_region_corners(angle, supply_pa, geometry)
        closed = np.vstack([corners, corners[:1]])
        axis.fill(closed[:, 0], closed[:, 1], color=color, alpha=0.12)
        axis.plot(
            closed[:, 0], closed[:, 1], color=color, lw=1.0, label=f"pair at {angle:+.2f} rad"
        )
    axis.plot(
        profile["torque_nm"],
        profile["stiffness_nm_per_rad"],
        color="C3",
        lw=1.5,
        label="Fig. 7 reference (6.8 +- 1 N m, 5 +- 0.5 N m/rad)",
    )
    axis.set_xlabel("joint torque [N m]")
    axis.set_ylabel("joint stiffness [N m/rad]")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7)
    figure.tight_layout()
    return figure


def figure_bode(identification: Identification, title: str):
    """Draw Fig. 5: measured pressure and force responses and the fitted models.

    The responses are normalised by the fitted gain.
    """
    figure, (magnitude, phase) = plt.subplots(2, 1, figsize=(9.0, 7.0), dpi=DPI, sharex=True)
    figure.suptitle(title, fontsize=10)
    dense = np.logspace(
        np.log10(identification.pressure.frequencies_hz.min()),
        np.log10(identification.pressure.frequencies_hz.max()),
        200,
    )
    for name, measured, fit, color, marker, line in (
        ("pressure", identification.pressure, identification.pressure_fit, "C0", "o", "-"),
        ("force", identification.force, identification.force_fit, "C1", "x", "--"),
    ):
        label = f"{name}: tau {fit.time_constant_s * 1e3:.1f} ms, delay {fit.delay_s * 1e3:.2f} ms"
        model = fit.response(dense)
        magnitude.semilogx(
            measured.frequencies_hz,
            20 * np.log10(measured.magnitude / fit.gain),
            marker,
            ms=8,
            color=color,
            label=f"{name}, measured",
        )
        magnitude.semilogx(
            dense, 20 * np.log10(np.abs(model) / fit.gain), line, color=color, label=label
        )
        phase.semilogx(
            measured.frequencies_hz,
            measured.phase_deg,
            marker,
            ms=8,
            color=color,
            label=f"{name}, measured",
        )
        phase.semilogx(
            dense, np.degrees(np.unwrap(np.angle(model))), line, color=color, label=label
        )
    magnitude.set_ylabel("|G| / K [dB]")
    phase.set_ylabel("phase [deg]")
    phase.set_xlabel("frequency [Hz]")
    for axis in (magnitude, phase):
        axis.grid(alpha=0.3, which="both")
        axis.legend(fontsize=7)
    return figure
