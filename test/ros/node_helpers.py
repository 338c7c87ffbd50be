"""Helpers for the in-process node tests: bring a managed node up as run_node does."""


def bring_up(node):
    """Configure and activate ``node`` as run_node does (ManagedNode.start_managed, autostart).

    A node built in a test is unconfigured: nothing gated on ``active`` would publish. Returns the
    node, active.
    """
    assert node.get_parameter("autostart").value, "bring_up follows autostart, which is false"
    state = node.start_managed()
    assert state == "active" and node.active, state
    return node
