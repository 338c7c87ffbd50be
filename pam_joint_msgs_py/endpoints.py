"""Publishers and subscriptions made from the contract's Topic entries, with its QoS.

rclpy attaches default QoS-event handlers (incompatible QoS, incompatible
type) to every endpoint; each one is a waitable the executor polls in Python
on every spin. Our endpoints all come from this one contract, so those
mismatches cannot arise between our nodes, and the hot loop skips them.
"""
from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

from pam_joint_msgs_py import qos


def create_publisher(node, topic, profile=qos.CONTROL):
    return node.create_publisher(topic.msg_type, topic.name, profile,
                                 event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def create_subscription(node, topic, callback, profile=qos.CONTROL, raw: bool = False, callback_group=None):
    return node.create_subscription(topic.msg_type, topic.name, callback, profile, raw=raw,
                                    callback_group=callback_group,
                                    event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
