"""Publishers and subscriptions made from the contract's Topic entries, with its QoS.

rclpy attaches default QoS-event handlers (incompatible QoS, incompatible
type) to every endpoint; each one is a waitable the executor polls in Python
on every spin. Our endpoints all come from this one contract, so those
mismatches cannot arise between our nodes, and the hot loop skips them.

Publishers come wrapped in :class:`ContractPublisher`, which a composed graph
(all nodes in one process) can short-cut to the subscribers in that process.
"""

from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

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

    __slots__ = ("publisher", "_local_readers", "_deliver", "subscription_count")

    def __init__(self, publisher):
        self.publisher = publisher
        self._local_readers = 0
        self._deliver = None
        # The readers the middleware has matched, asked of the rcl publisher directly: rclpy's
        # get_subscription_count wraps the same call in a handle guard that costs more than the
        # call itself, and this runs on every in-process publish. Our publishers live as long as
        # their node.
        self.subscription_count = publisher.handle.get_subscription_count

    def route_in_process(self, local_readers: int, deliver) -> None:
        """``deliver(message)`` reaches the ``local_readers`` subscriptions of this process."""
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
    publisher = ContractPublisher(
        node.create_publisher(
            topic.msg_type,
            topic.name,
            profile,
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False),
        )
    )
    if not hasattr(node, "contract_publishers"):
        node.contract_publishers = []
    node.contract_publishers.append(publisher)
    return publisher


def contract_publishers(node) -> list:
    """Return the ContractPublishers ``node`` made with create_publisher."""
    return getattr(node, "contract_publishers", [])


def create_subscription(
    node, topic, callback, profile=qos.CONTROL, raw: bool = False, callback_group=None
):
    return node.create_subscription(
        topic.msg_type,
        topic.name,
        callback,
        profile,
        raw=raw,
        callback_group=callback_group,
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
    )
