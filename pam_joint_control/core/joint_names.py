"""How a joint is named in sensor_msgs/JointState unless a node is told: after its namespace.

Every node of a joint, the simulator and the bag reader derive the same name, so a /joint_states
that several joints share holds each joint under its own name.
"""

from __future__ import annotations


def default_joint_name(namespace: str) -> str:
    """Return the namespace's last part ('/robot/left_knee' -> 'left_knee'; 'joint' at '/')."""
    return namespace.strip("/").rsplit("/", 1)[-1] or "joint"
