"""Hostile messages on every input topic of a joint's graph, on a fixed-rate schedule.

Run as a script by the fault tests: ``python hostile_messages.py [--rate-hz R] [--per-topic N]
[--setpoint joint_setpoint|impedance_setpoint] [--sim-time] [--namespace NS]``. For each topic in
turn it sends N messages at R Hz, cycling through that topic's bad variants: NaN, infinity,
implausible values, the wrong length, the wrong layout label, both valves on, a stamp 10 s in the
future and one 10 s in the past of this node's clock (sim time with --sim-time, as the graph's).
A late slot (this process kept off the CPU) is sent at once, so the count per second holds. Each
topic's publisher exists during its own flood only, and floods once every reader the graph has on
it matched (``readers_of``; the graph is recorded, and --sim-time means input_sync exact).
Prints one line per topic: its name, messages sent, seconds taken, and its slot's start and end
(time.time_ns()).
"""

import argparse
import math
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import (
    IMPEDANCE_SETPOINT,
    JOINT_SETPOINT,
    JOINT_STATES,
    muscle_topics,
)

OFFSET_NS = 10_000_000_000  # the future and past stamps: 10 s from this node's now
REFRESH_EVERY = 20  # messages between two readings of the clock (20 ms at 1 kHz)


def as_bytes(message) -> bytes:
    return message if isinstance(message, bytes) else serialize_message(message)


def wrong_label(layout, stamp_ns: int, values):
    message = layout.pack(stamp_ns, values)
    message.layout.dim[0].label = "not,this,layout"
    return message


def wrong_length(layout, stamp_ns: int, values):
    message = layout.pack(stamp_ns, values)
    message.data = list(message.data) + [0.0]
    return message


def array_variants(topic, good, bad_values):
    """(make(now_ns)) for each bad variant of an array topic whose valid values are ``good``."""
    layout = topic.layout
    variants = [lambda now, v=v: layout.serialize(now, v) for v in bad_values]
    variants += [
        lambda now: wrong_length(layout, now, good),
        lambda now: wrong_label(layout, now, good),
        lambda now: layout.serialize(now + OFFSET_NS, good),
        lambda now: layout.serialize(max(0, now - OFFSET_NS), good),
    ]
    return variants


def joint_state(name: str, stamp_ns: int, position: float) -> JointState:
    message = JointState(name=[name], position=[position], velocity=[0.0], effort=[0.0])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return message


def topics_and_variants(setpoint_topic, joint: str):
    nan, inf = math.nan, math.inf
    setpoint_good = {JOINT_SETPOINT.name: (1.0, 0.0, 5.0, 0.0)}.get(
        setpoint_topic.name, (0.0, 0.0, 10.0, 0.0, 6.8, 0.0)
    )
    setpoint_bad = [
        tuple(nan if i == 0 else v for i, v in enumerate(setpoint_good)),
        tuple(inf if i == 2 else v for i, v in enumerate(setpoint_good)),
        tuple(1e6 for _ in setpoint_good),
    ]
    plan = [
        (setpoint_topic, array_variants(setpoint_topic, setpoint_good, setpoint_bad)),
        (
            JOINT_STATES,
            [
                lambda now: joint_state(joint, now, nan),
                lambda now: joint_state(joint, now, 100.0),
                lambda now: JointState(),
                lambda now: joint_state(joint, now + OFFSET_NS, 0.0),
                lambda now: joint_state(joint, max(0, now - OFFSET_NS), 0.0),
            ],
        ),
    ]
    for index in (1, 2):
        topics = muscle_topics(index)
        plan += [
            (
                topics["sensors"],
                array_variants(topics["sensors"], (1e5, 100.0), [(inf, 100.0), (1e9, 100.0)]),
            ),
            (
                topics["target"],
                array_variants(
                    topics["target"], (100.0, 1e5, 0.0, 0.2, 0.0), [(nan, 1e5, 0.0, 0.2, 0.0)]
                ),
            ),
            (
                topics["valve_duty"],
                array_variants(
                    topics["valve_duty"], (0.0, 0.0), [(1.0, 1.0), (nan, 0.0), (5.0, -3.0)]
                ),
            ),
        ]
    return plan


def readers_of(topic_name: str, exact: bool) -> set:
    """Return the names of the nodes of a recorded joint graph that subscribe to ``topic_name``.

    Known, not discovered: what a new participant has discovered of a running graph can lag by
    seconds, and a flood that began while it knew only some readers missed the others (seen: the
    reference generator given none of 1000 joint_states, the recorder none of a setpoint flood).
    """
    readers = {"recorder"}
    if topic_name in (JOINT_SETPOINT.name, IMPEDANCE_SETPOINT.name):
        readers.add("allocator")
    elif topic_name == JOINT_STATES.name:
        readers |= {"allocator", "reference_generator"} if exact else {"allocator"}
    else:
        kind, index = topic_name.split("/")[1], topic_name.split("/")[0].removeprefix("muscle_")
        readers.add("plant_simulator" if kind == "valve_duty" else f"smc_{index}")
    return readers


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate-hz", type=float, default=1000.0)
    parser.add_argument("--per-topic", type=int, default=1000)
    parser.add_argument(
        "--setpoint",
        choices=(JOINT_SETPOINT.name, IMPEDANCE_SETPOINT.name),
        default="joint_setpoint",
    )
    parser.add_argument("--sim-time", action="store_true")
    parser.add_argument("--namespace", default="/")
    parser.add_argument("--joint", default="joint")
    arguments = parser.parse_args()
    rclpy.init()
    node = Node(
        "hostile_messages",
        namespace=arguments.namespace,
        parameter_overrides=[Parameter("use_sim_time", value=arguments.sim_time)],
    )
    setpoint = {t.name: t for t in (JOINT_SETPOINT, IMPEDANCE_SETPOINT)}[arguments.setpoint]
    # Under sim time, the graph's clock first.
    deadline = time.monotonic() + 30.0
    while arguments.sim_time and node.get_clock().now().nanoseconds == 0:
        if time.monotonic() > deadline:
            raise SystemExit("no /clock within 30 s")
        rclpy.spin_once(node, timeout_sec=0.01)
    print("matched", flush=True)
    period_s = 1.0 / arguments.rate_hz
    for topic, variants in topics_and_variants(setpoint, arguments.joint):
        # Each topic's publisher exists only for its own slot: on a valve topic it is a second
        # commanding node, whose presence alone makes the driver refuse every command there.
        publisher = create_publisher(node, topic)
        # Matched with every reader the graph has on the topic, not only the first: a flood that
        # begins before a node's reader matched would miss that node.
        resolved = node.resolve_topic_name(topic.name)
        expected = readers_of(topic.name, exact=arguments.sim_time)
        deadline = time.monotonic() + 30.0
        while True:
            known = {
                info.node_name
                for info in node.get_subscriptions_info_by_topic(resolved)
                if info.node_namespace == node.get_namespace()
            }
            if expected <= known and node.count_subscribers(resolved) <= (
                publisher.get_subscription_count()
            ):
                break
            if time.monotonic() > deadline:
                raise SystemExit(
                    f"not matched with every reader of {topic.name} within 30 s: "
                    f"{sorted(expected - known)} not discovered"
                )
            rclpy.spin_once(node, timeout_sec=0.01)
        start, start_ns = time.monotonic(), time.time_ns()
        next_due = start
        for sent in range(arguments.per_topic):
            if sent % REFRESH_EVERY == 0:
                # Serialized ahead, stamped with now: a publish is then all a slot costs, so the
                # rate holds on a loaded machine.
                rclpy.spin_once(node, timeout_sec=0.0)  # /clock, under sim time
                now_ns = node.get_clock().now().nanoseconds
                ready = [as_bytes(make(now_ns)) for make in variants]
            publisher.publish(ready[sent % len(ready)])
            next_due += period_s
            time.sleep(max(0.0, next_due - time.monotonic()))
        seconds = time.monotonic() - start
        print(topic.name, arguments.per_topic, seconds, start_ns, time.time_ns(), flush=True)
        node.destroy_publisher(publisher)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
