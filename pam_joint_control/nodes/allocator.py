"""allocator: per-muscle force and pressure targets from the setpoint and the measured joint angle.

One step per joint_states sample of its own joint (the encoder sets the pace, as on hardware),
using the setpoint synchronised as the parameter input_sync says: exact (lockstep; the bringup
sets it) the one of the same stamp, waited for as long as the simulator waits for the step (no
wall-clock timeout here: how loaded the machine is must not change a lockstep run); latest (the
default: real time, or a sim-time stack whose /clock and setpoints other nodes own) the newest,
moved to the measurement's time with its own rates. use_sim_time only picks the clock.

Exact: a sample newer than the step that waits for its setpoint means the simulator went on
without that step (it declared the muscles silent after its lockstep_timeout_s). That step, and
every one after it until setpoints come again, runs on the held setpoint (counted:
steps_on_held_setpoint).

Its joint is joint_name ('' : the namespace's last part, 'joint' at the root). On a /joint_states
that several joints share, a message without it is ignored and counted (ignored_joint_states),
never read as this joint's.

In mode impedance the setpoint (equilibrium angle, stiffness, feed-forward torque) becomes a
torque/stiffness setpoint at each step's measured angle, after the supervisor: a lost setpoint is
held as the spring S_d (theta_d - theta) + T_ff, re-evaluated at every measured angle, not as the
torque of its last step; the ramp to safe blends that spring's torque/stiffness at the step's angle
into safe_torque_nm and safe_stiffness_nm_per_rad, as in mode torque_stiffness.
"""

from __future__ import annotations

import math
import time
from typing import NoReturn

from pam_joint_control.core.allocator import joint_setpoint_at, targets_for_setpoint
from pam_joint_control.core.health import ERROR, STALE, WARN, Health
from pam_joint_control.core.input_sync import NEW, OUT_OF_ORDER, REPEAT, StampedInputs
from pam_joint_control.core.setpoints import (
    ImpedanceSetpoint,
    JointSetpoint,
    MuscleForceSetpoint,
)
from pam_joint_control.core.supervision import (
    FRESH,
    HOLDING,
    RECOVERING,
    SetpointSupervisor,
    Watchdog,
)
from pam_joint_control.ros.declared_parameters import DeclaredParameters
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.input_checks import RejectionLog
from pam_joint_control.ros.joint_state_input import JointStateInput
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import exit_process, run_node
from pam_joint_control.schema.node_parameters import ALLOCATOR, geometry_from, joint_name_of
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import (
    IMPEDANCE_SETPOINT,
    JOINT_SETPOINT,
    JOINT_STATES,
    MUSCLE_FORCE_SETPOINT,
    muscle_topics,
)

# Longest gap over which a wall-clock setpoint is carried forward by its rates.
_MAX_EXTRAPOLATION_S = 0.01
# Beyond these a setpoint is not a request to project but garbage: refused (and counted).
_PLAUSIBLE_SETPOINT = 1e4  # |torque| [N m], |stiffness| [N m/rad], |force| [N]
_PLAUSIBLE_SETPOINT_RATE = 1e6  # per second
_PLAUSIBLE_ANGLE_RAD = 10.0  # |equilibrium angle|, as for the measured one


def setpoint_at(setpoint, age_s: float):
    """Return the setpoint moved ``age_s`` seconds forward along its own rates.

    A first-order hold, over at most _MAX_EXTRAPOLATION_S.
    """
    age_s = min(max(age_s, 0.0), _MAX_EXTRAPOLATION_S)
    if age_s == 0.0:
        return setpoint
    if isinstance(setpoint, JointSetpoint):
        return JointSetpoint(
            setpoint.torque_nm + setpoint.torque_rate_nm_per_s * age_s,
            setpoint.torque_rate_nm_per_s,
            setpoint.stiffness_nm_per_rad + setpoint.stiffness_rate_nm_per_rad_s * age_s,
            setpoint.stiffness_rate_nm_per_rad_s,
        )
    if isinstance(setpoint, ImpedanceSetpoint):
        return ImpedanceSetpoint(
            setpoint.angle_rad + setpoint.angle_rate_rad_per_s * age_s,
            setpoint.angle_rate_rad_per_s,
            setpoint.stiffness_nm_per_rad + setpoint.stiffness_rate_nm_per_rad_s * age_s,
            setpoint.stiffness_rate_nm_per_rad_s,
            setpoint.feedforward_torque_nm + setpoint.feedforward_torque_rate_nm_per_s * age_s,
            setpoint.feedforward_torque_rate_nm_per_s,
        )
    return MuscleForceSetpoint(
        tuple(f + r * age_s for f, r in zip(setpoint.forces_n, setpoint.force_rates_n_per_s)),
        setpoint.force_rates_n_per_s,
    )


def _at_angle(joint_angle_rad: float):
    """Return resolve(setpoint): an impedance setpoint's joint setpoint at this angle [rad].

    Any other setpoint is returned as it is.
    """

    def resolve(setpoint):
        if isinstance(setpoint, ImpedanceSetpoint):
            return joint_setpoint_at(setpoint, joint_angle_rad)
        return setpoint

    return resolve


class Allocator(ManagedNode):
    def __init__(self, cli_args=None):
        super().__init__("allocator", cli_args=cli_args)
        self.params = DeclaredParameters(self, ALLOCATOR, on_change=self._configure)
        self.supervisor = None
        self._configure(())
        # Load the compiled kernels (up to a second) now, not at the first step.
        for setpoint in (
            JointSetpoint(0.0, 0.0, 0.0, 0.0),
            MuscleForceSetpoint((0.0, 0.0), (0.0, 0.0)),
        ):
            targets_for_setpoint(setpoint, 0.0, self.supply_pa, self.geometry)
        joint_setpoint_at(ImpedanceSetpoint(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)
        self.rejections = RejectionLog(self.get_logger())
        self.steps = 0
        self.projected_steps = 0
        self.projected_at_last_report = 0
        # Pairing by stamp is asked for, not implied by use_sim_time: a sim-time stack whose /clock
        # and setpoints come from other nodes has no stamps in common to wait for.
        self.exact = self.params["input_sync"] == "exact"
        self.joint_name = joint_name_of(self.params.values, self.get_namespace())
        self.inputs = StampedInputs(
            ("measurement", "setpoint"), trigger="measurement", exact=self.exact
        )
        self.setpoint_live = True  # exact: wait for each step's setpoint while they keep coming
        self.steps_on_held_setpoint = 0
        self.target_publishers = [
            create_publisher(self, muscle_topics(i)["target"]) for i in (1, 2)
        ]
        self.target_layout = muscle_topics(1)["target"].layout
        self.cached_targets = None
        self.hot = HotLoop(self)
        self.joint_states = JointStateInput(self.get_logger(), self.joint_name, self.rejections)
        # The largest |value| of each (value, rate) pair of the setpoint that is not garbage.
        self.plausible_values = (_PLAUSIBLE_SETPOINT, _PLAUSIBLE_SETPOINT)
        self.implausible = "implausible setpoint (|value| > 1e4 or |rate| > 1e6)"
        self.impedance = self.params["mode"] == "impedance"  # read-only: fixed for the run
        if self.params["mode"] == "torque_stiffness":
            self.setpoint_topic = JOINT_SETPOINT
            self.hot.subscribe(JOINT_SETPOINT, self._on_joint_setpoint, raw=True)
        elif self.impedance:
            self.setpoint_topic = IMPEDANCE_SETPOINT
            self.plausible_values = (
                _PLAUSIBLE_ANGLE_RAD,
                _PLAUSIBLE_SETPOINT,
                _PLAUSIBLE_SETPOINT,
            )
            self.implausible = (
                "implausible setpoint (|angle| > 10 rad, |stiffness| or |torque| > 1e4 or "
                "|rate| > 1e6)"
            )
            self.hot.subscribe(IMPEDANCE_SETPOINT, self._on_impedance_setpoint, raw=True)
        else:
            self.setpoint_topic = MUSCLE_FORCE_SETPOINT
            self.hot.subscribe(MUSCLE_FORCE_SETPOINT, self._on_force_setpoint, raw=True)
        # After the setpoint's: a take (HotLoop) reads the subscriptions in order, so after a stall
        # each queued setpoint is in before the samples behind it, and a newer sample never makes
        # a setpoint that is already here look lost (input_sync exact).
        self.hot.subscribe(JOINT_STATES, self._on_joint_states, raw=True)
        self.measurement_watchdog = Watchdog(self.params["measurement_timeout_s"])
        self.health = Health()
        self.diagnostics = DiagnosticsReporter(
            self, self.hot, self.health, self._refresh_health, hardware_id=self.joint_name
        )

    def _safe_setpoint(self):
        values = self.params.values
        if values["mode"] in ("torque_stiffness", "impedance"):  # impedance: the ramp's end
            return JointSetpoint(
                values["safe_torque_nm"], 0.0, values["safe_stiffness_nm_per_rad"], 0.0
            )
        return MuscleForceSetpoint((0.0, 0.0), (0.0, 0.0))

    def _configure(self, _changed) -> None:
        values = self.params.values
        self.geometry = geometry_from(values)
        self.supply_pa = values["supply_pressure_pa"]
        limits = (
            values["setpoint_timeout_s"],
            values["setpoint_hold_s"],
            values["safe_ramp_s"],
            self._safe_setpoint(),
        )
        if self.supervisor is None:
            self.supervisor = SetpointSupervisor(*limits)
        else:  # keep where it was, so a live change does not jump
            self.supervisor.configure(*limits)

    def _on_joint_states(self, data: bytes) -> None:
        sample = self.joint_states.parse(data)
        if sample is None:  # another joint's (ignored) or unreadable (rejected): both counted
            return
        stamp_ns, position, _velocity, _effort = sample
        if not math.isfinite(position) or abs(position) > 10.0:
            self.rejections.reject(
                JOINT_STATES.name, "missing, non-finite or implausible (> 10 rad) position"
            )
            return
        self.measurement_watchdog.feed(time.monotonic())
        if self.exact:
            # A sample from the future is garbage, not the simulator moving on.
            if self.rejections.from_the_future_of("measurement", stamp_ns, self.get_clock()):
                return
            self._go_on_past_a_missed_setpoint(stamp_ns)
        self._offer("measurement", stamp_ns, position)
        if self.exact and not self.setpoint_live and self.inputs.pending() is not None:
            self._step_without_fresh_setpoint()

    def _plausible(self, values) -> bool:
        if all(abs(v) <= limit for v, limit in zip(values[0::2], self.plausible_values)) and all(
            abs(v) <= _PLAUSIBLE_SETPOINT_RATE for v in values[1::2]
        ):
            return True
        self.rejections.reject(self.setpoint_topic.name, self.implausible)
        return False

    def _on_joint_setpoint(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.setpoint_topic, data)
        if unpacked is not None and self._plausible(unpacked[1]):
            stamp_ns, values = unpacked
            self._on_setpoint(stamp_ns, JointSetpoint(*values))

    def _on_impedance_setpoint(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.setpoint_topic, data)
        if unpacked is not None and self._plausible(unpacked[1]):
            stamp_ns, values = unpacked
            self._on_setpoint(stamp_ns, ImpedanceSetpoint(*values))

    def _on_force_setpoint(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.setpoint_topic, data)
        if unpacked is not None and self._plausible(unpacked[1]):
            stamp_ns, (f1, r1, f2, r2) = unpacked
            self._on_setpoint(stamp_ns, MuscleForceSetpoint((f1, f2), (r1, r2)))

    def _on_setpoint(self, stamp_ns: int, setpoint) -> None:
        # Live again only on a setpoint that counts: a stray old or future one must not make the
        # steps wait again (each wait costs a lockstep timeout).
        if self._offer("setpoint", stamp_ns, (stamp_ns, setpoint)) and not self.setpoint_live:
            self.get_logger().info("setpoints back: blending to them")
            self.setpoint_live = True

    def _offer(self, name: str, stamp_ns: int, value) -> bool:
        """Offer an input to the pairing and run what it allows; return whether it was taken.

        Not taken: from the future or older than the last one (both rejected and counted).
        """
        if self.rejections.from_the_future_of(name, stamp_ns, self.get_clock()):
            return False
        result = self.inputs.offer(name, stamp_ns, value)
        if result.verdict == NEW:
            self._step(result.stamp_ns, result.values["measurement"], *result.values["setpoint"])
        elif result.verdict == REPEAT and self.cached_targets is not None and self.active:
            for publisher, message in zip(self.target_publishers, self.cached_targets):
                publisher.publish(message)
        elif result.verdict == OUT_OF_ORDER:
            self.rejections.reject(name, "stamp older than the last one")
            return False
        return True

    def _go_on_past_a_missed_setpoint(self, stamp_ns: int) -> None:
        """Exact pairing: run the waiting steps on the held setpoint if the simulator went on.

        A sample stamped after the step that still waits for its setpoint comes only once the
        simulator gave up on that step's duties (its lockstep timeout, a declared fault): the
        setpoint is lost, not late. Before the first setpoint the simulator re-sends step 0 (same
        stamp) until the graph is connected, so nothing is given up on then.
        """
        pending = self.inputs.pending()
        if pending is None or pending[0] >= stamp_ns or self.inputs.latest["setpoint"] is None:
            return
        if self.setpoint_live:
            self.get_logger().warning(
                "the simulator went on without this step's setpoint: going on with the held one"
            )
            self.setpoint_live = False
        self._step_without_fresh_setpoint()

    def _step_without_fresh_setpoint(self) -> None:
        """Every waiting step, oldest first, on the held setpoint (the supervisor ages it)."""
        held = self.inputs.latest["setpoint"]
        setpoint_stamp_ns, setpoint = (
            held[1] if held is not None else (-(10**18), self._safe_setpoint())
        )
        for stamp_ns, angle in self.inputs.all_pending():
            self.inputs.mark_done(stamp_ns)
            self.steps_on_held_setpoint += self.active  # as steps: only those that ran
            self._step(stamp_ns, angle, setpoint_stamp_ns, setpoint)

    def _step(
        self, stamp_ns: int, joint_angle_rad: float, setpoint_stamp_ns: int, setpoint
    ) -> None:
        if not self.active:  # not active: no targets (the smc then send no duties)
            return
        age_s = (stamp_ns - setpoint_stamp_ns) * 1e-9
        if age_s <= self.params["setpoint_timeout_s"]:
            setpoint = setpoint_at(setpoint, age_s)
        # An impedance setpoint is held as it came and becomes the joint setpoint at this step's
        # angle only here: the supervisor's blends (ramp to the safe joint setpoint, recovery)
        # resolve it at this angle too.
        # (Other modes have nothing to resolve: no function is made for them on this 1 kHz path.)
        resolve = _at_angle(joint_angle_rad) if self.impedance else None
        setpoint = self.supervisor.effective(
            stamp_ns * 1e-9, setpoint, setpoint_stamp_ns * 1e-9, resolve
        )
        if resolve is not None:
            setpoint = resolve(setpoint)
        targets = targets_for_setpoint(setpoint, joint_angle_rad, self.supply_pa, self.geometry)
        projected = targets[2]
        self.projected_steps += projected
        messages = [
            self.target_layout.serialize(
                stamp_ns,
                (t.force_n, t.pressure_pa, t.pressure_rate_pa_per_s, t.length_m, float(projected)),
            )
            for t in targets[:2]
        ]
        for publisher, message in zip(self.target_publishers, messages):
            publisher.publish(message)
        self.cached_targets = messages
        self.steps += 1
        if (
            self.supervisor.state != FRESH
            and self.health.conditions.get("setpoint", (None,))[0] is None
        ):
            self._refresh_health()
            self.diagnostics.publish_if_changed()

    def _refresh_health(self) -> None:
        h = self.health
        h.counters.update(
            steps=self.steps,
            projected_steps=self.projected_steps,
            setpoint_state=self.supervisor.state,
            steps_on_held_setpoint=self.steps_on_held_setpoint,
        )
        self.rejections.report(h)
        self.joint_states.report(h)
        state = self.supervisor.state
        if state == FRESH:
            h.clear("setpoint")
        elif state in (HOLDING, RECOVERING):
            h.set("setpoint", WARN, f"setpoint {state.replace('_', ' ')}")
        else:
            h.set("setpoint", ERROR, "setpoints lost: ramping to the safe setpoint")
        projected = self.projected_steps - self.projected_at_last_report
        self.projected_at_last_report = self.projected_steps
        if projected:
            h.set(
                "projected",
                WARN,
                f"setpoint outside the feasible set: projected in {projected} steps",
            )
        else:
            h.clear("projected")
        if self.measurement_watchdog.check(time.monotonic()) or self.measurement_watchdog.tripped:
            h.set("measurement", STALE, self.joint_states.missing())
        elif self.measurement_watchdog.last_fed_s is None:
            h.set("measurement", STALE, f"{self.joint_states.missing()} yet")
        else:
            h.clear("measurement")

    def shutdown(self) -> None:
        self.get_logger().info(
            f"allocator ({self.joint_name}): {self.steps} steps, {self.projected_steps} "
            f"projected, {self.rejections.total} messages rejected, "
            f"{self.joint_states.ignored} joint_states of other joints ignored, "
            f"{self.steps_on_held_setpoint} steps on a held setpoint"
        )


def main(args=None) -> NoReturn:
    exit_process(run_node(Allocator, args))


if __name__ == "__main__":
    main()
