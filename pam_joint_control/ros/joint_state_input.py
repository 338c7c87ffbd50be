"""rclpy glue: a node's own joint out of the sensor_msgs/JointState on a topic joints may share.

Several joints remapped onto one /joint_states (a robot stack's usual layout) each see the others'
messages. One without this node's joint is ordinary traffic there, not bad input: it is ignored and
counted (``ignored``, the diagnostics counter ``ignored_joint_states``), never read as ours, and it
does not raise the node's ``rejected_input`` error, which would then be on for good. A message that
is no readable JointState at all is rejected through the node's RejectionLog, with the reason.
"""

from __future__ import annotations

from pam_joint_msgs_py.cdr import JointNotInMessage, JointStateCodec
from pam_joint_msgs_py.topics import JOINT_STATES

# Distinct "which joints were there" reasons logged (once each): a publisher inventing names must
# not grow the log or this set without bound.
_MAX_LOGGED_REASONS = 16


class JointStateInput:
    """Parse serialized JointStates for one named joint; ignore and count the others' messages."""

    def __init__(self, logger, joint_name: str, rejections, topic_name: str = JOINT_STATES.name):
        """``rejections``: the node's RejectionLog, for messages that are not JointStates."""
        self.joint_name = joint_name
        self.codec = JointStateCodec("", joint_name)
        self.logger = logger
        self.rejections = rejections
        self.topic_name = topic_name
        self.ignored = 0  # messages without this joint (another joint's, on a shared topic)
        self._logged_reasons = set()

    def parse(self, data: bytes):
        """Return (stamp_ns, position, velocity, effort) of this joint, or None.

        None for a message without this joint (ignored, counted) or an unreadable one (rejected,
        counted); it never raises, so a callback can return at once and the loop keeps running.
        """
        try:
            return self.codec.parse(data)
        except JointNotInMessage as error:
            self.ignored += 1
            reason = str(error)
            logged = self._logged_reasons
            if reason not in logged and len(logged) < _MAX_LOGGED_REASONS:
                logged.add(reason)
                self.logger.info(f"ignoring {self.topic_name} without our joint: {reason}")
            return None
        except Exception as error:  # not a JointState after all: count it, keep the loop running
            self.rejections.reject(self.topic_name, f"unreadable JointState: {error}")
            return None

    def report(self, health) -> None:
        """Put the count of ignored messages among ``health``'s counters."""
        health.counters["ignored_joint_states"] = self.ignored

    def missing(self) -> str:
        """Say why no sample of this joint came, for a STALE condition."""
        if self.ignored:
            return (
                f"no joint_states of joint {self.joint_name!r} "
                f"({self.ignored} of other joints ignored)"
            )
        return f"no joint_states of joint {self.joint_name!r}"
