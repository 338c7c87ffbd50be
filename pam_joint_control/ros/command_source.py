"""One accepted publisher per command topic: a valve driver's defence against a second writer.

rclpy tells a subscriber how many publishers it matched, and the ROS graph tells their node names,
but a message carries no publisher identity: rclpy's message info holds timestamps and sequence
numbers only (rclpy 7.1.6, Jazzy). So while a second node publishes on a command topic, no message
on it can be attributed to the accepted publisher, and every one is refused until the stranger
leaves; the valve driver's command watchdog then puts that muscle's valves in their safe state.
"""

from __future__ import annotations

# What rmw puts in a graph entry whose node it has not discovered yet (_NODE_NAME_UNKNOWN_).
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"


def qualified_node_name(namespace: str, name: str) -> str:
    """Return the node's fully qualified name, /namespace/name."""
    return f"{namespace.rstrip('/')}/{name}"


class CommandSourceGuard:
    """Accept a topic's messages only while every publisher matched on it is the accepted node.

    The accepted node is ``accepted_node`` (fully qualified), else the first node seen publishing.
    A controller restarted under the same name is the same source: its dead predecessor may stay
    matched until the middleware's liveliness lease runs out.
    """

    def __init__(self, node, subscription, accepted_node: str = ""):
        self.node = node
        self.subscription = subscription
        self.topic_name = subscription.topic_name
        self.accepted_node = accepted_node or None
        self._matched = -1  # the publisher count the cached verdict was judged at
        self._refusal = ""

    def watch(self) -> None:
        """Forget the cached verdict once the matched count changed, whether messages come or not.

        Call it every control period: the accepted controller can leave and another node match
        between two messages, leaving the count where it was (1, then 0, then 1 again).
        """
        if self.subscription.get_publisher_count() != self._matched:
            self._matched = -1

    def refusal(self) -> str:
        """Say why a message on the topic is refused now ("" to accept it).

        The graph is asked only when the matched count changes, so that a message costs one count
        query; a verdict is cached only once the graph lists as many publishers as were matched
        (the graph can lag the match by a discovery round).
        """
        matched = self.subscription.get_publisher_count()
        if matched == self._matched:
            return self._refusal
        if matched == 0:  # a message still queued from a publisher that has left
            return "no publisher matched any more: command refused"
        endpoints = self.node.get_publishers_info_by_topic(self.topic_name)
        names = sorted({qualified_node_name(e.node_namespace, e.node_name) for e in endpoints})
        # The graph can list an endpoint before it learns the node that owns it: that name is a
        # placeholder, refused until the graph knows better (the verdict is not cached meanwhile).
        unknown = [name for name in names if UNKNOWN_NODE_NAME in name]
        known = [name for name in names if UNKNOWN_NODE_NAME not in name]
        if self.accepted_node is None and len(known) == 1 and not unknown:
            self.accepted_node = known[0]
            self.node.get_logger().info(
                f"{self.topic_name}: commands accepted from {self.accepted_node} only"
            )
        strangers = [name for name in known if name != self.accepted_node]
        if strangers:
            refusal = (
                f"publisher {', '.join(strangers)} beside the accepted "
                f"{self.accepted_node or '(none yet)'}: every command refused"
            )
        elif unknown or (matched > 0 and not names):
            refusal = "a publisher not yet named in the ROS graph: command refused"
        else:
            refusal = ""
        if len(endpoints) == matched and not unknown:
            self._matched, self._refusal = matched, refusal
        return refusal
