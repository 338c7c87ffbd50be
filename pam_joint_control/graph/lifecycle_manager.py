"""A small lifecycle supervisor: drive managed nodes through their services, watch the graph.

What ``ros2 lifecycle set`` does (lifecycle_msgs/srv/ChangeState on ``/<node>/change_state``,
GetState on ``/<node>/get_state``), for many nodes at once, with an rclpy node of its own in a
context of its own. The bringup uses it to configure and activate the nodes it started
unconfigured (``autostart: false``) and to wait for the recorder to see the controllers; tests use
it to deactivate and activate nodes of a running graph. rclpy is imported only when one is made,
so a bringup without managed nodes starts as fast as before.

    manager = LifecycleManager()
    manager.change_state(["/smc_1", "/smc_2"], "configure")
    manager.change_state(["/smc_1", "/smc_2"], "activate")
    manager.close()
"""

from __future__ import annotations

import time

# The transitions a supervisor asks for, by ``ros2 lifecycle set`` label, and the state each ends
# in (lifecycle_msgs/msg/Transition, State).
TRANSITIONS = {
    "configure": (1, "inactive"),
    "cleanup": (2, "unconfigured"),
    "activate": (3, "active"),
    "deactivate": (4, "inactive"),
}
# A request whose reply does not come within this long is checked (get_state) and sent again:
# a reply can be lost while discovery between two new participants is still completing.
RETRY_S = 2.0


class LifecycleError(RuntimeError):
    pass


class LifecycleManager:
    def __init__(self, name: str = "pam_joint_lifecycle_manager", alive=None):
        """``alive()``, if given, is called while waiting; it raises if a watched process died."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from pam_joint_msgs_py import qos
        from pam_joint_msgs_py.topics import DIAGNOSTICS

        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            name, context=self.context, start_parameter_services=False, enable_rosout=False
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.alive = alive or (lambda: None)
        self._clients = {}
        # The newest key-values each node reported on /diagnostics, by its fully qualified name.
        self.diagnostics = {}
        self.node.create_subscription(
            DIAGNOSTICS.msg_type, DIAGNOSTICS.name, self._on_diagnostics, qos.CONTROL
        )

    def _on_diagnostics(self, array) -> None:
        for status in array.status:
            self.diagnostics[status.name] = {item.key: item.value for item in status.values}

    def reported(self, node: str, key: str) -> str | None:
        """Return the value ``node`` last reported for ``key`` on /diagnostics (None: not yet)."""
        return self.diagnostics.get(node, {}).get(key)

    def _client(self, node: str, service: str):
        from lifecycle_msgs.srv import ChangeState, GetState

        key = (node, service)
        if key not in self._clients:
            kind = ChangeState if service == "change_state" else GetState
            self._clients[key] = self.node.create_client(kind, f"{node.rstrip('/')}/{service}")
        return self._clients[key]

    def spin_until(self, condition, timeout_s: float, what: str) -> None:
        """Serve this node until ``condition()``; raise LifecycleError after ``timeout_s``."""
        if not self._spin_for(condition, timeout_s):
            raise LifecycleError(f"{what}: not within {timeout_s} s")

    def wait_for_services(self, nodes, timeout_s: float = 60.0) -> None:
        clients = [
            self._client(node, name) for node in nodes for name in ("change_state", "get_state")
        ]
        self.spin_until(
            lambda: all(client.service_is_ready() for client in clients),
            timeout_s,
            f"lifecycle services of {', '.join(nodes)}",
        )

    def states(self, nodes, timeout_s: float = 10.0) -> dict:
        """Return each node's lifecycle state label (GetState)."""
        from lifecycle_msgs.srv import GetState

        self.wait_for_services(nodes, timeout_s)
        futures = {
            node: self._client(node, "get_state").call_async(GetState.Request()) for node in nodes
        }
        self.spin_until(
            lambda: all(future.done() for future in futures.values()), timeout_s, "get_state"
        )
        return {node: future.result().current_state.label for node, future in futures.items()}

    def change_state(self, nodes, transition: str, timeout_s: float = 30.0) -> None:
        """Ask every node in ``nodes`` for ``transition`` at once; return when all made it.

        Raise LifecycleError naming the nodes that refused it or did not answer.
        """
        from lifecycle_msgs.srv import ChangeState

        transition_id, goal = TRANSITIONS[transition]
        nodes = list(nodes)
        if not nodes:
            return
        deadline = time.monotonic() + timeout_s
        self.wait_for_services(nodes, timeout_s)
        pending = set(nodes)
        while pending:
            request = ChangeState.Request()
            request.transition.id = transition_id
            client = self._client
            futures = {node: client(node, "change_state").call_async(request) for node in pending}
            self._spin_for(
                lambda: all(future.done() for future in futures.values()),
                min(RETRY_S, max(deadline - time.monotonic(), 0.0)),
            )
            for node, future in futures.items():
                if future.done() and future.result().success:
                    pending.discard(node)
                future.cancel()
            if not pending:
                return
            # Refused, or the reply lost: the transition may have been made all the same.
            states = self.states(sorted(pending), max(deadline - time.monotonic(), 1.0))
            pending -= {node for node, state in states.items() if state == goal}
            refused = sorted(node for node in pending if futures[node].done())
            if refused:
                raise LifecycleError(f"{transition} refused by {', '.join(refused)} ({states})")
            if pending and time.monotonic() > deadline:
                raise LifecycleError(
                    f"{transition} of {', '.join(sorted(pending))}: no reply within {timeout_s} s"
                )

    def _spin_for(self, condition, timeout_s: float) -> bool:
        """Serve this node until ``condition()`` (True) or for ``timeout_s`` (False)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            self.alive()
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def subscribers_of(self, topic: str) -> set:
        """Return the fully qualified names of the nodes subscribed to ``topic`` (graph view)."""
        return {
            f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            for info in self.node.get_subscriptions_info_by_topic(topic)
        }

    def publishers_of(self, topic: str) -> set:
        return {
            f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            for info in self.node.get_publishers_info_by_topic(topic)
        }

    def close(self) -> None:
        """Destroy the node and shut its context down (under the DDS domain's teardown lock)."""
        from pam_joint_control.ros.node_runtime import one_middleware_teardown_at_a_time

        with one_middleware_teardown_at_a_time():
            self.executor.shutdown()
            self.node.destroy_node()
            self.context.try_shutdown()
