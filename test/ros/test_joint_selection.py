"""Joints by name: each node reads and writes its own joint; pairing follows input_sync.

In-process rclpy, no graph: the nodes' callbacks are fed serialized messages directly.
"""

import pytest
import rclpy
from node_helpers import bring_up
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from pam_joint_control.core.allocator import targets_for_setpoint
from pam_joint_control.core.setpoints import JointSetpoint
from pam_joint_msgs_py.cdr import JointStateCodec
from pam_joint_msgs_py.topics import JOINT_SETPOINT, muscle_topics


@pytest.fixture
def ros_args(request):
    """Initialise rclpy with ``request.param`` (a list of --ros-args items); shut it down after."""
    rclpy.init(args=["--ros-args", *request.param])
    yield
    rclpy.shutdown()


def _joint_state(stamp_ns: int, names, positions) -> bytes:
    """Return a JointState of several joints, serialized by rclpy (not by our codec)."""
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    message.name = list(names)
    message.position = [float(p) for p in positions]
    message.velocity = [0.0] * len(names)
    message.effort = [0.0] * len(names)
    return serialize_message(message)


def _published_targets(node):
    layout = muscle_topics(1)["target"].layout
    return [layout.deserialize(message) for message in node.cached_targets]


@pytest.mark.parametrize(
    "ros_args", [["-r", "__node:=allocator_sel", "-r", "__ns:=/robot/joint_1"]], indirect=True
)
def test_the_allocator_steps_on_its_own_joint_and_ignores_the_others(ros_args):
    """Its joint is the namespace's last part; another joint's message is ignored and counted.

    The setpoint holds T = 6.8 N m, S = 5 N m/rad. joint_2 sits at 0.3 rad, joint_1 at 0.1 rad:
    the targets are those of eq 7-11 at 0.1 rad, which differ from those at 0.3 rad (so reading
    the other joint's angle would show).
    """
    from pam_joint_control.nodes.allocator import Allocator

    node = bring_up(Allocator())
    try:
        assert node.joint_name == "joint_1" and node.diagnostics.hardware_id == "joint_1"
        assert not node.exact  # input_sync latest, the default
        setpoint = JointSetpoint(6.8, 0.0, 5.0, 0.0)
        node._on_joint_setpoint(JOINT_SETPOINT.layout.serialize(1_000_000, setpoint))
        # Another joint's one-joint frame, the same size as ours: ignored, not a rejection.
        node._on_joint_states(JointStateCodec("", "joint_2").serialize(2_000_000, 0.3, 0.0, 0.0))
        assert node.steps == 0 and node.joint_states.ignored == 1
        assert node.rejections.total == 0 and node.measurement_watchdog.last_fed_s is None
        # A robot stack's message of both joints, ours second: our angle, 0.1 rad.
        node._on_joint_states(_joint_state(2_000_000, ("joint_2", "joint_1"), (0.3, 0.1)))
        assert node.steps == 1
        expected = targets_for_setpoint(setpoint, 0.1, 400e3, node.geometry)
        wrong = targets_for_setpoint(setpoint, 0.3, 400e3, node.geometry)
        assert expected[0].pressure_pa != pytest.approx(wrong[0].pressure_pa, rel=1e-3)
        for (stamp, values), target in zip(_published_targets(node), expected[:2]):
            assert stamp == 2_000_000 and values == (*target, 0.0)
        # Not a JointState at all: rejected with the reason, and the callback does not raise.
        node._on_joint_states(b"\x00\x01\x00\x00garbage")
        assert node.rejections.total == 1 and node.steps == 1
        assert any("unreadable JointState" in key for key in node.rejections.counts)
        node._refresh_health()
        assert node.health.counters["ignored_joint_states"] == 1
        assert node.health.counters["rejected_messages"] == 1
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "ros_args",
    [["-r", "__node:=allocator_named", "-p", "joint_name:=elbow", "-p", "input_sync:=exact"]],
    indirect=True,
)
def test_an_explicit_joint_name_and_exact_pairing_without_sim_time(ros_args):
    """An explicit joint_name wins over the namespace; input_sync exact pairs by stamp alone."""
    from pam_joint_control.nodes.allocator import Allocator

    node = bring_up(Allocator())
    try:
        assert node.joint_name == "elbow" and node.exact and node.inputs.exact
        assert not node.get_parameter("use_sim_time").value
        node._on_joint_setpoint(JOINT_SETPOINT.layout.serialize(1_000_000, (6.8, 0.0, 5.0, 0.0)))
        node._on_joint_states(JointStateCodec("", "elbow").serialize(2_000_000, 0.0, 0.0, 0.0))
        assert node.steps == 0  # exact: no setpoint stamped 2 ms yet
        node._on_joint_setpoint(JOINT_SETPOINT.layout.serialize(2_000_000, (6.8, 0.0, 5.0, 0.0)))
        assert node.steps == 1
        node._on_joint_states(JointStateCodec("", "joint").serialize(3_000_000, 0.0, 0.0, 0.0))
        assert node.joint_states.ignored == 1  # 'joint', the root default, is not 'elbow'
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "ros_args",
    [["-r", "__node:=smc_sync", "-p", "use_sim_time:=true", "-p", "input_sync:=latest"]],
    indirect=True,
)
def test_the_smc_pairs_by_input_sync_not_by_use_sim_time(ros_args):
    from pam_joint_control.nodes.muscle_force_controller import MuscleForceController

    node = MuscleForceController()
    try:
        assert node.get_parameter("use_sim_time").value and not node.inputs.exact
        assert node.diagnostics.hardware_id == "joint"  # at the root
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "ros_args", [["-r", "__node:=plant_simulator_sel", "-r", "__ns:=/arm/joint_2"]], indirect=True
)
def test_the_simulator_names_its_joint_after_its_namespace(ros_args):
    """What it publishes names joint_2 (rclpy's own deserialization); so do its diagnostics."""
    from pam_joint_control.nodes.plant_simulator import PlantSimulator

    node = PlantSimulator()
    try:
        assert node.joint_name == "joint_2" and node.diagnostics.hardware_id == "joint_2"
        node._publish_step(0)
        (data,) = [d for p, d in node.sent_step[1] if p is node.joint_publisher]
        assert list(deserialize_message(data, JointState).name) == ["joint_2"]
        sent = []

        class Capture:
            publish = sent.append

        node.diagnostics.publisher = Capture
        node.diagnostics.publish()
        assert [s.hardware_id for s in sent[0].status] == ["joint_2"]
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    "ros_args", [["-r", "__node:=allocator_hold", "-p", "mode:=impedance"]], indirect=True
)
def test_a_lost_impedance_setpoint_is_held_as_a_spring_then_ramped_to_the_safe_one(ros_args):
    """Held, T = S_d (theta_d - theta) + T_ff at each new angle, not the last step's torque.

    The last setpoint: theta_d = 0.05 rad, S_d = 10 N m/rad, T_ff = 6.8 N m, stamped 1 ms; the
    defaults: timeout 0.05 s, hold 0.5 s, ramp 2 s to T = 0 N m, S = 2 N m/rad. By hand:
    - fresh, theta = 0.02: T = 10 x 0.03 + 6.8 = 7.1 N m, S = 10;
    - held (age 0.1 s), theta = -0.03: T = 10 x 0.08 + 6.8 = 7.6 N m (the last step's 7.1 N m held
      would be the old behaviour), S = 10, rates 0;
    - half way down the ramp (age 0.05 + 0.5 + 1 s, w = 0.5, dw/dx = 1.875), theta = 0.01: the
      spring there, 10 x 0.04 + 6.8 = 7.2 N m, halved: T = 3.6 N m, dT/dt = (0 - 7.2) x 1.875 / 2 =
      -6.75 N m/s; S = 6, dS/dt = (2 - 10) x 1.875 / 2 = -7.5 N m/(rad s);
    - after the ramp, theta = 0.2: the safe T = 0, S = 2 whatever the angle.
    """
    from pam_joint_control.core.supervision import HOLDING, RAMPING_TO_SAFE
    from pam_joint_control.nodes.allocator import Allocator
    from pam_joint_msgs_py.topics import IMPEDANCE_SETPOINT

    node = bring_up(Allocator())
    try:
        node._on_impedance_setpoint(
            IMPEDANCE_SETPOINT.layout.serialize(1_000_000, (0.05, 0.0, 10.0, 0.0, 6.8, 0.0))
        )
        cases = [
            (0.0, 0.02, JointSetpoint(7.1, 0.0, 10.0, 0.0), "fresh"),
            (0.1, -0.03, JointSetpoint(7.6, 0.0, 10.0, 0.0), HOLDING),
            (1.55, 0.01, JointSetpoint(3.6, -6.75, 6.0, -7.5), RAMPING_TO_SAFE),
            (2.6, 0.2, JointSetpoint(0.0, 0.0, 2.0, 0.0), RAMPING_TO_SAFE),
        ]
        for age_s, angle, expected, state in cases:
            stamp_ns = 1_000_000 + round(age_s * 1e9)
            node._offer("measurement", stamp_ns, angle)
            assert node.supervisor.state == state, age_s
            want = targets_for_setpoint(expected, angle, 400e3, node.geometry)
            for (stamp, values), target in zip(_published_targets(node), want[:2]):
                assert stamp == stamp_ns
                assert values[:4] == pytest.approx(tuple(target)[:4], rel=1e-9, abs=1e-6), age_s
    finally:
        node.destroy_node()
