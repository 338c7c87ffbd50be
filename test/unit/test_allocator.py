"""Eq 7-11 by hand, the round trip through eq 5-6, and the projection onto the feasible set."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pam_joint_control.core.allocator import (
    allocate,
    allocate_pressures,
    muscle_force_targets,
    pressure_rates_for_setpoint_rates,
)
from pam_joint_control.core.muscle import (
    MuscleGeometry,
    joint_torque_and_stiffness,
    muscle_lengths,
)

G = MuscleGeometry()
PS = 400e3


def test_fig7_setpoint_by_hand():
    # At theta = 0, L1 = L2 = 0.2: P1 - P2 = 4 pi n^2 T / (r (3L^2 - b^2)),
    # P1 + P2 = 2 pi n^2 S / (3 r^2 L)
    allocation = allocate(6.8, 0.0, 5.0, 0.0, 0.0, PS, G)
    assert allocation.pressures_pa[0] == pytest.approx(145002.178, rel=1e-8)
    assert allocation.pressures_pa[1] == pytest.approx(33166.850, rel=1e-8)
    assert not allocation.projected
    # eq 11: F = phi(L) P
    assert allocation.forces_n[0] == pytest.approx(2.5334868e-3 * 145002.178, rel=1e-6)


@given(st.floats(-0.3, 0.3), st.floats(0.0, PS), st.floats(0.0, PS))
def test_round_trip_through_eq5_eq6(angle, pressure_1, pressure_2):
    """Any reachable (T, S) comes back exactly: allocate, then eq 5-6 on the targets."""
    torque, stiffness = joint_torque_and_stiffness((pressure_1, pressure_2), angle, G)
    allocation = allocate(torque, 0.0, stiffness, 0.0, angle, PS, G)
    back_torque, back_stiffness = joint_torque_and_stiffness(allocation.pressures_pa, angle, G)
    assert back_torque == pytest.approx(torque, abs=1e-6)
    assert back_stiffness == pytest.approx(stiffness, abs=1e-6)
    assert allocation.pressures_pa == pytest.approx((pressure_1, pressure_2), abs=1e-3)


def test_negative_pressure_is_projected_torque_first():
    # Large torque with low stiffness would need P2 < 0: torque kept, stiffness raised to the least
    # feasible.
    allocation = allocate(8.0, 0.0, 2.0, 0.0, 0.0, PS, G)
    assert allocation.stiffness_clamped and not allocation.torque_clamped
    assert allocation.pressures_pa[1] == 0.0
    assert allocation.torque_nm == pytest.approx(8.0)
    assert allocation.stiffness_nm_per_rad > 2.0


def test_torque_beyond_supply_is_clamped_to_the_reachable_maximum():
    allocation = allocate(100.0, 0.0, 5.0, 0.0, 0.0, PS, G)
    assert allocation.torque_clamped
    assert allocation.pressures_pa == (PS, 0.0)
    assert allocation.torque_nm == pytest.approx(0.024 * 2.5334868e-3 * PS, rel=1e-6)


def test_singular_q_both_muscles_fully_contracted():
    geometry = MuscleGeometry(working_length_m=0.24 / math.sqrt(3) - 0.01)
    pressures, torque_clamped, _ = allocate_pressures(
        1.0, 2.0, muscle_lengths(0.0, geometry), PS, geometry
    )
    assert torque_clamped
    assert all(0.0 <= p <= PS for p in pressures)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-0.5, 0.5))
def test_targets_always_inside_the_box(torque, stiffness, angle):
    allocation = allocate(torque, 0.0, stiffness, 0.0, angle, PS, G)
    assert all(0.0 <= p <= PS for p in allocation.pressures_pa)
    assert all(f >= 0.0 for f in allocation.forces_n)
    if allocation.torque_clamped is False and allocation.stiffness_clamped is False:
        assert allocation.torque_nm == pytest.approx(torque, abs=1e-6)


def test_pressure_rates_match_finite_differences_of_the_allocation():
    lengths = muscle_lengths(0.05, G)
    rates = pressure_rates_for_setpoint_rates(3.0, -1.0, lengths, G)
    h = 1e-4
    before = allocate_pressures(6.8, 5.0, lengths, PS, G)[0]
    after = allocate_pressures(6.8 + 3.0 * h, 5.0 - 1.0 * h, lengths, PS, G)[0]
    for rate, p0, p1 in zip(rates, before, after):
        assert rate == pytest.approx((p1 - p0) / h, rel=1e-6)


def test_force_mode_clamps_to_what_the_muscle_can_pull():
    force, pressure, rate, clamped = muscle_force_targets(440.0, 100.0, 0.2, PS, G)
    assert not clamped and pressure == pytest.approx(440.0 / 2.5334868e-3, rel=1e-6)
    force, pressure, rate, clamped = muscle_force_targets(5000.0, 100.0, 0.2, PS, G)
    assert clamped and pressure == PS and rate == 0.0
