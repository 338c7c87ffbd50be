"""A node refuses invalid start-up values; a running one refuses an invalid set and keeps the old.

Integers are accepted for floats, at start and at run time. And an invalid message, counted.
In-process rclpy (test_fail_fast.py starts the nodes as processes).
"""

import pytest
import rclpy
from node_helpers import bring_up
from rclpy.parameter import Parameter

from pam_joint_control.nodes.muscle_force_controller import MuscleForceController
from pam_joint_control.ros.declared_parameters import InvalidStartupParameters


@pytest.fixture
def smc_node():
    rclpy.init(args=["--ros-args", "-r", "__node:=smc_test"])
    node = MuscleForceController()
    yield node
    node.destroy_node()
    rclpy.shutdown()


def test_invalid_startup_values_are_all_named_and_the_node_is_not_built():
    rclpy.init(args=["--ros-args", "-r", "__node:=smc_refused"])
    try:
        with pytest.raises(InvalidStartupParameters) as refused:
            MuscleForceController(
                cli_args=[
                    "--ros-args",
                    "-p",
                    "switching_gain:=5.0",
                    "-p",
                    "duty_map:=bang_bang",
                    "-p",
                    "time_constant_s:=0.2",  # valid: not among the problems
                ]
            )
        problems = refused.value.problems
        assert len(problems) == 2
        assert "switching_gain=5.0 outside [0, 1]" in problems[0]
        assert "duty_map='bang_bang' is not one of 'paper', 'averaging'" in problems[1]
        assert refused.value.node.get_name() == "smc_refused"  # run_node destroys it
        refused.value.node.destroy_node()
    finally:
        rclpy.shutdown()


def test_an_integer_for_a_float_is_taken_as_that_float_at_start():
    """``duration_s:=1`` used to be refused by rclpy's static typing and replaced by 0.0."""
    from pam_joint_control.nodes.plant_simulator import PlantSimulator

    rclpy.init(args=["--ros-args", "-r", "__node:=plant_simulator_int_test"])
    try:
        node = PlantSimulator(cli_args=["--ros-args", "-p", "duration_s:=1", "-p", "seed:=7"])
        assert node.params["duration_s"] == 1.0 and type(node.params["duration_s"]) is float
        assert node.get_parameter("duration_s").type_ is Parameter.Type.DOUBLE
        assert node.get_parameter("duration_s").value == 1.0
        assert node.params["seed"] == 7 and type(node.params["seed"]) is int  # ints stay ints
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_an_integer_set_on_a_float_at_run_time_is_taken_as_that_float(smc_node):
    """``ros2 param set /smc_1 pwm_frequency_hz 500`` sends an integer."""
    assert smc_node.set_parameters([Parameter("pwm_frequency_hz", value=500)])[0].successful
    assert smc_node.params["pwm_frequency_hz"] == 500.0
    assert type(smc_node.params["pwm_frequency_hz"]) is float
    assert smc_node.get_parameter("pwm_frequency_hz").type_ is Parameter.Type.DOUBLE
    # Out of range ([1, 10000] Hz) as an integer: still refused, the old value kept.
    assert not smc_node.set_parameters([Parameter("pwm_frequency_hz", value=20000)])[0].successful
    assert smc_node.params["pwm_frequency_hz"] == 500.0
    # A word for a number: refused by type.
    assert not smc_node.set_parameters([Parameter("pwm_frequency_hz", value="fast")])[0].successful


def test_live_change_validated_and_applied_between_steps(smc_node):
    result = smc_node.set_parameters([Parameter("switching_gain", value=1.5)])[0]
    # rclpy's range check (from our descriptor) or ours: both name it all.
    assert not result.successful
    assert "switching_gain" in result.reason and "1.5" in result.reason and "1.0" in result.reason
    assert smc_node.loop.law.gains.switching_gain == 0.1
    smc_node.loop.law.integral_pa = 123.0
    assert smc_node.set_parameters([Parameter("switching_gain", value=0.2)])[0].successful
    assert smc_node.loop.law.gains.switching_gain == 0.2
    assert smc_node.loop.constants["switching_gain"][0] == 0.2  # what the compiled loop reads
    assert smc_node.loop.law.integral_pa == 123.0  # bumpless: the integral survives the rebuild
    # Read-only.
    assert not smc_node.set_parameters([Parameter("muscle_index", value=2)])[0].successful
    result = smc_node.set_parameters([Parameter("duty_map", value="bang_bang")])[0]
    assert not result.successful and "duty_map='bang_bang' is not one of" in result.reason
    assert smc_node.params["duty_map"] == "averaging"


def test_simulator_resends_a_step_byte_for_byte_without_new_noise():
    """A lockstep re-send must not draw new sensor noise, or the run would depend on timing."""
    from pam_joint_control.nodes.plant_simulator import PlantSimulator

    rclpy.init(args=["--ros-args", "-r", "__node:=plant_simulator_test"])
    try:
        node = PlantSimulator()
        node._publish_step(0)
        first = [data for _, data in node.sent_step[1]]
        drawn = node.plant.noise_samples_drawn
        node._publish_step(0)
        assert node.plant.noise_samples_drawn == drawn == 1
        assert [data for _, data in node.sent_step[1]] == first
        node.plant.step()
        node._publish_step(node.plant.time_ns)
        assert node.plant.noise_samples_drawn == drawn + 1
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_a_refused_duty_is_no_command_for_the_watchdog_or_the_lockstep_step():
    """A controller that sends only garbage must go safe: a refused duty feeds nothing."""
    import math

    from pam_joint_control.nodes.plant_simulator import PlantSimulator
    from pam_joint_msgs_py.topics import muscle_topics

    rclpy.init(args=["--ros-args", "-r", "__node:=plant_simulator_refusal_test"])
    try:
        node = bring_up(PlantSimulator())
        node.command_sources[0].refusal = lambda: ""  # no graph here: the source is accepted
        layout = muscle_topics(1)["valve_duty"].layout
        node.commanding[0], node.last_duty_wall[0] = False, -1.0  # the watchdog had tripped
        for duties in ((math.nan, 0.0), (5.0, -3.0), (0.4, 0.3)):
            node._on_duty(0, layout.serialize(1_000_000, duties))
            assert node.plant._duties[0].tolist() == [0.0, 0.0]  # both valves closed
            assert node.latest_duty_stamp_ns[0] == -1 and node.last_duty_wall[0] == -1.0
            assert not node.commanding[0]
        assert node.rejected_duty_commands == 3 and node.both_open_commands == 1
        node._on_duty(0, layout.serialize(1_000_000, (0.4, 0.0)))  # a valid one is a command
        assert node.commanding[0] and node.latest_duty_stamp_ns[0] == 1_000_000
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_allocator_in_mode_impedance_refuses_garbage_and_allocates_at_the_measured_angle():
    """A NaN or implausible impedance setpoint is refused and counted; a valid one is allocated.

    At the measured angle theta: T_d = S_d (theta_d - theta) + T_ff, stiffness S_d.
    """
    import math

    from pam_joint_control.core.allocator import targets_for_setpoint
    from pam_joint_control.core.setpoints import JointSetpoint
    from pam_joint_control.nodes.allocator import Allocator
    from pam_joint_msgs_py.topics import IMPEDANCE_SETPOINT, muscle_topics

    rclpy.init(args=["--ros-args", "-r", "__node:=allocator_test", "-p", "mode:=impedance"])
    try:
        node = bring_up(Allocator())
        assert node.setpoint_topic is IMPEDANCE_SETPOINT
        layout = IMPEDANCE_SETPOINT.layout
        for values in (
            (math.nan, 0.0, 10.0, 0.0, 6.8, 0.0),  # non-finite angle
            (0.0, 0.0, 10.0, 0.0, math.inf, 0.0),  # non-finite torque
            (20.0, 0.0, 10.0, 0.0, 6.8, 0.0),  # |theta_d| > 10 rad
            (0.0, 0.0, 1e5, 0.0, 6.8, 0.0),  # |S_d| > 1e4
            (0.0, 0.0, 10.0, 0.0, 6.8, 1e7),  # |dT_ff/dt| > 1e6
        ):
            node._on_impedance_setpoint(layout.serialize(1_000_000, values))
        assert node.inputs.latest["setpoint"] is None  # none of them got through
        assert node.rejections.total == 5
        assert node.rejections.counts["impedance_setpoint: non-finite value"] == 2
        assert sum(k.startswith("impedance_setpoint: implausible") for k in node.rejections.counts)
        # A valid one, then a measurement at theta = 0.02 of the same stamp: one step.
        node._on_impedance_setpoint(layout.serialize(1_000_000, (0.05, 0.0, 10.0, 0.0, 6.8, 0.0)))
        node._offer("measurement", 1_000_000, 0.02)
        assert node.steps == 1 and node.rejections.total == 5
        # T_d = 10 x (0.05 - 0.02) + 6.8 = 7.1 N m, S_d = 10 N m/rad.
        expected = targets_for_setpoint(
            JointSetpoint(10.0 * (0.05 - 0.02) + 6.8, 0.0, 10.0, 0.0), 0.02, 400e3, node.geometry
        )
        target_layout = muscle_topics(1)["target"].layout
        for message, target in zip(node.cached_targets, expected[:2]):
            assert target_layout.deserialize(message) == (1_000_000, (*target, 0.0))
        # The safe setpoint the supervisor ramps to is a joint one, as in torque_stiffness.
        assert node._safe_setpoint() == JointSetpoint(0.0, 0.0, 2.0, 0.0)
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_reference_generator_in_mode_impedance_publishes_the_impedance_setpoint():
    from pam_joint_control.nodes.reference_generator import ReferenceGenerator
    from pam_joint_msgs_py.topics import IMPEDANCE_SETPOINT

    rclpy.init(
        args=[
            "--ros-args",
            "-r",
            "__node:=reference_generator_test",
            "-p",
            "mode:=impedance",
            "-p",
            "angle_kind:=constant",
            "-p",
            "angle_offset:=0.1",
        ]
    )
    try:
        node = bring_up(ReferenceGenerator())
        assert [p.topic_name for p in node.setpoint_publishers] == ["/" + IMPEDANCE_SETPOINT.name]
        sent = []

        class Capture:
            publish = sent.append

        node.setpoint_publishers = [Capture]
        node.publish_at(2_000_000)
        # theta_d = 0.1 (constant); S_d and T_ff: the default Fig. 7 sines at t = 0.
        assert IMPEDANCE_SETPOINT.layout.deserialize(sent[0]) == (
            2_000_000,
            tuple(node.generator.at(0.0)),
        )
        assert node.generator.at(0.0)[:2] == (0.1, 0.0)
        node.destroy_node()
    finally:
        rclpy.shutdown()


class _Capture:
    """A publisher that keeps what it is given."""

    def __init__(self):
        self.sent = []

    def publish(self, message) -> None:
        self.sent.append(message)


def _smc_inputs(node, stamp_ns: int) -> None:
    """Feed the smc its muscle's sensors and target of one sample (sensors first, as they come)."""
    from pam_joint_msgs_py.topics import muscle_topics

    topics = muscle_topics(1)
    node._on_sensors(topics["sensors"].layout.serialize(stamp_ns, (150e3, 100.0)))
    node._on_target(topics["target"].layout.serialize(stamp_ns, (100.0, 150e3, 0.0, 0.2, 0.0)))


def test_an_inactive_allocator_and_an_inactive_smc_publish_nothing():
    """Unconfigured (as the bringup starts them), then configured only: no targets, no duties.

    Once brought up, the same inputs are commanded.
    """
    from pam_joint_control.nodes.allocator import Allocator
    from pam_joint_msgs_py.cdr import JointStateCodec
    from pam_joint_msgs_py.topics import JOINT_SETPOINT

    rclpy.init(args=["--ros-args", "-r", "__node:=inactive_test"])
    try:
        allocator, smc = Allocator(), MuscleForceController()
        targets, duties = _Capture(), _Capture()
        allocator.target_publishers = [targets, targets]
        smc.duty_publisher = duties
        codec = JointStateCodec("", "joint")
        for stamp_ns, configure in ((1_000_000, False), (2_000_000, True)):
            if configure:  # inactive: configured, not active
                allocator.trigger_configure()
                smc.trigger_configure()
                assert allocator.lifecycle_state == smc.lifecycle_state == "inactive"
            allocator._on_joint_setpoint(
                JOINT_SETPOINT.layout.serialize(stamp_ns, (6.8, 0.0, 5.0, 0.0))
            )
            allocator._on_joint_states(codec.serialize(stamp_ns, 0.0, 0.0, 0.0))
            _smc_inputs(smc, stamp_ns)
            assert targets.sent == [] and allocator.steps == 0 and allocator.cached_targets is None
            assert duties.sent == [] and smc.steps == 0 and smc.cached_duty is None
        allocator.trigger_activate()
        smc.trigger_activate()
        allocator._on_joint_setpoint(JOINT_SETPOINT.layout.serialize(3_000_000, (6.8, 0, 5.0, 0)))
        allocator._on_joint_states(codec.serialize(3_000_000, 0.0, 0.0, 0.0))
        _smc_inputs(smc, 3_000_000)
        assert len(targets.sent) == 2 and allocator.steps == 1
        assert len(duties.sent) == 1 and smc.steps == 1
        allocator.destroy_node()
        smc.destroy_node()
    finally:
        rclpy.shutdown()


def test_an_smc_leaving_active_sends_one_safe_duty_and_starts_afresh_when_activated():
    """Deactivated: one safe duty, at its last step's stamp (the driver applies it); then silence.

    Activated again: no previous stamp (the first step's dt is 0), no integral from before.
    """
    from pam_joint_msgs_py.topics import muscle_topics

    rclpy.init(args=["--ros-args", "-r", "__node:=smc_leaving", "-p", "safe_valve_state:=vent"])
    try:
        node = MuscleForceController()
        duties = _Capture()
        node.duty_publisher = duties
        bring_up(node)
        node.trigger_deactivate()  # never stepped: nothing of it stands on the valves
        assert duties.sent == []
        node.trigger_activate()
        for stamp_ns in (1_000_000, 2_000_000):
            _smc_inputs(node, stamp_ns)
        assert len(duties.sent) == 2 and node.previous_stamp_ns == 2_000_000
        node.loop.law.integral_pa = 123.0
        node.trigger_deactivate()
        layout = muscle_topics(1)["valve_duty"].layout
        assert len(duties.sent) == 3
        assert layout.deserialize(duties.sent[-1]) == (2_000_000, (0.0, 1.0))  # vent
        _smc_inputs(node, 3_000_000)
        node.shutdown()  # run_node's end: no second safe duty from an inactive node
        assert len(duties.sent) == 3
        node.trigger_activate()
        assert node.previous_stamp_ns is None and node.cached_duty is None
        assert node.loop.law.integral_pa == 0.0
        _smc_inputs(node, 4_000_000)
        assert len(duties.sent) == 4 and node.previous_stamp_ns == 4_000_000
        node.trigger_shutdown()  # the lifecycle's shutdown leaves the valves safe too
        assert layout.deserialize(duties.sent[-1]) == (4_000_000, (0.0, 1.0))
        assert len(duties.sent) == 5
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_valve_driver_safe_from_configure_validating_while_inactive_taking_a_withdrawal():
    """Configured: valves commanded safe; inactive: garbage rejected; active: a withdrawal taken.

    Inactive, garbage is rejected (not ignored) and closes no lockstep step. Active, at the stamp
    it holds, a no-inlet command is applied (a controller withdrawing its last duty), one that
    opens an inlet is a re-send and dropped.
    """
    import math

    from pam_joint_control.nodes.plant_simulator import PlantSimulator
    from pam_joint_msgs_py.topics import muscle_topics

    rclpy.init(args=["--ros-args", "-r", "__node:=plant_simulator_lifecycle_test"])
    try:
        node = PlantSimulator()  # safe_valve_state vent, the default
        node.command_sources[0].refusal = lambda: ""  # no graph here: the source is accepted
        layout = muscle_topics(1)["valve_duty"].layout
        assert node.plant._duties.tolist() == [[0.0, 0.0], [0.0, 0.0]]  # the plant's own start
        node.trigger_configure()
        assert node.plant._duties.tolist() == [[0.0, 1.0], [0.0, 1.0]]  # vent, both muscles
        node._on_duty(0, layout.serialize(0, (math.nan, 0.0)))
        assert node.rejected_duty_commands == 1 and node.ignored_duty_commands == 0
        assert node.latest_duty_stamp_ns[0] == -1  # closes no step
        node._on_duty(0, layout.serialize(0, (0.4, 0.0)))
        assert node.ignored_duty_commands == 1 and node.latest_duty_stamp_ns[0] == 0
        assert node.plant._duties[0].tolist() == [0.0, 1.0]  # ignored: still safe
        node.trigger_activate()
        node._on_duty(0, layout.serialize(1_000_000, (0.0, 0.0)))  # a command: applied
        node._on_duty(0, layout.serialize(0, (0.7, 0.0)))  # an older stamp: dropped
        node._on_duty(0, layout.serialize(1_000_000, (0.6, 0.0)))  # the stamp held, an inlet open
        assert node.plant._duties[0].tolist() == [0.0, 0.0]  # both dropped
        node._on_duty(0, layout.serialize(2_000_000, (0.6, 0.0)))
        assert node.plant._duties[0].tolist() == [0.6, 0.0]
        node._on_duty(0, layout.serialize(2_000_000, (0.0, 1.0)))  # the smc leaving active
        assert node.plant._duties[0].tolist() == [0.0, 1.0]
        assert node.latest_duty_stamp_ns[0] == 2_000_000 and node.rejected_duty_commands == 1
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_an_inactive_lockstep_simulator_still_waits_for_both_controllers():
    """Inactive, no muscle is commanding, yet a step closes only on both muscles' duties.

    It closed on the first muscle's alone: the plant then ran ahead of the slower controller, past
    its input backlog, and that controller never commanded some steps (muscle 1's duties missing
    for 25 stamps of test_lifecycle's inactive phase). A muscle whose duties stopped (a lockstep
    timeout) is no longer waited for.
    """
    from rclpy.executors import SingleThreadedExecutor

    from pam_joint_control.nodes.plant_simulator import PlantSimulator
    from pam_joint_control.ros.node_runtime import StopFlag
    from pam_joint_msgs_py.topics import muscle_topics

    rclpy.init(args=["--ros-args", "-r", "__node:=plant_simulator_pacing_test"])
    executor = SingleThreadedExecutor()
    try:
        node = bring_up(PlantSimulator())
        assert node.lockstep
        for guard in node.command_sources:
            guard.refusal = lambda: ""  # no graph here: the source is accepted
        executor.add_node(node)
        node.trigger_deactivate()
        assert node.commanding == [False, False]
        layout = muscle_topics(2)["valve_duty"].layout
        node._on_duty(1, layout.serialize(0, (0.3, 0.0)))  # muscle 2's duty for step 0 only
        assert node.ignored_duty_commands == 1
        assert not node._wait_for_duties(executor, StopFlag(), 0, 0.0)
        node._on_duty(0, layout.serialize(0, (0.3, 0.0)))
        assert node._wait_for_duties(executor, StopFlag(), 0, 0.0)
        node.awaited[0] = False  # muscle 1 timed out: muscle 2 alone closes a step
        node._on_duty(1, layout.serialize(1_000_000, (0.3, 0.0)))
        assert node._wait_for_duties(executor, StopFlag(), 1_000_000, 0.0)
        node._on_duty(0, layout.serialize(2_000_000, (0.3, 0.0)))  # muscle 1 back: waited for
        assert node.awaited == [True, True]
        assert not node._wait_for_duties(executor, StopFlag(), 2_000_000, 0.0)
        executor.remove_node(node)
        node.destroy_node()
    finally:
        executor.shutdown()
        rclpy.shutdown()
