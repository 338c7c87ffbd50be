"""McKibben muscle and antagonistic-joint model (paper eq 1, 3, 5, 6, 18), SI units.

Sign convention: muscle 1 (flexor) shortens as the joint angle grows,
``L1 = L0 - r theta`` and ``L2 = L0 + r theta``; positive joint torque
``T = r (F1 - F2)`` therefore drives the angle up.

The functions are plain arithmetic so they accept floats or numpy arrays,
except where they clamp (documented), which uses builtin ``max`` for speed
on the scalar hot path. They are kernels (kernels.py): the compiled batch
loop, the allocator and the plant call them from machine code.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.core.kernels import kernel


class MuscleGeometry(NamedTuple):
    """Geometry shared by both muscles and the pulley.

    Attributes:
        braid_length_m: strand length b of the braid [m] (Table I, printed "h").
        braid_turns: number of turns n of one strand around the muscle [-].
        pulley_radius_m: joint pulley radius r [m].
        working_length_m: muscle length L0 at joint angle zero [m]. Not in the
            paper's Table I; 0.20 m makes the Fig. 6 and Fig. 7 profiles
            feasible below the 400 kPa supply (see README, "Working length").
    """

    braid_length_m: float = 0.24
    braid_turns: float = 1.4
    pulley_radius_m: float = 0.024
    working_length_m: float = 0.20

    @property
    def minimum_length_m(self) -> float:
        """Length of full contraction, where eq 1 gives zero force: b / sqrt(3) [m]."""
        return self.braid_length_m / math.sqrt(3.0)


@kernel
def force_per_pressure(length_m, geometry: MuscleGeometry):
    """phi(L) = (3 L^2 - b^2) / (4 pi n^2), eq 18 [m^2 = N/Pa].

    Negative below the minimum length; callers that need a physical force
    (a muscle cannot push) use :func:`muscle_force`, which clamps at zero.
    """
    b = geometry.braid_length_m
    n = geometry.braid_turns
    return (3.0 * length_m * length_m - b * b) / (4.0 * math.pi * n * n)


@kernel
def muscle_force(pressure_pa: float, length_m: float, geometry: MuscleGeometry) -> float:
    """Return the pulling force F = phi(L) P of one muscle, eq 1 [N].

    Args:
        pressure_pa: gauge pressure in the muscle [Pa].
        length_m: muscle length [m].
    Clamped at zero below the minimum length, where the braid would push.
    """
    return max(force_per_pressure(length_m, geometry), 0.0) * pressure_pa


@kernel
def stiffness_per_pressure(length_m, geometry: MuscleGeometry):
    """K / P = 3 L / (2 pi n^2), eq 3 with dP/dL neglected [N/(m Pa)]."""
    n = geometry.braid_turns
    return 3.0 * length_m / (2.0 * math.pi * n * n)


@kernel
def muscle_stiffness(pressure_pa, length_m, geometry: MuscleGeometry):
    """Axial stiffness k = 3 P L / (2 pi n^2) of one muscle, eq 3 [N/m]."""
    return stiffness_per_pressure(length_m, geometry) * pressure_pa


@kernel
def muscle_lengths(joint_angle_rad, geometry: MuscleGeometry):
    """(L1, L2) = (L0 - r theta, L0 + r theta) [m] for a joint angle [rad]."""
    offset = geometry.pulley_radius_m * joint_angle_rad
    return geometry.working_length_m - offset, geometry.working_length_m + offset


@kernel
def joint_torque(flexor_force_n, extensor_force_n, geometry: MuscleGeometry):
    """T = r (F1 - F2), eq 5 [N m]."""
    return geometry.pulley_radius_m * (flexor_force_n - extensor_force_n)


@kernel
def joint_stiffness(
    flexor_stiffness_n_per_m, extensor_stiffness_n_per_m, geometry: MuscleGeometry
):
    """S = r^2 (k1 + k2), eq 6 [N m/rad]."""
    r = geometry.pulley_radius_m
    return r * r * (flexor_stiffness_n_per_m + extensor_stiffness_n_per_m)


@kernel
def joint_torque_and_stiffness(pressures_pa, joint_angle_rad, geometry: MuscleGeometry):
    """Joint torque [N m] and stiffness [N m/rad] from both pressures [Pa] and the angle [rad]."""
    length_1, length_2 = muscle_lengths(joint_angle_rad, geometry)
    torque = joint_torque(
        muscle_force(pressures_pa[0], length_1, geometry),
        muscle_force(pressures_pa[1], length_2, geometry),
        geometry,
    )
    stiffness = joint_stiffness(
        muscle_stiffness(pressures_pa[0], length_1, geometry),
        muscle_stiffness(pressures_pa[1], length_2, geometry),
        geometry,
    )
    return torque, stiffness
