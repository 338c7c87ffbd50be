"""Eq 1, 3, 5, 6, 18 against values computed by hand (Table I geometry, L0 = 0.20 m)."""

import math

import pytest

from pam_joint_control.core.muscle import (
    MuscleGeometry,
    force_per_pressure,
    joint_stiffness,
    joint_torque,
    joint_torque_and_stiffness,
    muscle_force,
    muscle_lengths,
    muscle_stiffness,
)

G = MuscleGeometry()


def test_force_per_pressure_eq18():
    # (3 * 0.2^2 - 0.24^2) / (4 pi 1.4^2) = 0.0624 / 24.6301 = 2.53349e-3 m^2
    assert force_per_pressure(0.2, G) == pytest.approx(2.5334868e-3, rel=1e-7)


def test_muscle_force_eq1():
    assert muscle_force(200e3, 0.2, G) == pytest.approx(506.69737, rel=1e-7)
    assert muscle_force(0.0, 0.2, G) == 0.0


def test_force_zero_at_full_contraction_and_clamped_below():
    assert G.minimum_length_m == pytest.approx(0.24 / math.sqrt(3))
    assert muscle_force(300e3, G.minimum_length_m, G) == pytest.approx(0.0, abs=1e-9)
    assert muscle_force(300e3, 0.12, G) == 0.0  # a muscle cannot push


def test_muscle_stiffness_eq3():
    # 3 * 200e3 * 0.2 / (2 pi 1.96) = 9744.18 N/m
    assert muscle_stiffness(200e3, 0.2, G) == pytest.approx(9744.1802, rel=1e-7)


def test_joint_torque_eq5_and_stiffness_eq6():
    assert joint_torque(500.0, 300.0, G) == pytest.approx(4.8)
    assert joint_stiffness(1e5, 5e4, G) == pytest.approx(86.4)


def test_lengths_follow_angle_with_stated_sign():
    length_1, length_2 = muscle_lengths(0.1, G)
    assert length_1 == pytest.approx(0.2 - 0.0024)
    assert length_2 == pytest.approx(0.2 + 0.0024)


def test_positive_torque_needs_more_flexor_pressure():
    torque, stiffness = joint_torque_and_stiffness((145e3, 33e3), 0.0, G)
    assert torque > 0 and stiffness > 0
