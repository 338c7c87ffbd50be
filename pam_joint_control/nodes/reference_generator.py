"""reference_generator: publishes the setpoint with rates.

Torque/stiffness (joint_setpoint), per-muscle force (muscle_force_setpoint) or impedance: the
equilibrium angle, stiffness and feed-forward torque (impedance_setpoint). Or, in mode open_loop,
each muscle's valve excitation (identification, Fig. 5).

Where the setpoint comes from (``command_source``): ``generator``, the built-in references
(reference time counted from zero under use_sim_time, else from the first setpoint); or
``external``, the latched command a robot stack sends on command/joint_trajectory,
command/joint_state or command/array (core/external_commands.py: field mapping, trajectory
sampling, latch, dead-man; modes torque_stiffness and impedance). Commands that come while the
node is not active are ignored (counted: commands_ignored_inactive); each activation starts with
no command (nothing published until one comes), never with one latched before it.

When it publishes (``input_sync``): exact, once per joint_states sample of its joint, stamped with
that sample, so the allocator always has the setpoint of the step it runs (lockstep: /clock ticks
less often than the steps); latest, at ``rate_hz`` wake-ups, stamped with the node's clock (sim
time under use_sim_time), never twice with one stamp.
"""

from __future__ import annotations

from typing import NoReturn

from pam_joint_control.core.external_commands import (
    ACTIVE,
    EXTERNAL_COMMAND_MODES,
    NO_COMMAND,
    TIMED_OUT,
    CommandLatch,
    CommandRejected,
)
from pam_joint_control.core.health import ERROR, STALE, Health
from pam_joint_control.core.setpoint_generator import SetpointGenerator
from pam_joint_control.core.setpoints import (
    SIGNALS_OF_MODE,
    Excitation,
    ImpedanceSetpoint,
    JointSetpoint,
)
from pam_joint_control.ros.command_inputs import CommandReader
from pam_joint_control.ros.declared_parameters import (
    DeclaredParameters,
    InvalidStartupParameters,
)
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.input_checks import RejectionLog
from pam_joint_control.ros.joint_state_input import JointStateInput
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import exit_process, run_node
from pam_joint_control.schema.node_parameters import REFERENCE_GENERATOR, joint_name_of
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import (
    ARRAY_COMMAND,
    JOINT_STATE_COMMAND,
    JOINT_STATES,
    JOINT_TRAJECTORY_COMMAND,
    SETPOINT_TOPIC_OF_MODE,
    muscle_topics,
)


def setpoint_values(setpoint) -> tuple:
    """Return a setpoint's fields in its topic's layout order (after the stamp)."""
    if isinstance(setpoint, ImpedanceSetpoint):
        return tuple(setpoint)  # the fields in IMPEDANCE_SETPOINT_LAYOUT's order
    if isinstance(setpoint, JointSetpoint):
        return (
            setpoint.torque_nm,
            setpoint.torque_rate_nm_per_s,
            setpoint.stiffness_nm_per_rad,
            setpoint.stiffness_rate_nm_per_rad_s,
        )
    return (
        setpoint.forces_n[0],
        setpoint.force_rates_n_per_s[0],
        setpoint.forces_n[1],
        setpoint.force_rates_n_per_s[1],
    )


class ReferenceGenerator(ManagedNode):
    def __init__(self, cli_args=None):
        super().__init__("reference_generator", cli_args=cli_args)
        self.params = DeclaredParameters(self, REFERENCE_GENERATOR, on_change=self._rebuild)
        mode = self.params["mode"]
        self.joint_name = joint_name_of(self.params.values, self.get_namespace())
        self.external = self.params["command_source"] == "external"
        self.rejections = RejectionLog(self.get_logger())
        self.hot = HotLoop(self)
        self.generator = self.latch = None
        if self.external:
            if mode not in EXTERNAL_COMMAND_MODES:
                raise InvalidStartupParameters(
                    self,
                    [
                        f"mode={mode!r} with command_source='external'; allowed: one of "
                        + ", ".join(repr(m) for m in EXTERNAL_COMMAND_MODES)
                    ],
                )
            self.stiffness_joint_name = (
                self.params["stiffness_joint_name"] or f"{self.joint_name}_stiffness"
            )
            self.reader = CommandReader(mode, self.joint_name, self.stiffness_joint_name)
            self.latch = CommandLatch(
                mode,
                self._fallback_values(),
                self.params["command_timeout_s"],
                self.reader.limits,
            )
            self.commands_accepted = {}
            # Commands that came while the node was not active: ignored (not read, not latched).
            self.commands_ignored_inactive = 0
            for topic, read in (
                (JOINT_TRAJECTORY_COMMAND, self.reader.from_trajectory),
                (JOINT_STATE_COMMAND, self.reader.from_joint_state),
                (ARRAY_COMMAND, self.reader.from_array),
            ):
                self.commands_accepted[topic.name] = 0
                # Deep in either input_sync (not the real-time newest-only reader): commands are
                # sparse, and each one counts, a rejected one too; taken in order, the newest wins.
                self.hot.subscribe(topic, self._command_callback(topic, read), qos.CONTROL)
            self.reported_timeouts = 0
        else:
            self.generator = SetpointGenerator(mode, self.params.values)
        if mode == "open_loop":
            topics = [muscle_topics(index)["excitation"] for index in (1, 2)]
        else:
            topics = [SETPOINT_TOPIC_OF_MODE[mode]]
        self.layout = topics[0].layout
        self.setpoint_publishers = [create_publisher(self, topic) for topic in topics]
        self.published = 0
        sim_time = bool(self.get_parameter("use_sim_time").value)
        self.origin_ns = 0 if sim_time else None  # simulated time starts at zero
        # The newest stamp published; under sim time a reading of 0 is "no /clock yet".
        self.last_stamp_ns = 0 if sim_time else -1
        self.exact = self.params["input_sync"] == "exact"
        if self.exact:
            self.last_sample_ns = -1
            self.joint_states = JointStateInput(
                self.get_logger(), self.joint_name, self.rejections
            )
            self.hot.subscribe(JOINT_STATES, self._on_sample, raw=True)
        else:
            self.hot.every(1.0 / self.params["rate_hz"], self._on_timer)
        self.health = Health()
        self.diagnostics = DiagnosticsReporter(
            self, self.hot, self.health, self._refresh_health, hardware_id=self.joint_name
        )
        if self.external:
            self.get_logger().info(
                f"external commands for joint {self.joint_name!r} (stiffness pseudo-joint "
                f"{self.stiffness_joint_name!r}), dead-man "
                f"{self.params['command_timeout_s']:g} s (0: latched forever)"
            )

    def _fallback_values(self) -> tuple:
        """Return each signal of the mode before a command gave it (None: each command does)."""
        fallbacks = {
            "angle": None,
            "stiffness": self.params["command_stiffness_nm_per_rad"],
            "torque": (
                self.params["command_feedforward_torque_nm"]
                if self.params["mode"] == "impedance"
                else None
            ),
        }
        return tuple(fallbacks[name] for name in SIGNALS_OF_MODE[self.params["mode"]])

    def _refresh_health(self) -> None:
        self.health.counters.update(
            published=self.published,
            mode=self.params["mode"],
            command_source=self.params["command_source"],
        )
        if self.exact:
            self.joint_states.report(self.health)
        if self.external:
            self.health.counters.update(
                {
                    f"commands_{name.rsplit('/', 1)[-1]}": count
                    for name, count in self.commands_accepted.items()
                }
            )
            self.health.counters.update(
                command_state=self.latch.state,
                command_timeouts=self.latch.timeouts,
                commands_ignored_inactive=self.commands_ignored_inactive,
            )
            if self.latch.state == NO_COMMAND:
                self.health.set("command", STALE, "no external command yet")
            elif self.latch.state == TIMED_OUT:
                self.health.set(
                    "command",
                    ERROR,
                    f"no command for command_timeout_s {self.latch.timeout_s:g} s: not "
                    "publishing (the allocator holds, then ramps to safe)",
                )
            else:
                self.health.clear("command")
        self.rejections.report(self.health)

    def _rebuild(self, _changed) -> None:
        if self.external:
            self.latch.configure(self._fallback_values(), self.params["command_timeout_s"])
        else:
            self.generator = SetpointGenerator(self.params["mode"], self.params.values)

    def lifecycle_changed(self, active: bool) -> None:
        """Every activation starts without a command: none from before it is republished."""
        if not self.external:
            return
        self.latch.clear()
        self.reported_timeouts = self.latch.timeouts
        self._refresh_health()
        self.diagnostics.publish_if_changed()

    def _command_callback(self, topic, read):
        def on_command(message) -> None:
            if not self.active:  # inactive: not ours to latch (the activation starts empty)
                if self.commands_ignored_inactive == 0:
                    self.get_logger().info(
                        f"ignoring commands on {topic.name} while not active (counted: "
                        "commands_ignored_inactive)"
                    )
                self.commands_ignored_inactive += 1
                return
            now_ns = self.get_clock().now().nanoseconds
            was = self.latch.state
            try:
                points = read(message, now_ns)
                self.latch.command(now_ns, points)
            except CommandRejected as error:  # counted and reported; the last good one stays
                self.rejections.reject(topic.name, str(error))
                return
            self.commands_accepted[topic.name] += 1
            if was != ACTIVE:
                if was == TIMED_OUT:
                    self.get_logger().info(f"commands back on {topic.name}: publishing again")
                self._refresh_health()
                self.diagnostics.publish_if_changed()

        return on_command

    def _on_sample(self, data: bytes) -> None:
        sample = self.joint_states.parse(data)
        if sample is None:  # another joint's (ignored, counted) or unreadable (rejected)
            return
        stamp_ns = sample[0]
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
        now_ns = self.get_clock().now().nanoseconds
        if now_ns <= self.last_stamp_ns:  # sim time standing still: nothing new to say
            return
        self.publish_at(now_ns)

    def _setpoint_at(self, stamp_ns: int):
        """Return the setpoint for ``stamp_ns``, or None when there is none to publish."""
        if self.generator is not None:
            if self.origin_ns is None:
                self.origin_ns = stamp_ns
            return self.generator.at((stamp_ns - self.origin_ns) * 1e-9)
        # The dead-man against the node's clock, which commands are stamped with on arrival, in
        # either input_sync (exact: joint_states stamps may be another epoch's); the path sampled
        # at the stamp the setpoint is for.
        now_ns = self.get_clock().now().nanoseconds if self.exact else stamp_ns
        setpoint = self.latch.at(now_ns, stamp_ns)
        if setpoint is None and self.latch.timeouts > self.reported_timeouts:
            # Once per trip: the allocator's supervision takes over from here.
            self.reported_timeouts = self.latch.timeouts
            self.get_logger().error(
                f"no command for command_timeout_s {self.latch.timeout_s:g} s: setpoints "
                "stopped; the allocator holds the last one, then ramps to its safe setpoint"
            )
            self._refresh_health()
            self.diagnostics.publish_if_changed()
        return setpoint

    def publish_at(self, stamp_ns: int) -> None:
        if not self.active:  # not active: no setpoints (the allocator holds, then ramps to safe)
            return
        setpoint = self._setpoint_at(stamp_ns)
        if setpoint is None:
            return
        self.last_stamp_ns = max(self.last_stamp_ns, stamp_ns)
        if isinstance(setpoint, Excitation):
            for publisher, control_input, frequency in zip(
                self.setpoint_publishers, setpoint.control_inputs, setpoint.frequencies_hz
            ):
                publisher.publish(self.layout.serialize(stamp_ns, (control_input, frequency)))
            self.published += 1
            return
        self.setpoint_publishers[0].publish(
            self.layout.serialize(stamp_ns, setpoint_values(setpoint))
        )
        self.published += 1


def main(args=None) -> NoReturn:
    exit_process(run_node(ReferenceGenerator, args))


if __name__ == "__main__":
    main()
