"""HotLoop with a real rclpy node in this process (domain and loopback from conftest)."""

import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter

from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_msgs_py.cdr import serialize_clock
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import CLOCK, VALVE_DUTY_LAYOUT, muscle_topics


class _Stop:
    requested = False


def _wait_until_queued(node, subscription, timeout_s: float = 30.0) -> None:
    """Block until the middleware put a message in ``subscription``'s queue; it stays untaken.

    A wait set of that subscription alone says when it is ready, without taking anything.
    """
    wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        wait_set.clear_entities()
        wait_set.add_subscription(subscription.handle)
        wait_set.wait(100_000_000)  # ns
        if wait_set.is_ready("subscription", 0):
            return
    raise AssertionError(f"nothing delivered to {subscription.topic_name} in {timeout_s} s")


@pytest.fixture
def node_and_executor():
    """Yield a node of its own context, and an executor over it; both gone after the test."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("hot_loop_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)


def test_periodic_callbacks_run_after_what_was_waiting_is_taken(node_and_executor):
    """A watchdog must not call an input missing that already waits in the queue.

    One may wait there after this machine stalled, say: the loop takes what is ready before it runs
    the periodic callbacks.
    """
    node, executor = node_and_executor
    topic = muscle_topics(1)["valve_duty"]
    received, seen_by_watchdog = [], []
    loop = HotLoop(node)
    subscription = loop.subscribe(topic, received.append, raw=True)
    publisher = create_publisher(node, topic)
    deadline = time.monotonic() + 10.0
    while subscription.get_publisher_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    publisher.publish(VALVE_DUTY_LAYOUT.serialize(1, (0.5, 0.0)))
    _wait_until_queued(node, subscription)
    loop.every(1e-6, lambda: seen_by_watchdog.append(len(received)))
    assert loop.run(executor, _Stop(), until=lambda: bool(seen_by_watchdog), timeout_s=5.0)
    assert seen_by_watchdog[0] == 1
    # Also what came after the loop's last wait (which found nothing ready): the message a process
    # stalled on, say, between its wait and its watchdog.
    seen_by_watchdog.clear()
    loop.periodic.clear()
    loop.run(executor, _Stop(), timeout_s=0.05)
    publisher.publish(VALVE_DUTY_LAYOUT.serialize(2, (0.5, 0.0)))
    _wait_until_queued(node, subscription)
    loop.every(1e-6, lambda: seen_by_watchdog.append(len(received)))
    assert loop.run(executor, _Stop(), until=lambda: bool(seen_by_watchdog), timeout_s=5.0)
    assert seen_by_watchdog[0] == 2


def test_in_process_messages_reach_every_reader_decoded_once_per_message(node_and_executor):
    """Composed: the same serialized /clock goes to several readers that want messages.

    Each gets its value, and a later message its own.
    """
    node, executor = node_and_executor
    decoded_a, decoded_b, raw = [], [], []
    loop = HotLoop(node)
    loop.subscribe(CLOCK, lambda m: decoded_a.append(m.clock.nanosec))
    loop.subscribe(CLOCK, lambda m: decoded_b.append(m.clock.nanosec))
    loop.subscribe(CLOCK, raw.append, raw=True)
    publisher = create_publisher(node, CLOCK)
    assert loop.connect_in_process([node]) == 1
    for stamp_ns in (1_000, 2_000):
        publisher.publish(serialize_clock(stamp_ns))
    assert loop.run(executor, _Stop(), until=lambda: len(raw) == 2, timeout_s=5.0)
    assert decoded_a == decoded_b == [1_000, 2_000]
    assert raw == [serialize_clock(1_000), serialize_clock(2_000)]


def test_what_a_periodic_callback_routes_in_process_is_served_before_the_loop_waits(
    node_and_executor,
):
    """A composed real-time tick publishes the sensors in process: their readers run at once.

    Not at the loop's next wake-up (a period later, which made a composed graph's duties late).
    """
    node, executor = node_and_executor
    topic = muscle_topics(1)["valve_duty"]
    received_at, published_at = [], []
    loop = HotLoop(node, service_period_s=10.0)  # no executor spin to wake the loop meanwhile
    loop.subscribe(topic, lambda _data: received_at.append(time.monotonic()), raw=True)
    publisher = create_publisher(node, topic)
    assert loop.connect_in_process([node]) == 1

    def tick():
        if not published_at:
            published_at.append(time.monotonic())
            publisher.publish(VALVE_DUTY_LAYOUT.serialize(1, (0.5, 0.0)))

    loop.every(0.5, tick)
    assert loop.run(executor, _Stop(), until=lambda: bool(received_at), timeout_s=5.0)
    assert received_at[0] - published_at[0] < 0.25  # the next periodic wake-up is 0.5 s later


def test_a_sim_time_clock_follows_each_tick_in_the_loop_not_at_the_executor_spin():
    """serve_clock_of: the node's TimeSource subscription is served by the loop.

    Not by the executor, which, spun every service period, ran one callback per spin and let clocks
    fall behind. A /clock subscription the loop serves already (the recorder's own) is not served
    twice.
    """
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(
        "hot_loop_clock_test",
        context=context,
        parameter_overrides=[Parameter("use_sim_time", value=True)],
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        loop = HotLoop(node, service_period_s=10.0)  # the executor spins once, at the start
        recorded = []
        loop.subscribe(CLOCK, lambda data, _info: recorded.append(data), raw=True, with_info=True)
        assert loop.serve_clock_of(node) == 1  # the TimeSource's, not the recorded one again
        publisher = create_publisher(node, CLOCK)
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        loop.run(executor, _Stop(), timeout_s=0.05)  # past the first spin
        for stamp_ns in (3_000_000_000, 4_000_000_000):
            publisher.publish(serialize_clock(stamp_ns))
            assert loop.run(
                executor,
                _Stop(),
                until=lambda: node.get_clock().now().nanoseconds == stamp_ns,
                timeout_s=5.0,
            )
        assert len(recorded) == 2
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


class _CountingExecutor:
    """Stands in for the executor: counts its spins and serves nothing."""

    def __init__(self):
        self.spins = 0

    def spin_once(self, timeout_sec=None):
        self.spins += 1


def _set_gain(client, loop, executor, caller_executor, value: float) -> bool:
    """Ask ``client`` (a set_parameters client) to set gain; run ``loop`` until it answers."""
    from rcl_interfaces.srv import SetParameters

    request = SetParameters.Request(parameters=[Parameter("gain", value=value).to_parameter_msg()])
    future = client.call_async(request)
    deadline = time.monotonic() + 30.0
    while not future.done():
        loop.run(executor, _Stop(), timeout_s=0.02)  # the service nodes' loop
        caller_executor.spin_once(timeout_sec=0.0)  # the caller takes its response
        assert time.monotonic() < deadline, "no response"
    return future.result().results[0].successful


@pytest.fixture
def two_nodes_and_a_caller():
    """Yield two nodes with a gain parameter, a caller node and its executor; all gone after."""
    context = Context()
    rclpy.init(context=context)
    nodes = [rclpy.create_node(f"hot_loop_service_{k}", context=context) for k in (1, 2)]
    for node in nodes:
        node.declare_parameter("gain", 1.0)
    caller = rclpy.create_node("hot_loop_service_caller", context=context)
    caller_executor = SingleThreadedExecutor(context=context)
    caller_executor.add_node(caller)
    yield nodes, caller, caller_executor
    caller_executor.shutdown()
    for node in (*nodes, caller):
        node.destroy_node()
    rclpy.shutdown(context=context)


def test_the_loop_answers_its_nodes_parameter_requests_and_spins_the_executor_once_a_second(
    two_nodes_and_a_caller,
):
    """Every node's parameter services, an adopted loop's too, are served by the loop.

    An executor spin cost 0.3-0.6 ms in a composed controller process whatever it found; the loop
    takes each service's requests (a few microseconds), one node per turn, and spins the executor
    only every EXECUTOR_PERIOD_S, for what else it may hold. The executor here serves nothing.
    """
    from rcl_interfaces.srv import SetParameters

    from pam_joint_control.ros.hot_loop import EXECUTOR_PERIOD_S

    nodes, caller, caller_executor = two_nodes_and_a_caller
    loop, adopted = HotLoop(nodes[0], service_period_s=0.01), HotLoop(nodes[1])
    loop.adopt(adopted)
    executor = _CountingExecutor()
    clients = [
        caller.create_client(SetParameters, f"/{node.get_name()}/set_parameters") for node in nodes
    ]
    assert all(client.wait_for_service(timeout_sec=30.0) for client in clients)
    started = time.monotonic()
    for value in (2.5, 3.5):
        for client in clients:
            assert _set_gain(client, loop, executor, caller_executor, value)
    assert [node.get_parameter("gain").value for node in nodes] == [3.5, 3.5]
    elapsed_s = time.monotonic() - started
    # the first look spins it once; after that once every EXECUTOR_PERIOD_S at most
    spins_allowed = 1 + elapsed_s / EXECUTOR_PERIOD_S
    assert 1 <= executor.spins <= spins_allowed, (executor.spins, elapsed_s)


def test_a_polling_loop_still_answers_its_prompt_services_at_every_wake_up(
    two_nodes_and_a_caller,
):
    """poll_every (a real-time valve driver): no wait on messages, yet a lifecycle transition.

    A prompt service (a managed node's change_state) is looked at each wake-up: answered within
    the poll period, not at the loop's turn for the node's other services (10 s here).
    """
    from rcl_interfaces.srv import SetParameters

    nodes, caller, caller_executor = two_nodes_and_a_caller
    loop = HotLoop(nodes[0], service_period_s=10.0)
    (prompt,) = [s for s in nodes[0].services if s.srv_name.endswith("/set_parameters")]
    loop.services.append(prompt)
    loop.poll_every(0.005)
    loop.every(0.005, lambda: None)  # a tick, as the driver's
    executor = _CountingExecutor()
    client = caller.create_client(SetParameters, f"/{nodes[0].get_name()}/set_parameters")
    assert client.wait_for_service(timeout_sec=30.0)
    loop.run(executor, _Stop(), timeout_s=0.02)  # past the first look at every node's services
    started = time.monotonic()
    assert _set_gain(client, loop, executor, caller_executor, 4.5)
    assert time.monotonic() - started < 5.0  # the node's own turn would be 10 s away
    assert nodes[0].get_parameter("gain").value == 4.5
