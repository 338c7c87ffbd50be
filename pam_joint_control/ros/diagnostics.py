"""rclpy glue: publish a node's Health on /diagnostics at 1 Hz and whenever its summary changes.

Each status names the node (its fully qualified name) and, as hardware_id, the joint it serves,
so that an operator watching the /diagnostics of several joints knows which hardware is meant.

Each status also says, per output topic, how many readers the node's writer has matched
(``matched_readers.<resolved topic>``), and a report goes out as soon as one of those counts
changes. Matching is the writer's own: a reader that matched a writer (what a subscriber can see)
gets nothing until the writer matched it too, which can come later (each side learns of the other
from its own discovery messages). So a supervisor that must not start a run before a recorder
gets every message (the bringup) waits for the writers' counts, which only the writing process
knows.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from pam_joint_control.core.health import Health
from pam_joint_control.schema.node_parameters import joint_name_of
from pam_joint_msgs_py.endpoints import contract_publishers, create_publisher
from pam_joint_msgs_py.topics import DIAGNOSTICS

# How often the matched-reader counts are looked at (a few C calls): a supervisor waiting for a
# writer to match learns of it this much later at most (once its own reader is matched).
MATCH_CHECK_PERIOD_S = 0.05


def matched_reader_counts(node) -> dict:
    """Return {resolved topic: readers its writer matched} of ``node``'s outputs.

    Its contract publishers but /diagnostics (whose readers are the reports' own).
    """
    return {
        publisher.topic_name: publisher.subscription_count()
        for publisher in contract_publishers(node)
        if publisher.topic_name != DIAGNOSTICS.name
    }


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
        self.matched_readers = None  # the counts last published
        self.last_status = None  # the last health report, without the counts
        hot_loop.every(period_s, self.publish)
        hot_loop.every(MATCH_CHECK_PERIOD_S, self._publish_if_matching_changed)

    def publish(self) -> None:
        """Refresh the health and publish it, with the matched-reader counts as they are now."""
        if self.refresh is not None:
            self.refresh()
        level, message = self.health.summary()
        self.last_status = DiagnosticStatus(
            level=bytes([level]), name=self.name, message=message, hardware_id=self.hardware_id
        )
        self.last_status.values = [
            KeyValue(key=key, value=str(value)) for key, value in self.health.counters.items()
        ]
        self.last_status.values += [
            KeyValue(key=f"condition.{key}", value=text)
            for key, (_, text) in self.health.conditions.items()
        ]
        self._send(self.last_status)
        self.last_summary = (level, message)
        self.last_publish = time.monotonic()

    def _send(self, health_status: DiagnosticStatus, counts: dict | None = None) -> None:
        """Publish ``health_status`` with the matched-reader counts appended (``counts``: read)."""
        self.matched_readers = matched_reader_counts(self.node) if counts is None else counts
        status = DiagnosticStatus(
            level=health_status.level,
            name=health_status.name,
            message=health_status.message,
            hardware_id=health_status.hardware_id,
            values=health_status.values
            + [
                KeyValue(key=f"matched_readers.{topic}", value=str(count))
                for topic, count in self.matched_readers.items()
            ],
        )
        array = DiagnosticArray()
        array.header.stamp = self.node.get_clock().now().to_msg()
        array.status = [status]
        self.publisher.publish(array)

    def _publish_if_matching_changed(self) -> None:
        """On a changed count, the last health report again with the new counts.

        Not a refresh: a node's refresh closes its counting windows (e.g. saturated steps since the
        last report), and readers coming and going must not shorten them.
        """
        counts = matched_reader_counts(self.node)
        if counts == self.matched_readers:
            return
        if self.last_status is None:
            self.publish()  # no report yet: the first one
        else:
            self._send(self.last_status, counts)

    def publish_if_changed(self) -> None:
        """Publish at once if the summary differs from the last one.

        Call after a condition changed.
        """
        if self.health.summary() != self.last_summary:
            self.publish()
