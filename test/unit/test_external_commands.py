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
        "impedance", "elbow", "elbow_stiffness", names, points, 99 * S, now
    )
    assert [p.time_ns for p in stamped] == [99 * S + S // 2, 99 * S + 3 * S // 2]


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


def test_a_trajectory_ending_in_the_past_is_rejected_beyond_max_late_s_else_its_end_applies():
    def stamped(stamp_ns, points, now_ns=100 * S):
        return trajectory_points(
            "impedance", "elbow", "elbow_stiffness", ["elbow"], points, stamp_ns, now_ns
        )

    # A clock 10 s behind: 0 -> 1 rad over 1 s, stamped 10 s before now: ended 9 s ago.
    with pytest.raises(CommandRejected, match=r"last point \(point 1\) was due 9 s ago"):
        stamped(90 * S, [_point(0.0, 0.0), _point(1.0, 1.0)])
    # Ended 0.5 s + 1 ns ago: just beyond max_late_s (0.5 s).
    with pytest.raises(CommandRejected, match="ends in the past"):
        stamped(100 * S - S // 2 - 1, [_point(0.0, 0.4)])
    # A "go there now" stamped by its sender, delivered 0.3 s late: kept, due (applied at once).
    late = stamped(100 * S - 3 * S // 10, [_point(0.0, 0.4)])
    latch = impedance_latch()
    latch.command(100 * S, late)
    assert latch.at(100 * S) == ImpedanceSetpoint(0.4, 0.0, 5.0, 0.0, 0.0, 0.0)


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


def test_a_trajectory_under_way_on_arrival_starts_where_it_is_now_at_its_own_rate():
    latch = impedance_latch()
    latch.command(
        5 * S,
        [
            CommandPoint(3 * S, (0.5, None, None), (None,) * 3),
            CommandPoint(4 * S, (0.4, None, None), (None,) * 3),
            CommandPoint(6 * S, (0.6, None, None), (None,) * 3),
        ],
    )
    # At 5 s, halfway from 0.4 rad (4 s) to 0.6 rad (6 s): 0.5 rad at 0.2 / 2 = 0.1 rad/s.
    assert latch.at(5 * S)[:2] == pytest.approx((0.5, 0.1))
    # At 5.5 s: 0.4 + 0.75 x 0.2 = 0.55 rad, still 0.1 rad/s; at 6 s and after, 0.6 rad, still.
    assert latch.at(int(5.5 * S))[:2] == pytest.approx((0.55, 0.1))
    assert latch.at(7 * S)[:2] == pytest.approx((0.6, 0.0))


def test_a_late_stamped_trajectory_runs_on_its_own_time_base_not_faster():
    # 0 -> 1 rad over 1 s, stamped 0.5 s before it arrives (at 100 s).
    points = trajectory_points(
        "impedance", "elbow", "elbow_stiffness", ["elbow"],
        [_point(0.0, 0.0), _point(1.0, 1.0)], 100 * S - S // 2, 100 * S,
    )
    latch = impedance_latch()
    latch.command(100 * S, points)
    # Now: 0.5 s into it, 0.5 rad at 1 rad/s (not 0.0 rad at 2 rad/s); 0.25 s on: 0.75 rad.
    assert latch.at(100 * S)[:2] == pytest.approx((0.5, 1.0))
    assert latch.at(100 * S + S // 4)[:2] == pytest.approx((0.75, 1.0))
    assert latch.at(100 * S + S // 2) == ImpedanceSetpoint(1.0, 0.0, 5.0, 0.0, 0.0, 0.0)


def _angles(*pairs):
    return [CommandPoint(int(t * S), (angle, None, None), (None,) * 3) for t, angle in pairs]


@pytest.mark.parametrize(
    "points, reason",
    [
        # 1 ms apart at +-2.9 rad: -5.8 rad / 1 ms = -5800 rad/s (limit 20 rad/s).
        (
            _angles((11.0, 2.9), (11.001, -2.9)),
            r"point 0 to 1: implausible angle rate -5800 rad/s \(\|rate\| > 20\)",
        ),
        # From the setpoint at arrival (0.2 rad at 10 s) to 2.9 rad 0.1 s later: 27 rad/s.
        (_angles((10.1, 2.9)), "the setpoint at arrival to point 0: implausible angle rate 27"),
        # Two points at one time with different values: a step inside the path.
        (_angles((11.0, 0.1), (11.0, 0.3)), "point 0 to 1: angle steps from 0.1 to 0.3 rad"),
        # S_d from 5 to 1000 N m/rad in 50 ms: 19900 N m/(rad s) (limit 1e4).
        (
            [CommandPoint(int(10.05 * S), (0.2, 1000.0, None), (None,) * 3)],
            "implausible stiffness rate 19900",
        ),
        # T_ff from 0 to 200 N m in 10 ms: 20000 N m/s (limit 1e4).
        (
            [CommandPoint(int(10.01 * S), (0.2, None, 200.0), (None,) * 3)],
            "implausible torque rate 20000 N m/s",
        ),
    ],
)
def test_slopes_beyond_the_rate_limits_reject_the_command_and_the_latch_stays(points, reason):
    latch = impedance_latch()
    latch.command(9 * S, _angles((9.0, 0.2)))  # theta_d 0.2 rad, S_d 5, T_ff 0 from 9 s on
    with pytest.raises(CommandRejected, match=reason):
        latch.command(10 * S, points)
    assert latch.commands == 1
    assert latch.at(12 * S) == ImpedanceSetpoint(0.2, 0.0, 5.0, 0.0, 0.0, 0.0)


def test_slopes_within_the_limits_and_steps_on_arrival_are_taken():
    latch = impedance_latch()
    latch.command(9 * S, _angles((9.0, 0.2)))
    # 0.2 -> 2.2 rad in 0.1 s: 20 rad/s, the limit itself.
    latch.command(10 * S, _angles((10.1, 2.2)))
    assert latch.at(10 * S + S // 20)[:2] == pytest.approx((1.2, 20.0))
    # A step at once (a due point, as a JointState or an array) is no rate: taken.
    latch.command(11 * S, _angles((11.0, -2.9)))
    assert latch.at(11 * S)[:2] == (-2.9, 0.0)


def test_a_joint_state_commands_velocities_are_checked_not_latched_its_value_stands_still():
    latch = impedance_latch()
    latch.command(S, [CommandPoint(S, (0.2, 12.0, 1.5), (0.5, 1.0, None))])
    # theta_d 0.2 and S_d 12 stay put, so their rates are zero: on arrival and 100 s later (a
    # latched 0.5 rad/s would be a standing feed-forward bias downstream).
    assert latch.at(S) == ImpedanceSetpoint(0.2, 0.0, 12.0, 0.0, 1.5, 0.0)
    assert latch.at(101 * S) == ImpedanceSetpoint(0.2, 0.0, 12.0, 0.0, 1.5, 0.0)


def test_a_velocity_without_its_position_is_dropped():
    # torque_stiffness, no positions at all: the pseudo-joint's velocity 1e9 is no S_d's rate
    # (not given: not read, not even checked), the knee's NaN velocity is not used either.
    values, rates = joints(
        "torque_stiffness", names=NAMES[:2], velocities=[math.nan, 1e9], efforts=[3.0, 0.0]
    )
    assert values == (3.0, None) and rates == (None, None)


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
    latch.configure((None, 5.0), 0.0)  # live change to "latch forever", before a trip
    assert latch.at(10_000 * S) == JointSetpoint(2.0, 0.0, 6.0, 0.0) and latch.state == ACTIVE


@pytest.mark.parametrize("new_timeout_s", [0.0, 100.0])
def test_a_tripped_dead_man_stays_tripped_until_a_new_command_whatever_the_timeout(
    new_timeout_s,
):
    latch = CommandLatch("torque_stiffness", (None, 5.0), timeout_s=0.5)
    latch.command(S, [CommandPoint(S, (2.0, 6.0), (None, None))])
    assert latch.at(2 * S) is None and latch.state == TIMED_OUT  # deadline 1.5 s
    # The timeout turned off or raised past now at run time: still nothing, still one trip.
    latch.configure((None, 5.0), new_timeout_s)
    assert latch.at(int(2.1 * S)) is None and latch.state == TIMED_OUT
    assert latch.timeouts == 1
    latch.command(3 * S, [CommandPoint(3 * S, (1.0, None), (None, None))])  # a new command
    assert latch.state == ACTIVE and latch.at(int(3.4 * S)) == JointSetpoint(1.0, 0.0, 6.0, 0.0)


def test_the_deadline_is_tested_against_now_whatever_the_samples_stamp():
    latch = CommandLatch("torque_stiffness", (None, 5.0), timeout_s=0.5)
    latch.command(100 * S, [CommandPoint(100 * S, (2.0, 6.0), (None, None))])
    # Samples stamped in another epoch (1 s): sampled there (the path's first values, still).
    assert latch.at(int(100.4 * S), 1 * S) == JointSetpoint(2.0, 0.0, 6.0, 0.0)
    # The node's clock past the deadline (100.5 s) trips it, though the sample says 2 s.
    assert latch.at(int(100.6 * S), 2 * S) is None and latch.state == TIMED_OUT


def test_clear_forgets_the_command_until_the_next_one_and_keeps_the_counts():
    latch = CommandLatch("torque_stiffness", (None, 5.0), timeout_s=0.5)
    latch.command(S, [CommandPoint(S, (2.0, 6.0), (None, None))])
    latch.clear()  # a (re)activation
    assert latch.state == NO_COMMAND and latch.at(S) is None and latch.commands == 1
    # The next command starts afresh: S_d from its fallback, not the 6 of before.
    latch.command(2 * S, [CommandPoint(2 * S, (1.0, None), (None, None))])
    assert latch.at(2 * S) == JointSetpoint(1.0, 0.0, 5.0, 0.0)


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
