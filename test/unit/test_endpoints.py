"""The in-process route of a composed graph (endpoints.ContractPublisher).

Local while every matched reader is local, through the middleware as soon as one is not.
"""

from pam_joint_msgs_py.endpoints import ContractPublisher


class StubPublisher:
    """Stands in for an rclpy publisher.

    A matched-reader count and what went through the middleware.
    """

    def __init__(self, matched: int):
        self.matched = matched
        self.sent = []
        self.topic_name = "/joint_states"

    def get_subscription_count(self) -> int:
        return self.matched

    @property
    def handle(self):
        """Rclpy's is the rcl publisher, which answers get_subscription_count itself."""
        return self

    def publish(self, message) -> None:
        self.sent.append(message)


def test_without_a_route_every_message_goes_through_the_middleware():
    stub = StubPublisher(matched=0)
    publisher = ContractPublisher(stub)
    publisher.publish(b"a")
    assert stub.sent == [b"a"] and not publisher.routed_in_process
    assert publisher.topic_name == "/joint_states"  # the rest is the rclpy publisher's


def test_routed_messages_stay_local_until_a_reader_outside_matches_then_stay_on_the_middleware():
    stub = StubPublisher(matched=2)
    delivered = []
    publisher = ContractPublisher(stub)
    publisher.route_in_process(2, delivered.append)
    publisher.publish(b"1")
    assert delivered == [b"1"] and stub.sent == []
    stub.matched = 3  # a recorder (or ros2 topic echo) matched
    publisher.publish(b"2")
    # Once, through the middleware, to all readers.
    assert delivered == [b"1"] and stub.sent == [b"2"]
    stub.matched = 2  # it left again; "2" may still wait in a local reader's queue
    publisher.publish(b"3")
    assert delivered == [b"1"] and stub.sent == [b"2", b"3"]  # so "3" cannot overtake it
    assert not publisher.routed_in_process
