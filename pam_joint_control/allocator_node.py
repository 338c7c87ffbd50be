"""allocator: per-muscle force and pressure targets from the setpoint and the measured joint angle.

One step per joint_states message (the encoder sets the pace, as on
hardware), using the setpoint synchronised by input_sync: in lockstep the
one of the same stamp, on the wall clock the newest, moved to the
measurement's time with its own rates.
"""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from pam_joint_control.allocator import targets_for_setpoint
from pam_joint_control.input_checks import RejectionLog, all_finite
from pam_joint_control.input_sync import NEW, REPEAT, STALE, StampedInputs
from pam_joint_control.node_parameters import ALLOCATOR, geometry_from
from pam_joint_control.node_runtime import run_node
from pam_joint_control.ros_parameters import DeclaredParameters
from pam_joint_control.setpoints import JointSetpoint, MuscleForceSetpoint
from pam_joint_control.hot_loop import HotLoop
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import JOINT_SETPOINT, JOINT_STATES, MUSCLE_FORCE_SETPOINT, muscle_topics, stamp_to_ns

# Longest gap over which a wall-clock setpoint is carried forward by its rates.
_MAX_EXTRAPOLATION_S = 0.01


def setpoint_at(setpoint, age_s: float):
    """The setpoint moved ``age_s`` seconds forward along its own rates (first-order hold)."""
    age_s = min(max(age_s, 0.0), _MAX_EXTRAPOLATION_S)
    if age_s == 0.0:
        return setpoint
    if isinstance(setpoint, JointSetpoint):
        return JointSetpoint(setpoint.torque_nm + setpoint.torque_rate_nm_per_s * age_s,
                             setpoint.torque_rate_nm_per_s,
                             setpoint.stiffness_nm_per_rad + setpoint.stiffness_rate_nm_per_rad_s * age_s,
                             setpoint.stiffness_rate_nm_per_rad_s)
    return MuscleForceSetpoint(tuple(f + r * age_s for f, r in zip(setpoint.forces_n, setpoint.force_rates_n_per_s)),
                               setpoint.force_rates_n_per_s)


class Allocator(Node):
    def __init__(self):
        super().__init__("allocator")
        self.params = DeclaredParameters(self, ALLOCATOR, on_change=self._configure)
        self._configure(())
        self.rejections = RejectionLog(self.get_logger())
        self.steps = 0
        self.projected_steps = 0
        exact = bool(self.get_parameter("use_sim_time").value)
        self.inputs = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=exact)
        self.target_publishers = [create_publisher(self, muscle_topics(i)["target"]) for i in (1, 2)]
        self.target_layout = muscle_topics(1)["target"].layout
        self.cached_targets = None
        self.hot = HotLoop(self)
        self.hot.subscribe(JOINT_STATES, self._on_joint_states)
        if self.params["mode"] == "torque_stiffness":
            self.setpoint_topic = JOINT_SETPOINT
            self.hot.subscribe(JOINT_SETPOINT, self._on_joint_setpoint, raw=True)
        else:
            self.setpoint_topic = MUSCLE_FORCE_SETPOINT
            self.hot.subscribe(MUSCLE_FORCE_SETPOINT, self._on_force_setpoint, raw=True)

    def _configure(self, _changed) -> None:
        self.geometry = geometry_from(self.params.values)
        self.supply_pa = self.params["supply_pressure_pa"]

    def _on_joint_states(self, message: JointState) -> None:
        if len(message.position) < 1 or not all_finite(message.position[:1]):
            self.rejections.reject(JOINT_STATES.name, "missing or non-finite position")
            return
        self._offer("measurement", stamp_to_ns(message.header.stamp), message.position[0])

    def _on_joint_setpoint(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.setpoint_topic, data)
        if unpacked is not None:
            stamp_ns, values = unpacked
            self._offer("setpoint", stamp_ns, (stamp_ns, JointSetpoint(*values)))

    def _on_force_setpoint(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.setpoint_topic, data)
        if unpacked is not None:
            stamp_ns, (f1, r1, f2, r2) = unpacked
            self._offer("setpoint", stamp_ns, (stamp_ns, MuscleForceSetpoint((f1, f2), (r1, r2))))

    def _offer(self, name: str, stamp_ns: int, value) -> None:
        result = self.inputs.offer(name, stamp_ns, value)
        if result.verdict == NEW:
            self._step(result.stamp_ns, result.values["measurement"], *result.values["setpoint"])
        elif result.verdict == REPEAT and self.cached_targets is not None:
            for publisher, message in zip(self.target_publishers, self.cached_targets):
                publisher.publish(message)
        elif result.verdict == STALE:
            self.rejections.reject(name, "stamp older than the last one")

    def _step(self, stamp_ns: int, joint_angle_rad: float, setpoint_stamp_ns: int, setpoint) -> None:
        setpoint = setpoint_at(setpoint, (stamp_ns - setpoint_stamp_ns) * 1e-9)
        targets = targets_for_setpoint(setpoint, joint_angle_rad, self.supply_pa, self.geometry)
        projected = targets[2]
        self.projected_steps += projected
        messages = [self.target_layout.serialize(stamp_ns, (t.force_n, t.pressure_pa, t.pressure_rate_pa_per_s,
                                                             t.length_m, float(projected))) for t in targets[:2]]
        for publisher, message in zip(self.target_publishers, messages):
            publisher.publish(message)
        self.cached_targets = messages
        self.steps += 1

    def shutdown(self) -> None:
        self.get_logger().info(f"allocator: {self.steps} steps, {self.projected_steps} projected, "
                               f"{self.rejections.total} messages rejected")


def main(args=None) -> int:
    return run_node(Allocator, args)


if __name__ == "__main__":
    raise SystemExit(main())
