"""Feasibility map (Fig. 1): built on the allocator's functions, consistent with the allocator."""

import numpy as np
import pytest

from pam_joint_control.analysis.feasibility import (
    check_profile,
    joint_range,
    muscle_torque_and_stiffness,
    pair_region_corners,
)
from pam_joint_control.core.allocator import allocate_pressures
from pam_joint_control.core.muscle import (
    MuscleGeometry,
    joint_torque_and_stiffness,
    muscle_lengths,
)

GEOMETRY = MuscleGeometry()
SUPPLY = 400e3


@pytest.mark.parametrize("angle", [-0.5, 0.0, 0.3])
def test_corners_are_the_joint_torque_and_stiffness_of_the_pressure_box(angle):
    corners = pair_region_corners(angle, SUPPLY, GEOMETRY)
    for (p1, p2), corner in zip(((0, 0), (SUPPLY, 0), (SUPPLY, SUPPLY), (0, SUPPLY)), corners):
        assert corner == pytest.approx(joint_torque_and_stiffness((p1, p2), angle, GEOMETRY))


def test_muscles_pull_in_opposite_directions():
    t1, s1 = muscle_torque_and_stiffness(1, 0.0, 2e5, GEOMETRY)
    t2, s2 = muscle_torque_and_stiffness(2, 0.0, 2e5, GEOMETRY)
    assert t1 > 0 > t2 and t1 == pytest.approx(-t2) and s1 > 0 and s1 == pytest.approx(s2)


def test_the_allocator_reaches_every_interior_point_and_projects_outside():
    span = joint_range([0.0], SUPPLY, GEOMETRY)
    inside = 0.5 * span.torque_max_nm[0], 0.5 * span.stiffness_max_nm_per_rad[0]
    (p1, p2), torque_clamped, stiffness_clamped = allocate_pressures(
        *inside, muscle_lengths(0.0, GEOMETRY), SUPPLY, GEOMETRY
    )
    assert not torque_clamped and not stiffness_clamped
    assert joint_torque_and_stiffness((p1, p2), 0.0, GEOMETRY) == pytest.approx(inside)
    outside = check_profile([1.1 * span.torque_max_nm[0]], [5.0], [0.0], SUPPLY, GEOMETRY)
    assert outside.projected_samples == 1


def test_the_fig7_profile_lies_inside_with_margin():
    t = np.linspace(0.0, 2.0, 400)
    profile = check_profile(
        6.8 + np.sin(3 * np.pi * t),
        5.0 + 0.5 * np.sin(3 * np.pi * t),
        0.05 * np.sin(3 * np.pi * t),
        SUPPLY,
        GEOMETRY,
    )
    assert profile.projected_samples == 0 and profile.min_pressure_margin_pa > 10e3
