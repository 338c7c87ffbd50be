"""rclpy glue: the external command messages read into core.external_commands' CommandPoints.

Three messages a robot stack already produces command the joint (the reference generator with
``command_source: external`` subscribes to all three; the topics are in pam_joint_msgs_py.topics):
trajectory_msgs/JointTrajectory, sensor_msgs/JointState and a plain std_msgs/Float64MultiArray
(the mode's signals in order, no stamp: ``ros2 topic pub`` can type it). The field mapping, the
checks and the timing are core.external_commands'; this module only unpacks the messages. They
come as message objects, not bytes: a command has a second joint (the stiffness pseudo-joint) and
arrays of any length, which pam_joint_msgs_py.cdr's one-joint JointStateCodec does not read, and
commands come at a stack's rate, not the control rate.
"""

from __future__ import annotations

from pam_joint_control.core.external_commands import (
    CommandLimits,
    CommandPoint,
    CommandRejected,
    signals_from_array,
    signals_from_joints,
    trajectory_points,
)


def _ns(time_or_duration) -> int:
    """Return a builtin_interfaces Time or Duration as integer nanoseconds."""
    return time_or_duration.sec * 1_000_000_000 + time_or_duration.nanosec


class CommandReader:
    """Reads each command message of one joint and mode into CommandPoints.

    Every method raises core.external_commands.CommandRejected with the reason.
    """

    def __init__(
        self,
        mode: str,
        joint_name: str,
        stiffness_joint_name: str,
        limits: CommandLimits = CommandLimits(),
    ):
        self.mode = mode
        self.joint_name = joint_name
        self.stiffness_joint_name = stiffness_joint_name
        self.limits = limits

    def from_trajectory(self, message, now_ns: int) -> list:
        """trajectory_msgs/JointTrajectory: each point at header.stamp + time_from_start."""
        points = [
            (_ns(point.time_from_start), point.positions, point.velocities, point.effort)
            for point in message.points
        ]
        return trajectory_points(
            self.mode,
            self.joint_name,
            self.stiffness_joint_name,
            message.joint_names,
            points,
            _ns(message.header.stamp),
            now_ns,
            self.limits,
        )

    def from_joint_state(self, message, now_ns: int) -> list:
        """sensor_msgs/JointState: applied on arrival (a state has no time to come).

        Its velocities are checked (CommandLimits' rates) but the latch does not apply them: the
        value it latches stands still, rate zero.
        """
        values, rates = signals_from_joints(
            self.mode,
            self.joint_name,
            self.stiffness_joint_name,
            message.name,
            message.position,
            message.velocity,
            message.effort,
            self.limits,
        )
        return [CommandPoint(now_ns, values, rates)]

    def from_array(self, message, now_ns: int) -> list:
        """std_msgs/Float64MultiArray of the mode's signals, no stamp: stamped on arrival."""
        dims = message.layout.dim
        label = dims[0].label if len(dims) == 1 else ""
        if len(dims) > 1:
            raise CommandRejected(f"{len(dims)} layout dimensions (give none, or one)")
        values, rates = signals_from_array(self.mode, message.data, label, self.limits)
        return [CommandPoint(now_ns, values, rates)]
