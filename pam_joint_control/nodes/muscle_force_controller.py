"""smc: the sliding-mode force controller of one muscle, publishing its two valves' duty cycles.

Which muscle is the read-only parameter ``muscle_index`` (1 or 2); run one
process per muscle, e.g. ``ros2 run pam_joint smc --ros-args -r __node:=smc_2
-p muscle_index:=2``. One step per target; the target and the muscle's
sensors (pressure and force, one message) must carry the same stamp with
``input_sync`` exact (lockstep; the bringup sets it), and with latest (the
default: real time, or a sim-time stack driven by other nodes) a step waits
for its target's sample at most until the next target (core/input_sync.py);
use_sim_time only picks the clock. ``control_law`` pid runs
the PID baseline in its place; open_loop steps on ``muscle_<i>/excitation``
instead of the target and applies its u through the same duty map
(identification).
"""

from __future__ import annotations

import math
import time
from typing import NoReturn

from pam_joint_control.core.health import ERROR, STALE, WARN, Health
from pam_joint_control.core.input_sync import NEW, OUT_OF_ORDER, REPEAT, StampedInputs
from pam_joint_control.core.setpoints import MuscleTarget
from pam_joint_control.core.supervision import Watchdog, safe_duties
from pam_joint_control.ros.declared_parameters import DeclaredParameters
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.input_checks import RejectionLog
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import exit_process, run_node
from pam_joint_control.schema.node_parameters import SMC, force_loop_from, joint_name_of
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import muscle_topics

# A hardware driver may stamp the pressure sensors and the encoder a little apart: within half of
# the paper's 1 ms control period they count as one sample.
SAME_SAMPLE_TOLERANCE_NS = 500_000


class MuscleForceController(ManagedNode):
    def __init__(self, cli_args=None):
        super().__init__("smc", cli_args=cli_args)
        self.params = DeclaredParameters(self, SMC, on_change=self._configure)
        self.loop = None
        self._configure(())
        # Load the compiled kernels (slow) now, not at the first control step.
        spare = force_loop_from(self.params.values)
        spare.update(0.0, MuscleTarget(0.0, 0.0, 0.0, 0.2), 0.0, 0.0)
        spare.open_loop(0.0, 0.0)
        self.rejections = RejectionLog(self.get_logger())
        self.steps = 0
        self.saturated_steps = 0
        self.previous_stamp_ns = None
        self.topics = muscle_topics(self.params["muscle_index"])
        # Pairing by stamp is asked for, not implied by use_sim_time (see the allocator).
        exact = self.params["input_sync"] == "exact"
        self.open_loop = self.params["control_law"] == "open_loop"
        command_input = "excitation" if self.open_loop else "target"
        # The target comes from the same sample as the sensors (one allocator hop later): on the
        # wall clock a step waits for that sample's sensors if the target overtook them. The
        # excitation has its own clock.
        self.inputs = StampedInputs(
            (command_input, "sensors"),
            trigger=command_input,
            exact=exact,
            same_instant=() if self.open_loop else ("sensors",),
            same_instant_tolerance_ns=SAME_SAMPLE_TOLERANCE_NS,
        )
        self.duty_publisher = create_publisher(self, self.topics["valve_duty"])
        self.state_publisher = (
            create_publisher(self, self.topics["controller_state"])
            if self.params["publish_controller_state"]
            else None
        )
        self.cached_duty = None
        self.hot = HotLoop(self)
        if self.open_loop:
            self.hot.subscribe(self.topics["excitation"], self._on_excitation, raw=True)
        else:
            self.hot.subscribe(self.topics["target"], self._on_target, raw=True)
        self.hot.subscribe(self.topics["sensors"], self._on_sensors, raw=True)
        self.sensor_watchdog = Watchdog(self.params["sensor_timeout_s"])
        self.health = Health()
        self.saturated_at_last_report = 0
        self.steps_at_last_report = 0
        # hardware_id: the joint of this namespace (the smc reads no JointState, so it has no
        # joint_name of its own).
        self.diagnostics = DiagnosticsReporter(
            self,
            self.hot,
            self.health,
            self._refresh_health,
            hardware_id=joint_name_of(self.params.values, self.get_namespace()),
        )
        self.hot.every(0.01, self._watch_sensors)

    def _configure(self, changed) -> None:
        """(Re)build the force loop from the parameters, keeping the integral (bumpless)."""
        values = self.params.values
        if "sensor_timeout_s" in changed:
            self.sensor_watchdog.timeout_s = values["sensor_timeout_s"]
        integral = self.loop.law.integral_pa if self.loop is not None else 0.0
        self.loop = force_loop_from(values)
        self.loop.law.integral_pa = integral

    def _on_target(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.topics["target"], data)
        if unpacked is not None:
            stamp_ns, (force, pressure, pressure_rate, length, _projected) = unpacked
            self._offer("target", stamp_ns, MuscleTarget(force, pressure, pressure_rate, length))

    def _on_excitation(self, data: bytes) -> None:
        unpacked = self.rejections.decode(self.topics["excitation"], data)
        if unpacked is not None:
            stamp_ns, (control_input, _frequency) = unpacked
            self._offer("excitation", stamp_ns, control_input)

    def _on_sensors(self, data: bytes) -> None:
        topic = self.topics["sensors"].name
        unpacked = self.rejections.decode(self.topics["sensors"], data)
        if unpacked is None:
            return
        stamp_ns, (pressure, force) = unpacked
        supply = self.params["supply_pressure_pa"]
        if not math.isfinite(pressure) or not (-0.5 * supply <= pressure <= 2.0 * supply):
            self.rejections.reject(topic, "pressure not finite or far outside [0, supply]")
            return
        if self.sensor_watchdog.feed(time.monotonic()):
            self.get_logger().info("sensor data back: control resumed")
            self.health.clear("sensor_watchdog")
            self.diagnostics.publish_if_changed()
        self._offer("sensors", stamp_ns, (pressure, force))

    def _offer(self, name: str, stamp_ns: int, value) -> None:
        if self.rejections.from_the_future_of(name, stamp_ns, self.get_clock()):
            return
        result = self.inputs.offer(name, stamp_ns, value)
        if result.verdict == NEW:
            self._step(result.stamp_ns, result.values)
        elif result.verdict == REPEAT and self.cached_duty is not None and self.active:
            self.duty_publisher.publish(self.cached_duty)
        elif result.verdict == OUT_OF_ORDER:
            self.rejections.reject(name, "stamp older than the last one")

    def _step(self, stamp_ns: int, values: dict) -> None:
        if not self.active:  # not active: no duties, the driver's watchdog makes the muscle safe
            return
        if self.sensor_watchdog.tripped and not self.inputs.exact:
            # Pressure readings stopped (another input may still arrive): no step on stale data;
            # the integral stays frozen until fresh pressure readings return. In lockstep a step
            # only runs on the sensors of its own stamp, never stale: there the watchdog trips when
            # the simulator waits for this very step (a slow allocator), and refusing it would lose
            # the step.
            self._publish_safe()
            return
        dt_s = (
            0.0 if self.previous_stamp_ns is None else (stamp_ns - self.previous_stamp_ns) * 1e-9
        )
        self.previous_stamp_ns = stamp_ns
        pressure, force = values["sensors"]
        if self.open_loop:
            command = self.loop.open_loop(values["excitation"], pressure)
        else:
            command = self.loop.update(dt_s, values["target"], pressure, force)
        duty = self.topics["valve_duty"].layout.serialize(
            stamp_ns, (command.inlet_duty, command.exhaust_duty)
        )
        self.duty_publisher.publish(duty)
        self.cached_duty = duty
        law = command.law
        if (
            self.state_publisher is not None and self.state_publisher.subscription_count()
        ):  # analysis only
            self.state_publisher.publish(
                self.topics["controller_state"].layout.serialize(
                    stamp_ns,
                    (
                        law.control_input,
                        law.equivalent_input,
                        law.switching_input,
                        law.surface_pa,
                        self.loop.law.integral_pa,
                    ),
                )
            )
        self.steps += 1
        self.saturated_steps += law.saturated

    def _publish_safe(self, leaving: bool = False) -> None:
        """Command this muscle's valves to safe_valve_state, at the last step's stamp.

        Only while active, or ``leaving`` it (the one safe duty on the way out). Stamped with the
        last step's stamp, not a new one: it answers no new sample, so in lockstep it closes no
        step; the driver applies a no-inlet command at the stamp it holds (plant_simulator
        _on_duty). Never stepped: nothing of this controller stands on the valves, nothing to
        withdraw (and a stamp of its own would close a lockstep step it never computed).
        """
        if not (self.active or leaving) or self.previous_stamp_ns is None:
            return
        self.duty_publisher.publish(
            self.topics["valve_duty"].layout.serialize(
                self.previous_stamp_ns, safe_duties(self.params["safe_valve_state"])
            )
        )

    def lifecycle_changed(self, active: bool) -> None:
        """Leaving active: one safe duty; activated: start afresh.

        A deactivated (or shut down) controller must not leave its last duty on the valves until
        the driver's watchdog fires (an inlet at 1.0 keeps filling meanwhile). Activated again, it
        must not resume from the state it left: no previous stamp (the first step's dt is 0), a new
        force loop (no integral wound up before, no held duty).
        """
        if not active:
            self._publish_safe(leaving=True)
            return
        self.previous_stamp_ns = None
        self.cached_duty = None
        self.loop = force_loop_from(self.params.values)

    def _watch_sensors(self) -> None:
        """Wall clock: no pressure reading for sensor_timeout_s puts the valves in the safe state.

        Exact pairing (lockstep): the trip is reported, and nothing is commanded. There, no sample
        comes while any node of the graph is slow (the simulator waits for every step's duties),
        so a safe duty at the held step would change the run by how loaded the machine is. The
        simulator is the one that declares a muscle silent (lockstep_timeout_s) and makes its
        valves safe, as a valve driver would. So exact is for a simulator that waits for the
        duties: beside a driver that steps on regardless (a foreign sim-time simulator), use
        latest, where this watchdog commands the safe state.
        """
        if self.sensor_watchdog.check(time.monotonic()):
            if self.inputs.exact:
                self.get_logger().warning(
                    f"no sensor data for {self.sensor_watchdog.timeout_s} s: waiting for the "
                    "simulator (lockstep)"
                )
                self.health.set("sensor_watchdog", ERROR, "sensor watchdog tripped: waiting")
            else:
                state = self.params["safe_valve_state"]
                self._publish_safe()
                self.get_logger().error(
                    f"no sensor data for {self.sensor_watchdog.timeout_s} s: valves to {state}"
                )
                self.health.set(
                    "sensor_watchdog", ERROR, f"sensor watchdog tripped: valves {state}"
                )
            self.diagnostics.publish_if_changed()

    def _refresh_health(self) -> None:
        h = self.health
        h.counters.update(
            steps=self.steps,
            saturated_steps=self.saturated_steps,
            watchdog_trips=self.sensor_watchdog.trips,
            integral_pa=round(self.loop.law.integral_pa, 3),
            waits_for_own_sensors=self.inputs.same_instant_waits,
            ran_without_own_sensors=self.inputs.same_instant_given_up,
        )
        self.rejections.report(h)
        steps = self.steps - self.steps_at_last_report
        saturated = self.saturated_steps - self.saturated_at_last_report
        self.steps_at_last_report, self.saturated_at_last_report = self.steps, self.saturated_steps
        if saturated:
            h.set("saturated", WARN, f"control input saturated in {saturated} of {steps} steps")
        else:
            h.clear("saturated")
        if self.sensor_watchdog.last_fed_s is None:
            h.set("no_data", STALE, "no sensor data yet")
        else:
            h.clear("no_data")

    def shutdown(self) -> None:
        # Leave the valves safe (a lifecycle shutdown has done so already, and left it inactive).
        self._publish_safe()
        self.get_logger().info(
            f"smc muscle {self.params['muscle_index']}: {self.steps} steps, "
            f"{self.saturated_steps} saturated, {self.rejections.total} messages rejected"
        )


def main(args=None) -> NoReturn:
    exit_process(run_node(MuscleForceController, args))


if __name__ == "__main__":
    main()
