"""Topics, their message types and the layouts of their Float64MultiArray payloads.

Names are relative (one namespace holds one joint); only /clock is absolute.
Every Float64MultiArray of the graph carries its stamp in its first two fields
(``stamp_sec``, ``stamp_nanosec``, exact integers in float64) and one
dimension whose label lists the fields, e.g.
``stamp_sec,stamp_nanosec,inlet_duty,exhaust_duty``. ``unpack`` checks size
and label, so a message of another layout is rejected, never misread. The external command
topics (``command/...``) take what a robot stack sends instead: a JointTrajectory, a JointState,
or a plain array of values with no stamp (stamped on arrival).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from functools import cached_property

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory

STAMP_FIELDS = ("stamp_sec", "stamp_nanosec")


class LayoutError(ValueError):
    """A message does not have the layout its topic promises."""


def _stamp_ns(seconds: float, nanoseconds: float) -> int:
    """Return the stamp fields as integer nanoseconds.

    Raise LayoutError unless they are finite, non-negative, ns < 1e9.
    """
    # NaN fails every comparison, so the bounds refuse non-finite fields too (cheaper than isfinite
    # calls).
    if not (0.0 <= seconds < math.inf and 0.0 <= nanoseconds < 1e9):
        raise LayoutError(f"invalid stamp ({seconds}, {nanoseconds})")
    return int(seconds) * 1_000_000_000 + int(nanoseconds)


@dataclass(frozen=True)
class ArrayLayout:
    """Named fields of a Float64MultiArray, stamp first."""

    fields: tuple
    units: tuple

    @property
    def label(self) -> str:
        return ",".join(self.fields)

    @cached_property
    def _cdr_prefix(self) -> bytes:
        """CDR (little endian) of everything before the float64 values.

        That is the layout and the data length.
        """
        label = self.label.encode() + b"\0"
        body = struct.pack("<II", 1, len(label)) + label
        body += b"\0" * (-len(body) % 4)
        body += struct.pack("<IIII", len(self.fields), len(self.fields), 0, len(self.fields))
        body += b"\0" * (-len(body) % 8)  # float64 aligns to 8 from the start of the body
        return b"\x00\x01\x00\x00" + body

    @cached_property
    def _cdr_values(self) -> struct.Struct:
        return struct.Struct(f"<{len(self.fields)}d")

    @cached_property
    def _cdr_message(self) -> struct.Struct:
        """The whole message: the prefix as one field, then the values.

        One pack instead of pack and join.
        """
        return struct.Struct(f"<{len(self._cdr_prefix)}s{len(self.fields)}d")

    def serialize(self, stamp_ns: int, values) -> bytes:
        """Return the serialized message :meth:`pack` would give, built directly (publish it raw).

        rclpy converts a message object to C before the middleware serializes it; handing it the
        bytes skips that conversion, a large share of a publish's CPU (test_topics checks the
        bytes).
        """
        return self._cdr_message.pack(
            self._cdr_prefix,
            float(stamp_ns // 1_000_000_000),
            float(stamp_ns % 1_000_000_000),
            *values,
        )

    def pack(self, stamp_ns: int, values) -> Float64MultiArray:
        """Return a message with the stamp [ns] and ``values`` (the fields after the stamp)."""
        message = Float64MultiArray()
        dimension = MultiArrayDimension()
        dimension.label = self.label
        dimension.size = len(self.fields)
        dimension.stride = len(self.fields)
        message.layout.dim = [dimension]
        message.data = [float(stamp_ns // 1_000_000_000), float(stamp_ns % 1_000_000_000), *values]
        return message

    def unpack(self, message: Float64MultiArray):
        """(stamp_ns, values after the stamp); raises LayoutError on a layout mismatch."""
        data = message.data
        if len(data) != len(self.fields):
            raise LayoutError(
                f"expected {len(self.fields)} values ({self.label}), got {len(data)}"
            )
        dims = message.layout.dim
        if len(dims) != 1 or dims[0].label != self.label:
            got = dims[0].label if dims else "no dimension"
            raise LayoutError(f"layout label {got!r} is not {self.label!r}")
        return _stamp_ns(data[0], data[1]), tuple(data[2:])

    def deserialize(self, data: bytes):
        """Return (stamp_ns, values) from a serialized message (subscribe with raw=True).

        Raise LayoutError if the message is not ours. A message of this layout is the fixed prefix
        followed by the values, so checking the prefix checks dimension label, size and data length
        at once.
        """
        prefix = self._cdr_prefix
        if len(data) != len(prefix) + self._cdr_values.size or not data.startswith(prefix):
            from rclpy.serialization import deserialize_message

            try:
                message = deserialize_message(data, Float64MultiArray)
            except Exception as error:  # not even a Float64MultiArray
                raise LayoutError(f"not a Float64MultiArray: {error}") from error
            return self.unpack(
                message
            )  # raises the precise LayoutError (or accepts big-endian CDR)
        values = self._cdr_values.unpack_from(data, len(prefix))
        return _stamp_ns(values[0], values[1]), values[2:]


def _layout(*fields_and_units) -> ArrayLayout:
    fields = STAMP_FIELDS + tuple(f for f, _ in fields_and_units)
    units = ("s", "ns") + tuple(u for _, u in fields_and_units)
    return ArrayLayout(fields, units)


JOINT_SETPOINT_LAYOUT = _layout(
    ("torque_nm", "N m"),
    ("torque_rate_nm_per_s", "N m/s"),
    ("stiffness_nm_per_rad", "N m/rad"),
    ("stiffness_rate_nm_per_rad_s", "N m/(rad s)"),
)
IMPEDANCE_SETPOINT_LAYOUT = _layout(
    ("angle_rad", "rad"),
    ("angle_rate_rad_per_s", "rad/s"),
    ("stiffness_nm_per_rad", "N m/rad"),
    ("stiffness_rate_nm_per_rad_s", "N m/(rad s)"),
    ("feedforward_torque_nm", "N m"),
    ("feedforward_torque_rate_nm_per_s", "N m/s"),
)
MUSCLE_FORCE_SETPOINT_LAYOUT = _layout(
    ("force_1_n", "N"),
    ("force_1_rate_n_per_s", "N/s"),
    ("force_2_n", "N"),
    ("force_2_rate_n_per_s", "N/s"),
)
MUSCLE_TARGET_LAYOUT = _layout(
    ("force_n", "N"),
    ("pressure_pa", "Pa"),
    ("pressure_rate_pa_per_s", "Pa/s"),
    ("length_m", "m"),
    ("projected", "0/1"),
)
MUSCLE_SENSORS_LAYOUT = _layout(("pressure_pa", "Pa"), ("force_n", "N"))
EXCITATION_LAYOUT = _layout(("control_input", "0..1"), ("frequency_hz", "Hz"))
VALVE_DUTY_LAYOUT = _layout(("inlet_duty", "0..1"), ("exhaust_duty", "0..1"))
CONTROLLER_STATE_LAYOUT = _layout(
    ("control_input", "0..1"),
    ("equivalent_input", "0..1"),
    ("switching_input", "duty"),
    ("surface_pa", "Pa"),
    ("integral_pa", "Pa"),
)
TRUE_STATE_LAYOUT = _layout(
    ("angle_rad", "rad"),
    ("velocity_rad_per_s", "rad/s"),
    ("pressure_1_pa", "Pa"),
    ("pressure_2_pa", "Pa"),
    ("force_1_n", "N"),
    ("force_2_n", "N"),
    ("length_1_m", "m"),
    ("length_2_m", "m"),
    ("torque_nm", "N m"),
    ("stiffness_nm_per_rad", "N m/rad"),
    ("inlet_1_open", "fraction"),
    ("exhaust_1_open", "fraction"),
    ("inlet_2_open", "fraction"),
    ("exhaust_2_open", "fraction"),
    ("closed_valve_stiffness_nm_per_rad", "N m/rad"),
)
PLANT_STATUS_LAYOUT = _layout(
    ("steps", "count"),
    ("lockstep_timeouts", "count"),
    ("rejected_duty_commands", "count"),
    ("both_open_commands", "count"),
    ("both_open_physical_steps", "count"),
    ("max_pressure_pa", "Pa"),
    ("finished", "0/1"),
    ("muscle_1_safe", "0/1"),
    ("muscle_2_safe", "0/1"),
    ("command_watchdog_trips", "count"),
    # real time: periods whose duties came more than a period after their sample, or never, or
    # that had no sample (scored 0.1 s after the sample); 0 in lockstep
    ("late_periods", "count"),
    # the oldest duty a commanded muscle's valves ran on in a step since the previous status: the
    # step's start minus the duty's stamp (the sample's it answered; open loop, the excitation's);
    # 0 while every duty comes before its step, a period per late one, the length of a stall of
    # the loop or the machine, or of a controller's silence until the watchdog trips
    ("oldest_duty_age_s", "s"),
)


@dataclass(frozen=True)
class Topic:
    """One topic of the graph."""

    name: str
    msg_type: type
    type_name: str
    publisher: str
    subscribers: str
    description: str
    layout: ArrayLayout | None = None
    # A controller output's readers in a joint's graph, by node name (``subscribers`` says it for
    # people): whom, with a recorder, its writer must have matched before a recorded run starts
    # (the bringup's start gate). Left empty for the other topics.
    readers: tuple = ()


def muscle_topic(muscle_index: int, leaf: str) -> str:
    """Return the relative per-muscle topic name.

    For example muscle_topic(1, 'sensors') -> 'muscle_1/sensors'.
    """
    return f"muscle_{muscle_index}/{leaf}"


CLOCK = Topic(
    "/clock",
    Clock,
    "rosgraph_msgs/msg/Clock",
    "plant_simulator (lockstep)",
    "all (use_sim_time)",
    "simulated time, one tick per clock_period_s (10 ms; the steps go by stamps)",
)
JOINT_STATES = Topic(
    "joint_states",
    JointState,
    "sensor_msgs/msg/JointState",
    "plant_simulator",
    "allocator, reference_generator (input_sync exact)",
    "encoder angle [rad], its difference quotient [rad/s], torque from the load cells [N m]",
)
JOINT_SETPOINT = Topic(
    "joint_setpoint",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "reference_generator",
    "allocator",
    "torque and stiffness setpoint with rates",
    JOINT_SETPOINT_LAYOUT,
    readers=("allocator",),
)
IMPEDANCE_SETPOINT = Topic(
    "impedance_setpoint",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "reference_generator (impedance)",
    "allocator (impedance)",
    "equilibrium angle, stiffness and feed-forward torque with rates; the allocator commands "
    "torque S_d (theta_d - theta) + T_ff and stiffness S_d at the measured angle theta",
    IMPEDANCE_SETPOINT_LAYOUT,
    readers=("allocator",),
)
MUSCLE_FORCE_SETPOINT = Topic(
    "muscle_force_setpoint",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "reference_generator",
    "allocator",
    "per-muscle force setpoint with rates (Fig. 6)",
    MUSCLE_FORCE_SETPOINT_LAYOUT,
    readers=("allocator",),
)
# Which setpoint topic carries each reference mode (open_loop has none: the excitation goes to
# the controllers directly).
SETPOINT_TOPIC_OF_MODE = {
    "torque_stiffness": JOINT_SETPOINT,
    "muscle_force": MUSCLE_FORCE_SETPOINT,
    "impedance": IMPEDANCE_SETPOINT,
}

# External commands (reference_generator with command_source external; core/external_commands.py
# maps the fields). One joint and a stiffness pseudo-joint (its position is S_d [N m/rad], named by
# stiffness_joint_name, '<joint>_stiffness' by default).
_COMMAND_READER = "reference_generator (command_source external)"
_COMMAND_LATCH = (
    "; a signal left out keeps its last commanded value (at first: command_stiffness_nm_per_rad, "
    "command_feedforward_torque_nm); latched (republished) until the next command on any command "
    "topic, or until command_timeout_s passed after it and its last point on the node's clock "
    "(then not published, the allocator holds, then ramps to safe, until a new command is "
    "accepted); rejected (counted, the last good one stays) when any rate it implies exceeds "
    "20 rad/s, 1e4 N m/(rad s) or 1e4 N m/s; ignored (counted: commands_ignored_inactive) while "
    "the node is not active, and each activation starts with no command; read in order, every "
    "one (reliable, keep-last 1000, whatever input_sync)"
)
JOINT_TRAJECTORY_COMMAND = Topic(
    "command/joint_trajectory",
    JointTrajectory,
    "trajectory_msgs/msg/JointTrajectory",
    "external (robot stack)",
    _COMMAND_READER,
    "points for the joint and its stiffness pseudo-joint: impedance: position theta_d [rad], "
    "effort T_ff [N m]; torque_stiffness: effort T_d [N m]; both: pseudo-joint position S_d "
    "[N m/rad]. Point i applies at header.stamp (0: on arrival) + time_from_start; between "
    "points linear, the slope its rate (each slope checked, from the setpoint at arrival to the "
    "first point too); sampled at arrival on its own time base: one under way starts where it "
    "is now, between the last due point and the next, at that slope; one that ended up to 0.5 s "
    "ago applies its last point at once; one that ended longer ago (late, or a clock behind the "
    "node's), or with a point more than 600 s ahead, is rejected" + _COMMAND_LATCH,
)
JOINT_STATE_COMMAND = Topic(
    "command/joint_state",
    JointState,
    "sensor_msgs/msg/JointState",
    "external (robot stack)",
    _COMMAND_READER,
    "the joint and its stiffness pseudo-joint, applied on arrival: as command/joint_trajectory; "
    "velocities (theta_d [rad/s], S_d [N m/(rad s)]) are checked, not applied: the latched "
    "value stands still, rate 0 (a velocity without its position is dropped)" + _COMMAND_LATCH,
)
ARRAY_COMMAND = Topic(
    "command/array",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "external (robot stack, ros2 topic pub)",
    _COMMAND_READER,
    "plain values, no stamp (stamped on arrival), no label needed (one given must name the "
    "fields): torque_stiffness: torque_nm [N m], then stiffness_nm_per_rad [N m/rad]; "
    "impedance: angle_rad [rad], then stiffness_nm_per_rad [N m/rad], then "
    "feedforward_torque_nm [N m]; the first one alone or more" + _COMMAND_LATCH,
)
COMMAND_TOPICS = (JOINT_TRAJECTORY_COMMAND, JOINT_STATE_COMMAND, ARRAY_COMMAND)

TRUE_STATE = Topic(
    "plant/true_state",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "plant_simulator",
    "analysis only",
    "noise-free plant state; valve fractions over the last period; sent only while subscribed",
    TRUE_STATE_LAYOUT,
)

DIAGNOSTICS = Topic(
    "/diagnostics",
    DiagnosticArray,
    "diagnostic_msgs/msg/DiagnosticArray",
    "every node",
    "recorder, operators",
    "health: OK, WARN, ERROR or STALE with counters, at 1 Hz and on change",
)
PLANT_STATUS = Topic(
    "plant/status",
    Float64MultiArray,
    "std_msgs/msg/Float64MultiArray",
    "plant_simulator",
    "analysis, bringup",
    "simulator counters at 10 Hz of simulated time and at the end",
    PLANT_STATUS_LAYOUT,
)


def muscle_topics(muscle_index: int) -> dict:
    """Return the per-muscle topics of muscle 1 or 2, keyed by leaf name."""
    return {
        "sensors": Topic(
            muscle_topic(muscle_index, "sensors"),
            Float64MultiArray,
            "std_msgs/msg/Float64MultiArray",
            "plant_simulator",
            f"smc_{muscle_index}",
            "the muscle's gauge pressure sensor and load cell, sampled together",
            MUSCLE_SENSORS_LAYOUT,
        ),
        "target": Topic(
            muscle_topic(muscle_index, "target"),
            Float64MultiArray,
            "std_msgs/msg/Float64MultiArray",
            "allocator",
            f"smc_{muscle_index}",
            "force and pressure target (eq 11), pressure rate",
            MUSCLE_TARGET_LAYOUT,
            readers=(f"smc_{muscle_index}",),
        ),
        "excitation": Topic(
            muscle_topic(muscle_index, "excitation"),
            Float64MultiArray,
            "std_msgs/msg/Float64MultiArray",
            "reference_generator (open_loop)",
            f"smc_{muscle_index} (open_loop)",
            "average-model input u (eq 12) driven open loop "
            "and the sweep frequency it measures (0: settling); identification, Fig. 5",
            EXCITATION_LAYOUT,
            readers=(f"smc_{muscle_index}",),
        ),
        "valve_duty": Topic(
            muscle_topic(muscle_index, "valve_duty"),
            Float64MultiArray,
            "std_msgs/msg/Float64MultiArray",
            f"smc_{muscle_index}",
            "plant_simulator",
            "inlet and exhaust valve duty cycles, never both > 0",
            VALVE_DUTY_LAYOUT,
            readers=("plant_simulator",),
        ),
        "controller_state": Topic(
            muscle_topic(muscle_index, "controller_state"),
            Float64MultiArray,
            "std_msgs/msg/Float64MultiArray",
            f"smc_{muscle_index}",
            "analysis only",
            "sliding-mode law internals (eq 14'-19); sent only while subscribed",
            CONTROLLER_STATE_LAYOUT,
        ),
    }


def all_topics() -> list:
    """Every topic of one joint's graph, /clock included."""
    topics = [
        CLOCK,
        DIAGNOSTICS,
        JOINT_STATES,
        JOINT_SETPOINT,
        IMPEDANCE_SETPOINT,
        MUSCLE_FORCE_SETPOINT,
        *COMMAND_TOPICS,
        TRUE_STATE,
        PLANT_STATUS,
    ]
    for index in (1, 2):
        topics.extend(muscle_topics(index).values())
    return topics


def markdown_table() -> str:
    lines = ["| topic | type | from | to | content |", "|---|---|---|---|---|"]
    for topic in all_topics():
        content = topic.description
        if topic.layout is not None:
            fields = [f"{f} [{u}]" for f, u in zip(topic.layout.fields, topic.layout.units)][2:]
            content += ": " + ", ".join(fields)
        lines.append(
            f"| `{topic.name}` | {topic.type_name} | {topic.publisher} | "
            f"{topic.subscribers} | {content} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
