"""A node's /diagnostics say how many readers each of its writers matched, measured on the wire.

The count is the writer's own matching (what a supervisor waits for before it starts a run whose
every message a recorder must get), so it must follow the readers that come and go.
"""

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from pam_joint_control.core.health import Health
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.node_runtime import StopFlag
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import DIAGNOSTICS, JOINT_SETPOINT


def test_each_writer_s_matched_readers_are_reported_as_they_change():
    context = Context()
    rclpy.init(context=context)
    nodes = []
    try:
        writer, listener, readers = (
            rclpy.create_node(name, context=context)
            for name in ("reporting_writer", "diagnostics_listener", "setpoint_readers")
        )
        nodes += [writer, listener, readers]
        loop = HotLoop(writer)
        publisher = create_publisher(writer, JOINT_SETPOINT)
        # No periodic report within the test: every report seen is one made on a change.
        DiagnosticsReporter(writer, loop, Health(), period_s=3600.0)
        reported = {}

        def on_diagnostics(array):
            for status in array.status:
                if status.name == writer.get_fully_qualified_name():
                    reported.update({item.key: item.value for item in status.values})

        listen = HotLoop(listener)
        listen.subscribe(DIAGNOSTICS, on_diagnostics)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(writer)
        key = f"matched_readers./{JOINT_SETPOINT.name}"

        def until_reported(count: str) -> None:
            def seen() -> bool:
                listen.take_all()
                return reported.get(key) == count

            assert loop.run(executor, StopFlag(), until=seen, timeout_s=20.0), (count, reported)

        until_reported("0")
        subscriptions = [
            readers.create_subscription(
                JOINT_SETPOINT.msg_type, JOINT_SETPOINT.name, lambda _m: None, qos.CONTROL
            )
            for _ in range(2)
        ]
        until_reported("2")
        readers.destroy_subscription(subscriptions[0])
        until_reported("1")
        # The writer's own count, not the graph's (which says 1 here too): made to differ, it is
        # what is reported.
        matched = publisher.subscription_count
        publisher.subscription_count = lambda: matched() + 40
        until_reported("41")
        assert writer.count_subscribers(JOINT_SETPOINT.name) == 1
        # Not the reports' own topic: its readers are whoever listens to them.
        assert "matched_readers./diagnostics" not in reported
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
