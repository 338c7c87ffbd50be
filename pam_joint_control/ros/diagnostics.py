"""rclpy glue: publish a node's Health on /diagnostics at 1 Hz and whenever its summary changes.

Each status names the node (its fully qualified name) and, as hardware_id, the joint it serves,
so that an operator watching the /diagnostics of several joints knows which hardware is meant.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from pam_joint_control.core.health import Health
from pam_joint_control.schema.node_parameters import joint_name_of
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import DIAGNOSTICS


class DiagnosticsReporter:
    def __init__(
        self,
        node,
        hot_loop,
        health: Health,
        refresh=None,
        period_s: float = 1.0,
        *,
        hardware_id: str | None = None,
    ):
        """``refresh()`` (optional) updates conditions and counters just before each publish.

        ``hardware_id`` is the joint's name (a node's joint_name); None: the one a joint_name of
        '' gives in the node's namespace (its last part, 'joint' at the root).
        """
        self.node = node
        self.hardware_id = (
            joint_name_of({"joint_name": ""}, node.get_namespace())
            if hardware_id is None
            else hardware_id
        )
        self.health = health
        self.refresh = refresh
        self.publisher = create_publisher(node, DIAGNOSTICS)
        self.name = node.get_fully_qualified_name()
        self.last_summary = None
        self.last_publish = 0.0
        hot_loop.every(period_s, self.publish)

    def publish(self) -> None:
        if self.refresh is not None:
            self.refresh()
        level, message = self.health.summary()
        status = DiagnosticStatus()
        status.level = bytes([level])
        status.name = self.name
        status.message = message
        status.hardware_id = self.hardware_id
        status.values = [
            KeyValue(key=key, value=str(value)) for key, value in self.health.counters.items()
        ]
        status.values += [
            KeyValue(key=f"condition.{key}", value=text)
            for key, (_, text) in self.health.conditions.items()
        ]
        array = DiagnosticArray()
        array.header.stamp = self.node.get_clock().now().to_msg()
        array.status = [status]
        self.publisher.publish(array)
        self.last_summary = (level, message)
        self.last_publish = time.monotonic()

    def publish_if_changed(self) -> None:
        """Publish at once if the summary differs from the last one.

        Call after a condition changed.
        """
        if self.health.summary() != self.last_summary:
            self.publish()
