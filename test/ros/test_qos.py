"""QoS per role, measured on the wire (in-process rclpy; domain and loopback from conftest).

A real-time node that stalls while its publisher goes on acts on the newest sample when it wakes,
a lockstep node gets every one in order; qos_overrides parameters take effect, per endpoint, and
live beside our schema's parameters and the in-process route.
"""

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy

from pam_joint_control.ros.declared_parameters import DeclaredParameters
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.schema.node_parameters import INPUT_SYNC
from pam_joint_control.schema.parameters import ParameterSchema
from pam_joint_control.schema.parameters import ParameterSpec as P
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import JOINT_SETPOINT, JOINT_SETPOINT_LAYOUT

BURST = 500  # messages sent while the reader does not take any (half a second at 1 kHz)
TOPIC = JOINT_SETPOINT
DEPTH_OVERRIDE = f"qos_overrides./{TOPIC.name}.subscription.depth"
SCHEMA = ParameterSchema((INPUT_SYNC, P("gain", 1.0, "-", "a live parameter", 0.0, 10.0)))


@pytest.fixture
def context():
    """Yield a context of its own, shut down after the test with every node made in it."""
    context = Context()
    rclpy.init(context=context)
    nodes = []
    yield context, nodes
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)


def _node(context, name: str, *ros_args: str, schema: bool = True):
    """Return a node of ``context`` (kept for teardown) declaring SCHEMA unless not ``schema``."""
    ctx, nodes = context
    node = rclpy.create_node(
        name, context=ctx, cli_args=["--ros-args", *ros_args] if ros_args else None
    )
    nodes.append(node)
    if schema:
        node.params = DeclaredParameters(node, SCHEMA)
    return node


def _wait_until(condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.01)


def _stalled_reader_receives(context, *reader_args: str, schema: bool = True):
    """Stamps the reader takes after BURST messages were sent while it did not take any."""
    reader = _node(context, "stalled_reader", *reader_args, schema=schema)
    writer = _node(context, "burst_writer", schema=False)
    loop = HotLoop(reader)
    received = []
    subscription = loop.subscribe(
        TOPIC, lambda data: received.append(JOINT_SETPOINT_LAYOUT.deserialize(data)[0]), raw=True
    )
    publisher = create_publisher(writer, TOPIC)
    _wait_until(
        lambda: publisher.get_subscription_count() == 1 and subscription.get_publisher_count()
    )
    for stamp_ns in range(1, BURST + 1):
        publisher.publish(JOINT_SETPOINT_LAYOUT.serialize(stamp_ns, (0.0, 0.0, 0.0, 0.0)))
    # Reliable: acknowledged once in the reader's history (replaced or not), not once taken.
    assert publisher.wait_for_all_acked(Duration(seconds=10.0))
    loop.take_all()
    return received, subscription


def test_a_stalled_real_time_reader_acts_on_the_newest_sample_only(context):
    received, subscription = _stalled_reader_receives(context, "-p", "input_sync:=latest")
    assert received == [BURST]
    assert subscription.qos_profile.depth == 1


def test_a_stalled_lockstep_reader_gets_every_sample_in_order(context):
    received, _ = _stalled_reader_receives(context, "-p", "input_sync:=exact")
    assert received == list(range(1, BURST + 1))


@pytest.mark.parametrize("clock_mode, depth", [("realtime", 1), ("lockstep", 1000)])
def test_the_simulator_s_clock_mode_picks_its_readers_profile(context, clock_mode, depth):
    """The simulator has no input_sync: its clock_mode says its mode."""
    node = _node(context, "simulator_like", schema=False)
    node.declare_parameter("clock_mode", clock_mode)
    subscription = HotLoop(node).subscribe(TOPIC, lambda _data: None, raw=True)
    assert subscription.qos_profile.depth == depth


def test_an_override_parameter_sets_that_subscription_s_depth_and_no_other(context):
    received, subscription = _stalled_reader_receives(
        context, "-p", "input_sync:=latest", "-p", f"{DEPTH_OVERRIDE}:=50"
    )
    assert received == list(range(BURST - 49, BURST + 1))  # the newest 50, in order
    assert subscription.qos_profile.depth == 50
    # The contract's profile, which rclpy was handed a copy of, is untouched, and so is the next
    # node's subscription without the override.
    assert qos.REALTIME_READER.depth == 1
    other = _node(context, "other_reader", "-p", "input_sync:=latest")
    assert HotLoop(other).subscribe(TOPIC, lambda _data: None, raw=True).qos_profile.depth == 1


def test_override_parameters_live_beside_the_schema_s(context):
    node = _node(context, "with_schema", "-p", "input_sync:=latest", "-p", f"{DEPTH_OVERRIDE}:=50")
    HotLoop(node).subscribe(TOPIC, lambda _data: None, raw=True)
    assert node.get_parameter(DEPTH_OVERRIDE).value == 50
    assert node.params.rejections == 0  # not a schema parameter: no rejection counted for it
    # A live schema parameter is still validated and applied, the read-only override refused by
    # rclpy without counting as one of ours.
    assert node.set_parameters([Parameter("gain", value=2.5)])[0].successful
    assert node.params["gain"] == 2.5
    assert not node.set_parameters([Parameter(DEPTH_OVERRIDE, value=7)])[0].successful
    assert node.params.rejections == 0
    assert not node.set_parameters([Parameter("gain", value=50.0)])[0].successful
    assert node.params["gain"] == 2.5


def test_a_node_without_a_mode_and_the_publishers_stay_deep(context):
    node = _node(context, "no_mode", schema=False)
    subscription = HotLoop(node).subscribe(TOPIC, lambda _data: None, raw=True)
    publisher = create_publisher(node, TOPIC)
    assert subscription.qos_profile.depth == qos.CONTROL.depth == 1000
    assert publisher.qos_profile.depth == 1000
    assert publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE


def test_the_in_process_route_is_kept_only_for_a_reliable_writer(context):
    """A best-effort writer (overridden) goes through the middleware, which knows who matches."""
    reader = _node(context, "local_reader", "-p", "input_sync:=exact")
    reliable = _node(context, "reliable_writer", schema=False)
    best_effort = _node(
        context,
        "best_effort_writer",
        "-p",
        f"qos_overrides./{TOPIC.name}.publisher.reliability:=best_effort",
        schema=False,
    )
    loop = HotLoop(reader)
    received = []
    loop.subscribe(TOPIC, received.append, raw=True)
    publishers = [create_publisher(reliable, TOPIC), create_publisher(best_effort, TOPIC)]
    assert publishers[1].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    loop.connect_in_process([reliable, best_effort])
    assert [p.routed_in_process for p in publishers] == [True, False]
    message = JOINT_SETPOINT_LAYOUT.serialize(7, (0.0, 0.0, 0.0, 0.0))
    publishers[0].publish(message)
    loop.take_all()
    assert received == [message]  # the route still delivers, overrides declared or not
