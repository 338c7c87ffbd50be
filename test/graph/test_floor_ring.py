"""The benchmark floors: the graph layout is the lockstep graph's, and every floor runs laps."""

import pytest

from pam_joint_control.bench.benchmarks import floor_laps_per_s
from pam_joint_control.bench.floor_ring import FLOOR_LAYOUTS, FLOOR_TOPICS
from pam_joint_msgs_py.topics import CLOCK, MUSCLE_FORCE_SETPOINT, all_topics


def _node_names(field: str) -> set:
    """Return the node names of a Topic's publisher/subscribers text.

    E.g. 'allocator, reference_generator (lockstep)'.
    """
    return {part.split()[0] for part in field.split(",") if part.strip()}


def test_graph_floor_has_the_lockstep_graphs_nodes_topics_and_hops():
    layout = {name: (inputs, outputs) for name, _, inputs, outputs in FLOOR_LAYOUTS["graph"]}
    for name, (inputs, outputs) in layout.items():
        for topic in outputs:
            assert FLOOR_TOPICS[topic].publisher == name, topic
        for topic in inputs:
            assert name in _node_names(FLOOR_TOPICS[topic].subscribers), (name, topic)
    # Every topic one node of the real graph sends another each closed-loop lockstep step is in the
    # floor, from the same node to the same nodes: the default torque/stiffness mode's (open-loop
    # and analysis topics, the per-muscle force setpoint of the other mode, /clock and diagnostics
    # are not).
    sent = {topic for _, outputs in layout.values() for topic in outputs}
    for topic in all_topics():
        readers = {n for n in _node_names(topic.subscribers) if n in layout}
        per_step = topic.publisher in layout and readers and "open_loop" not in topic.publisher
        if per_step and topic not in (CLOCK, MUSCLE_FORCE_SETPOINT):
            assert topic.name in sent, topic.name
            assert {n for n, (inputs, _) in layout.items() if topic.name in inputs} == readers, (
                topic.name
            )


@pytest.mark.parametrize("layout", sorted(FLOOR_LAYOUTS))
def test_every_floor_runs_laps_and_ends(layout, tmp_path):
    assert floor_laps_per_s(1.0, tmp_path, layout) > 50.0
