"""The reference generator with command_source external, as a process, commanded from a test node.

A JointTrajectory, a JointState and a plain Float64MultiArray become the setpoint the allocator
reads (impedance_setpoint, joint_setpoint); the values are worked out by hand; the plain form is
stamped on arrival; bad commands are counted and the last good one stays; after
command_timeout_s without commands it stops publishing and says so (ERROR). Real time, no
simulator. Every wait is on a condition (a message, a count, a diagnostics line).
"""

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pam_joint_control.core.health import ERROR, STALE
from pam_joint_msgs_py.topics import (
    ARRAY_COMMAND,
    IMPEDANCE_SETPOINT,
    JOINT_SETPOINT,
    JOINT_STATE_COMMAND,
    JOINT_TRAJECTORY_COMMAND,
)

ROOT = Path(__file__).resolve().parents[2]
RATE_HZ = 100.0  # light on a shared 2-core machine; the stamps say when each setpoint is for
TIMEOUT_S = 2.0  # longer than a diagnostics report (1 Hz) takes to show the rejections
WAIT_S = 30.0  # a node's start-up on a loaded machine


class CommandBench:
    """A reference generator process in namespace ``namespace`` and a test node talking to it."""

    def __init__(self, namespace: str, setpoint_topic, parameters: dict, log_path: Path):
        self.namespace = namespace
        self.setpoint_topic = setpoint_topic
        arguments = ["--ros-args", "-r", f"__ns:=/{namespace}"]
        values = {"command_source": "external", "rate_hz": RATE_HZ, **parameters}
        for name, value in values.items():
            arguments += ["-p", f"{name}:={value}"]
        self.log = open(log_path, "w")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "pam_joint_control.nodes.reference_generator", *arguments],
            cwd=ROOT,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.node = rclpy.create_node(f"command_bench_{namespace}", namespace=f"/{namespace}")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.publishers = {
            topic.name: self.node.create_publisher(topic.msg_type, topic.name, qos)
            for topic in (JOINT_TRAJECTORY_COMMAND, JOINT_STATE_COMMAND, ARRAY_COMMAND)
        }
        self.setpoints = []  # (stamp_ns, values, receive time.time_ns())
        self.diagnostics = []  # DiagnosticStatus of the generator
        layout = setpoint_topic.layout
        self.node.create_subscription(
            Float64MultiArray,
            setpoint_topic.name,
            lambda m: self.setpoints.append((*layout.unpack(m), time.time_ns())),
            qos,
        )
        generator = f"/{namespace}/reference_generator"
        self.node.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            lambda m: self.diagnostics.extend(s for s in m.status if s.name == generator),
            qos,
        )

    def wait_for(self, condition, what: str, timeout_s: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"{what}: not within {timeout_s} s")
            if self.process.poll() is not None:
                raise AssertionError(f"{what}: the reference generator exited")
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def connect(self) -> None:
        """Wait until the generator reads every command topic and reports (STALE: no command)."""
        self.wait_for(
            lambda: all(p.get_subscription_count() > 0 for p in self.publishers.values()),
            "command topics matched",
        )
        self.wait_for(
            lambda: any(
                s.level == bytes([STALE]) and "no external command yet" in s.message
                for s in self.diagnostics
            ),
            "STALE before the first command",
        )
        assert self.setpoints == []  # nothing is published before a command

    def counter(self, key: str):
        """Return the newest diagnostics value of ``key`` (None before any)."""
        for status in reversed(self.diagnostics):
            for pair in status.values:
                if pair.key == key:
                    return pair.value
        return None

    def publish(self, topic, message) -> int:
        """Publish; return how many setpoints had come before (the ones after answer it)."""
        before = len(self.setpoints)
        self.publishers[topic.name].publish(message)
        return before

    def next_setpoint(self, after: int, matching, what: str):
        """Wait for a setpoint received after index ``after`` whose values satisfy ``matching``."""
        found = []

        def arrived() -> bool:
            found[:] = [s for s in self.setpoints[after:] if matching(s[1])]
            return bool(found)

        self.wait_for(arrived, what)
        return found[0]

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        code = self.process.wait(timeout=15)
        self.node.destroy_node()
        self.log.close()
        assert code == 0


@pytest.fixture
def ros_context():
    rclpy.init()
    yield
    rclpy.shutdown()


def _close(values, expected, tolerance=1e-9) -> bool:
    return all(math.isclose(v, e, abs_tol=tolerance) for v, e in zip(values, expected))


def _array(*data) -> Float64MultiArray:
    message = Float64MultiArray()
    message.data = [float(x) for x in data]
    return message


def _joint_state(names, positions=(), velocities=(), efforts=()) -> JointState:
    message = JointState()
    message.name = list(names)
    message.position = [float(x) for x in positions]
    message.velocity = [float(x) for x in velocities]
    message.effort = [float(x) for x in efforts]
    return message


def test_impedance_commands_from_a_trajectory_a_joint_state_and_a_plain_array(
    ros_context, tmp_path
):
    bench = CommandBench(
        "external_impedance",
        IMPEDANCE_SETPOINT,
        {
            "mode": "impedance",
            "joint_name": "elbow",
            "command_timeout_s": TIMEOUT_S,
            "command_stiffness_nm_per_rad": 5.0,
            "command_feedforward_torque_nm": 6.8,
        },
        tmp_path / "reference_generator.log",
    )
    try:
        bench.connect()

        # Plain array, as `ros2 topic pub` types it: theta_d 0.1 rad, S_d 10 N m/rad; T_ff not
        # given: the parameter's 6.8 N m. Stamped on arrival: between sending and receiving.
        sent_ns = time.time_ns()
        before = bench.publish(ARRAY_COMMAND, _array(0.1, 10.0))
        stamp_ns, values, received_ns = bench.next_setpoint(
            before, lambda v: v[0] == 0.1, "the array command's setpoint"
        )
        assert values == (0.1, 0.0, 10.0, 0.0, 6.8, 0.0)
        assert sent_ns <= stamp_ns <= received_ns

        # JointState: theta_d, its rate, T_ff from the joint; S_d from the pseudo-joint; the
        # wrist is someone else's.
        before = bench.publish(
            JOINT_STATE_COMMAND,
            _joint_state(
                ["wrist", "elbow", "elbow_stiffness"],
                positions=[2.5, 0.2, 12.0],
                velocities=[0.0, 0.0, 0.0],
                efforts=[9.0, 1.5, 0.0],
            ),
        )
        _, values, _ = bench.next_setpoint(before, lambda v: v[0] == 0.2, "the JointState's")
        assert values == (0.2, 0.0, 12.0, 0.0, 1.5, 0.0)

        # Bad ones: another joint only, a NaN, a wrong length. Counted; the last good one stays.
        bench.publish(JOINT_STATE_COMMAND, _joint_state(["wrist"], positions=[0.3]))
        bench.publish(ARRAY_COMMAND, _array(math.nan, 10.0))
        bench.publish(ARRAY_COMMAND, _array(0.1, 10.0, 6.8, 1.0))
        bench.wait_for(lambda: bench.counter("rejected_messages") == "3", "3 rejections reported")
        assert any(
            s.level == bytes([ERROR]) and "rejecting input" in s.message for s in bench.diagnostics
        )
        latest = len(bench.setpoints)
        bench.wait_for(lambda: len(bench.setpoints) > latest, "setpoints go on")
        assert bench.setpoints[-1][1] == (0.2, 0.0, 12.0, 0.0, 1.5, 0.0)

        # A trajectory stamped 2 s ahead (far more than delivery takes, even on a loaded machine:
        # the path on [stamp, end) does not depend on when it arrived): theta_d 0.5 rad at its
        # stamp, 0.9 rad 0.4 s later, linearly (1 rad/s); S_d and T_ff not given: kept (12,
        # 1.5). Then latched, rate 0, until the dead-man: TIMEOUT_S after the last point nothing
        # more is published.
        start_ns = time.time_ns() + 2_000_000_000
        trajectory = JointTrajectory()
        trajectory.header.stamp.sec, trajectory.header.stamp.nanosec = divmod(start_ns, 10**9)
        trajectory.joint_names = ["elbow"]
        for from_start_s, angle in ((0.0, 0.5), (0.4, 0.9)):
            point = JointTrajectoryPoint(positions=[angle])
            point.time_from_start.sec, point.time_from_start.nanosec = 0, int(from_start_s * 1e9)
            trajectory.points.append(point)
        before = bench.publish(JOINT_TRAJECTORY_COMMAND, trajectory)
        end_ns = start_ns + 400_000_000
        deadline_ns = end_ns + int(TIMEOUT_S * 1e9)
        bench.wait_for(
            lambda: any(
                s.level == bytes([ERROR]) and "no command for command_timeout_s" in s.message
                for s in bench.diagnostics
            ),
            "the dead-man's ERROR",
        )
        # One more diagnostics report (1 Hz) after that: every setpoint sent before it is in.
        reports = len(bench.diagnostics)
        bench.wait_for(lambda: len(bench.diagnostics) > reports, "a later report")
        answered = bench.setpoints[before:]
        on_path = [(s, v) for s, v, _ in answered if start_ns <= s < end_ns]
        held = [(s, v) for s, v, _ in answered if s >= end_ns]
        assert len(on_path) >= 10 and len(held) >= 10  # 0.4 s and 2 s at 100 Hz, with slack
        for stamp_ns, values in on_path:
            angle = 0.5 + (stamp_ns - start_ns) * 1e-9  # 1 rad/s from 0.5 rad
            assert _close(values, (angle, 1.0, 12.0, 0.0, 1.5, 0.0), 1e-6), values
        for _, values in held:
            assert _close(values, (0.9, 0.0, 12.0, 0.0, 1.5, 0.0)), values
        # Nothing stamped after the dead-man's deadline (the node tests it against the clock it
        # stamps with), and it tripped once.
        assert max(s for s, _ in held) <= deadline_ns
        assert bench.counter("command_timeouts") == "1"
    finally:
        bench.close()


def test_torque_stiffness_takes_the_effort_and_a_named_stiffness_pseudo_joint(
    ros_context, tmp_path
):
    bench = CommandBench(
        "external_torque",
        JOINT_SETPOINT,
        {"mode": "torque_stiffness", "joint_name": "knee", "stiffness_joint_name": "knee_k"},
        tmp_path / "reference_generator.log",
    )
    try:
        bench.connect()
        # T_d from the effort, S_d from the pseudo-joint knee_k; the knee's position is unused.
        before = bench.publish(
            JOINT_STATE_COMMAND,
            _joint_state(["knee", "knee_k"], positions=[math.nan, 7.0], efforts=[3.0, 0.0]),
        )
        _, values, _ = bench.next_setpoint(before, lambda v: v[0] == 3.0, "the JointState's")
        assert values == (3.0, 0.0, 7.0, 0.0)
        # The plain array with the torque alone: S_d stays the last commanded 7 N m/rad.
        before = bench.publish(ARRAY_COMMAND, _array(-2.0))
        _, values, _ = bench.next_setpoint(before, lambda v: v[0] == -2.0, "the array's")
        assert values == (-2.0, 0.0, 7.0, 0.0)
    finally:
        bench.close()


def _report_after(bench, index: int, matching, what: str):
    """Wait for a diagnostics report after index ``index`` satisfying ``matching``."""
    bench.wait_for(lambda: any(matching(s) for s in bench.diagnostics[index:]), what)


def test_commands_while_inactive_are_ignored_and_activation_starts_without_a_command(
    ros_context, tmp_path
):
    from pam_joint_control.graph.lifecycle_manager import LifecycleManager

    bench = CommandBench(
        "external_lifecycle",
        IMPEDANCE_SETPOINT,
        {
            "mode": "impedance",
            "joint_name": "elbow",
            "command_stiffness_nm_per_rad": 5.0,
            "command_feedforward_torque_nm": 6.8,
        },
        tmp_path / "reference_generator.log",
    )

    def alive():
        if bench.process.poll() is not None:
            raise AssertionError("the reference generator exited")

    manager = LifecycleManager("command_bench_lifecycle_manager", alive=alive)
    node = "/external_lifecycle/reference_generator"
    try:
        bench.connect()
        before = bench.publish(ARRAY_COMMAND, _array(0.1, 10.0))
        bench.next_setpoint(before, lambda v: v[0] == 0.1, "the first command's setpoint")

        manager.change_state([node], "deactivate")
        # Every setpoint from now on would be stamped after the deactivation.
        deactivated_ns = time.time_ns()
        bench.publish(ARRAY_COMMAND, _array(0.3, 10.0))  # while inactive: ignored, counted
        bench.wait_for(
            lambda: bench.counter("commands_ignored_inactive") == "1", "the ignored command"
        )

        reports = len(bench.diagnostics)
        manager.change_state([node], "activate")
        # Active again, and no command: neither the one latched before the deactivation nor the
        # one sent while inactive.
        _report_after(
            bench,
            reports,
            lambda s: s.level == bytes([STALE])
            and "no external command yet" in s.message
            and any(p.key == "command_state" and p.value == "no_command" for p in s.values),
            "STALE (no command) after the activation",
        )
        reports = len(bench.diagnostics)
        bench.wait_for(lambda: len(bench.diagnostics) > reports, "a later report")
        assert [s for s in bench.setpoints if s[0] >= deactivated_ns] == []

        # A new command: published, S_d and T_ff from their parameters again (not the 10 before).
        before = bench.publish(ARRAY_COMMAND, _array(0.2))
        _, values, _ = bench.next_setpoint(before, lambda v: v[0] == 0.2, "the new command's")
        assert values == (0.2, 0.0, 5.0, 0.0, 6.8, 0.0)
        assert bench.counter("commands_ignored_inactive") == "1"
    finally:
        manager.close()
        bench.close()


def test_input_sync_exact_dead_man_runs_on_the_nodes_clock_whatever_the_sample_stamps(
    ros_context, tmp_path
):
    bench = CommandBench(
        "external_exact",
        JOINT_SETPOINT,
        {
            "mode": "torque_stiffness",
            "joint_name": "knee",
            "input_sync": "exact",
            "command_timeout_s": TIMEOUT_S,
        },
        tmp_path / "reference_generator.log",
    )
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    samples = bench.node.create_publisher(JointState, "joint_states", qos)
    stamp_ns = [1_000_000_000]  # a driver whose clock started at 0 (another epoch): 1 s, ...

    def sample_and(condition):
        """Send the next joint_states sample (10 ms on in the driver's epoch), then check."""

        def check() -> bool:
            stamp_ns[0] += 10_000_000
            message = _joint_state(["knee"], [0.0], [0.0], [0.0])
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns[0], 10**9)
            samples.publish(message)
            return condition()

        return check

    try:
        bench.connect()
        bench.wait_for(lambda: samples.get_subscription_count() > 0, "joint_states matched")
        before = bench.publish(
            JOINT_STATE_COMMAND, _joint_state(["knee", "knee_stiffness"], [0.0, 7.0], [], [3.0, 0])
        )
        # One setpoint per sample, stamped with it (the driver's epoch, long before the command).
        bench.wait_for(
            sample_and(lambda: any(v[0] == 3.0 for _, v, _ in bench.setpoints[before:])),
            "a setpoint for a sample",
        )
        answered = [(s, v) for s, v, _ in bench.setpoints[before:]]
        assert all(s < 100 * 10**9 and v == (3.0, 0.0, 7.0, 0.0) for s, v in answered)
        # The samples' stamps never reach the command's deadline; the node's clock does.
        bench.wait_for(
            sample_and(
                lambda: any(
                    s.level == bytes([ERROR]) and "no command for command_timeout_s" in s.message
                    for s in bench.diagnostics
                )
            ),
            "the dead-man's ERROR",
        )
        assert bench.counter("command_timeouts") == "1"
        # Tripped: samples go on, setpoints do not (none for a sample sent from now on).
        tripped_at = stamp_ns[0]
        reports = len(bench.diagnostics)
        bench.wait_for(
            sample_and(lambda: len(bench.diagnostics) > reports + 1), "two later reports"
        )
        assert [s for s, _, _ in bench.setpoints if s > tripped_at] == []
        assert bench.counter("command_timeouts") == "1"
    finally:
        bench.close()
