"""External commands (core/external_commands.py): field mapping, trajectories, latch, dead-man.

Every expected number is worked out by hand in the comment beside it.
"""

import math

import pytest

from pam_joint_control.core.external_commands import (
    ACTIVE,
    NO_COMMAND,
    TIMED_OUT,
    CommandLatch,
    CommandPoint,
    CommandRejected,
    plain_field_names,
    setpoint_of,
    signals_from_array,
    signals_from_joints,
    trajectory_points,
)
from pam_joint_control.core.setpoints import ImpedanceSetpoint, JointSetpoint

S = 1_000_000_000  # ns per second
NAMES = ["elbow", "elbow_stiffness", "wrist"]


def joints(mode, names=NAMES, positions=(), velocities=(), efforts=()):
    return signals_from_joints(
        mode, "elbow", "elbow_stiffness", names, positions, velocities, efforts
    )


def test_impedance_takes_position_velocity_effort_and_the_pseudo_joints_position_and_velocity():
    values, rates = joints(
        "impedance",
        positions=[0.2, 12.0, 9.9],  # the wrist's 9.9 rad is another joint's: never read
        velocities=[0.5, 1.0, 0.0],
        efforts=[1.5, 0.0, 300.0],
    )
    assert values == (0.2, 12.0, 1.5)  # theta_d, S_d, T_ff
    assert rates == (0.5, 1.0, None)  # no field gives dT_ff/dt


def test_torque_stiffness_takes_the_effort_and_ignores_the_joints_position():
    # The joint's position is NaN ("unknown", as some stacks send it): not used, so not refused.
    values, rates = joints(
        "torque_stiffness", names=NAMES[:2], positions=[math.nan, 7.0], efforts=[3.0, 0.0]
    )
    assert values == (3.0, 7.0) and rates == (None, None)


def test_fields_not_given_are_none_for_the_latch_to_fill():
    # No pseudo-joint, no efforts: S_d and T_ff not given.
    assert joints("impedance", names=["elbow"], positions=[0.1]) == (
        (0.1, None, None),
        (None, None, None),
    )


@pytest.mark.parametrize(
    "mode, arguments, reason",
    [
        ("impedance", dict(positions=[0.1, 5.0]), "2 positions for 3 joints"),
        ("impedance", dict(names=["elbow", "elbow"], positions=[0.1, 0.2]), "named twice"),
        ("impedance", dict(names=["wrist"], positions=[0.1]), "no joint 'elbow'"),
        ("impedance", dict(efforts=[1.0, 0.0, 0.0]), "no position for joint 'elbow'"),
        ("torque_stiffness", dict(positions=[0.1, 5.0, 0.0]), "no effort for joint 'elbow'"),
        ("impedance", dict(positions=[math.nan, 5.0, 0.0]), "non-finite angle"),
        ("impedance", dict(positions=[0.1, 5, 0], efforts=[math.inf, 0, 0]), "non-finite torque"),
        ("impedance", dict(positions=[5.0, 5.0, 0.0]), "implausible angle 5 rad"),
        ("torque_stiffness", dict(positions=[0, -1.0, 0], efforts=[1, 0, 0]), "stiffness -1"),
        ("torque_stiffness", dict(efforts=[250.0, 0, 0]), "implausible torque 250"),
        (
            "impedance",
            dict(positions=[0.1, 5.0, 0.0], velocities=[0.0, 1e6, 0.0]),
            "implausible stiffness rate",
        ),
        ("impedance", dict(positions=[0.1, 5.0, 0.0], velocities=[math.nan, 0, 0]), "angle rate"),
    ],
)
def test_bad_joint_commands_are_rejected_with_their_reason(mode, arguments, reason):
    with pytest.raises(CommandRejected, match=reason):
        joints(mode, **arguments)


def test_plain_array_takes_the_first_values_of_the_modes_order():
    assert plain_field_names("impedance") == (
        "angle_rad",
        "stiffness_nm_per_rad",
        "feedforward_torque_nm",
    )
    assert signals_from_array("torque_stiffness", [2.0]) == ((2.0, None), (None, None))
    assert signals_from_array("torque_stiffness", [2.0, 8.0]) == ((2.0, 8.0), (None, None))
    assert signals_from_array("impedance", [0.1, 10.0, 6.8])[0] == (0.1, 10.0, 6.8)
    # A label is not needed, but one given must name exactly the values given.
    assert signals_from_array("impedance", [0.1, 10.0], "angle_rad,stiffness_nm_per_rad")[0] == (
        0.1,
        10.0,
        None,
    )


@pytest.mark.parametrize(
    "data, label, reason",
    [
        ([], "", "0 values: give 1 to 2"),
        ([1.0, 2.0, 3.0], "", "3 values"),
        # The contract's stamped layout sent here by mistake: refused, not read as 0 s = 0 N m.
        ([0.0, 5.0], "stamp_sec,stamp_nanosec", "label 'stamp_sec,stamp_nanosec'"),
        ([math.nan, 2.0], "", "non-finite torque"),
        ([1.0, -2.0], "", "implausible stiffness"),
    ],
)
def test_bad_plain_arrays_are_rejected_with_their_reason(data, label, reason):
    with pytest.raises(CommandRejected, match=reason):
        signals_from_array("torque_stiffness", data, label)


def _point(from_start_s, angle, stiffness=None):
    positions = [angle] if stiffness is None else [angle, stiffness]
    return (int(from_start_s * S), positions, [], [])


def test_trajectory_points_apply_at_stamp_plus_time_from_start_and_stamp_zero_means_now():
    names = ["elbow", "elbow_stiffness"]
    points = [_point(0.5, 0.1, 5.0), _point(1.5, 0.3, 10.0)]
    now = 100 * S
    at_arrival = trajectory_points("impedance", "elbow", "elbow_stiffness", names, points, 0, now)
    assert [p.time_ns for p in at_arrival] == [now + S // 2, now + 3 * S // 2]
    assert at_arrival[1].values == (0.3, 10.0, None)
    stamped = trajectory_points(
        "impedance", "elbow", "elbow_stiffness", names, points, 90 * S, now
    )
    assert [p.time_ns for p in stamped] == [90 * S + S // 2, 90 * S + 3 * S // 2]


@pytest.mark.parametrize(
    "points, reason",
    [
        ([], "without points"),
        ([_point(-0.1, 0.1)], "point 0: time_from_start -0.1 s negative"),
        ([_point(1.0, 0.1), _point(0.5, 0.2)], "point 1: time_from_start 0.5 s before"),
        ([_point(700.0, 0.1)], "point 0 applies 700 s from now"),
        ([_point(0.0, 0.1), _point(1.0, math.nan)], "point 1: non-finite angle"),
    ],
)
def test_bad_trajectories_are_rejected_naming_the_point(points, reason):
    with pytest.raises(CommandRejected, match=reason):
        trajectory_points("impedance", "elbow", "elbow_stiffness", ["elbow"], points, 0, S)


def impedance_latch(timeout_s=0.0):
    # Before any command: S_d 5 N m/rad, T_ff 0 N m; theta_d always comes with a command.
    return CommandLatch("impedance", (None, 5.0, 0.0), timeout_s)


def test_a_trajectory_is_sampled_linearly_its_slope_the_rate_then_latched_with_rate_zero():
    latch = impedance_latch()
    assert latch.at(S) is None and latch.state == NO_COMMAND
    latch.command(
        1 * S,
        [
            CommandPoint(int(1.5 * S), (0.1, None, None), (None,) * 3),
            CommandPoint(int(2.5 * S), (0.3, 10.0, None), (None,) * 3),
        ],
    )
    # The first point lies ahead: its values from the start, still; S_d and T_ff their fallbacks.
    assert latch.at(int(1.2 * S)) == ImpedanceSetpoint(0.1, 0.0, 5.0, 0.0, 0.0, 0.0)
    # Halfway from 1.5 s to 2.5 s: theta_d 0.1 + 0.5 x 0.2 = 0.2 rad at 0.2 rad/s, S_d from 5
    # (the first point kept it) to 10: 7.5 N m/rad at 5 N m/(rad s).
    got = latch.at(2 * S)
    assert got == pytest.approx(ImpedanceSetpoint(0.2, 0.2, 7.5, 5.0, 0.0, 0.0))
    # Reached: latched, rate zero.
    assert latch.at(3 * S) == ImpedanceSetpoint(0.3, 0.0, 10.0, 0.0, 0.0, 0.0)
    assert latch.at(1000 * S) == ImpedanceSetpoint(0.3, 0.0, 10.0, 0.0, 0.0, 0.0)


def test_a_new_command_starts_from_where_the_old_one_was_and_keeps_what_it_does_not_give():
    latch = impedance_latch()
    latch.command(
        S,
        [
            CommandPoint(S, (0.0, 5.0, 1.0), (None,) * 3),
            CommandPoint(3 * S, (0.4, 9.0, 1.0), (None,) * 3),
        ],
    )
    # At 2 s the path is at theta_d 0.2, S_d 7; a point 0.2 s ahead to theta_d 0.0 (nothing else).
    latch.command(2 * S, [CommandPoint(int(2.2 * S), (0.0, None, None), (None,) * 3)])
    # At 2.1 s: halfway, 0.1 rad going at -1 rad/s; S_d stays at 7, T_ff at 1 (no rates).
    got = latch.at(int(2.1 * S))
    assert got == pytest.approx(ImpedanceSetpoint(0.1, -1.0, 7.0, 0.0, 1.0, 0.0))
    assert latch.at(3 * S) == pytest.approx(ImpedanceSetpoint(0.0, 0.0, 7.0, 0.0, 1.0, 0.0))


def test_points_already_due_are_applied_at_once_the_latest_of_them():
    latch = impedance_latch()
    latch.command(
        5 * S,
        [
            CommandPoint(3 * S, (0.5, None, None), (None,) * 3),
            CommandPoint(4 * S, (0.4, None, None), (None,) * 3),
            CommandPoint(6 * S, (0.6, None, None), (None,) * 3),
        ],
    )
    assert latch.at(5 * S).angle_rad == 0.4  # the 4 s point, at once
    # Then from 0.4 at 5 s to 0.6 at 6 s: 0.5 rad at 0.2 rad/s at 5.5 s.
    assert latch.at(int(5.5 * S))[:2] == pytest.approx((0.5, 0.2))


def test_a_joint_state_commands_velocities_are_its_latched_rates():
    latch = impedance_latch()
    latch.command(S, [CommandPoint(S, (0.2, 12.0, 1.5), (0.5, 1.0, None))])
    assert latch.at(2 * S) == ImpedanceSetpoint(0.2, 0.5, 12.0, 1.0, 1.5, 0.0)


def test_torque_stiffness_stiffness_falls_back_then_keeps_the_last_commanded():
    latch = CommandLatch("torque_stiffness", (None, 5.0), 0.0)
    latch.command(S, [CommandPoint(S, (2.0, None), (None, None))])
    assert latch.at(S) == JointSetpoint(2.0, 0.0, 5.0, 0.0)  # the parameter's S_d
    latch.command(2 * S, [CommandPoint(2 * S, (2.0, 9.0), (None, None))])
    latch.command(3 * S, [CommandPoint(3 * S, (-1.0, None), (None, None))])
    assert latch.at(3 * S) == JointSetpoint(-1.0, 0.0, 9.0, 0.0)  # the last commanded S_d


def test_dead_man_stops_after_the_timeout_counted_once_and_a_command_brings_it_back():
    latch = CommandLatch("torque_stiffness", (None, 5.0), timeout_s=0.5)
    latch.command(S, [CommandPoint(S, (2.0, 6.0), (None, None))])
    assert latch.at(int(1.5 * S)) == JointSetpoint(2.0, 0.0, 6.0, 0.0)  # 0.5 s: still on
    assert latch.at(int(1.5 * S) + 1) is None and latch.state == TIMED_OUT
    assert latch.at(3 * S) is None and latch.timeouts == 1  # one trip, however often asked
    latch.command(4 * S, [CommandPoint(4 * S, (1.0, None), (None, None))])
    assert latch.state == ACTIVE and latch.at(4 * S) == JointSetpoint(1.0, 0.0, 6.0, 0.0)


def test_dead_man_counts_from_the_end_of_a_trajectory_and_zero_latches_forever():
    latch = CommandLatch("torque_stiffness", (None, 5.0), timeout_s=0.5)
    latch.command(S, [CommandPoint(3 * S, (2.0, 6.0), (None, None))])  # ends at 3 s
    assert latch.at(int(3.4 * S)) is not None
    assert latch.at(int(3.6 * S)) is None
    latch.configure((None, 5.0), 0.0)  # live change to "latch forever": publishing again
    assert latch.at(10_000 * S) == JointSetpoint(2.0, 0.0, 6.0, 0.0) and latch.state == ACTIVE


def test_setpoint_of_puts_value_rate_pairs_in_the_setpoints_field_order():
    assert setpoint_of("torque_stiffness", (1.0, 2.0), (3.0, 4.0)) == JointSetpoint(
        1.0, 3.0, 2.0, 4.0
    )
    assert setpoint_of("impedance", (0.1, 2.0, 3.0), (0.4, 0.5, 0.6)) == ImpedanceSetpoint(
        0.1, 0.4, 2.0, 0.5, 3.0, 0.6
    )


def test_modes_without_external_commands_are_refused():
    with pytest.raises(ValueError, match="external commands need mode"):
        CommandLatch("muscle_force", (None, None), 0.0)
