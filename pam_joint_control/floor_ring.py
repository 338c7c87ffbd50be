"""floor_ring: the bare rclpy ring the control loop is measured against (``benchmarks floor``).

Same hops and process layout as one lockstep step (simulator -> allocator ->
controller -> simulator), same loop (HotLoop beside a SingleThreadedExecutor),
same QoS and the same raw Float64MultiArray messages, but empty callbacks: a
relay republishes what it takes, the head counts laps. What the real graph
costs beyond this ring is ours to remove.

    python -m pam_joint_control.floor_ring --ros-args -p role:=relay -p input:=a -p output:=b
"""
from __future__ import annotations

import json
import time

from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from pam_joint_control.hot_loop import HotLoop
from pam_joint_control.node_runtime import run_node
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import VALVE_DUTY_LAYOUT, Topic


def _ring_topic(name: str) -> Topic:
    return Topic(name, Float64MultiArray, "std_msgs/msg/Float64MultiArray", "floor_ring", "floor_ring",
                 "benchmark ring hop", VALVE_DUTY_LAYOUT)


class FloorRing(Node):
    def __init__(self):
        super().__init__("floor_ring")
        self.role = self.declare_parameter("role", "relay").value
        self.duration_s = self.declare_parameter("duration_s", 5.0).value
        self.summary_path = self.declare_parameter("summary_path", "").value
        self.publisher = create_publisher(self, _ring_topic(self.declare_parameter("output", "b").value))
        self.hot = HotLoop(self)
        self.subscription = self.hot.subscribe(_ring_topic(self.declare_parameter("input", "a").value),
                                               self._on_message, raw=True)
        self.received = -1

    def _on_message(self, data: bytes) -> None:
        if self.role == "relay":
            self.publisher.publish(data)
        else:
            self.received += 1

    def run(self, executor, stop) -> int:
        if self.role == "relay":
            self.hot.run(executor, stop)
            return 0
        connected = lambda: (self.publisher.get_subscription_count() > 0    # noqa: E731
                             and self.subscription.get_publisher_count() > 0)
        if not self.hot.run(executor, stop, until=connected, timeout_s=60.0):
            return 2
        message = VALVE_DUTY_LAYOUT.serialize(0, (0.0, 0.0))
        laps = 0
        # The first laps wait for the relays to discover one another; re-send until one comes back.
        while not stop.requested and self.received < 0:
            self.publisher.publish(message)
            self.hot.run(executor, stop, until=lambda: self.received >= 0, timeout_s=0.2)
        self.hot.run(executor, stop, timeout_s=0.3)   # let the warm-up's extra tokens come home
        baseline = self.received
        started = time.monotonic()
        while not stop.requested and time.monotonic() - started < self.duration_s:
            self.publisher.publish(message)
            expected = baseline + laps + 1
            if not self.hot.run(executor, stop, until=lambda: self.received >= expected, timeout_s=1.0):
                break
            laps += 1
        wall_s = time.monotonic() - started
        if self.summary_path:
            with open(self.summary_path, "w") as handle:
                json.dump({"laps": laps, "wall_s": wall_s}, handle)
        return 0


def main(args=None) -> int:
    return run_node(FloorRing, args)


if __name__ == "__main__":
    raise SystemExit(main())
