"""Serialized (CDR, little endian) forms of the standard messages on the 1 kHz path.

They are built and read directly. rclpy turns a message object into C before the middleware
serializes it, and a taken message back into a Python object: a cost paid for every message,
several times a control step. For the fixed shapes we send (one clock stamp, one joint's state) the
bytes are a constant frame with the stamp and the numbers in known places. ``serialize`` fills the
frame; ``parse`` reads a message in that frame directly and any other one (another frame_id, more
joints, big endian) through rclpy, so every valid message is accepted. test_topics.py checks both
against rclpy's own serialization.
"""

from __future__ import annotations

import struct

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little endian, no options
_STAMP = struct.Struct("<iI")


def _pad(body: bytes, alignment: int) -> bytes:
    """Pad ``body`` (counted from the start of the message body) to ``alignment``."""
    return body + b"\0" * (-len(body) % alignment)


def _string(body: bytes, text: str) -> bytes:
    encoded = text.encode() + b"\0"
    return _pad(body, 4) + struct.pack("<I", len(encoded)) + encoded


def _stamp_ns(seconds: int, nanoseconds: int) -> int:
    return seconds * 1_000_000_000 + nanoseconds


def _stamp_fields(stamp_ns: int):
    return stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000


def serialize_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return ENCAPSULATION + _STAMP.pack(*_stamp_fields(stamp_ns))


class JointNotInMessage(ValueError):
    """A JointState without the joint a node reads (another joint's, on a shared topic)."""


class JointStateCodec:
    """sensor_msgs/JointState of one named joint: (stamp_ns, position, velocity, effort)."""

    def __init__(self, frame_id: str, joint_name: str):
        self.joint_name = joint_name
        body = _string(b"\0" * 8, frame_id)
        body = _pad(body, 4) + struct.pack("<I", 1)
        body = _string(body, joint_name)
        self.head = _pad(_pad(body, 4) + struct.pack("<I", 1), 8)[
            8:
        ]  # ... position count, aligned
        self.between = struct.pack("<I", 1) + b"\0" * 4  # next count, then align to 8
        # The whole frame as one struct: encapsulation, stamp, head, position, between, velocity,
        # between, effort.
        self._frame = struct.Struct(
            f"<4siI{len(self.head)}sd{len(self.between)}sd{len(self.between)}sd"
        )
        self.size = self._frame.size

    def serialize(self, stamp_ns: int, position: float, velocity: float, effort: float) -> bytes:
        return self._frame.pack(
            ENCAPSULATION,
            *_stamp_fields(stamp_ns),
            self.head,
            position,
            self.between,
            velocity,
            self.between,
            effort,
        )

    def parse(self, data: bytes):
        """Return (stamp_ns, position, velocity, effort) of this codec's joint in a JointState.

        Any serialized JointState is accepted (the fast path is this codec's own one-joint frame);
        the joint is found by name, and nan stands where its field is empty. Raises
        JointNotInMessage if the message has no joint of that name, so another joint's values are
        never taken for ours.
        """
        if len(data) == self.size:
            (
                encapsulation,
                seconds,
                nanoseconds,
                head,
                position,
                between,
                velocity,
                between_2,
                effort,
            ) = self._frame.unpack(data)
            if (
                encapsulation == ENCAPSULATION
                and head == self.head
                and between == between_2 == self.between
            ):
                return _stamp_ns(seconds, nanoseconds), position, velocity, effort
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        message = deserialize_message(data, JointState)
        try:
            index = list(message.name).index(self.joint_name)
        except ValueError:
            raise JointNotInMessage(
                f"no joint {self.joint_name!r} in JointState of {list(message.name)}"
            ) from None

        def field(values):
            return float(values[index]) if index < len(values) else float("nan")

        return (
            _stamp_ns(message.header.stamp.sec, message.header.stamp.nanosec),
            field(message.position),
            field(message.velocity),
            field(message.effort),
        )
