"""HotLoop with a real rclpy node in this process (domain and loopback from conftest)."""
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from pam_joint_control.hot_loop import HotLoop
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import VALVE_DUTY_LAYOUT, muscle_topics


class _Stop:
    requested = False


def test_periodic_callbacks_run_after_what_was_waiting_is_taken():
    """A watchdog must not call an input missing that already waits in the queue (after this machine
    stalled, say): the loop takes what is ready before it runs the periodic callbacks."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("hot_loop_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        topic = muscle_topics(1)["valve_duty"]
        received, seen_by_watchdog = [], []
        loop = HotLoop(node)
        subscription = loop.subscribe(topic, received.append, raw=True)
        publisher = create_publisher(node, topic)
        deadline = time.monotonic() + 10.0
        while subscription.get_publisher_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        publisher.publish(VALVE_DUTY_LAYOUT.serialize(1, (0.5, 0.0)))
        time.sleep(0.3)   # delivered into the subscription's queue, not taken
        loop.every(1e-6, lambda: seen_by_watchdog.append(len(received)))
        assert loop.run(executor, _Stop(), until=lambda: bool(seen_by_watchdog), timeout_s=5.0)
        assert seen_by_watchdog[0] == 1
        # Also what came after the loop's last wait (which found nothing ready): the message a process
        # stalled on, say, between its wait and its watchdog.
        seen_by_watchdog.clear()
        loop.periodic.clear()
        loop.run(executor, _Stop(), timeout_s=0.05)
        publisher.publish(VALVE_DUTY_LAYOUT.serialize(2, (0.5, 0.0)))
        time.sleep(0.3)
        loop.every(1e-6, lambda: seen_by_watchdog.append(len(received)))
        assert loop.run(executor, _Stop(), until=lambda: bool(seen_by_watchdog), timeout_s=5.0)
        assert seen_by_watchdog[0] == 2
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
