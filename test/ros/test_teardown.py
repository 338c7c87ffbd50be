"""close_nodes goes on past a failing step: every node is shut down and destroyed all the same."""

from pam_joint_control.ros.node_runtime import close_nodes


class _Node:
    def __init__(self, name: str, failing: bool = False):
        self.name, self.failing, self.calls = name, failing, []

    def get_name(self) -> str:
        return self.name

    def shutdown(self) -> None:
        self.calls.append("shutdown")
        if self.failing:
            raise RuntimeError("bag writer broke")

    def destroy_node(self) -> None:
        self.calls.append("destroyed")


def test_a_failing_shutdown_leaves_the_other_nodes_torn_down_and_is_reported(capsys):
    failing, other, unfinished = _Node("recorder", failing=True), _Node("smc"), _Node("half")
    assert close_nodes([failing, other], 0.0, [unfinished]) is False
    assert failing.calls == ["shutdown", "destroyed"]
    assert other.calls == ["shutdown", "destroyed"]
    assert unfinished.calls == ["destroyed"]  # built only in part: never shut down
    printed = capsys.readouterr().err
    assert "recorder.shutdown() failed" in printed and "bag writer broke" in printed


def test_a_clean_teardown_says_so():
    nodes = [_Node("allocator"), _Node("smc")]
    assert close_nodes(nodes, 0.0) is True
    assert all(node.calls == ["shutdown", "destroyed"] for node in nodes)
