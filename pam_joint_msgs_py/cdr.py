"""Serialized (CDR, little endian) forms of the standard messages on the 1 kHz path, built and read directly.

rclpy turns a message object into C before the middleware serializes it, and a
taken message back into a Python object: tens of microseconds a message here,
several times a control step. For the fixed shapes we send (one clock stamp,
one joint's state) the bytes are a constant frame with
the stamp and the numbers in known places. ``serialize`` fills the frame;
``parse`` reads a message in that frame directly and any other one (another
frame_id, more joints, big endian) through rclpy, so every valid message is
accepted. test_topics.py checks both against rclpy's own serialization.
"""
from __future__ import annotations

import struct

ENCAPSULATION = b"\x00\x01\x00\x00"   # CDR little endian, no options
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


class JointStateCodec:
    """sensor_msgs/JointState of one named joint: (stamp_ns, position, velocity, effort)."""

    def __init__(self, frame_id: str, joint_name: str):
        body = _string(b"\0" * 8, frame_id)
        body = _pad(body, 4) + struct.pack("<I", 1)
        body = _string(body, joint_name)
        self.head = _pad(_pad(body, 4) + struct.pack("<I", 1), 8)[8:]      # ... position count, aligned
        self.between = struct.pack("<I", 1) + b"\0" * 4                   # next count, then align to 8
        self.size = len(ENCAPSULATION) + 8 + len(self.head) + 3 * 8 + 2 * len(self.between)
        self._double = struct.Struct("<d")

    def serialize(self, stamp_ns: int, position: float, velocity: float, effort: float) -> bytes:
        d = self._double.pack
        return (ENCAPSULATION + _STAMP.pack(*_stamp_fields(stamp_ns)) + self.head + d(position) + self.between
                + d(velocity) + self.between + d(effort))

    def parse(self, data: bytes):
        """(stamp_ns, position, velocity, effort) of the first joint of any serialized JointState (nan where
        a field is empty)."""
        head = len(self.head)
        if (len(data) == self.size and data[:4] == ENCAPSULATION and data[12:12 + head] == self.head
                and data[20 + head:28 + head] == self.between and data[36 + head:44 + head] == self.between):
            seconds, nanoseconds = _STAMP.unpack_from(data, 4)
            unpack = self._double.unpack_from
            return (_stamp_ns(seconds, nanoseconds), unpack(data, 12 + head)[0], unpack(data, 28 + head)[0],
                    unpack(data, 44 + head)[0])
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        message = deserialize_message(data, JointState)

        def first(values):
            return float(values[0]) if len(values) else float("nan")
        return (_stamp_ns(message.header.stamp.sec, message.header.stamp.nanosec), first(message.position),
                first(message.velocity), first(message.effort))
