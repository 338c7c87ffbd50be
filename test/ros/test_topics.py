"""Array layouts: stamp and values survive a round trip; another layout is refused."""

import math

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from pam_joint_msgs_py.topics import (
    MUSCLE_TARGET_LAYOUT,
    VALVE_DUTY_LAYOUT,
    LayoutError,
    all_topics,
    markdown_table,
)


def test_round_trip_through_cdr():
    message = VALVE_DUTY_LAYOUT.pack(12_345_678_901, (0.25, 0.0))
    back = deserialize_message(serialize_message(message), Float64MultiArray)
    assert VALVE_DUTY_LAYOUT.unpack(back) == (12_345_678_901, (0.25, 0.0))


def test_other_layout_or_length_is_refused():
    message = MUSCLE_TARGET_LAYOUT.pack(1, (1.0, 2.0, 3.0, 4.0, 0.0))
    with pytest.raises(LayoutError):
        VALVE_DUTY_LAYOUT.unpack(message)
    message = VALVE_DUTY_LAYOUT.pack(1, (0.1, 0.0))
    message.layout.dim[0].label = "inlet,exhaust"
    message.data = [0.0, 1.0, 0.1, 0.0]
    with pytest.raises(LayoutError, match="label"):
        VALVE_DUTY_LAYOUT.unpack(message)
    message.data = [float("nan"), 0.0, 0.1, 0.0]
    message.layout.dim[0].label = VALVE_DUTY_LAYOUT.label
    with pytest.raises(LayoutError, match="stamp"):
        VALVE_DUTY_LAYOUT.unpack(message)


@pytest.mark.parametrize(
    "seconds, nanoseconds",
    [
        (float("nan"), 0.0),
        (0.0, float("nan")),
        (float("inf"), 0.0),
        (-1.0, 0.0),
        (0.0, -1.0),
        (0.0, 1e9),
    ],
)
def test_serialized_message_with_an_invalid_stamp_is_refused(seconds, nanoseconds):
    """The bytes path (what the nodes subscribe to) checks the stamp as the message path does."""
    message = VALVE_DUTY_LAYOUT.pack(0, (0.1, 0.0))
    message.data = [seconds, nanoseconds, 0.1, 0.0]
    with pytest.raises(LayoutError, match="stamp"):
        VALVE_DUTY_LAYOUT.deserialize(serialize_message(message))


def test_serialized_message_at_the_stamp_bounds_is_read():
    for stamp_ns in (0, 999_999_999, 4_000_000_000 * 1_000_000_000 + 999_999_999):
        assert VALVE_DUTY_LAYOUT.deserialize(
            VALVE_DUTY_LAYOUT.serialize(stamp_ns, (0.1, 0.0))
        ) == (stamp_ns, (0.1, 0.0))


def test_topic_names_are_relative_except_clock():
    names = [t.name for t in all_topics()]
    assert len(names) == len(set(names))
    assert [n for n in names if n.startswith("/")] == ["/clock", "/diagnostics"]
    assert "muscle_1/valve_duty" in markdown_table()


def test_direct_serialization_equals_rclpy_serialization():
    """Same length and same decoded message.

    Padding bytes are unspecified in CDR, so not compared.
    """
    for layout in (VALVE_DUTY_LAYOUT, MUSCLE_TARGET_LAYOUT):
        values = tuple(0.5 + i for i in range(len(layout.fields) - 2))
        ours = layout.serialize(98_765_432_101, values)
        reference = serialize_message(layout.pack(98_765_432_101, values))
        assert len(ours) == len(reference)
        assert deserialize_message(ours, Float64MultiArray) == layout.pack(98_765_432_101, values)
        assert layout.unpack(deserialize_message(ours, Float64MultiArray)) == (
            98_765_432_101,
            values,
        )


def test_direct_cdr_equals_rclpy_for_the_standard_messages():
    """The simulator's bytes decode as rclpy would.

    Parse also reads any valid message, ours or not.
    """
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from pam_joint_msgs_py.cdr import JointNotInMessage, JointStateCodec, serialize_clock

    stamp_ns = 12 * 1_000_000_000 + 345
    assert deserialize_message(serialize_clock(stamp_ns), Clock).clock.nanosec == 345
    joint = JointStateCodec("", "joint")
    message = deserialize_message(joint.serialize(stamp_ns, 0.1, -0.2, 6.8), JointState)
    assert (
        list(message.name),
        list(message.position),
        list(message.velocity),
        list(message.effort),
    ) == (["joint"], [0.1], [-0.2], [6.8])
    assert joint.parse(joint.serialize(stamp_ns, 0.1, -0.2, 6.8)) == (stamp_ns, 0.1, -0.2, 6.8)
    several = JointState()
    several.name, several.position, several.velocity = ["elbow", "wrist"], [0.3, 0.4], []
    stamp, position, velocity, effort = JointStateCodec("", "wrist").parse(
        serialize_message(several)
    )
    assert (stamp, position) == (0, 0.4) and math.isnan(velocity) and math.isnan(effort)
    # another joint's message, even one of exactly our frame's size, is never read as ours
    with pytest.raises(JointNotInMessage, match="no joint 'joint'"):
        joint.parse(serialize_message(several))
    other = JointStateCodec("", "jo1nt").serialize(stamp_ns, 0.5, 0.0, 0.0)
    assert len(other) == joint.size
    with pytest.raises(JointNotInMessage):
        joint.parse(other)
