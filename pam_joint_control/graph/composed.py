"""All nodes of a joint in one process (``bringup --composed``), served by one loop in one thread.

The same node classes, handing messages to each other in process (HotLoop.connect_in_process)
instead of through shared memory between processes.

The simulator's HotLoop adopts every other node's hot-path subscriptions and periodic callbacks,
and one executor holds all nodes for their services and clocks; the simulator's own run (lockstep
or real time) then drives the whole graph: a message published by one node is taken by the next in
the same wait loop, with no process or thread hand-off, so lockstep runs several times faster than
in separate processes, and faster than the first try, a thread per node.

    python -m pam_joint_control.graph.composed NODES.json

Without a simulator among them (``bringup --composed-controllers``: the controller stack in one
process, the simulator or a hardware driver in another) the first node's loop serves the others
until stopped. Several real-time simulators (``bringup --deployment``: one process for every
joint's plant, as one valve driver serves every joint) step on one grid in the first one's loop
(plant_simulator.run_in_real_time).

NODES.json lists ``{"module": ..., "ros_args": [...]}`` as the bringup writes it (the same remaps
and parameter files it gives separate processes); a recorded graph's simulator entry also has
``"recorded_outputs": [relative topic, ...]``, the other nodes' outputs its first step waits for a
recorder on. The process ends when the simulator's run ends (a lockstep run of fixed duration) or
on SIGINT/SIGTERM; every node's ``shutdown()`` runs, then the nodes are destroyed and the context
shut down.
"""

from __future__ import annotations

import importlib
import json
import signal
import sys
import traceback
from collections import Counter
from pathlib import Path
from typing import NoReturn

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from pam_joint_control.ros.declared_parameters import InvalidStartupParameters
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import (
    StopFlag,
    ack_budget_for,
    close_nodes,
    default_loopback_environment,
    dump_stacks_on_request_and_crash,
    exit_process,
    log_start,
    refuse_to_start,
    settle_garbage_collector,
)
from pam_joint_control.schema.parameters import InvalidParameters
from pam_joint_msgs_py.endpoints import contract_publishers

NODE_CLASSES = {
    "pam_joint_control.nodes.reference_generator": "ReferenceGenerator",
    "pam_joint_control.nodes.allocator": "Allocator",
    "pam_joint_control.nodes.muscle_force_controller": "MuscleForceController",
    "pam_joint_control.nodes.plant_simulator": "PlantSimulator",
}
SIMULATOR_MODULE = "pam_joint_control.nodes.plant_simulator"


def recorded_outputs_to_wait_for(recorded, namespace: str, nodes, local_readers) -> list:
    """Return (publisher, readers to match) of ``nodes``' outputs a recorder outside records.

    ``recorded``: their names relative to ``namespace``; ``local_readers``: resolved topic ->
    subscriptions of this process. A recorder outside sees these outputs only through the
    middleware, once their writers matched it: a simulator's first step waits for that (a
    best-effort writer, which never matches the reliable recorder, is left out).
    """
    wanted = {f"{namespace.rstrip('/')}/{name}" for name in recorded}
    return [
        (publisher, local_readers[publisher.topic_name] + 1)
        for node in nodes
        for publisher in contract_publishers(node)
        if publisher.topic_name in wanted and publisher.routable
    ]


def main(argv=None) -> NoReturn:
    argv = sys.argv[1:] if argv is None else argv
    entries = json.loads(Path(argv[0]).read_text())
    default_loopback_environment()
    stop = StopFlag()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    dump_stacks_on_request_and_crash()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes, unfinished, code = [], [], 1
    try:
        for entry in entries:
            node_class = getattr(
                importlib.import_module(entry["module"]), NODE_CLASSES[entry["module"]]
            )
            nodes.append(node_class(cli_args=entry["ros_args"]))
            log_start(nodes[-1])
            if isinstance(nodes[-1], ManagedNode):
                # autostart (the bringup leaves it true here): one process, started as one
                nodes[-1].start_managed(stop)
        simulators = [
            node for node, entry in zip(nodes, entries) if entry["module"] == SIMULATOR_MODULE
        ]
        simulator_entries = [entry for entry in entries if entry["module"] == SIMULATOR_MODULE]
        if len(simulators) > 1 and any(simulator.lockstep for simulator in simulators):
            raise ValueError("lockstep owns /clock: a composed graph holds one lockstep simulator")
        # The simulators' loop drives the graph; without one (the controllers apart from their
        # hardware driver) the first node's loop serves them all until stopped.
        owner = simulators[0] if simulators else nodes[0]
        executor = SingleThreadedExecutor()
        # The owner's loop serves every node: their hot-path subscriptions and periodic callbacks,
        # and their clocks (serve_clock_of), so the executor is left with the five nodes' parameter
        # services.
        for node in nodes:
            executor.add_node(node)
            if node is not owner:
                owner.hot.adopt(node.hot)
            owner.hot.serve_clock_of(node)
        owner.hot.connect_in_process(nodes)
        local_readers = Counter(subscribed.topic_name for subscribed in owner.hot.subscriptions)
        others = [node for node in nodes if node not in simulators]
        for simulator, entry in zip(simulators, simulator_entries):
            simulator.composed_outputs = recorded_outputs_to_wait_for(
                entry.get("recorded_outputs", ()), simulator.get_namespace(), others, local_readers
            )
        settle_garbage_collector()
        if len(simulators) > 1:  # one valve driver for several joints (bringup --deployment)
            from pam_joint_control.nodes.plant_simulator import run_in_real_time

            code = run_in_real_time(simulators, executor, stop)
        elif simulators:
            code = simulators[0].run(executor, stop) or 0
        else:
            owner.hot.run(executor, stop)
            code = 0
    except InvalidParameters as error:  # one line naming them, exit 2, as a node of its own
        code = refuse_to_start(error, "composed")
        if isinstance(error, InvalidStartupParameters):
            unfinished.append(error.node)
    except Exception:
        traceback.print_exc()
        code = 1
    finally:
        if not close_nodes(nodes, ack_budget_for(stop), unfinished) and not code:
            code = 1
    exit_process(code)


if __name__ == "__main__":
    main()
