"""reference_generator: publishes the setpoint with rates.

Torque/stiffness (joint_setpoint), per-muscle force (muscle_force_setpoint) or impedance: the
equilibrium angle, stiffness and feed-forward torque (impedance_setpoint). Or, in mode open_loop,
each muscle's valve excitation (identification, Fig. 5).

With use_sim_time (lockstep) it publishes once per sample on joint_states,
stamped with that sample, so the allocator always has the setpoint of the step
it runs (/clock ticks less often than the steps: clock_period_s); on the wall
clock it publishes at ``rate_hz``, reference time counted from its start.
"""

from __future__ import annotations

from pam_joint_control.core.health import Health
from pam_joint_control.core.setpoint_generator import SetpointGenerator
from pam_joint_control.core.setpoints import Excitation, ImpedanceSetpoint, JointSetpoint
from pam_joint_control.ros.declared_parameters import DeclaredParameters
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.input_checks import RejectionLog
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import run_node
from pam_joint_control.schema.node_parameters import REFERENCE_GENERATOR
from pam_joint_msgs_py.cdr import JointStateCodec
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import JOINT_STATES, SETPOINT_TOPIC_OF_MODE, muscle_topics


class ReferenceGenerator(ManagedNode):
    def __init__(self, cli_args=None):
        super().__init__("reference_generator", cli_args=cli_args)
        self.params = DeclaredParameters(self, REFERENCE_GENERATOR, on_change=self._rebuild)
        self.generator = SetpointGenerator(self.params["mode"], self.params.values)
        mode = self.params["mode"]
        if mode == "open_loop":
            topics = [muscle_topics(index)["excitation"] for index in (1, 2)]
        else:
            topics = [SETPOINT_TOPIC_OF_MODE[mode]]
        self.layout = topics[0].layout
        self.setpoint_publishers = [create_publisher(self, topic) for topic in topics]
        self.published = 0
        self.origin_ns = None
        self.rejections = RejectionLog(self.get_logger())
        self.last_sample_ns = -1
        self.hot = HotLoop(self)
        if self.get_parameter("use_sim_time").value:
            self.origin_ns = 0  # simulated time starts at zero
            self.joint_state_codec = JointStateCodec(
                "", "joint"
            )  # the simulator's; any other still parses
            self.hot.subscribe(JOINT_STATES, self._on_sample, raw=True)
        else:
            self.hot.every(1.0 / self.params["rate_hz"], self._on_timer)
        self.health = Health()
        self.diagnostics = DiagnosticsReporter(self, self.hot, self.health, self._refresh_health)

    def _refresh_health(self) -> None:
        self.health.counters.update(published=self.published, mode=self.params["mode"])
        self.rejections.report(self.health)

    def _rebuild(self, _changed) -> None:
        self.generator = SetpointGenerator(self.params["mode"], self.params.values)

    def _on_sample(self, data: bytes) -> None:
        try:
            stamp_ns = self.joint_state_codec.parse(data)[0]
        except Exception as error:  # not a JointState after all: count it, keep the loop running
            self.rejections.reject(JOINT_STATES.name, f"unreadable JointState: {error}")
            return
        # Only samples that move on (or repeat, a re-sent step): a foreign or stale one must not
        # make a setpoint stamped where the allocator would then refuse the genuine ones behind it.
        if stamp_ns < self.last_sample_ns:
            self.rejections.reject(JOINT_STATES.name, "stamp older than the last one")
            return
        if self.rejections.from_the_future_of(JOINT_STATES.name, stamp_ns, self.get_clock()):
            return
        self.last_sample_ns = stamp_ns
        self.publish_at(stamp_ns)

    def _on_timer(self) -> None:
        self.publish_at(self.get_clock().now().nanoseconds)

    def publish_at(self, stamp_ns: int) -> None:
        if not self.active:  # not active: no setpoints (the allocator holds, then ramps to safe)
            return
        if self.origin_ns is None:
            self.origin_ns = stamp_ns
        setpoint = self.generator.at((stamp_ns - self.origin_ns) * 1e-9)
        if isinstance(setpoint, Excitation):
            for publisher, control_input, frequency in zip(
                self.setpoint_publishers, setpoint.control_inputs, setpoint.frequencies_hz
            ):
                publisher.publish(self.layout.serialize(stamp_ns, (control_input, frequency)))
            self.published += 1
            return
        if isinstance(setpoint, ImpedanceSetpoint):
            values = setpoint  # the fields in IMPEDANCE_SETPOINT_LAYOUT's order
        elif isinstance(setpoint, JointSetpoint):
            values = (
                setpoint.torque_nm,
                setpoint.torque_rate_nm_per_s,
                setpoint.stiffness_nm_per_rad,
                setpoint.stiffness_rate_nm_per_rad_s,
            )
        else:
            values = (
                setpoint.forces_n[0],
                setpoint.force_rates_n_per_s[0],
                setpoint.forces_n[1],
                setpoint.force_rates_n_per_s[1],
            )
        self.setpoint_publishers[0].publish(self.layout.serialize(stamp_ns, values))
        self.published += 1


def main(args=None) -> int:
    return run_node(ReferenceGenerator, args)


if __name__ == "__main__":
    raise SystemExit(main())
