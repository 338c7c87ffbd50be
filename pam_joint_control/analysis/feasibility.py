"""What torque and stiffness each muscle, and the joint as a pair, can apply (the paper's Fig. 1).

Built on the functions the allocator uses (muscle.py eq 1, 3, 5, 6 and
allocator.allocate_pressures), so the map shows exactly what the allocator can
reach: at a joint angle, the pair's (T, S) set is the image of the pressure box
0 <= P1, P2 <= Ps under the linear map of eq 9, a parallelogram whose corners
are the box's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pam_joint_control.core.allocator import allocate_pressures
from pam_joint_control.core.muscle import (
    MuscleGeometry,
    joint_stiffness,
    joint_torque,
    muscle_force,
    muscle_lengths,
    muscle_stiffness,
)


def muscle_torque_and_stiffness(
    muscle: int, joint_angle_rad: float, pressure_pa: float, geometry: MuscleGeometry
):
    """Return the joint torque and stiffness one muscle gives alone (eq 1, 3, 5, 6).

    Joint torque [N m] (flexor positive, extensor negative) and joint stiffness [N m/rad] that one
    muscle (1 or 2) gives alone at an angle [rad] and pressure [Pa].
    """
    length = muscle_lengths(joint_angle_rad, geometry)[muscle - 1]
    force = muscle_force(pressure_pa, length, geometry)
    torque = (
        joint_torque(force, 0.0, geometry) if muscle == 1 else joint_torque(0.0, force, geometry)
    )
    return torque, joint_stiffness(muscle_stiffness(pressure_pa, length, geometry), 0.0, geometry)


def pair_region_corners(
    joint_angle_rad: float, supply_pa: float, geometry: MuscleGeometry
) -> np.ndarray:
    """Return (T, S) of the pressure box's corners.

    The corners are (0,0), (Ps,0), (Ps,Ps), (0,Ps), in order round the region.
    """
    corners = []
    for p1, p2 in ((0.0, 0.0), (supply_pa, 0.0), (supply_pa, supply_pa), (0.0, supply_pa)):
        t1, s1 = muscle_torque_and_stiffness(1, joint_angle_rad, p1, geometry)
        t2, s2 = muscle_torque_and_stiffness(2, joint_angle_rad, p2, geometry)
        corners.append((t1 + t2, s1 + s2))
    return np.array(corners)


@dataclass(frozen=True)
class JointRange:
    """Torque range and largest stiffness of the joint, per angle [rad].

    The torque range [N m] (one muscle at supply, the other empty) and the largest stiffness
    [N m/rad] (both at supply); the smallest stiffness is 0 (both empty).
    """

    angles_rad: np.ndarray
    torque_min_nm: np.ndarray
    torque_max_nm: np.ndarray
    stiffness_max_nm_per_rad: np.ndarray


def joint_range(angles_rad, supply_pa: float, geometry: MuscleGeometry) -> JointRange:
    corners = np.array([pair_region_corners(angle, supply_pa, geometry) for angle in angles_rad])
    return JointRange(
        np.asarray(angles_rad, dtype=float), corners[:, 3, 0], corners[:, 1, 0], corners[:, 2, 1]
    )


@dataclass(frozen=True)
class ProfileCheck:
    """How a (T, S, angle) trajectory sits in the feasible set.

    Samples the allocator had to project, and the lowest pressure margin min(P, Ps - P) of the
    allocated pressures over both muscles [Pa] (0 where a sample was projected onto the box edge).
    """

    samples: int
    projected_samples: int
    min_pressure_margin_pa: float


def allocated_profile(
    torques_nm, stiffnesses_nm_per_rad, angles_rad, supply_pa: float, geometry: MuscleGeometry
):
    """Run the allocator on each sample; return (projected: bool array, pressures [n, 2] [Pa])."""
    count = len(torques_nm)
    projected, pressures = np.zeros(count, dtype=bool), np.zeros((count, 2))
    for k, (torque, stiffness, angle) in enumerate(
        zip(torques_nm, stiffnesses_nm_per_rad, angles_rad)
    ):
        allocated, torque_clamped, stiffness_clamped = allocate_pressures(
            torque, stiffness, muscle_lengths(angle, geometry), supply_pa, geometry
        )
        projected[k] = torque_clamped or stiffness_clamped
        pressures[k] = allocated
    return projected, pressures


def check_profile(
    torques_nm, stiffnesses_nm_per_rad, angles_rad, supply_pa: float, geometry: MuscleGeometry
) -> ProfileCheck:
    """Run the allocator on each sample.

    Count projections and the closest approach to the box edges.
    """
    projected, pressures = allocated_profile(
        torques_nm, stiffnesses_nm_per_rad, angles_rad, supply_pa, geometry
    )
    margin = (
        float(np.min(np.minimum(pressures, supply_pa - pressures)))
        if len(pressures)
        else (float("inf"))
    )
    return ProfileCheck(len(torques_nm), int(np.sum(projected)), margin)
