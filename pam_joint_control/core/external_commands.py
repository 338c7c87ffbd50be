"""Commands from outside the graph as setpoints: field mapping, trajectories, latch, dead-man.

No rclpy: ros/command_inputs.py turns the messages (trajectory_msgs/JointTrajectory,
sensor_msgs/JointState, a plain std_msgs/Float64MultiArray) into the plain sequences these
functions take; the reference generator publishes what :class:`CommandLatch` gives.

A command sets the signals of the mode (setpoints.SIGNALS_OF_MODE), in that order:

- torque_stiffness: (torque T_d [N m], stiffness S_d [N m/rad]);
- impedance: (equilibrium angle theta_d [rad], stiffness S_d [N m/rad], feed-forward torque
  T_ff [N m]).

From joints (a JointState or a trajectory point): impedance takes theta_d from the joint's
position (required), its rate from the joint's velocity (JointState only), T_ff from its effort;
torque_stiffness takes T_d from the joint's effort (required). Both take S_d from the position of
the stiffness pseudo-joint (e.g. ``<joint>_stiffness``, as variable-stiffness actuator packages
name it) and its rate from that joint's velocity (JointState only). A signal a command does not
give keeps its value at the command's arrival (the last commanded), or, before any command gave
it, its fallback (the node's parameters). A field the mode does not use is not read, not even
checked (torque_stiffness ignores the joint's position).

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
    """Beyond these a command is not a request but garbage: rejected.

    The angle and torque bounds are those of the built-in references (the reference generator's
    ``angle_*`` and ``torque_*`` parameters); a negative stiffness is no spring a muscle pair
    makes.
    """

    max_abs_angle_rad: float = 3.0
    max_abs_torque_nm: float = 200.0
    max_stiffness_nm_per_rad: float = 1e3
    max_abs_angle_rate_rad_per_s: float = 100.0
    max_abs_stiffness_rate_nm_per_rad_s: float = 1e5
    max_points: int = 10_000
    # A point further ahead than this is taken for another clock's stamp (a wall-clock stamp on a
    # sim-time graph would otherwise hold the first point for decades and keep the dead-man off).
    max_horizon_s: float = 600.0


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
    bound = (
        limits.max_abs_angle_rate_rad_per_s
        if name == "angle"
        else limits.max_abs_stiffness_rate_nm_per_rad_s
    )
    if abs(rate) > bound:
        raise CommandRejected(
            f"implausible {name} rate {rate:g} {_SIGNAL_UNITS[name]}/s (> {bound:g})"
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
    given) or one per joint. Raises CommandRejected: another length, a repeated name, no joint
    ``joint_name`` (a message for other joints), the mode's required field missing (impedance:
    the joint's position, torque_stiffness: its effort), a used field non-finite or implausible.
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
        if value is not None:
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
    slope their rate. Raises CommandRejected: no points, more than limits.max_points, a negative
    or decreasing time_from_start, a point more than limits.max_horizon_s ahead, or a point
    signals_from_joints rejects (the reason names the point).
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
    hold_rates: tuple  # the rates after the last knot (a JointState's velocities), else zeros


class CommandLatch:
    """The latched external command: a piecewise-linear path of knots, and its dead-man.

    Each accepted command replaces the path: it starts at the command's arrival from the signals
    there (the path sampled then; before the first command: the command's first point), points
    already due are applied at once (the latest of them), the others are reached linearly at their
    times, the slope being the rate. After the last point the signals stay (latched) with rate
    zero, or the command's own rates (a JointState's velocities). Signals a point does not give
    keep the value before it.

    Dead-man: with ``timeout_s`` > 0, once ``timeout_s`` has passed since the later of the last
    command's arrival and its last point, :meth:`at` gives None (nothing to publish) until the next
    command: the allocator's supervision (hold, then ramp to its safe setpoint) takes over.
    """

    def __init__(self, mode: str, fallback_values, timeout_s: float = 0.0):
        """``fallback_values``: each signal before any command gave it (None: always given)."""
        self.signals = _require_mode(mode)
        self.mode = mode
        self.knots = []
        self.times_ns = []
        self.deadline_ns = None  # after this, with a timeout, the command is dead
        self.configure(fallback_values, timeout_s)
        self.state = NO_COMMAND
        self.commands = 0
        self.timeouts = 0

    def configure(self, fallback_values, timeout_s: float) -> None:
        """Set the fallbacks and the dead-man timeout [s] (0: latch forever); the path stays."""
        if len(fallback_values) != len(self.signals):
            raise ValueError(f"fallback_values needs one value per signal of {self.signals}")
        self.fallback_values = tuple(fallback_values)
        self.timeout_s = timeout_s
        if self.knots:
            self._set_deadline(self.last_arrival_ns)

    def _set_deadline(self, arrival_ns: int) -> None:
        self.last_arrival_ns = arrival_ns
        end_ns = max(arrival_ns, self.knots[-1].time_ns)
        self.deadline_ns = end_ns + int(self.timeout_s * 1e9) if self.timeout_s > 0 else None

    def command(self, now_ns: int, points) -> None:
        """Apply a command that arrived at ``now_ns``: CommandPoints, in time order."""
        if not points:
            raise ValueError("a command has at least one point")
        current = self._values_at(now_ns) if self.knots else None
        previous = current if current is not None else self.fallback_values
        filled = []
        for point in points:
            values = tuple(v if v is not None else p for v, p in zip(point.values, previous))
            if any(v is None for v in values):  # signals_from_* never let this through
                raise ValueError(f"command point without its required signal: {point}")
            hold = tuple(r if r is not None else 0.0 for r in point.rates)
            filled.append(_Knot(point.time_ns, values, hold))
            previous = values
        due = [knot for knot in filled if knot.time_ns <= now_ns]
        ahead = [knot for knot in filled if knot.time_ns > now_ns]
        if due:
            start = due[-1]._replace(time_ns=now_ns)
        elif current is not None:
            start = _Knot(now_ns, current, (0.0,) * len(current))
        else:
            start = ahead[0]._replace(time_ns=now_ns)
        self.knots = [start] + ahead
        self.times_ns = [knot.time_ns for knot in self.knots]
        self._set_deadline(now_ns)
        self.state = ACTIVE
        self.commands += 1

    def _values_at(self, now_ns: int) -> tuple:
        return self._sample(now_ns)[0]

    def _sample(self, now_ns: int):
        knots = self.knots
        index = bisect.bisect_right(self.times_ns, now_ns)
        if index >= len(knots):
            last = knots[-1]
            return last.values, last.hold_rates
        if index == 0:  # before the path's start (a clock gone back): its first values, still
            return knots[0].values, (0.0,) * len(knots[0].values)
        before, after = knots[index - 1], knots[index]
        span_ns = after.time_ns - before.time_ns  # > 0: bisect_right passes equal times
        fraction = (now_ns - before.time_ns) / span_ns
        values = tuple(a + (b - a) * fraction for a, b in zip(before.values, after.values))
        rates = tuple((b - a) / (span_ns * 1e-9) for a, b in zip(before.values, after.values))
        return values, rates

    def at(self, now_ns: int):
        """Return the setpoint to publish at ``now_ns``, or None (no command yet, or timed out).

        The first call past the deadline moves ``state`` to TIMED_OUT and counts it in
        ``timeouts`` (the node reports that once).
        """
        if self.state == NO_COMMAND:
            return None
        if self.deadline_ns is not None and now_ns > self.deadline_ns:
            if self.state != TIMED_OUT:
                self.state = TIMED_OUT
                self.timeouts += 1
            return None
        if self.state == TIMED_OUT:  # the timeout was raised or turned off (live) since
            self.state = ACTIVE
        values, rates = self._sample(now_ns)
        return setpoint_of(self.mode, values, rates)
