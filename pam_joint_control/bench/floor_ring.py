r"""floor_ring: the bare rclpy graphs the control loop is measured against (``benchmarks``).

Each node of a floor runs in its own process, with the control loop's own
loop (HotLoop beside a SingleThreadedExecutor), QoS, message types and sizes,
and stamp matching, but empty callbacks: once every input has brought the
message of one stamp, a node publishes that stamp on each of its outputs; the
head starts each lap and counts the laps that come back. What the real graph
costs beyond its floor is ours to remove. Two layouts (FLOOR_LAYOUTS):

graph   the lockstep graph's own: plant_simulator -> joint_states, muscle_{1,2}/sensors;
        reference_generator: joint_states -> joint_setpoint; allocator: joint_states +
        joint_setpoint -> muscle_{1,2}/target; smc_i: muscle_i/sensors + muscle_i/target ->
        muscle_i/valve_duty -> plant_simulator. Five processes, nine deliveries per lap.
ring3   head -> relay -> relay -> head, one Float64MultiArray per hop.

Topics are the real ones under ``floor/``, so a floor beside a running graph
never crosses it.

    python -m pam_joint_control.bench.floor_ring --ros-args \
        -p role:=relay -p inputs:="[a]" -p outputs:="[b]"
"""

from __future__ import annotations

import dataclasses
import json
import time

from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.node_runtime import default_loopback_environment, run_node
from pam_joint_msgs_py.cdr import JointStateCodec
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import (
    JOINT_SETPOINT,
    JOINT_STATES,
    VALVE_DUTY_LAYOUT,
    Topic,
    muscle_topics,
)

FLOOR_NAMESPACE = "floor/"


def _ring_topic(name: str) -> Topic:
    return Topic(
        name,
        Float64MultiArray,
        "std_msgs/msg/Float64MultiArray",
        "floor_ring",
        "floor_ring",
        "benchmark ring hop",
        VALVE_DUTY_LAYOUT,
    )


# What a floor may carry: the real graph's step topics, and the three hops of ring3.
FLOOR_TOPICS = {
    topic.name: topic
    for topic in (
        JOINT_STATES,
        JOINT_SETPOINT,
        *(muscle_topics(i)[leaf] for i in (1, 2) for leaf in ("sensors", "target", "valve_duty")),
        *(_ring_topic(f"ring_{hop}") for hop in "abc"),
    )
}

# (node name, role, inputs, outputs) per process.
FLOOR_LAYOUTS = {
    "graph": (
        (
            "plant_simulator",
            "head",
            ("muscle_1/valve_duty", "muscle_2/valve_duty"),
            ("joint_states", "muscle_1/sensors", "muscle_2/sensors"),
        ),
        ("reference_generator", "relay", ("joint_states",), ("joint_setpoint",)),
        (
            "allocator",
            "relay",
            ("joint_states", "joint_setpoint"),
            ("muscle_1/target", "muscle_2/target"),
        ),
        ("smc_1", "relay", ("muscle_1/sensors", "muscle_1/target"), ("muscle_1/valve_duty",)),
        ("smc_2", "relay", ("muscle_2/sensors", "muscle_2/target"), ("muscle_2/valve_duty",)),
    ),
    "ring3": (
        ("head", "head", ("ring_c",), ("ring_a",)),
        ("relay_1", "relay", ("ring_a",), ("ring_b",)),
        ("relay_2", "relay", ("ring_b",), ("ring_c",)),
    ),
}


class StampCodec:
    """Stamp codec of a floor topic, in the real nodes' way.

    Builds the topic's message of a given stamp, and reads the stamp of one received.
    """

    def __init__(self, topic: Topic):
        if topic.msg_type is Float64MultiArray:
            zeros = (0.0,) * (len(topic.layout.fields) - 2)
            self.serialize = lambda stamp_ns: topic.layout.serialize(stamp_ns, zeros)  # noqa: E731
            self.stamp_of = lambda data: topic.layout.deserialize(data)[0]  # noqa: E731
        else:
            codec = JointStateCodec("", "joint")
            self.serialize = lambda stamp_ns: codec.serialize(stamp_ns, 0.0, 0.0, 0.0)  # noqa: E731
            self.stamp_of = lambda data: codec.parse(data)[0]  # noqa: E731


class FloorRing(Node):
    def __init__(self):
        super().__init__("floor_ring")
        self.role = self.declare_parameter("role", "relay").value
        self.duration_s = self.declare_parameter("duration_s", 5.0).value
        self.summary_path = self.declare_parameter("summary_path", "").value
        inputs = self.declare_parameter("inputs", ["a"]).value
        outputs = self.declare_parameter("outputs", ["b"]).value
        self.hot = HotLoop(self)
        self.outputs = [
            (create_publisher(self, self._floor_topic(name)), StampCodec(FLOOR_TOPICS[name]))
            for name in outputs
        ]
        self.subscriptions_in = []
        for index, name in enumerate(inputs):
            codec = StampCodec(FLOOR_TOPICS[name])
            self.subscriptions_in.append(
                self.hot.subscribe(
                    self._floor_topic(name),
                    lambda data, index=index, codec=codec: self._on_input(index, codec, data),
                    raw=True,
                )
            )
        self.latest_ns = [-1] * len(inputs)  # the newest stamp each input brought
        self.published_ns = -1

    @staticmethod
    def _floor_topic(name: str) -> Topic:
        return dataclasses.replace(FLOOR_TOPICS[name], name=FLOOR_NAMESPACE + name)

    def _on_input(self, index: int, codec: StampCodec, data: bytes) -> None:
        stamp_ns = codec.stamp_of(data)
        # A stamp this input brought before is a re-send (lap 0, while discovery connects the
        # floor): sent on again, as the real nodes do, or a lap lost to a reader not yet matched
        # would never come back.
        resent = stamp_ns == self.latest_ns[index] == self.published_ns
        self.latest_ns[index] = max(self.latest_ns[index], stamp_ns)
        if self.role == "relay" and (resent or min(self.latest_ns) > self.published_ns):
            self.publish(min(self.latest_ns))

    def publish(self, stamp_ns: int) -> None:
        self.published_ns = stamp_ns
        for publisher, codec in self.outputs:
            publisher.publish(codec.serialize(stamp_ns))

    def run(self, executor, stop) -> int:
        if self.role == "relay":
            self.hot.run(executor, stop)
            return 0

        def connected():
            return all(p.get_subscription_count() > 0 for p, _ in self.outputs) and all(
                s.get_publisher_count() > 0 for s in self.subscriptions_in
            )

        if not self.hot.run(executor, stop, until=connected, timeout_s=60.0):
            return 2
        # Lap 0 waits for the relays to discover one another; re-sent until it comes back.
        while not stop.requested and min(self.latest_ns) < 0:
            self.publish(0)
            self.hot.run(executor, stop, until=lambda: min(self.latest_ns) >= 0, timeout_s=0.2)
        self.hot.run(executor, stop, timeout_s=0.3)  # let the re-sent lap 0s come home
        laps = 0
        started = time.monotonic()
        while not stop.requested and time.monotonic() - started < self.duration_s:
            stamp_ns = (laps + 1) * 1_000_000
            self.publish(stamp_ns)
            if not self.hot.run(
                executor, stop, until=lambda: min(self.latest_ns) >= stamp_ns, timeout_s=1.0
            ):
                break
            laps += 1
        wall_s = time.monotonic() - started
        if self.summary_path:
            with open(self.summary_path, "w") as handle:
                json.dump({"laps": laps, "wall_s": wall_s}, handle)
        return 0


def main(args=None) -> int:
    default_loopback_environment()  # a bench, started by hand too: it stays on this machine
    return run_node(FloorRing, args)


if __name__ == "__main__":
    raise SystemExit(main())
