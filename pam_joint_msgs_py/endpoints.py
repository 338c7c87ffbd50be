"""Publishers and subscriptions made from the contract's Topic entries, with its QoS.

rclpy attaches default QoS-event handlers (incompatible QoS, incompatible
type) to every endpoint; each one is a waitable the executor polls in Python
on every spin. Our endpoints all come from this one contract, so those
mismatches cannot arise between our nodes, and the hot loop skips them.

Each endpoint gets its own copy of its profile, and rclpy's qos_overrides parameters
(``qos_overrides.<resolved topic>.<publisher|subscription>.<history|depth|reliability>``,
read-only, applied when the endpoint is made); DeclaredParameters leaves them to rclpy (they are
not in a schema). A subscription made without an explicit profile gets its node's mode's
(qos.subscription_profile): deep in lockstep, the newest sample only in real time.

Publishers come wrapped in :class:`ContractPublisher`, which a composed graph
(all nodes in one process) can short-cut to the subscribers in that process.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import ReliabilityPolicy

from pam_joint_msgs_py import qos


class ContractPublisher:
    """An rclpy publisher, with an optional in-process route (set by HotLoop.connect_in_process).

    While the readers the middleware has matched are exactly this process' own subscriptions of the
    topic, a message goes straight to them, and serializing, the middleware and the wake-up are
    skipped. As soon as any other reader is matched (a recorder, ``ros2 topic echo``, another
    process) every message goes through the middleware as usual, and the local subscriptions get it
    from there, so no reader ever misses one or sees one twice; the topic then stays on the
    middleware for good (going back could hand a local subscription a newer message before an older
    one still queued in the middleware). Everything else is the rclpy publisher's.
    """

    __slots__ = ("publisher", "routable", "_local_readers", "_deliver", "subscription_count")

    def __init__(self, publisher, routable: bool = True):
        """``routable``: whether route_in_process may take effect.

        Not for a publisher whose QoS was overridden to best effort: the route delivers every
        message, as a reliable writer would, and it would count a reliable local reader, which the
        middleware does not match with such a writer, as one of the matched readers.
        """
        self.publisher = publisher
        self.routable = routable
        self._local_readers = 0
        self._deliver = None
        # The readers the middleware has matched, asked of the rcl publisher directly: rclpy's
        # get_subscription_count wraps the same call in a handle guard that costs more than the
        # call itself, and this runs on every in-process publish. Our publishers live as long as
        # their node.
        self.subscription_count = publisher.handle.get_subscription_count

    def route_in_process(self, local_readers: int, deliver) -> None:
        """``deliver(message)`` reaches the ``local_readers`` subscriptions of this process.

        Declined (the middleware stays) unless ``routable``.
        """
        if self.routable:
            self._local_readers, self._deliver = local_readers, deliver

    @property
    def routed_in_process(self) -> bool:
        return self._deliver is not None

    def publish(self, message) -> None:
        """Publish a message (or its serialized bytes)."""
        if self._deliver is not None:
            if self.subscription_count() <= self._local_readers:
                self._deliver(message)
                return
            self._deliver = None  # a reader outside: the middleware from now on
        self.publisher.publish(message)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


def create_publisher(node, topic, profile=qos.CONTROL) -> ContractPublisher:
    """Publish ``topic`` from ``node`` with ``profile`` (a copy), overridable by parameters."""
    rclpy_publisher = node.create_publisher(
        topic.msg_type,
        topic.name,
        qos.own_copy(profile),
        event_callbacks=PublisherEventCallbacks(use_default_callbacks=False),
        qos_overriding_options=qos.overriding_options(),
    )
    # The profile as the overrides left it.
    reliable = rclpy_publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    publisher = ContractPublisher(rclpy_publisher, routable=reliable)
    if not hasattr(node, "contract_publishers"):
        node.contract_publishers = []
    node.contract_publishers.append(publisher)
    return publisher


def contract_publishers(node) -> list:
    """Return the ContractPublishers ``node`` made with create_publisher."""
    return getattr(node, "contract_publishers", [])


def node_mode(node) -> str | None:
    """Return what ``node``'s parameters say of its mode (qos.MODE_PARAMETERS), or None.

    The validated value where the node keeps its schema's values in ``params`` (a
    DeclaredParameters: a rejected start-up value left the default there, not in rclpy's
    parameter), else rclpy's parameter; None if the node declares neither.
    """
    values = getattr(getattr(node, "params", None), "values", None)
    for name in qos.MODE_PARAMETERS:
        if isinstance(values, dict) and name in values:
            return values[name]
        if node.has_parameter(name):
            return node.get_parameter(name).value
    return None


def create_subscription(
    node, topic, callback, profile=None, raw: bool = False, callback_group=None
):
    """Subscribe ``node`` to ``topic``; ``profile`` None: the one of the node's mode.

    The profile (a copy) is overridable by parameters.
    """
    if profile is None:
        profile = qos.subscription_profile(node_mode(node))
    return node.create_subscription(
        topic.msg_type,
        topic.name,
        callback,
        qos.own_copy(profile),
        raw=raw,
        callback_group=callback_group,
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
        qos_overriding_options=qos.overriding_options(),
    )
