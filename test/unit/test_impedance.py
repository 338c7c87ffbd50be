"""The impedance (equilibrium-point) command: its conversion by hand and the joint it makes.

T_d = S_d (theta_d - theta) + T_ff at the measured angle theta, S_d the stiffness setpoint
(allocator.impedance_joint_values), in the allocator's path and in the batch loop.
"""

import math

import numpy as np
import pytest

from pam_joint_control.core.allocator import (
    impedance_joint_values,
    joint_setpoint_at,
    target_inputs,
    target_values,
    targets_for_setpoint,
)
from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.core.setpoint_generator import SetpointGenerator
from pam_joint_control.core.setpoints import (
    SETPOINT_KIND_FORCES,
    SETPOINT_KIND_IMPEDANCE,
    SETPOINT_KIND_JOINT,
    ImpedanceSetpoint,
    JointSetpoint,
    MuscleForceSetpoint,
)
from pam_joint_control.schema.config_file import default_config
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_sim.batch import run_from_config

G = MuscleGeometry()
PS = 400e3


def test_conversion_by_hand():
    # theta_d = 0.1, dtheta_d/dt = 0.2, S_d = 10, dS_d/dt = 3, T_ff = 6.8, dT_ff/dt = -0.5 at
    # theta = 0.04: the deflection is 0.06 rad, so
    #   T_d     = 10 x 0.06 + 6.8              = 7.4 N m
    #   dT_d/dt = 3 x 0.06 + 10 x 0.2 - 0.5    = 0.18 + 2 - 0.5 = 1.68 N m/s
    # (no -S_d dtheta/dt term: the allocator has no joint velocity), S_d and dS_d/dt as given.
    torque, torque_rate, stiffness, stiffness_rate = impedance_joint_values(
        0.1, 0.2, 10.0, 3.0, 6.8, -0.5, 0.04
    )
    assert torque == pytest.approx(7.4, abs=1e-14)
    assert torque_rate == pytest.approx(1.68, abs=1e-14)
    assert (stiffness, stiffness_rate) == (10.0, 3.0)
    # Below the equilibrium the spring pulls the other way: theta = 0.3 > theta_d = 0.1, S_d = 5,
    # T_ff = 0: T_d = 5 x (0.1 - 0.3) = -1 N m.
    assert impedance_joint_values(0.1, 0.0, 5.0, 0.0, 0.0, 0.0, 0.3)[0] == pytest.approx(
        -1.0, abs=1e-14
    )
    # The node's conversion (allocator.joint_setpoint_at) is the same kernel.
    setpoint = joint_setpoint_at(ImpedanceSetpoint(0.1, 0.2, 10.0, 3.0, 6.8, -0.5), 0.04)
    assert setpoint == JointSetpoint(torque, torque_rate, stiffness, stiffness_rate)


@pytest.mark.parametrize("angle", [-0.3, -0.04, 0.0, 0.123456789, 0.5])
@pytest.mark.parametrize(
    "stiffness, stiffness_rate, torque, torque_rate",
    [(10.0, 0.0, 6.8, 0.0), (5.0, 0.7, 6.8, 9.42), (2.5, -1.3, -3.1, -0.2), (50.0, 0.0, 0.0, 0.0)],
)
def test_at_its_equilibrium_an_impedance_command_is_the_joint_setpoint_of_its_feedforward(
    angle, stiffness, stiffness_rate, torque, torque_rate
):
    """theta_d = theta: exactly T_ff's joint targets, bit for bit, in every path."""
    angle_rate = 0.37  # moves the torque rate by S_d dtheta_d/dt, exactly
    impedance = ImpedanceSetpoint(
        angle, angle_rate, stiffness, stiffness_rate, torque, torque_rate
    )
    joint = JointSetpoint(torque, stiffness * angle_rate + torque_rate, stiffness, stiffness_rate)
    assert joint_setpoint_at(impedance, angle) == joint
    expected = targets_for_setpoint(joint, angle, PS, G)
    assert targets_for_setpoint(impedance, angle, PS, G) == expected  # target_values, kind 2
    assert targets_for_setpoint(joint_setpoint_at(impedance, angle), angle, PS, G) == expected
    still = ImpedanceSetpoint(angle, 0.0, stiffness, stiffness_rate, torque, torque_rate)
    assert targets_for_setpoint(still, angle, PS, G) == targets_for_setpoint(
        JointSetpoint(torque, torque_rate, stiffness, stiffness_rate), angle, PS, G
    )


def test_target_values_takes_each_kind_and_joint_and_forces_ignore_the_last_two():
    assert target_inputs(JointSetpoint(1.0, 2.0, 3.0, 4.0)) == (
        SETPOINT_KIND_JOINT,
        (1.0, 2.0, 3.0, 4.0, 0.0, 0.0),
    )
    assert target_inputs(MuscleForceSetpoint((1.0, 2.0), (3.0, 4.0))) == (
        SETPOINT_KIND_FORCES,
        (1.0, 2.0, 3.0, 4.0, 0.0, 0.0),
    )
    assert target_inputs(ImpedanceSetpoint(1.0, 2.0, 3.0, 4.0, 5.0, 6.0)) == (
        SETPOINT_KIND_IMPEDANCE,
        (1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
    )
    for kind, values in (
        (SETPOINT_KIND_JOINT, (6.8, 1.0, 5.0, 0.2)),
        (SETPOINT_KIND_FORCES, (440.0, 20.0, 30.0, 0.0)),
    ):
        plain = target_values(kind, *values, 0.0, 0.0, 0.05, PS, G)
        assert target_values(kind, *values, 123.0, -4.0, 0.05, PS, G) == plain


def test_the_generator_gives_angle_stiffness_and_feedforward_torque():
    config = {
        "angle_kind": "sine",
        "angle_offset": 0.02,
        "angle_amplitude": 0.05,
        "angle_frequency_hz": 0.5,
        "stiffness_kind": "constant",
        "stiffness_offset": 10.0,
        "stiffness_amplitude": 0.0,
        "stiffness_frequency_hz": 0.0,
        "torque_kind": "constant",
        "torque_offset": 6.8,
        "torque_amplitude": 0.0,
        "torque_frequency_hz": 0.0,
        "end_frequency_hz": 0.0,
        "start_s": 0.0,
        "duration_s": 1.0,
        "sweep_steps": 1,
        "sweep_settle_s": 0.0,
        "sweep_min_measure_s": 0.0,
    }
    # At t = 0.5 s: 2 pi 0.5 x 0.5 = pi/2, so theta_d = 0.02 + 0.05 and its rate is 0.
    setpoint = SetpointGenerator("impedance", config).at(0.5)
    assert isinstance(setpoint, ImpedanceSetpoint)
    assert setpoint.angle_rad == pytest.approx(0.07, abs=1e-15)
    assert setpoint.angle_rate_rad_per_s == pytest.approx(0.0, abs=1e-15)
    assert setpoint[2:] == (10.0, 0.0, 6.8, 0.0)
    # At t = 0: theta_d = 0.02, rate 0.05 x 2 pi x 0.5 = 0.05 pi rad/s.
    setpoint = SetpointGenerator("impedance", config).at(0.0)
    assert setpoint.angle_rate_rad_per_s == pytest.approx(0.05 * math.pi, rel=1e-15)


def _impedance_run(duration_s: float, angle_overrides: dict) -> object:
    overrides = {node: dict(values) for node, values in SCENARIOS["impedance_tracking"].items()}
    overrides["reference_generator"].update(angle_overrides)
    overrides["plant_simulator"] = {"plant_model": "ideal"}
    return run_from_config(default_config(), duration_s, overrides)


def test_the_joint_follows_the_equilibrium_of_its_springs_on_the_ideal_plant():
    """Slow theta_d: the joint rests where the command's spring balances the load's.

    Scenario impedance_tracking (S_d = 10 N m/rad, T_ff = 6.8 N m) with theta_d = 0.05 sin(2 pi
    0.1 t) rad. The load (LoadParameters) is a spring of 20 N m/rad about -0.34 rad, so statically
        S_d (theta_d - theta) + T_ff = 20 (theta + 0.34)
        theta = (S_d theta_d + T_ff - 6.8) / (S_d + 20) = theta_d / 3,
    +- 0.0167 rad. At 0.1 Hz the joint's own dynamics (inertia 0.01 kg m^2, friction 0.5 N m s/rad,
    30 N m/rad in all: resonance at 8.7 Hz) lag it by about 0.5 N m s/rad x 0.63 rad/s / 30 = 0.01
    rad of phase, 0.0167 x 0.0105 = 1.7e-4 rad of angle in quadrature; the torque loop's error
    divided by 30 N m/rad adds the rest (seen: the quadrature term 1.7e-4 rad, a bias of 1.3e-4
    rad, i.e. 4 mN m of torque, and a ripple of 1.4e-4 rad std; error max 7e-4 rad, RMS 2.3e-4).
    Tolerance: 1e-3 rad at every sample after the first second (6 % of the swing), 4e-4 rad RMS.
    """
    result = _impedance_run(10.0, {"angle_frequency_hz": 0.1})
    time_s, columns = result.time_s, result.columns
    after = time_s >= 1.0
    angle_d = 0.05 * np.sin(2.0 * math.pi * 0.1 * time_s)
    predicted = (10.0 * angle_d + 6.8 - 20.0 * 0.34) / (10.0 + 20.0)
    error = columns["angle"][after] - predicted[after]
    print(
        f"equilibrium: predicted +-{np.abs(predicted).max():.5f} rad, simulated "
        f"[{columns['angle'][after].min():.5f}, {columns['angle'][after].max():.5f}] rad; error "
        f"max {np.abs(error).max():.2e} rad, RMS {np.sqrt(np.mean(error**2)):.2e} rad"
    )
    assert result.projected_steps == 0
    assert np.abs(error).max() < 1e-3
    assert np.sqrt(np.mean(error**2)) < 4e-4
    # torque_ref is the T_d of each measured angle: the spring's torque about theta_d plus T_ff.
    # The encoder (quantised, noisy) is what it saw, so against the true angle it agrees to the
    # encoder's error times S_d.
    spring = 10.0 * (angle_d - columns["angle"]) + 6.8
    assert np.abs(columns["torque_ref"] - spring).max() < 10.0 * 2e-3
    assert np.array_equal(columns["stiffness_ref"], np.full(time_s.size, 10.0))


def test_a_constant_equilibrium_holds_the_joint_where_the_feedforward_balances_the_load():
    """impedance_stiffness: theta_d = 0, T_ff = 6.8 N m = 20 N m/rad x 0.34 rad: rest at 0."""
    overrides = {node: dict(values) for node, values in SCENARIOS["impedance_stiffness"].items()}
    result = run_from_config(default_config(), 2.0, overrides)
    after = result.time_s >= 1.0
    angle = result.columns["angle"][after]
    print(f"impedance_stiffness: angle in [{angle.min():.2e}, {angle.max():.2e}] rad")
    assert np.abs(angle).max() < 1e-3
    assert result.columns["true_stiffness_nm_per_rad"][after] == pytest.approx(10.0, rel=0.02)
