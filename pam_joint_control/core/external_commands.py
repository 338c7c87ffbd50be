"""Commands from outside the graph as setpoints: field mapping, trajectories, latch, dead-man.

No rclpy: ros/command_inputs.py turns the messages (trajectory_msgs/JointTrajectory,
sensor_msgs/JointState, a plain std_msgs/Float64MultiArray) into the plain sequences these
functions take; the reference generator publishes what :class:`CommandLatch` gives.

A command sets the signals of the mode (setpoints.SIGNALS_OF_MODE), in that order:

- torque_stiffness: (torque T_d [N m], stiffness S_d [N m/rad]);
- impedance: (equilibrium angle theta_d [rad], stiffness S_d [N m/rad], feed-forward torque
  T_ff [N m]).

From joints (a JointState or a trajectory point): impedance takes theta_d from the joint's
position (required), T_ff from its effort; torque_stiffness takes T_d from the joint's effort
(required). Both take S_d from the position of the stiffness pseudo-joint (e.g.
``<joint>_stiffness``, as variable-stiffness actuator packages name it). Velocities are checked
(finite, within CommandLimits' rates), not applied: the latch's rates are the slopes of its path,
zero once a command's last point is reached. A signal a command does not give keeps its value
at the command's arrival (the last commanded), or, before any command gave it, its fallback (the
node's parameters). A field the mode does not use is not read, not even checked
(torque_stiffness ignores the joint's position).

Times are integer nanoseconds of the node's clock; rates are per second.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

from pam_joint_control.core.setpoints import SIGNALS_OF_MODE, ImpedanceSetpoint, JointSetpoint

COMMAND_SOURCES = ("generator", "external")
# The modes an external command can drive (per-muscle forces and open-loop excitation are
# identification experiments, not commands a robot stack gives).
EXTERNAL_COMMAND_MODES = ("torque_stiffness", "impedance")
# Where each signal of a mode comes from in a JointState or trajectory point, and its unit.
_SIGNAL_UNITS = {"angle": "rad", "stiffness": "N m/rad", "torque": "N m"}


class CommandRejected(ValueError):
    """A command that is not applied; the message says why (counted by the node)."""


class CommandLimits(NamedTuple):
    """Beyond these a command is not a request but garbage: rejected, with the reason.

    The angle and torque bounds are those of the built-in references (the reference generator's
    ``angle_*`` and ``torque_*`` parameters); a negative stiffness is no spring a muscle pair
    makes.

    The rate bounds apply to every rate a command implies, not only to the ones it gives (a
    JointState's velocities): the slope of every segment of a trajectory, from the setpoint at
    its arrival to its first point too. They are several times what a muscle pair does (a few
    rad/s; the full stiffness range in about a second) and keep what the allocator makes of a
    rate bounded: it carries theta_d, S_d and T forward by rate x age, up to 10 ms, so 20 rad/s
    moves theta_d at most 0.2 rad. Steeper is a planner's time base gone wrong (points 1 ms apart
    at +-2.9 rad: -5800 rad/s), not a motion: the command is rejected. A step (a JointState, a
    plain array, the points already due) is no rate and is applied at once.
    """

    max_abs_angle_rad: float = 3.0
    max_abs_torque_nm: float = 200.0
    max_stiffness_nm_per_rad: float = 1e3
    max_abs_angle_rate_rad_per_s: float = 20.0  # -3 to 3 rad in 0.3 s
    max_abs_stiffness_rate_nm_per_rad_s: float = 1e4  # 0 to 1e3 N m/rad in 0.1 s
    max_abs_torque_rate_nm_per_s: float = 1e4  # -200 to 200 N m in 40 ms
    max_points: int = 10_000
    # A point further ahead than this is taken for another clock's stamp (a wall-clock stamp on a
    # sim-time graph would otherwise hold the first point for decades and keep the dead-man off).
    max_horizon_s: float = 600.0
    # A stamped trajectory whose last point was due longer ago than this is rejected (as
    # joint_trajectory_controller rejects one that ends in the past): delivered far too late, or
    # stamped by a clock behind the node's (a sim-time stamp on a wall-clock graph). Within it a
    # trajectory that has ended applies its last point at once (a "go there now" stamped by the
    # sender, delivered a little late).
    max_late_s: float = 0.5


class CommandPoint(NamedTuple):
    """One point of a command: when it applies [ns, node clock], its signals and their rates.

    ``values`` and ``rates`` follow SIGNALS_OF_MODE[mode]; None where the command gives nothing.
    """

    time_ns: int
    values: tuple
    rates: tuple


def _check_value(name: str, value: float, limits: CommandLimits) -> None:
    if not math.isfinite(value):
        raise CommandRejected(f"non-finite {name}: {value}")
    if name == "angle" and abs(value) > limits.max_abs_angle_rad:
        raise CommandRejected(
            f"implausible angle {value:g} rad (|theta_d| > {limits.max_abs_angle_rad:g})"
        )
    if name == "torque" and abs(value) > limits.max_abs_torque_nm:
        raise CommandRejected(
            f"implausible torque {value:g} N m (|T| > {limits.max_abs_torque_nm:g})"
        )
    if name == "stiffness" and not 0.0 <= value <= limits.max_stiffness_nm_per_rad:
        raise CommandRejected(
            f"implausible stiffness {value:g} N m/rad "
            f"(outside [0, {limits.max_stiffness_nm_per_rad:g}])"
        )


def _check_rate(name: str, rate: float, limits: CommandLimits) -> None:
    if not math.isfinite(rate):
        raise CommandRejected(f"non-finite {name} rate: {rate}")
    bound = {
        "angle": limits.max_abs_angle_rate_rad_per_s,
        "stiffness": limits.max_abs_stiffness_rate_nm_per_rad_s,
        "torque": limits.max_abs_torque_rate_nm_per_s,
    }[name]
    if abs(rate) > bound:
        raise CommandRejected(
            f"implausible {name} rate {rate:g} {_SIGNAL_UNITS[name]}/s (|rate| > {bound:g})"
        )


def _require_mode(mode: str) -> tuple:
    if mode not in EXTERNAL_COMMAND_MODES:
        raise ValueError(f"external commands need mode in {EXTERNAL_COMMAND_MODES}, not {mode!r}")
    return SIGNALS_OF_MODE[mode]


def signals_from_joints(
    mode: str,
    joint_name: str,
    stiffness_joint_name: str,
    names,
    positions,
    velocities,
    efforts,
    limits: CommandLimits = CommandLimits(),
):
    """Return (values, rates) of the mode's signals from one JointState or trajectory point.

    ``names`` lists the joints; ``positions``, ``velocities`` and ``efforts`` are each empty (not
    given) or one per joint. A velocity without its position (the stiffness pseudo-joint's, in a
    message without positions) is dropped, not read: the rate of a value not given. Raises
    CommandRejected: another length, a repeated name, no joint ``joint_name`` (a message for
    other joints), the mode's required field missing (impedance: the joint's position,
    torque_stiffness: its effort), a used field non-finite or implausible.
    """
    signals = _require_mode(mode)
    names = list(names)
    arrays = (("positions", positions), ("velocities", velocities), ("efforts", efforts))
    for field, array in arrays:
        if len(array) not in (0, len(names)):
            raise CommandRejected(f"{len(array)} {field} for {len(names)} joints {names}")
    if len(set(names)) != len(names):
        raise CommandRejected(f"a joint named twice in {names}")
    if joint_name not in names:
        raise CommandRejected(f"no joint {joint_name!r} in command for {names}")
    joint = names.index(joint_name)
    stiffness_joint = names.index(stiffness_joint_name) if stiffness_joint_name in names else None

    def of(array, index):
        return float(array[index]) if index is not None and len(array) else None

    if mode == "impedance":
        given = {
            "angle": (of(positions, joint), of(velocities, joint)),
            "torque": (of(efforts, joint), None),
        }
        required, field = "angle", "position"
    else:
        given = {"torque": (of(efforts, joint), None)}
        required, field = "torque", "effort"
    given["stiffness"] = (of(positions, stiffness_joint), of(velocities, stiffness_joint))
    if given[required][0] is None:
        raise CommandRejected(f"no {field} for joint {joint_name!r}: mode {mode} needs it")
    values, rates = [], []
    for name in signals:
        value, rate = given[name]
        if value is None:
            rate = None  # the rate of a value not given: dropped
        else:
            _check_value(name, value, limits)
        if rate is not None:
            _check_rate(name, rate, limits)
        values.append(value)
        rates.append(rate)
    return tuple(values), tuple(rates)


def plain_field_names(mode: str) -> tuple:
    """Return the field names of the plain array command of ``mode``, in order.

    torque_stiffness: torque_nm, stiffness_nm_per_rad; impedance: angle_rad,
    stiffness_nm_per_rad, feedforward_torque_nm. A command gives the first one, two or three.
    """
    names = {
        "angle": "angle_rad",
        "stiffness": "stiffness_nm_per_rad",
        "torque": "torque_nm" if mode == "torque_stiffness" else "feedforward_torque_nm",
    }
    return tuple(names[signal] for signal in _require_mode(mode))


def signals_from_array(mode: str, data, label: str = "", limits: CommandLimits = CommandLimits()):
    """Return (values, rates) from a plain array command: the mode's signals in order, no stamp.

    ``data`` holds the first 1..n of plain_field_names(mode) (the rest are not given); ``label``,
    if not empty, must name exactly those fields, comma-separated (so a stamped contract message
    sent here by mistake is refused, not misread). Raises CommandRejected.
    """
    fields = plain_field_names(mode)
    data = [float(x) for x in data]
    if not 1 <= len(data) <= len(fields):
        raise CommandRejected(
            f"{len(data)} values: give 1 to {len(fields)} of {','.join(fields)} in that order"
        )
    if label and label != ",".join(fields[: len(data)]):
        raise CommandRejected(
            f"label {label!r} is not {','.join(fields[: len(data)])!r} (or empty)"
        )
    signals = _require_mode(mode)
    for name, value in zip(signals, data):
        _check_value(name, value, limits)
    values = tuple(data) + (None,) * (len(signals) - len(data))
    return values, (None,) * len(signals)


def trajectory_points(
    mode: str,
    joint_name: str,
    stiffness_joint_name: str,
    joint_names,
    points,
    stamp_ns: int,
    now_ns: int,
    limits: CommandLimits = CommandLimits(),
) -> list:
    """Return the CommandPoints of a JointTrajectory.

    ``points`` holds (time_from_start_ns, positions, velocities, efforts) per point. Point i
    applies at ``stamp_ns`` + its time_from_start, ``stamp_ns`` 0 meaning ``now_ns`` (as ROS
    does). Velocities are checked but not used: between points the signals move linearly, the
    slope their rate (CommandLatch.command checks the slopes). Raises CommandRejected: no points,
    more than limits.max_points, a negative or decreasing time_from_start, a point more than
    limits.max_horizon_s ahead, a stamped trajectory whose last point was due more than
    limits.max_late_s ago, or a point signals_from_joints rejects (the reason names the point).
    """
    if not points:
        raise CommandRejected("trajectory without points")
    if len(points) > limits.max_points:
        raise CommandRejected(f"{len(points)} points (more than {limits.max_points})")
    start_ns = stamp_ns if stamp_ns != 0 else now_ns
    result, previous_ns = [], 0
    for index, (from_start_ns, positions, velocities, efforts) in enumerate(points):
        if from_start_ns < previous_ns:
            raise CommandRejected(
                f"point {index}: time_from_start {from_start_ns * 1e-9:g} s "
                f"{'negative' if from_start_ns < 0 else 'before the point before it'}"
            )
        previous_ns = from_start_ns
        time_ns = start_ns + from_start_ns
        if time_ns - now_ns > limits.max_horizon_s * 1e9:
            raise CommandRejected(
                f"point {index} applies {(time_ns - now_ns) * 1e-9:.3g} s from now "
                f"(more than {limits.max_horizon_s:g} s: a stamp of another clock?)"
            )
        try:
            values, _rates = signals_from_joints(
                mode, joint_name, stiffness_joint_name, joint_names, positions, velocities,
                efforts, limits,
            )
        except CommandRejected as error:
            raise CommandRejected(f"point {index}: {error}") from None
        result.append(CommandPoint(time_ns, values, (None,) * len(values)))
    late_ns = now_ns - result[-1].time_ns
    if late_ns > limits.max_late_s * 1e9:
        raise CommandRejected(
            f"ends in the past: its last point (point {len(result) - 1}) was due "
            f"{late_ns * 1e-9:.3g} s ago (more than {limits.max_late_s:g} s: delivered late, "
            "or a stamp of another clock?)"
        )
    return result


def setpoint_of(mode: str, values, rates):
    """Return the JointSetpoint (torque_stiffness) or ImpedanceSetpoint of the mode's signals.

    Both setpoint types list (value, rate) pairs in the mode's signal order.
    """
    fields = [x for pair in zip(values, rates) for x in pair]
    return ImpedanceSetpoint(*fields) if mode == "impedance" else JointSetpoint(*fields)


# CommandLatch.state
NO_COMMAND, ACTIVE, TIMED_OUT = "no_command", "active", "timed_out"


class _Knot(NamedTuple):
    time_ns: int
    values: tuple


def _interpolate(before: _Knot, after: _Knot, time_ns: int) -> tuple:
    """Return the values at ``time_ns`` on the segment ``before`` -> ``after`` (later)."""
    fraction = (time_ns - before.time_ns) / (after.time_ns - before.time_ns)
    return tuple(a + (b - a) * fraction for a, b in zip(before.values, after.values))


class CommandLatch:
    """The latched external command: a piecewise-linear path of knots, and its dead-man.

    Each accepted command replaces the path from its arrival (``now_ns``) on, the command sampled
    there: points already due are past (a trajectory between two points starts where it is now,
    between the last due point and the first ahead, on that segment's slope; one whose points are
    all due applies its last at once: a JointState and a plain array are one point due on
    arrival); the points ahead are reached linearly at their times, the slope being the rate;
    when no point is due, the path goes from the setpoint at arrival (before the first command:
    the first point's values, held) to the first point. After the last point the signals stay
    (latched) with rate zero. Signals a point does not give keep the value before it. A point's
    rates (a JointState's velocities) are checked, not applied: a latched value does not move, so
    its rate is zero (a rate with a value standing still is a feed-forward bias downstream).

    A command is rejected (CommandRejected, the latch unchanged) when a segment's slope (between
    two of its points, or from the setpoint at arrival to its first point) exceeds ``limits``'
    rate bounds, or two points at one time differ.

    Dead-man: with ``timeout_s`` > 0, once ``timeout_s`` has passed since the later of the last
    command's arrival and its last point, :meth:`at` gives None (nothing to publish) until the next
    command is accepted: the allocator's supervision (hold, then ramp to its safe setpoint) takes
    over. Raising the timeout or setting it to 0 afterwards does not bring a tripped command back.
    """

    def __init__(
        self, mode: str, fallback_values, timeout_s: float = 0.0, limits=CommandLimits()
    ):
        """``fallback_values``: each signal before any command gave it (None: always given)."""
        self.signals = _require_mode(mode)
        self.mode = mode
        self.limits = limits
        self.configure(fallback_values, timeout_s)
        self.clear()
        self.commands = 0
        self.timeouts = 0

    def clear(self) -> None:
        """Forget the command (state NO_COMMAND, nothing to publish); the counts stay."""
        self.knots = []
        self.times_ns = []
        self.deadline_ns = None  # after this, with a timeout, the command is dead
        self.state = NO_COMMAND

    def configure(self, fallback_values, timeout_s: float) -> None:
        """Set the fallbacks and the dead-man timeout [s] (0: latch forever); the path stays.

        A command that has timed out stays timed out (until the next command).
        """
        if len(fallback_values) != len(self.signals):
            raise ValueError(f"fallback_values needs one value per signal of {self.signals}")
        self.fallback_values = tuple(fallback_values)
        self.timeout_s = timeout_s
        if getattr(self, "knots", None):
            self._set_deadline(self.last_arrival_ns)

    def _set_deadline(self, arrival_ns: int) -> None:
        self.last_arrival_ns = arrival_ns
        end_ns = max(arrival_ns, self.knots[-1].time_ns)
        self.deadline_ns = end_ns + int(self.timeout_s * 1e9) if self.timeout_s > 0 else None

    def _check_slope(self, before: _Knot, after: _Knot, where: str) -> None:
        span_s = (after.time_ns - before.time_ns) * 1e-9
        for name, a, b in zip(self.signals, before.values, after.values):
            if a == b:
                continue
            if span_s <= 0.0:
                raise CommandRejected(
                    f"{where}: {name} steps from {a:g} to {b:g} {_SIGNAL_UNITS[name]} at one time"
                )
            try:
                _check_rate(name, (b - a) / span_s, self.limits)
            except CommandRejected as error:
                raise CommandRejected(f"{where}: {error}") from None

    def command(self, now_ns: int, points) -> None:
        """Apply a command that arrived at ``now_ns``: CommandPoints, in time order.

        Raises CommandRejected (the latch unchanged) for a slope beyond the limits.
        """
        if not points:
            raise ValueError("a command has at least one point")
        current = self._values_at(now_ns) if self.knots else None
        previous = current if current is not None else self.fallback_values
        filled = []
        for point in points:
            values = tuple(v if v is not None else p for v, p in zip(point.values, previous))
            if any(v is None for v in values):  # signals_from_* never let this through
                raise ValueError(f"command point without its required signal: {point}")
            filled.append(_Knot(point.time_ns, values))
            previous = values
        for index in range(1, len(filled)):
            self._check_slope(filled[index - 1], filled[index], f"point {index - 1} to {index}")
        first_ahead = bisect.bisect_right([knot.time_ns for knot in filled], now_ns)
        if first_ahead == len(filled):  # all due (a JointState, an array): the last, at once
            knots = [filled[-1]._replace(time_ns=now_ns)]
        elif first_ahead > 0:  # under way: where it is now, between the last due and the next
            before, after = filled[first_ahead - 1], filled[first_ahead]
            knots = [_Knot(now_ns, _interpolate(before, after, now_ns))] + filled[first_ahead:]
        elif current is not None:  # all ahead: from the setpoint now to the first point
            start = _Knot(now_ns, current)
            self._check_slope(start, filled[0], "the setpoint at arrival to point 0")
            knots = [start] + filled
        else:  # all ahead, no setpoint yet: the first point's values from now, still
            knots = [filled[0]._replace(time_ns=now_ns)] + filled
        self.knots = knots
        self.times_ns = [knot.time_ns for knot in knots]
        self._set_deadline(now_ns)
        self.state = ACTIVE
        self.commands += 1

    def _values_at(self, now_ns: int) -> tuple:
        return self._sample(now_ns)[0]

    def _sample(self, now_ns: int):
        knots = self.knots
        zeros = (0.0,) * len(self.signals)
        index = bisect.bisect_right(self.times_ns, now_ns)
        if index >= len(knots):  # after the last point: latched, still
            return knots[-1].values, zeros
        if index == 0:  # before the path's start (a clock gone back): its first values, still
            return knots[0].values, zeros
        before, after = knots[index - 1], knots[index]
        span_s = (after.time_ns - before.time_ns) * 1e-9  # > 0: bisect_right passes equal times
        rates = tuple((b - a) / span_s for a, b in zip(before.values, after.values))
        return _interpolate(before, after, now_ns), rates

    def at(self, now_ns: int, sample_ns: int | None = None):
        """Return the setpoint to publish, or None (no command yet, or timed out).

        ``now_ns``: the node's clock now, which the dead-man's deadline is tested against (the
        clock commands are stamped on arrival with); ``sample_ns``: the time the setpoint is for
        (input_sync exact: the joint_states sample's stamp), ``now_ns`` if None. The first call
        past the deadline moves ``state`` to TIMED_OUT and counts it in ``timeouts`` (the node
        reports that once); it stays TIMED_OUT until the next command.
        """
        if self.state != ACTIVE:
            return None
        if self.deadline_ns is not None and now_ns > self.deadline_ns:
            self.state = TIMED_OUT
            self.timeouts += 1
            return None
        values, rates = self._sample(now_ns if sample_ns is None else sample_ns)
        return setpoint_of(self.mode, values, rates)
