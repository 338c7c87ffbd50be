"""A sim-time stack whose /clock and setpoints other nodes own (a Gazebo-like simulator).

The allocator and smc_1 run as their own processes with use_sim_time true; this test process is
the simulator and the outside setpoint node: /clock at 1 kHz, joint_states and muscle_1/sensors at
500 Hz, joint_setpoint at 100 Hz stamped 0.37 ms off the samples' grid, so no setpoint ever has a
sample's stamp. With input_sync latest every sample makes targets at once, each on a fresh
setpoint; with exact (what use_sim_time used to imply) the same stack does not keep up: a step
waits for a setpoint of its stamp, and runs on the held one only once the next sample came.
"""

import signal
import subprocess
import sys
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor

from pam_joint_control.schema.config_file import default_config
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.cdr import JointStateCodec, serialize_clock
from pam_joint_msgs_py.endpoints import create_publisher, create_subscription
from pam_joint_msgs_py.topics import (
    CLOCK,
    JOINT_SETPOINT,
    JOINT_STATES,
    MUSCLE_SENSORS_LAYOUT,
    muscle_topics,
)

NAMESPACE = "/gz_joint"  # the nodes' joint: gz_joint (joint_name '' takes the namespace's part)
STEPS = 1500  # simulated (and about wall) milliseconds the foreign stack runs
SAMPLE_EVERY = 2  # joint_states and sensors every 2 ms of simulated time
SETPOINT_EVERY, SETPOINT_OFFSET_NS = 10, 370_000  # 100 Hz, 0.37 ms after a clock tick
START_TIMEOUT_S = 60.0


# Each node's inputs, read as deep as the writers (qos_overrides): a real-time reader may keep
# only the newest sample, and a sample the loaded machine woke it late for would be skipped, not
# waited for; here each sample must make its step, so that a missing one can only be a wait.
INPUTS = {
    "allocator": ("joint_states", "joint_setpoint"),
    "smc_1": ("muscle_1/target", "muscle_1/sensors"),
}


def _deep_readers(topics) -> list:
    return [
        item
        for topic in topics
        for item in ("-p", f"qos_overrides.{NAMESPACE}/{topic}.subscription.depth:=1000")
    ]


def _start(module: str, name: str, pairing: str, log_path) -> subprocess.Popen:
    log = open(log_path, "w")
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            module,
            "--ros-args",
            "-r",
            f"__node:={name}",
            "-r",
            f"__ns:={NAMESPACE}",
            "--params-file",
            str(default_config()),
            "-p",
            "use_sim_time:=true",
            "-p",
            f"input_sync:={pairing}",
            *(["-p", "muscle_index:=1"] if name == "smc_1" else []),
            *_deep_readers(INPUTS[name]),
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    log.close()
    return process


def _wait_for(condition, what: str, spin, timeout_s: float = START_TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        spin(0.05)


@pytest.mark.parametrize("pairing", ["latest", "exact"])
def test_a_foreign_clock_and_setpoints_need_latest_pairing_and_get_it(tmp_path, pairing):
    """Latest: every sample -> targets -> duties, at once, no setpoint wait; exact does not.

    The exact run is the control: it shows this stack is one where pairing by stamp fails, so
    the latest run's zero waits and complete steps come from input_sync, not from the stack.
    """
    processes = [
        _start("pam_joint_control.nodes.allocator", "allocator", pairing, tmp_path / "alloc.log"),
        _start(
            "pam_joint_control.nodes.muscle_force_controller",
            "smc_1",
            pairing,
            tmp_path / "smc_1.log",
        ),
    ]
    rclpy.init(args=[])
    node = rclpy.create_node("foreign_simulator", namespace=NAMESPACE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin(timeout_s: float) -> None:
        executor.spin_once(timeout_sec=timeout_s)

    try:
        clock = create_publisher(node, CLOCK)
        joint_states = create_publisher(node, JOINT_STATES)
        sensors = create_publisher(node, muscle_topics(1)["sensors"])
        setpoints = create_publisher(node, JOINT_SETPOINT)
        targets, duties, statuses = [], [], []
        target_layout = muscle_topics(1)["target"].layout
        duty_layout = muscle_topics(1)["valve_duty"].layout
        readers = [
            create_subscription(
                node,
                muscle_topics(1)["target"],
                lambda data: targets.append(target_layout.deserialize(data)[0]),
                qos.CONTROL,
                raw=True,
            ),
            create_subscription(
                node,
                muscle_topics(1)["valve_duty"],
                lambda data: duties.append(duty_layout.deserialize(data)[0]),
                qos.CONTROL,
                raw=True,
            ),
        ]
        node.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            lambda array: statuses.extend((time.monotonic(), s) for s in array.status),
            100,
        )

        def connected() -> bool:
            for process in processes:
                assert process.poll() is None, (tmp_path / "alloc.log").read_text()
            return all(
                p.get_subscription_count() > 0 for p in (clock, joint_states, sensors, setpoints)
            ) and all(r.get_publisher_count() > 0 for r in readers)

        _wait_for(connected, "allocator and smc_1 matched", spin)
        codec = JointStateCodec("", NAMESPACE.strip("/"))
        # Warm-up, until the whole chain answers (the allocator's targets matched smc_1 too):
        # a sample and a setpoint of the same stamp (so either pairing steps) every 10 ms until a
        # duty comes back.
        warm_up = iter(range(0, 10**6, 10))

        def chain_answers() -> bool:
            stamp_ns = next(warm_up) * 1_000_000
            clock.publish(serialize_clock(stamp_ns))
            setpoints.publish(JOINT_SETPOINT.layout.serialize(stamp_ns, (6.8, 0.0, 5.0, 0.0)))
            sensors.publish(MUSCLE_SENSORS_LAYOUT.serialize(stamp_ns, (150e3, 400.0)))
            joint_states.publish(codec.serialize(stamp_ns, 0.0, 0.0, 0.0))
            return bool(duties)

        _wait_for(chain_answers, "a first duty from the chain", spin)
        first_step = next(warm_up) + 10
        samples = []
        next_tick = time.monotonic()
        for step in range(first_step, first_step + STEPS):
            stamp_ns = step * 1_000_000
            clock.publish(serialize_clock(stamp_ns))
            if step % SETPOINT_EVERY == 3:
                setpoints.publish(
                    JOINT_SETPOINT.layout.serialize(
                        stamp_ns + SETPOINT_OFFSET_NS, (6.8, 0.0, 5.0, 0.0)
                    )
                )
            if step % SAMPLE_EVERY == 0:
                sensors.publish(MUSCLE_SENSORS_LAYOUT.serialize(stamp_ns, (150e3, 400.0)))
                joint_states.publish(codec.serialize(stamp_ns, 0.0, 0.0, 0.0))
                samples.append(stamp_ns)
            # A simulator paced by the wall clock, 1 ms per step; meanwhile take what came.
            next_tick += 1e-3
            while True:
                left = next_tick - time.monotonic()
                if left <= 0:
                    break
                spin(left)
        ended = time.monotonic()

        def reports_of(name: str):
            """[(when received, counters)] of ``name``'s diagnostics since the run ended."""
            return [
                (received, {kv.key: kv.value for kv in s.values})
                for received, s in statuses
                if received > ended and s.name == f"{NAMESPACE}/{name}"
            ]

        # Every sample's targets in, then the allocator's own count of them (1 Hz diagnostics):
        # two reports after the run that count the same steps, at least one per stamp this test
        # got targets of (with exact pairing the steps left waiting for a setpoint never run; more
        # steps than stamps here is a target this test's reader lost, which the latest run then
        # fails on). Stamps, not messages: exact pairing re-sends a step's targets, uncounted, when
        # a setpoint of a step already run on the held one comes late (the warm-up's setpoints
        # have the samples' stamps), as it does for a simulator's re-send.
        if pairing == "latest":
            _wait_for(lambda: samples[-1] in targets, "the last sample's targets", spin, 10.0)

        def settled_counters():
            # Two periodic reports (a report on a change may follow another at once) that count
            # the same steps: the allocator is through with its queue.
            reports = reports_of("allocator")
            for (earlier, before), (later, after) in zip(reports, reports[1:]):
                if later - earlier >= 0.5 and before["steps"] == after["steps"]:
                    if int(after["steps"]) >= len(set(targets)):
                        return after
            return None

        _wait_for(
            lambda: settled_counters() is not None,
            "allocator diagnostics after the run",
            spin,
            10.0,
        )
        counters = settled_counters()
        held = int(counters["steps_on_held_setpoint"])
        run_targets = [stamp for stamp in targets if stamp >= samples[0]]
        missing = sorted(set(samples) - set(run_targets))
        if pairing == "latest":
            assert held == 0
            assert missing == [] and sorted(run_targets) == samples  # each once, in order
            # (No count of rejections here: on a loaded machine the allocator's own clock, set by
            # this test's /clock through its executor, can lag the samples by over the 0.5 s it
            # allows, and it refuses one as "from the future"; seen twice beside a busy loop. What
            # pairing promises is above: every sample made its targets.)
            # smc_1 (latest too) steps on each target, on its stamp, at once: a target it took
            # before that sample's sensors waits for them only until the next target, which then
            # runs instead (counted: ran_without_own_sensors), never for a wall-clock timeout.
            _wait_for(lambda: samples[-1] in duties, "the last sample's duties", spin, 10.0)
            _wait_for(
                lambda: any(int(c["steps"]) == len(set(duties)) for _, c in reports_of("smc_1")),
                "smc_1 diagnostics after the run",
                spin,
                10.0,
            )
            smc = [c for _, c in reports_of("smc_1") if int(c["steps"]) == len(set(duties))][-1]
            run_duties = {stamp for stamp in duties if stamp >= samples[0]}
            assert run_duties <= set(samples)
            assert len(run_duties) + int(smc["ran_without_own_sensors"]) >= len(samples)
            assert len(run_duties) >= 0.9 * len(samples)
        else:
            # Pairing by stamp waits for setpoints stamped like the samples, which never come.
            assert held > 0 or missing
    finally:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        node.destroy_node()
        rclpy.shutdown()
