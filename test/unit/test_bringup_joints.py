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


class _Manager:
    """The bringup's lifecycle manager as _await_recorders sees it: a graph view, reports."""

    def __init__(self, publishers: dict, subscribers: dict, matched: dict):
        self.publishers, self.subscribers, self.matched = publishers, subscribers, matched
        self.waited_for = None

    def publishers_of(self, topic):
        return set(self.publishers.get(topic, ()))

    def subscribers_of(self, topic):
        return set(self.subscribers.get(topic, ()))

    def reported(self, node, key):
        if key == "awaited_publishers_matched":
            return "True"
        count = self.matched.get((node, key.removeprefix("matched_readers.")))
        return None if count is None else str(count)  # None: not reported yet

    def spin_until(self, condition, timeout_s, what):
        self.waited_for = condition()  # the graph does not change here: one look


def _joint_2_graph(tmp_path, simulators_started=True, **changes):
    """Whether the start gate of joint 2 (of two) opens on a graph where every match was made.

    ``changes`` replace entries of that graph: (writer, topic) -> matched count, or a topic ->
    its subscribers.
    """
    spec = GraphSpec(
        clock_mode="realtime", joints=2, record=tmp_path / "bag", log_dir=tmp_path / "logs"
    )
    bringup = Bringup(spec)
    ns = "/joint_2"
    readers = {
        f"{ns}/joint_setpoint": {f"{ns}/allocator", f"{ns}/recorder"},
        **{f"{ns}/muscle_{i}/target": {f"{ns}/smc_{i}", f"{ns}/recorder"} for i in (1, 2)},
        **{f"{ns}/muscle_{i}/valve_duty": {f"{ns}/recorder"} for i in (1, 2)},
    }
    if simulators_started:
        for i in (1, 2):
            readers[f"{ns}/muscle_{i}/valve_duty"].add(f"{ns}/plant_simulator")
    writers = {
        f"{ns}/joint_setpoint": f"{ns}/reference_generator",
        **{f"{ns}/muscle_{i}/target": f"{ns}/allocator" for i in (1, 2)},
        **{f"{ns}/muscle_{i}/valve_duty": f"{ns}/smc_{i}" for i in (1, 2)},
    }
    matched = {(writers[topic], topic): len(names) for topic, names in readers.items()}
    for key, value in changes.get("matched", {}).items():
        matched[key] = value
    readers.update(changes.get("readers", {}))
    manager = _Manager({t: {w} for t, w in writers.items()}, readers, matched)
    recorder = bringup.node_process(*RECORDER, ns, bringup.recorder_values(ns))
    bringup._await_recorders(manager, {ns: recorder}, simulators_started)
    return manager.waited_for


def test_a_recorded_run_starts_only_once_each_writer_matched_the_recorder_and_its_readers(
    tmp_path,
):
    """Joint 2 of two: each controller writer must have matched its graph readers and the recorder.

    The allocator's target writer, read by smc_1 and the recorder: matched by one only, it holds
    the start back, also when the graph view does not list smc_1 yet.
    """
    target = "/joint_2/muscle_1/target"
    assert _joint_2_graph(tmp_path)
    assert not _joint_2_graph(tmp_path, matched={("/joint_2/allocator", target): 1})
    assert not _joint_2_graph(tmp_path, matched={("/joint_2/allocator", target): None})
    assert not _joint_2_graph(
        tmp_path,
        matched={("/joint_2/allocator", target): 1},
        readers={target: {"/joint_2/recorder"}},
    )
    # A reader that is not the graph's (an operator's echo) is not waited for ...
    echo = {"/joint_2/recorder", "/joint_2/smc_1", "/operator_echo"}
    assert _joint_2_graph(tmp_path, readers={target: echo})
    # ... nor, before the simulators start (the deployment layout), the simulator.
    assert _joint_2_graph(tmp_path, simulators_started=False)
    duty = "/joint_2/muscle_2/valve_duty"
    assert not _joint_2_graph(tmp_path, matched={("/joint_2/smc_2", duty): 1})


class _Publisher:
    def __init__(self, topic_name: str, routable: bool = True):
        self.topic_name, self.routable = topic_name, routable


class _Node:
    def __init__(self, *publishers):
        self.contract_publishers = list(publishers)


def test_a_composed_simulator_waits_for_a_recorder_on_the_recorded_outputs_only():
    """Composed: its first step waits until each recorded output's writer has its readers here + 1.

    Not on an output nobody records (controller_state off the list), nor a best-effort writer.
    """
    from collections import Counter

    from pam_joint_control.graph.composed import recorded_outputs_to_wait_for

    target = _Publisher("/joint_2/muscle_1/target")
    duty = _Publisher("/joint_2/muscle_1/valve_duty")
    state = _Publisher("/joint_2/muscle_1/controller_state")
    best_effort = _Publisher("/joint_2/muscle_2/valve_duty", routable=False)
    local = Counter({"/joint_2/muscle_1/target": 1, "/joint_2/muscle_1/valve_duty": 1})
    waits = recorded_outputs_to_wait_for(
        ["muscle_1/target", "muscle_1/valve_duty", "muscle_2/valve_duty"],
        "/joint_2",
        [_Node(target), _Node(duty, state, best_effort)],
        local,
    )
    assert waits == [(target, 2), (duty, 2)]
    assert recorded_outputs_to_wait_for([], "/joint_2", [_Node(target)], local) == []
