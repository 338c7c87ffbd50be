"""Start a whole pam_joint graph, one process per node, as ``ros2 launch`` would; stop it cleanly.

Needs neither ros2cli nor launch. Each node runs as ``python -m <module>
--ros-args ...`` with the YAML config, any extra parameter YAMLs, its name,
namespace and overrides;
its output goes to ``<log_dir>/<namespace>_<node>.log``. In lockstep the
controllers get use_sim_time and input_sync exact (inputs paired by stamp);
in real time neither. With ``shared_joint_states`` every joint's
joint_states is remapped onto one /joint_states, each joint named after its
namespace (joint_1, joint_2). On Ctrl-C or
SIGTERM, or when the simulator finishes a lockstep run of fixed duration,
the controllers get SIGINT first, then the recorder (so it drains and closes
the bag), then anything still alive after a grace period is killed. Children
also get SIGTERM if this process dies (PR_SET_PDEATHSIG), so none is orphaned.

    python -m pam_joint_control.graph.bringup --duration 10 --record runs/x/bag
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pam_joint_control.core.joint_names import default_joint_name
from pam_joint_control.ros.node_runtime import (
    EXIT_INVALID_PARAMETERS,
    default_loopback_environment,
)
from pam_joint_control.schema.config_file import (
    add_parameter_file_arguments,
    check_parameter_files,
    default_config,
    load_sections,
    parameter_files_from,
    yaml_value,
)
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_msgs_py.topics import JOINT_STATES, SETPOINT_TOPIC_OF_MODE, all_topics

CONTROLLER_NODES = (
    ("reference_generator", "pam_joint_control.nodes.reference_generator"),
    ("allocator", "pam_joint_control.nodes.allocator"),
    ("smc_1", "pam_joint_control.nodes.muscle_force_controller"),
    ("smc_2", "pam_joint_control.nodes.muscle_force_controller"),
)
SIMULATOR = ("plant_simulator", "pam_joint_control.nodes.plant_simulator")
# The controllers that read joint_states (the reference generator: in lockstep, or stamp-driven).
JOINT_STATE_READERS = ("allocator", "reference_generator")
RECORDER = ("recorder", "pam_joint_control.nodes.recorder")
COMPOSED = "composed"
CONTROLLERS = "controllers"
SIMULATORS = "plant_simulators"
# The processes whose run is the graph's: the graph has finished when every one exited 0.
SIMULATING = (SIMULATOR[0], COMPOSED, SIMULATORS)


def _die_with_parent() -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


# The recorder runs at a lower CPU priority (set before it starts, so its DDS threads inherit it):
# on a saturated machine the control loop goes first and the recorder catches up in the gaps.
# The writers' history (1000 samples, 1 s at 1 kHz; pam_joint_msgs_py/qos.py) bounds how far
# behind it may fall without losing a message; it counts sequence-number gaps, and the tests count
# every message of every step. (SCHED_IDLE gives a better recording ratio, but it also starves the
# recorder's discovery threads: a writer may not yet have matched it when the simulator starts, and
# then the first setpoints are missing from the bag.)
RECORDER_NICENESS = 10
# What the death of a controller process does (the simulator, the valve driver's place, and the
# recorder are never restarted):
# - stop: the bringup stops the graph; the simulator leaves every valve in its safe_valve_state
#   (vent unless configured hold) and says so on its topics before it exits.
# - restart: the controller is started again, up to MAX_RESTARTS times; meanwhile the simulator's
#   command watchdog keeps that muscle's valves in the safe state, as a valve driver would.
ON_NODE_EXIT_POLICIES = ("stop", "restart")
MAX_RESTARTS = 3
STACK_DUMP_WAIT_S = 0.5  # for a node's stacks to reach its log before it is killed


def _recorder_preexec() -> None:
    _die_with_parent()
    os.nice(RECORDER_NICENESS)


@dataclass
class NodeProcess:
    name: str
    namespace: str
    command: list
    log_path: Path
    process: subprocess.Popen | None = None
    ros_args: list = field(default_factory=list)  # what follows the module in ``command``

    @property
    def label(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"


@dataclass
class GraphSpec:
    """What to start. ``overrides`` maps node name -> {parameter: value}.

    A key ``/<namespace>/<node>`` (e.g. ``/joint_2/reference_generator``) applies to that joint's
    node only, after the key of the node's name.
    """

    config: Path = field(default_factory=default_config)
    # Extra parameter YAMLs after ``config``, in order, a later one winning (e.g. controller
    # parameters identified from the plant); the node-specific override file still comes last.
    params_files: tuple = ()
    clock_mode: str = "lockstep"
    duration_s: float = 0.0
    scenario: str = "fig7_torque_stiffness"
    duty_map: str | None = None
    record: Path | None = None
    joints: int = 1
    namespace: str = ""
    log_dir: Path = Path("runs/latest/logs")
    overrides: dict = field(default_factory=dict)
    # Every node of a joint in one process (composed.py); the recorder stays apart.
    composed: bool = False
    # The controller stack (reference generator, allocator, both smc) in one process, the simulator
    # in its own: the layout of a real robot, a hardware driver beside one controller process.
    controllers_composed: bool = False
    # The layout a robot runs, for any number of joints: every joint's controller stack in one
    # process, and every joint's plant in one more, stepped on one 1 kHz grid as one valve driver
    # serves every joint.
    deployment: bool = False
    # What a controller process that dies does to the graph (ON_NODE_EXIT_POLICIES).
    on_node_exit: str = "stop"
    # Every joint's joint_states remapped onto one /joint_states, as in a robot stack: each node
    # reads its own joint by name (joint_name '': the namespace's last part).
    shared_joint_states: bool = False

    def parameter_files(self) -> tuple:
        """Return the parameter YAMLs every node reads, in order: config, then params_files."""
        return (self.config, *self.params_files)

    def namespaces(self) -> list:
        if self.joints == 1:
            return ["/" + self.namespace.strip("/")]
        base = self.namespace.strip("/")
        return [
            f"/{base}/joint_{k + 1}".replace("//", "/") if base else f"/joint_{k + 1}"
            for k in range(self.joints)
        ]


class Bringup:
    def __init__(self, spec: GraphSpec, env: dict | None = None):
        if spec.scenario not in SCENARIOS:
            raise ValueError(
                f"unknown scenario {spec.scenario!r}; choose from {sorted(SCENARIOS)}"
            )
        if spec.composed + spec.controllers_composed + spec.deployment > 1:
            raise ValueError(
                "one layout: composed (every node of a joint in one process), "
                "controllers_composed or deployment"
            )
        if spec.on_node_exit not in ON_NODE_EXIT_POLICIES:
            raise ValueError(
                f"on_node_exit {spec.on_node_exit!r} not in {sorted(ON_NODE_EXIT_POLICIES)}"
            )
        if spec.clock_mode == "lockstep" and spec.joints != 1:
            raise ValueError(
                "lockstep owns /clock: run one joint per ROS_DOMAIN_ID, "
                "or use --clock-mode realtime"
            )
        check_parameter_files(spec.parameter_files())
        self.spec = spec
        # The processes it starts default to loopback discovery (only the bringup's own; building a
        # Bringup changes no environment: the launch file builds one for the parameters alone).
        self.env = dict(os.environ if env is None else env)
        if "ROS_LOCALHOST_ONLY" not in self.env:
            self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.processes: list[NodeProcess] = []
        self.restarts: dict = {}  # label -> how often that process was started again

    def _parameters(self, node: str, namespace: str = "/") -> dict:
        """Return ``node``'s parameters in ``namespace`` beyond the YAMLs'.

        The scenario's, the overrides' (by node name, then by namespace and node) and the graph's
        own.
        """
        spec = self.spec
        values = {}
        for source in (SCENARIOS[spec.scenario], spec.overrides):
            values.update(source.get(node, {}))
        values.update(spec.overrides.get(_namespaced(namespace, node), {}))
        sim_time = spec.clock_mode == "lockstep"
        if node == SIMULATOR[0]:
            values.setdefault("clock_mode", spec.clock_mode)
            values.setdefault("duration_s", float(spec.duration_s))
            values.setdefault("min_subscribers", 2 if spec.record else 1)
            values.setdefault("min_analysis_subscribers", 1 if spec.record else 0)
            # joint_states readers: the allocator (not in open loop), a recorder, and in lockstep
            # the reference generator, which publishes one setpoint per sample; on a shared
            # /joint_states those of every joint.
            readers = (not self._open_loop()) + bool(spec.record) + sim_time
            values.setdefault(
                "min_joint_states_subscribers",
                readers * (spec.joints if spec.shared_joint_states else 1),
            )
        else:
            values.setdefault("use_sim_time", sim_time)
            schema = node_schema(node)
            if sim_time and schema is not None and "input_sync" in schema.specs:
                # Lockstep: a step waits for the inputs of its own stamp. Not implied by
                # use_sim_time (a sim-time stack with a foreign /clock wants latest, the default).
                values.setdefault("input_sync", "exact")
            if spec.shared_joint_states and not sim_time and node in JOINT_STATE_READERS:
                # A real-time reader may keep only the newest message of a topic; on a shared
                # /joint_states that is often another joint's, and this joint's newest sample
                # would be lost under it. One per joint keeps each joint's newest.
                values.setdefault(
                    f"qos_overrides./{JOINT_STATES.name}.subscription.depth", spec.joints
                )
        if node.startswith("smc_"):
            values.setdefault("muscle_index", int(node[-1]))
            if spec.duty_map:
                values.setdefault("duty_map", spec.duty_map)
        return values

    def _open_loop(self) -> bool:
        return self._parameters("reference_generator").get("mode") == "open_loop"

    def controller_nodes(self) -> list:
        """Return the controller nodes of this scenario: open loop needs no allocator."""
        return [
            (name, module)
            for name, module in CONTROLLER_NODES
            if not (name == "allocator" and self._open_loop())
        ]

    def controller_topics(self) -> list:
        """Topics the controller nodes publish in this scenario."""
        if self._open_loop():
            return [
                f"muscle_{index}/{leaf}"
                for index in (1, 2)
                for leaf in ("excitation", "valve_duty")
            ]
        mode = self._parameters("reference_generator").get("mode", "torque_stiffness")
        topics = [SETPOINT_TOPIC_OF_MODE[mode].name]
        for index in (1, 2):
            topics += [f"muscle_{index}/target", f"muscle_{index}/valve_duty"]
            if self._parameters(f"smc_{index}").get("publish_controller_state"):
                topics.append(f"muscle_{index}/controller_state")
        return topics

    def recorder_values(self, namespace: str) -> dict:
        """Return the recorder's graph values for a joint: its bag, the run, whom to wait for."""
        spec = self.spec
        bag = (
            spec.record
            if spec.joints == 1
            else spec.record / namespace.strip("/").replace("/", "_")
        )
        description = {
            "scenario": spec.scenario,
            "clock_mode": spec.clock_mode,
            "duty_map": spec.duty_map or "averaging",
            "namespace": namespace,
            "duration_s": spec.duration_s,
            # whose entries in a JointState are this bag's (others' share a shared /joint_states)
            "joint_name": self._parameters(SIMULATOR[0], namespace).get("joint_name")
            or default_joint_name(namespace),
        }
        return {
            "bag_path": str(bag),
            "run_description": json.dumps(description),
            "wait_for_publishers": ",".join(self.controller_topics()),
        }

    def node_process(
        self, name: str, module: str, namespace: str, extra: dict | None = None
    ) -> NodeProcess:
        values = self._parameters(name, namespace)
        values.update(extra or {})
        label = namespace.strip("/").replace("/", "_") or "root"
        if isinstance(values.get("summary_path"), str):  # one summary file per joint
            values["summary_path"] = values["summary_path"].replace("{namespace}", label)
        # Overrides go in a node-specific file after the package YAML and the extra ones: rcl ranks
        # a `-p` override like a `/**` entry, below the YAML's `/**/<node>` sections, so `-p`
        # would silently lose to them.
        overrides = self.spec.log_dir / f"{label}_{name}.params.yaml"
        overrides.parent.mkdir(parents=True, exist_ok=True)
        lines = [f"/**/{name}:", "  ros__parameters:"]
        lines += [f"    {key}: {yaml_value(value)}" for key, value in values.items()]
        overrides.write_text("\n".join(lines) + "\n")
        ros_args = [
            "--ros-args",
            "-r",
            f"__node:={name}",
            "-r",
            f"__ns:={namespace}",
        ]
        if self.spec.shared_joint_states:
            ros_args += ["-r", f"{JOINT_STATES.name}:=/{JOINT_STATES.name}"]
        for path in (*self.spec.parameter_files(), overrides):
            ros_args += ["--params-file", str(path)]
        return NodeProcess(
            name,
            namespace,
            [sys.executable, "-m", module, *ros_args],
            self.spec.log_dir / f"{label}_{name}.log",
            ros_args=ros_args,
        )

    def _composed(self, namespace: str, with_simulator: bool = True) -> NodeProcess:
        """Return one process (composed.py) holding the joint's controllers and the simulator.

        The simulator is left out when not ``with_simulator``.
        """
        nodes = (
            (*self.controller_nodes(), SIMULATOR) if with_simulator else self.controller_nodes()
        )
        # Recorded, the simulator's first step waits for the recorder on the controllers' outputs
        # too (composed.py): no recorder outside sees them before this process starts.
        recorded = {"recorded_outputs": self.controller_topics()} if self.spec.record else {}
        return self._composed_process(
            COMPOSED if with_simulator else CONTROLLERS,
            namespace,
            [(node, module, namespace) for node, module in nodes],
            simulator_entry=recorded if with_simulator else {},
        )

    def deployment_processes(self) -> list:
        """Return the deployment layout's two processes: every joint's controllers, every plant."""
        base = "/" + self.spec.namespace.strip("/")
        namespaces = self.spec.namespaces()
        controllers = [
            (node, module, namespace)
            for namespace in namespaces
            for node, module in self.controller_nodes()
        ]
        plants = [(*SIMULATOR, namespace) for namespace in namespaces]
        return [
            self._composed_process(CONTROLLERS, base, controllers),
            self._composed_process(SIMULATORS, base, plants),
        ]

    def _composed_process(
        self, name: str, namespace: str, members: list, simulator_entry: dict | None = None
    ) -> NodeProcess:
        """Return the process (composed.py) of the nodes ``members``: (node, module, namespace).

        Each node gets the parameters and remaps it would get in a process of its own; the
        simulator's entry also ``simulator_entry``.
        """
        entries = [
            {
                "module": module,
                "ros_args": self.node_process(node, module, where).ros_args,
                **((simulator_entry or {}) if (node, module) == SIMULATOR else {}),
            }
            for node, module, where in members
        ]
        label = namespace.strip("/").replace("/", "_") or "root"
        nodes_file = self.spec.log_dir / f"{label}_{name}.json"
        nodes_file.write_text(json.dumps(entries, indent=2))
        return NodeProcess(
            name,
            namespace,
            [sys.executable, "-m", "pam_joint_control.graph.composed", str(nodes_file)],
            self.spec.log_dir / f"{label}_{name}.log",
        )

    def _launch(self, node: NodeProcess) -> None:
        node.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(node.log_path, "a" if node in self.processes else "w")
        preexec = _recorder_preexec if node.name == RECORDER[0] else _die_with_parent
        node.process = subprocess.Popen(
            node.command,
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,
            preexec_fn=preexec,
        )
        log.close()
        if node not in self.processes:
            self.processes.append(node)

    def start(self) -> None:
        """Start recorders, controllers and simulators at once; bring the managed ones up.

        Nodes in their own processes start unconfigured (autostart false): they are configured,
        the controllers activated, and each simulator activated once its recorder and the writers
        of every controller topic matched each other (_bring_up). Composed processes start their
        nodes themselves.
        """
        from pam_joint_control.tooling.kernel_warmup import ensure_compiled

        default_loopback_environment()  # this process's own DDS (the lifecycle client) too

        ensure_compiled()  # once, here, not in every node process at the same time
        spec = self.spec
        recorders = {}
        managed = {"controllers": [], "simulators": []}
        unconfigured = {"autostart": False}
        for namespace in spec.namespaces():
            if spec.record is not None:
                recorders[namespace] = self.node_process(
                    *RECORDER, namespace, self.recorder_values(namespace)
                )
                self._launch(recorders[namespace])
            if spec.composed or spec.deployment:
                continue
            if spec.controllers_composed:
                self._launch(self._composed(namespace, with_simulator=False))
                continue
            for name, module in self.controller_nodes():
                managed["controllers"].append(
                    self.node_process(name, module, namespace, unconfigured)
                )
                self._launch(managed["controllers"][-1])
        if spec.deployment:
            # Both processes start their nodes themselves. The simulators' one starts once every
            # recorder and the controller writers matched each other, as a managed simulator is
            # activated.
            controllers, plants = self.deployment_processes()
            self._launch(controllers)
            if recorders:
                from pam_joint_control.graph.lifecycle_manager import LifecycleManager

                manager = LifecycleManager("pam_joint_bringup", alive=self._raise_if_one_exited)
                try:
                    self._await_recorders(manager, recorders, simulators_started=False)
                finally:
                    manager.close()
            self._launch(plants)
            return
        for namespace in spec.namespaces():
            # Composed, the recorder cannot see the controllers before their process starts; the
            # simulator's own start gate waits instead, for its subscribers and, recorded, for the
            # recorder on every controller output (recorded_outputs, composed.py).
            if spec.composed:
                self._launch(self._composed(namespace))
                continue
            managed["simulators"].append(self.node_process(*SIMULATOR, namespace, unconfigured))
            self._launch(managed["simulators"][-1])
        self._bring_up(managed["controllers"], managed["simulators"], recorders)

    def _bring_up(self, controllers: list, simulators: list, recorders: dict) -> None:
        """Configure the managed nodes, activate the controllers, then the simulators.

        A simulator only once its recorder and the writers of every controller topic matched each
        other (_await_recorders): volatile topics, a message sent before then is lost to the
        recorder, and the simulator's first sample starts every publication.
        """
        if not controllers and not simulators:
            return
        from pam_joint_control.graph.lifecycle_manager import LifecycleManager

        manager = LifecycleManager("pam_joint_bringup", alive=self._raise_if_one_exited)
        try:
            manager.change_state([n.label for n in controllers + simulators], "configure", 60.0)
            manager.change_state([n.label for n in controllers], "activate", 60.0)
            self._await_recorders(manager, recorders)
            manager.change_state([n.label for n in simulators], "activate", 60.0)
        finally:
            manager.close()

    def _await_recorders(self, manager, recorders: dict, simulators_started: bool = True) -> None:
        """Block until each recorder and the controllers' writers matched each other.

        On every controller topic of the recorder's joint: the recorder matched a writer, and each
        writer matched the recorder and the topic's readers in the graph (Topic.readers; the
        simulator's only if ``simulators_started``).
        """
        contract = {topic.name: topic for topic in all_topics()}
        for namespace, recorder in recorders.items():
            writers = {_namespaced(namespace, name) for name, _ in self.controller_nodes()}
            readers_of = {
                f"{namespace.rstrip('/')}/{name}": {recorder.label}
                | {
                    _namespaced(namespace, reader)
                    for reader in contract[name].readers
                    if simulators_started or reader != SIMULATOR[0]
                }
                for name in self.controller_topics()
            }
            # The graph view (the manager's own discovery) is not the recorder's matching: its
            # participant can match the controllers' publishers hundreds of ms later (seen: a bag
            # missing its first 0.3 s once the simulator's activation was served at once, not up to
            # 100 ms late). The recorder says on /diagnostics when it matched them. Nor is the
            # recorder's match the writers' (a reliable writer sends only to readers it matched):
            # each controller says how many readers its writers matched (a lockstep bag on a loaded
            # CI machine lacked steps of muscle_1/target while it had every plant/true_state, whose
            # writer the simulator itself checks so before its first step).
            manager.spin_until(
                lambda: all(
                    _writers_matched(manager, topic, writers, readers)
                    for topic, readers in readers_of.items()
                )
                and manager.reported(recorder.label, "awaited_publishers_matched") == "True",
                60.0,
                f"{recorder.label} and the writers of {', '.join(readers_of)} matched",
            )

    def _raise_if_one_exited(self) -> None:
        for node in self.processes:
            if node.process.poll() is not None:
                raise RuntimeError(
                    f"{node.label} exited with {node.process.returncode}: {self.tail(node)}"
                )

    @staticmethod
    def tail(node: NodeProcess, lines: int = 5) -> str:
        try:
            content = [
                line
                for line in node.log_path.read_text(errors="replace").splitlines()
                if "bootstrap" not in line
            ]
        except OSError:
            return ""
        return " | ".join(content[-lines:])

    def simulators(self):
        return [p for p in self.processes if p.name in SIMULATING]

    def _restartable(self, node: NodeProcess) -> bool:
        """Whether the on_node_exit policy starts ``node`` again: controllers only, a few times."""
        return (
            self.spec.on_node_exit == "restart"
            and node.name not in (*SIMULATING, RECORDER[0])
            and self.restarts.get(node.label, 0) < MAX_RESTARTS
        )

    def wait(self, stop_requested=lambda: False, poll_s: float = 0.1) -> str:
        """Block until every simulator ended, a node died, or ``stop_requested()``; say which.

        A controller that dies is started again under the restart policy (at most MAX_RESTARTS
        times); otherwise its death ends the wait, and the caller stops the graph.
        """
        while True:
            if stop_requested():
                return "stop requested"
            for node in self.processes:
                code = node.process.poll()
                if code is None or (node.name in SIMULATING and code == 0):
                    continue
                # a node refusing its parameters would refuse them again: no restart
                if code != EXIT_INVALID_PARAMETERS and self._restartable(node):
                    self.restarts[node.label] = self.restarts.get(node.label, 0) + 1
                    if node.name in dict(CONTROLLER_NODES):
                        # its parameters again, without autostart false: it comes back by itself
                        self.node_process(
                            node.name, dict(CONTROLLER_NODES)[node.name], node.namespace
                        )
                    print(
                        f"bringup: {node.label} exited with {code}; restarting it "
                        f"({self.restarts[node.label]} of {MAX_RESTARTS})",
                        file=sys.stderr,
                    )
                    self._launch(node)
                    continue
                return f"{node.label} exited with {code}: {self.tail(node)}"
            if self.simulators() and all(p.process.poll() == 0 for p in self.simulators()):
                return "finished"
            time.sleep(poll_s)

    def stop(self, grace_s: float = 5.0, poll_s: float = 0.02) -> dict:
        """SIGINT controllers and simulators, then recorders; kill what outlives the grace period.

        The grace period runs from the group's last progress: the SIGINT, then each exit. The nodes
        tear their middleware down one at a time (node_runtime.one_middleware_teardown_at_a_time),
        so on a loaded machine the last of six may end seconds after the first without hanging;
        one that ends nothing for ``grace_s`` is hung. A stop therefore takes at most (its
        processes + 2) x ``grace_s``. Return each exit code by its label.
        """
        first = [p for p in self.processes if p.name != RECORDER[0]]
        last = [p for p in self.processes if p.name == RECORDER[0]]
        for group in (first, last):
            for node in group:
                if node.process.poll() is None:
                    node.process.send_signal(signal.SIGINT)
            running = [node for node in group if node.process.poll() is None]
            deadline = time.monotonic() + grace_s
            while running and time.monotonic() < deadline:
                time.sleep(poll_s)
                still = [node for node in running if node.process.poll() is None]
                if len(still) < len(running):
                    deadline = time.monotonic() + grace_s
                running = still
            for node in running:
                print(
                    f"bringup: {node.label} outlived the {grace_s} s grace period; "
                    "its stacks are in its log",
                    file=sys.stderr,
                )
                # node_runtime.dump_stacks_on_request_and_crash writes its stacks to its log
                node.process.send_signal(signal.SIGUSR1)
            for node in running:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    node.process.wait(timeout=STACK_DUMP_WAIT_S)
                node.process.kill()
                node.process.wait()
        return {node.label: node.process.returncode for node in self.processes}


def _writers_matched(manager, topic: str, writers: set, readers: set) -> bool:
    """Whether ``topic`` has a writer among ``writers``, and each matched its ``readers``.

    The readers (fully qualified node names) in the manager's graph view, and each writer's count
    on /diagnostics (matched_readers.<topic>) at least their number. A count, not names: the
    middleware tells a writer how many readers it matched, not which (another node's reader, an
    operator's echo, can stand in for one; never for long, as they are all matched in the end).
    """
    present = manager.publishers_of(topic) & writers
    return (
        bool(present)
        and readers <= manager.subscribers_of(topic)
        and all(
            int(manager.reported(writer, f"matched_readers.{topic}") or -1) >= len(readers)
            for writer in present
        )
    )


def _namespaced(namespace: str, node: str) -> str:
    """Return the overrides key of ``node`` in ``namespace``: ``/joint_2/allocator``."""
    return f"{namespace.rstrip('/')}/{node}" if namespace.strip("/") else f"/{node}"


# Parameters rclpy declares on every node itself (not in our schemas).
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


def node_schema(node: str):
    """Return the declared parameters of one of the graph's nodes by its name.

    The name is one the bringup starts (smc_1, plant_simulator, recorder, ...); None for a name the
    bringup does not start.
    """
    from pam_joint_control.schema.node_parameters import (
        ALLOCATOR,
        RECORDER,
        REFERENCE_GENERATOR,
        SMC,
    )
    from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

    schemas = {
        "reference_generator": REFERENCE_GENERATOR,
        "allocator": ALLOCATOR,
        "smc_1": SMC,
        "smc_2": SMC,
        SIMULATOR[0]: PLANT_SIMULATOR,
        "recorder": RECORDER,
    }
    return schemas.get(node)


def parse_overrides(items) -> dict:
    """Parse 'node:param=value' strings into {node: {param: value}}, values as YAML scalars.

    ``node`` may name a namespace too, 'joint_2/reference_generator:...': that joint's node only
    (key '/joint_2/reference_generator', see GraphSpec). Each is checked against the node's
    declared parameters before anything starts (a node would only log the rejection and run on its
    default). A whole number for a float parameter (rate_hz=200) becomes that float, as rcl would
    not convert it.
    """
    from ruamel.yaml import YAML

    overrides: dict = {}
    for item in items or []:
        try:
            target, text = item.split("=", 1)
            node, parameter = target.split(":", 1)
        except ValueError:
            raise SystemExit(f"--set {item!r}: expected node:parameter=value")
        value = YAML(typ="safe").load(text)
        namespace, _, name = node.rpartition("/")
        if namespace.strip("/"):
            node = _namespaced("/" + namespace.strip("/"), name)
        schema = node_schema(name)
        if (
            schema is not None
            and parameter not in RCLPY_PARAMETERS
            and not parameter.startswith("qos_overrides.")
        ):
            problem = schema.check(parameter, value)
            if problem:
                raise SystemExit(f"--set {item!r}: {problem}")
            if schema.specs[parameter].value_type is float:
                value = float(value)
        overrides.setdefault(node, {})[parameter] = value
    return overrides


def configured_plant_model(parameter_files) -> str | None:
    """Return the simulator's plant_model as ``parameter_files`` set it, or None if they do not."""
    if not parameter_files:
        return None
    sections = load_sections(list(parameter_files))
    chosen = None
    for key in ("/**", f"/**/{SIMULATOR[0]}", SIMULATOR[0], f"/{SIMULATOR[0]}"):
        chosen = sections.get(key, {}).get("plant_model", chosen)
    return chosen


def argument_parser(description: str = __doc__.splitlines()[0]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    from pam_joint_sim.plant import PLANT_MODELS  # numba loads only for a command line

    add_parameter_file_arguments(parser)
    parser.add_argument("--clock-mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--duration", type=float, default=0.0, help="simulated seconds (0: until Ctrl-C)"
    )
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="fig7_torque_stiffness")
    parser.add_argument("--duty-map", choices=("averaging", "paper"), default=None)
    parser.add_argument(
        "--joints", type=int, default=1, help="joints side by side, each in its own namespace"
    )
    parser.add_argument(
        "--namespace", default="", help="namespace of the joint (or prefix of joint_<k>)"
    )
    parser.add_argument("--log-dir", type=Path, default=Path("runs/latest/logs"))
    parser.add_argument(
        "--set", action="append", metavar="NODE:PARAM=VALUE", help="parameter override"
    )
    parser.add_argument(
        "--on-node-exit",
        choices=ON_NODE_EXIT_POLICIES,
        default="stop",
        help="when a controller process dies: stop the graph (valves to the simulator's "
        "safe_valve_state) or restart the controller",
    )
    parser.add_argument(
        "--plant-model",
        choices=PLANT_MODELS,
        default=None,
        help="the simulator's plant: physical (ISO 6358 valves, supply pipe, polytropic air, "
        "end-corrected muscles with braid friction) or ideal (the controller's own eq 4); "
        "default: a --params-file's plant_model, else physical",
    )
    parser.add_argument(
        "--safe-valve-state",
        choices=("vent", "hold"),
        default=None,
        help="the simulator's safe valve state, without commands and on a stop (default: the "
        "YAML's, vent)",
    )
    parser.add_argument(
        "--shared-joint-states",
        action="store_true",
        help="remap every joint's joint_states onto one /joint_states; each node reads its own "
        "joint by name (joint_name, default: the namespace's last part)",
    )
    layout = parser.add_mutually_exclusive_group()
    layout.add_argument(
        "--composed",
        action="store_true",
        help="each joint's nodes in one process (the recorder apart)",
    )
    layout.add_argument(
        "--composed-controllers",
        action="store_true",
        help="each joint's controller nodes in "
        "one process, the simulator in its own (as a hardware driver would be)",
    )
    layout.add_argument(
        "--deployment",
        action="store_true",
        help="the layout a robot runs: every joint's controller nodes in one process, every "
        "joint's plant in one more, stepped together as one valve driver would",
    )
    return parser


def spec_from_arguments(arguments) -> GraphSpec:
    overrides = parse_overrides(arguments.set)
    config, *params_files = parameter_files_from(arguments)
    # The command line runs the physical plant unless told otherwise; the package YAML's
    # plant_model (ideal, for the exact tests and launch files) does not count as telling.
    plant_model = arguments.plant_model or configured_plant_model(params_files) or "physical"
    simulator = overrides.setdefault(SIMULATOR[0], {})
    if arguments.plant_model:
        simulator["plant_model"] = arguments.plant_model
    simulator.setdefault("plant_model", plant_model)
    if arguments.safe_valve_state:
        simulator["safe_valve_state"] = arguments.safe_valve_state
    return GraphSpec(
        config=config,
        params_files=tuple(params_files),
        clock_mode=arguments.clock_mode,
        duration_s=arguments.duration,
        scenario=arguments.scenario,
        duty_map=arguments.duty_map,
        record=getattr(arguments, "record", None),
        joints=arguments.joints,
        namespace=arguments.namespace,
        log_dir=arguments.log_dir,
        overrides=overrides,
        composed=arguments.composed,
        controllers_composed=arguments.composed_controllers,
        deployment=arguments.deployment,
        on_node_exit=arguments.on_node_exit,
        shared_joint_states=arguments.shared_joint_states,
    )


class SignalFlag:
    """While entered, SIGINT and SIGTERM only raise this flag.

    The previous handlers come back on exit.
    """

    def __init__(self):
        self.raised = False
        self._previous = {}

    def __enter__(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self)
        return self

    def __exit__(self, *_):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def __call__(self, *_):
        self.raised = True


def run_graph(spec: GraphSpec) -> tuple[str, dict]:
    """Start the graph, wait for the end or a signal, stop it; (reason, exit codes)."""
    with SignalFlag() as flag:
        bringup = Bringup(spec)
        try:
            bringup.start()
            reason = bringup.wait(lambda: flag.raised)
        except RuntimeError as error:
            reason = str(error)
        finally:
            codes = bringup.stop()
    return reason, codes


def run_to_end(spec: GraphSpec) -> None:
    """Run a graph of fixed duration to its end.

    Raise RuntimeError naming the reason unless every node exited 0.
    """
    reason, codes = run_graph(spec)
    if reason != "finished" or any(code not in (0, None) for code in codes.values()):
        raise RuntimeError(
            f"the graph ({spec.scenario}, {spec.clock_mode}) did not finish cleanly: {reason}; "
            f"exit codes {codes}"
        )


def main(argv=None) -> int:
    parser = argument_parser()
    parser.add_argument(
        "--record", type=Path, default=None, help="record every topic to this bag folder"
    )
    arguments = parser.parse_args(argv)
    try:
        spec = spec_from_arguments(arguments)
        print(
            f"bringup: {spec.joints} joint(s), {spec.clock_mode}, scenario {spec.scenario}, "
            f"logs in {spec.log_dir}"
        )
        reason, codes = run_graph(spec)
    except ValueError as error:
        print(f"bringup: {error}", file=sys.stderr)
        return 2
    print(f"bringup: {reason}")
    failed = {label: code for label, code in codes.items() if code not in (0, None)}
    for label, code in failed.items():
        print(f"bringup: {label} exited with {code}", file=sys.stderr)
    return 0 if reason in ("finished", "stop requested") and not failed else 1


if __name__ == "__main__":
    raise SystemExit(main())
