"""What the bringup gives each node about pairing and joints: input_sync, remaps, overrides.

No processes: the parameter files and command lines it would start the nodes with.
"""

import pytest
from ruamel.yaml import YAML

from pam_joint_control.graph.bringup import (
    CONTROLLER_NODES,
    RECORDER,
    SIMULATOR,
    Bringup,
    GraphSpec,
    argument_parser,
    parse_overrides,
    spec_from_arguments,
)


def _override_file(node) -> dict:
    """Return the node-specific parameters the bringup wrote (its last --params-file)."""
    path = [node.ros_args[i + 1] for i, a in enumerate(node.ros_args) if a == "--params-file"][-1]
    (section,) = YAML(typ="safe").load(open(path)).values()
    return section["ros__parameters"]


def _remaps(node) -> list:
    return [node.ros_args[i + 1] for i, a in enumerate(node.ros_args) if a == "-r"]


@pytest.mark.parametrize("clock_mode, pairing", [("lockstep", "exact"), ("realtime", None)])
def test_lockstep_asks_every_controller_for_exact_pairing_and_real_time_leaves_latest(
    tmp_path, clock_mode, pairing
):
    """input_sync exact comes with lockstep, not from use_sim_time; real time keeps the default."""
    bringup = Bringup(GraphSpec(clock_mode=clock_mode, log_dir=tmp_path))
    for name, module in CONTROLLER_NODES:
        values = _override_file(bringup.node_process(name, module, "/"))
        assert values.get("input_sync") == pairing, name
        assert values["use_sim_time"] is (clock_mode == "lockstep")
    for name, module in (SIMULATOR, RECORDER):
        assert "input_sync" not in _override_file(bringup.node_process(name, module, "/"))


def test_an_explicit_input_sync_override_wins_over_the_lockstep_default(tmp_path):
    spec = GraphSpec(log_dir=tmp_path, overrides={"allocator": {"input_sync": "latest"}})
    node = Bringup(spec).node_process("allocator", "pam_joint_control.nodes.allocator", "/")
    assert _override_file(node)["input_sync"] == "latest"


def test_shared_joint_states_remaps_every_node_of_every_joint_onto_one_topic(tmp_path):
    spec = GraphSpec(
        clock_mode="realtime",
        joints=2,
        shared_joint_states=True,
        record=tmp_path / "bag",
        log_dir=tmp_path,
    )
    bringup = Bringup(spec)
    assert spec.namespaces() == ["/joint_1", "/joint_2"]
    for namespace in spec.namespaces():
        for name, module in (*CONTROLLER_NODES, SIMULATOR, RECORDER):
            node = bringup.node_process(name, module, namespace)
            assert "joint_states:=/joint_states" in _remaps(node), (namespace, name)
            # No joint_name given: each node derives it from its namespace (joint_1, joint_2).
            assert "joint_name" not in _override_file(node)
        # Real time: each reader keeps a sample per joint, so another joint's newest cannot hide
        # its own newest.
        allocator = _override_file(bringup.node_process("allocator", "", namespace))
        assert allocator["qos_overrides./joint_states.subscription.depth"] == 2
        simulator = _override_file(bringup.node_process(*SIMULATOR, namespace))
        # Its publisher on the shared topic meets both joints' allocators and recorders.
        assert simulator["min_joint_states_subscribers"] == 2 * 2
    alone = Bringup(GraphSpec(clock_mode="realtime", joints=2, log_dir=tmp_path / "alone"))
    node = alone.node_process(*SIMULATOR, "/joint_1")
    assert not any("joint_states" in remap for remap in _remaps(node))
    assert _override_file(node)["min_joint_states_subscribers"] == 1


def test_an_override_keyed_by_namespace_and_node_reaches_that_joint_only(tmp_path):
    overrides = parse_overrides(
        [
            "reference_generator:torque_offset=7.0",
            "joint_2/reference_generator:torque_offset=8",
            "/joint_2/allocator:safe_torque_nm=1.5",
        ]
    )
    assert overrides["/joint_2/reference_generator"] == {"torque_offset": 8.0}  # float, checked
    spec = GraphSpec(clock_mode="realtime", joints=2, log_dir=tmp_path, overrides=overrides)
    bringup = Bringup(spec)
    module = dict(CONTROLLER_NODES)
    first = _override_file(
        bringup.node_process("reference_generator", module["reference_generator"], "/joint_1")
    )
    second = _override_file(
        bringup.node_process("reference_generator", module["reference_generator"], "/joint_2")
    )
    assert first["torque_offset"] == 7.0 and second["torque_offset"] == 8.0
    assert "safe_torque_nm" not in _override_file(
        bringup.node_process("allocator", module["allocator"], "/joint_1")
    )
    assert (
        _override_file(bringup.node_process("allocator", module["allocator"], "/joint_2"))[
            "safe_torque_nm"
        ]
        == 1.5
    )
    with pytest.raises(SystemExit, match="no_such_parameter"):
        parse_overrides(["joint_2/allocator:no_such_parameter=1"])


def test_the_command_line_flag_shares_joint_states():
    spec = spec_from_arguments(
        argument_parser().parse_args(
            ["--clock-mode", "realtime", "--joints", "2", "--shared-joint-states"]
        )
    )
    assert spec.shared_joint_states and spec.joints == 2
    assert not spec_from_arguments(argument_parser().parse_args([])).shared_joint_states


class _GraphView:
    """What the bringup's lifecycle manager knows: graph view and the reports on /diagnostics."""

    def __init__(self, publishers, subscribers, reports):
        self.publishers, self.subscribers, self.reports = publishers, subscribers, reports

    def publishers_of(self, topic):
        return set(self.publishers)

    def subscribers_of(self, topic):
        return set(self.subscribers)

    def reported(self, node, key):
        return self.reports.get(node, {}).get(key)


def test_a_run_starts_only_once_each_writer_matched_every_reader_of_the_graph_view():
    """The allocator's target writer: read by smc_1 and the recorder, so two matches are needed."""
    from pam_joint_control.graph.bringup import _writers_matched_every_reader

    topic, ours = "/muscle_1/target", {"/allocator", "/smc_1"}
    key = f"matched_readers.{topic}"

    def started(publishers, reports):
        view = _GraphView(publishers, {"/smc_1", "/recorder"}, reports)
        return _writers_matched_every_reader(view, topic, ours)

    assert not started({"/allocator"}, {})  # no report yet
    assert not started({"/allocator"}, {"/allocator": {key: "1"}})  # the recorder unmatched
    assert started({"/allocator"}, {"/allocator": {key: "2"}})
    assert not started(set(), {})  # no writer of ours yet
    # Another node's writer (a test's, an operator's) does not report and is not waited for.
    assert started({"/allocator", "/hostile"}, {"/allocator": {key: "2"}})
