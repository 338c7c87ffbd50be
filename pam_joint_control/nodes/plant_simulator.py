"""plant_simulator: valves, muscles, joint, encoder, sensors; the node a hardware driver replaces.

It consumes what a valve driver would (per-muscle inlet/exhaust duty) and
publishes what real sensors would (encoder JointState; each muscle's pressure
and load cell force, sampled together), plus its true state and counters on topics of their own.

clock_mode lockstep: it owns /clock (a tick every clock_period_s of simulated
time) and advances one control period only when both muscles' duties for the
current step have arrived. A step whose
duties do not come within lockstep_timeout_s is re-sent once (a lost
message), then counted as a timeout; the silent muscle's valves go to the safe
state and lockstep goes on without it until its controller sends again.
clock_mode realtime: a wall-clock timer steps the plant with the latest duties.
"""

from __future__ import annotations

import json
import time
from typing import NoReturn

from pam_joint_control.core.health import ERROR, WARN, Health
from pam_joint_control.core.supervision import safe_duties
from pam_joint_control.ros.command_source import CommandSourceGuard
from pam_joint_control.ros.declared_parameters import DeclaredParameters
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.input_checks import RejectionLog
from pam_joint_control.ros.managed_node import ManagedNode
from pam_joint_control.ros.node_runtime import exit_process, run_node
from pam_joint_control.schema.node_parameters import joint_name_of
from pam_joint_msgs_py.cdr import JointStateCodec, serialize_clock
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import (
    CLOCK,
    JOINT_STATES,
    MUSCLE_SENSORS_LAYOUT,
    PLANT_STATUS,
    TRUE_STATE,
    LayoutError,
    muscle_topics,
)
from pam_joint_sim.command_timing import CommandTiming, periods_elapsed
from pam_joint_sim.plant import BOTH_VALVES_OPEN, DUTY_REASONS, JointPlant, check_valve_duties
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR, plant_parameters_from

_STATUS_PERIOD_NS = 100_000_000  # counters every 0.1 s of simulated time
_STARTUP_RESEND_S = 0.2


class PlantSimulator(ManagedNode):
    def __init__(self, cli_args=None):
        super().__init__("plant_simulator", cli_args=cli_args)
        self.params = DeclaredParameters(self, PLANT_SIMULATOR)
        self.command_timeout_ns = int(round(self.params["command_timeout_s"] * 1e9))
        self.plant = JointPlant(plant_parameters_from(self.params.values))
        # Load the compiled kernels (up to a second) now, on a spare plant, not at the first step.
        spare = JointPlant(self.plant.params)
        spare.set_duties(0, 0.0, 0.0)
        spare.step()
        spare.read_sensors()
        spare.true_state()
        self.lockstep = self.params["clock_mode"] == "lockstep"
        self.rejections = RejectionLog(self.get_logger())
        self.lockstep_timeouts = 0
        self.rejected_duty_commands = 0
        self.ignored_duty_commands = 0  # valid ones that came while not active
        self.both_open_commands = 0
        self.steps = 0
        self.geometry = self.plant.geometry
        self.muscle_topics = [muscle_topics(i) for i in (1, 2)]
        self.latest_duty_stamp_ns = [-1, -1]
        self.clock_publisher = create_publisher(self, CLOCK) if self.lockstep else None
        self.clock_period_ns = int(round(self.params["clock_period_s"] * 1e9))
        self.joint_publisher = create_publisher(self, JOINT_STATES)
        self.sensor_publishers = [create_publisher(self, t["sensors"]) for t in self.muscle_topics]
        self.truth_publisher = create_publisher(self, TRUE_STATE)
        self.status_publisher = create_publisher(self, PLANT_STATUS)
        self.hot = HotLoop(self)
        # With the middleware's receipt time: in real time this loop takes duties at its ticks
        # only (run_in_real_time), and a duty's latency is from its sample to its receipt.
        self.duty_subscriptions = [
            self.hot.subscribe(
                t["valve_duty"],
                lambda data, info, index=i: self._on_duty(index, data, info),
                raw=True,
                with_info=True,
            )
            for i, t in enumerate(self.muscle_topics)
        ]
        sources = [name.strip() for name in self.params["command_sources"].split(",")]
        self.command_sources = [
            CommandSourceGuard(self, subscription, sources[i] if i < len(sources) else "")
            for i, subscription in enumerate(self.duty_subscriptions)
        ]
        # joint_name '' : the namespace's last part, so joints side by side on one shared
        # /joint_states (bringup --shared-joint-states) are told apart by name.
        self.joint_name = joint_name_of(self.params.values, self.get_namespace())
        self.joint_state_codec = JointStateCodec("", self.joint_name)
        self.wall_origin_ns = None
        # time.monotonic_ns() at which the first real-time sample is due
        self.realtime_origin_ns = 0
        self.finished = False
        self.stepping_started = None
        self.stepping_ended = None
        self.sent_step = None  # (stamp_ns, [(publisher, bytes)]) of the last step published
        # Composed (graph/composed.py): (publisher, readers it must have matched) of the other
        # nodes' outputs that a recorder outside records.
        self.composed_outputs = []
        # real time: sensor-to-duty latency
        self.timing = CommandTiming(self.params["control_period_s"])
        self.commanding = [True, True]  # False: that muscle's valves are in the safe state
        # Lockstep: True while a step waits for that muscle's duties. Apart from commanding: while
        # this node is inactive no muscle is commanding, yet both controllers still pace the steps
        # (a step closed by whichever muscle came first let the plant run ahead of the slower
        # controller, past its input backlog: steps it never commanded). False only once its
        # duties stopped coming (a lockstep timeout), True again from its next duty.
        self.awaited = [True, True]
        self.last_duty_wall = [None, None]
        # the oldest duty a step ran on since the last status [ns]: what a stall did to the loop
        self.oldest_duty_age_ns = 0
        self.command_watchdog_trips = 0
        self.last_timeout_wall = -1e9
        self.health = Health()
        self.diagnostics = DiagnosticsReporter(
            self, self.hot, self.health, self._refresh_health, hardware_id=self.joint_name
        )

    # -- duties in -------------------------------------------------------------------------
    def _on_duty(self, index: int, data: bytes, info: dict | None = None) -> None:
        topic = self.muscle_topics[index]["valve_duty"]
        refusal = self.command_sources[index].refusal()
        if refusal:
            self.rejections.reject(topic.name, refusal)
            self.rejected_duty_commands += 1
            return
        try:
            stamp_ns, (inlet, exhaust) = topic.layout.deserialize(data)
        except LayoutError as error:
            # non-finite duties are not rejected here: check_valve_duties closes the valves
            self.rejections.reject(topic.name, str(error))
            self.rejected_duty_commands += 1
            return
        now_ns = self.plant.time_ns if self.lockstep else self.get_clock().now().nanoseconds
        if self.rejections.from_the_future(topic.name, stamp_ns, now_ns):
            self.rejected_duty_commands += 1
            return
        # Validated first, in every state (once: the plant holds this verdict): garbage is
        # rejected (and counted so) whether or not this node is active, and never closes a
        # lockstep step.
        check = check_valve_duties(inlet, exhaust)
        if check.rejected_reason:
            if self.active:
                # Both valves are closed now; a refused command is no command: it feeds no
                # watchdog and closes no lockstep step, so a controller that sends only garbage
                # goes safe. (Inactive, the valves are safe already and stay so.)
                self.plant.hold_checked_duties(index, check)
            self.rejections.reject(topic.name, check.rejected_reason)
            self.rejected_duty_commands += 1
            self.both_open_commands += check.rejected_reason == DUTY_REASONS[BOTH_VALVES_OPEN]
            return
        latest_ns = self.latest_duty_stamp_ns[index]
        if stamp_ns <= latest_ns:
            # The command that stands is the newest by stamp; this driver has its own watchdog.
            # An older stamp, or an equal one that opens an inlet, is a re-send of a step already
            # applied (identical) and dropped. At an equal stamp a command with the inlet closed
            # is applied: a re-send of it changes nothing, and any other one is the controller
            # withdrawing what it commanded for that step (its sensor watchdog, its deactivation
            # or shutdown: its safe duty, stamped with its last step's stamp since it answers no
            # new sample). A closed inlet cannot fill the muscle, so taking it errs on the safe
            # side; it feeds no watchdog and closes no step (it is no new command).
            if (
                stamp_ns == latest_ns
                and check.inlet == 0.0
                and self.active
                and self.commanding[index]
            ):
                self.plant.hold_checked_duties(index, check)
            return
        if not self.lockstep and now_ns - stamp_ns > self.command_timeout_ns:
            # A new command, but for a sample older than the watchdog's timeout: a backlog this
            # driver finds after a stall of its own (or the controller's). Taken as fresh it would
            # feed the watchdog and hold a second-old command on the valves. (Re-sends and the
            # equal-stamp withdrawals above are not commands: a withdrawal closes the inlet
            # whatever its age.)
            self.rejections.reject(topic.name, "stale: stamped more than command_timeout_s ago")
            self.rejected_duty_commands += 1
            return
        self.awaited[index] = True  # its controller is there: lockstep waits for it again
        if not self.active:
            # Inactive: the valves stay safe. The command still closes its lockstep step (the
            # controllers' replies pace the plant), so the valves' safe state plays out in time.
            self.ignored_duty_commands += 1
            self.latest_duty_stamp_ns[index] = stamp_ns
            return
        self.plant.hold_checked_duties(index, check)
        if not self.lockstep:
            now = time.monotonic()
            received_ns = (info or {}).get("received_timestamp") or 0  # system clock: time_ns
            since_receipt_s = max(time.time_ns() - received_ns, 0) * 1e-9 if received_ns else 0.0
            self.timing.duty_arrived(stamp_ns, index, now - since_receipt_s)
        self.latest_duty_stamp_ns[index] = stamp_ns
        self.last_duty_wall[index] = time.monotonic()
        if not self.commanding[index]:
            self.commanding[index] = True
            self.get_logger().info(
                f"muscle {index + 1}: commands back, valves under control again"
            )
            self.health.clear(f"muscle_{index + 1}_safe")
            self.diagnostics.publish_if_changed()

    def _go_safe(self, index: int, why: str) -> None:
        """Put this muscle's valves in the safe state until its commands return.

        The valve driver's watchdog.
        """
        if not self.commanding[index]:
            return
        state = self.params["safe_valve_state"]
        self.commanding[index] = False
        self.awaited[index] = False
        self.command_watchdog_trips += 1
        self.plant.set_duties(index, *safe_duties(state))
        self.get_logger().error(f"muscle {index + 1}: {why}: valves {state}")
        self.health.set(
            f"muscle_{index + 1}_safe",
            ERROR,
            f"muscle {index + 1} without commands: valves {state}",
        )
        self.diagnostics.publish_if_changed()

    def on_configure(self, state):
        """Command every valve to safe_valve_state: configured, it stays so until it is active.

        The plant does not step before the first activation (its time starts there), so the
        command is held and acts from the first step on, unless a controller's first command
        replaces it first (lockstep: step 0 waits for them). Configured again after a cleanup,
        the node was inactive: its valves are safe already.
        """
        if not self.steps:
            for index in (0, 1):
                self.plant.set_duties(index, *safe_duties(self.params["safe_valve_state"]))
        return super().on_configure(state)

    def lifecycle_changed(self, active: bool) -> None:
        """Inactive: every valve to safe_valve_state now, within this control period.

        Not at the next PWM period start, as a command would (plant.set_valves_now). Each muscle
        is under control again from its first command after the activation.
        """
        if active:
            self.get_logger().info(f"active at t={self.plant.time_ns} ns: commands applied")
            self.health.clear("inactive")
            self.diagnostics.publish_if_changed()
            return
        state = self.params["safe_valve_state"]
        for index in (0, 1):
            self.commanding[index] = False
            self.plant.set_valves_now(index, *safe_duties(state))
        self.get_logger().warning(
            f"inactive at t={self.plant.time_ns} ns: every valve {state}, commands ignored"
        )
        self.health.set("inactive", WARN, f"inactive: every valve {state}, commands ignored")
        self.diagnostics.publish_if_changed()

    # -- sensors out -----------------------------------------------------------------------
    def _publish_step(self, stamp_ns: int) -> None:
        """Sample the sensors once for this stamp and publish them.

        A re-send of the same stamp repeats the bytes. Sampling again would draw new noise and
        shift the noise stream, so a run that needed a re-send (slow discovery at start-up, a lost
        message) would no longer be deterministic.
        """
        if self.sent_step is not None and self.sent_step[0] == stamp_ns:
            for publisher, data in self.sent_step[1]:
                publisher.publish(data)
            return
        outgoing = []
        if (
            self.clock_publisher is not None
            and stamp_ns % self.clock_period_ns < self.plant.step_ns
        ):
            outgoing.append((self.clock_publisher, serialize_clock(stamp_ns)))
        readings = self.plant.read_sensors()
        effort = self.geometry.pulley_radius_m * (readings.forces_n[0] - readings.forces_n[1])
        outgoing.append(
            (
                self.joint_publisher,
                self.joint_state_codec.serialize(
                    stamp_ns, readings.angle_rad, readings.velocity_rad_per_s, effort
                ),
            )
        )
        for i in range(2):
            outgoing.append(
                (
                    self.sensor_publishers[i],
                    MUSCLE_SENSORS_LAYOUT.serialize(
                        stamp_ns, (readings.pressures_pa[i], readings.forces_n[i])
                    ),
                )
            )
        if self.truth_publisher.subscription_count():  # analysis only: nothing built for no reader
            truth = self.plant.true_state()
            outgoing.append(
                (
                    self.truth_publisher,
                    TRUE_STATE.layout.serialize(
                        stamp_ns,
                        (
                            truth.angle_rad,
                            truth.velocity_rad_per_s,
                            *truth.pressures_pa,
                            *truth.forces_n,
                            *truth.lengths_m,
                            truth.torque_nm,
                            truth.stiffness_nm_per_rad,
                            *truth.valve_open_fractions,
                            truth.closed_valve_stiffness_nm_per_rad,
                        ),
                    ),
                )
            )
        for publisher, data in outgoing:
            publisher.publish(data)
        self.sent_step = (stamp_ns, outgoing)

    def _publish_status(self, stamp_ns: int) -> None:
        self.status_publisher.publish(
            PLANT_STATUS.layout.serialize(
                stamp_ns,
                (
                    float(self.steps),
                    float(self.lockstep_timeouts),
                    float(self.rejected_duty_commands),
                    float(self.both_open_commands),
                    float(self.plant.both_open_steps),
                    self.plant.max_pressure_pa,
                    float(self.finished),
                    float(not self.commanding[0]),
                    float(not self.commanding[1]),
                    float(self.command_watchdog_trips),
                    float(self.timing.late_periods),
                    self.oldest_duty_age_ns * 1e-9,
                ),
            )
        )
        self.oldest_duty_age_ns = 0

    def _advance(self, stamp_ns: int) -> None:
        """Step the plant from ``stamp_ns`` on the duties it holds."""
        for guard in self.command_sources:
            guard.watch()
        for i in (0, 1):
            if self.commanding[i] and self.latest_duty_stamp_ns[i] >= 0:
                age_ns = stamp_ns - self.latest_duty_stamp_ns[i]
                if age_ns > self.oldest_duty_age_ns:
                    self.oldest_duty_age_ns = age_ns
        self.plant.step()
        self.steps += 1
        if self.plant.time_ns % _STATUS_PERIOD_NS < self.plant.step_ns:
            self._publish_status(stamp_ns)

    # -- lockstep --------------------------------------------------------------------------
    def _graph_connected(self) -> bool:
        """Whether the graph is there to start (nothing is missing)."""
        return not self._missing_for_start()

    def _missing_for_start(self) -> list:
        """Return what the graph still lacks to start, each as "<topic>: <what>".

        Every duty topic a publisher, every sensor topic its subscribers. The analysis topics
        (true state, status) too, as many as min_analysis_subscribers: a message sent before the
        recorder matched its publisher would be lost. Composed, also the other nodes' recorded
        outputs (``composed_outputs``), as many readers as each needs.
        """
        needed = self.params["min_subscribers"]
        joint_needed = self.params["min_joint_states_subscribers"]
        required = [(self.joint_publisher, needed if joint_needed < 0 else joint_needed)]
        required += [(p, needed) for p in self.sensor_publishers]
        analysis = self.params["min_analysis_subscribers"]
        required += [(p, analysis) for p in (self.truth_publisher, self.status_publisher)]
        required += self.composed_outputs
        missing = [
            f"{s.topic_name}: no publisher" for s in self.duty_subscriptions
            if s.get_publisher_count() == 0
        ]
        for publisher, count in required:
            matched = publisher.get_subscription_count()
            if matched < count:
                missing.append(f"{publisher.topic_name}: {matched} of {count} readers matched")
        return missing

    def _wait_for_duties(self, executor, stop, stamp_ns: int, timeout_s: float) -> bool:
        """Wait until every awaited muscle sent its duties for ``stamp_ns``.

        If no muscle is awaited (both timed out), until any muscle did. Awaited, not commanding:
        while this node is inactive both controllers still pace the plant.
        """
        latest, awaited = self.latest_duty_stamp_ns, self.awaited

        def arrived() -> bool:
            if awaited[0] and awaited[1]:  # the usual case, asked once or twice a step
                return latest[0] >= stamp_ns and latest[1] >= stamp_ns
            waited = [i for i in (0, 1) if awaited[i]] or [0, 1]
            done = [latest[i] >= stamp_ns for i in waited]
            return all(done) if any(awaited) else any(done)

        return self.hot.run(executor, stop, until=arrived, timeout_s=timeout_s)

    def run(self, executor, stop) -> int:
        if not self.lockstep:
            return run_in_real_time([self], executor, stop)
        # Managed: the plant's time starts at the first activation (autostart: at once).
        if not self.hot.run(executor, stop, until=lambda: self.active):
            return 0
        # Start only once the controllers (and a recorder, if asked) are connected.
        if not self.hot.run(
            executor, stop, until=self._graph_connected, timeout_s=self.params["startup_timeout_s"]
        ):
            return self._never_connected(stop)
        self.stepping_started = time.monotonic()
        self.get_logger().info("graph connected: lockstep stepping started")
        # the loop runs in one piece per step: hold its handles throughout
        with self.hot.holding_handles():
            early_exit = self._run_lockstep(executor, stop)
        if early_exit is not None:
            return early_exit
        if stop.requested:
            self._stop_in_safe_state()
        self.finished = True
        self.stepping_ended = time.monotonic()
        self._publish_status(self.plant.time_ns)
        return 0

    def _never_connected(self, stop) -> int:
        """Exit code when the graph did not connect: 2 after startup_timeout_s, 0 when stopped."""
        if stop.requested:
            return 0
        self.get_logger().error(
            "the graph did not connect within startup_timeout_s: "
            + "; ".join(self._missing_for_start())
        )
        return 2

    def _run_lockstep(self, executor, stop) -> int | None:
        """Step until the duration or a stop (None), or return an exit code on an early end.

        An early end is one before the first step closed: 2 if it never did within
        startup_timeout_s, 0 if stopped meanwhile.
        """
        duration_ns = int(round(self.params["duration_s"] * 1e9))
        timeout_s = self.params["lockstep_timeout_s"]
        startup_deadline = time.monotonic() + self.params["startup_timeout_s"]
        while not stop.requested:
            stamp_ns = self.plant.time_ns
            self._publish_step(stamp_ns)
            if duration_ns and stamp_ns >= duration_ns:
                # The last sensors out: stay until their duties come back (the step closes as
                # every other does), so no controller is stopped with them unread and no reader
                # loses them to this process ending while the middleware still delivers.
                self._wait_for_duties(executor, stop, stamp_ns, timeout_s)
                break
            if self.steps == 0:
                # Discovery between the other nodes may still be under way: re-send step 0 until it
                # closes.
                while not self._wait_for_duties(executor, stop, stamp_ns, _STARTUP_RESEND_S):
                    if stop.requested:
                        # asked to stop while the graph was still connecting: a clean stop
                        return 0
                    if time.monotonic() > startup_deadline:
                        self.get_logger().error(
                            "first lockstep step never closed within startup_timeout_s"
                        )
                        return 2
                    self._publish_step(stamp_ns)
                # what a caller waits for to know the loop runs (not only that the graph matched)
                self.get_logger().info("first lockstep step closed")
            elif not self._wait_for_duties(executor, stop, stamp_ns, timeout_s):
                if stop.requested:
                    break
                self._publish_step(stamp_ns)  # one re-send, in case a message was lost
                if (
                    not self._wait_for_duties(executor, stop, stamp_ns, timeout_s)
                    and not stop.requested
                ):
                    self.lockstep_timeouts += 1
                    self.last_timeout_wall = time.monotonic()
                    for i in (0, 1):
                        if self.awaited[i] and self.latest_duty_stamp_ns[i] < stamp_ns:
                            why = (
                                f"no duties for t={stamp_ns * 1e-9:.3f} s within "
                                f"{2 * timeout_s:g} s (lockstep goes on without it)"
                            )
                            if self.commanding[i]:
                                self._go_safe(i, why)
                            else:  # inactive (valves safe already): only no longer waited for
                                self.awaited[i] = False
                                self.get_logger().warning(f"muscle {i + 1}: {why}")
            self._advance(stamp_ns)
        return None

    def _stop_in_safe_state(self) -> None:
        """Leave every valve in the safe state, and run on for safe_stop_s so that readers see it.

        A valve driver that is told to stop must not leave a muscle filling, nor pressurised
        without a controller (safe_valve_state vent, the default) unless told to hold.
        """
        self._command_safe_state()
        self._run_on_safe()

    def _command_safe_state(self) -> None:
        state = self.params["safe_valve_state"]
        for index in (0, 1):
            self.commanding[index] = False
            self.plant.set_duties(index, *safe_duties(state))
        self.get_logger().warning(f"stop requested: every valve {state}")

    def _run_on_safe(self) -> None:
        """Step safe_stop_s with the valves safe, publishing every sample, then the status."""
        origin_ns = 0 if self.lockstep else self.wall_origin_ns or 0
        for _ in range(int(round(self.params["safe_stop_s"] * 1e9 / self.plant.step_ns))):
            self._advance(origin_ns + self.plant.time_ns)
            self._publish_step(origin_ns + self.plant.time_ns)
        self._publish_status(origin_ns + self.plant.time_ns)

    # -- real time -------------------------------------------------------------------------
    def _on_realtime_tick(self) -> None:
        """Keep the plant on the wall clock: step every control period passed, then sample once.

        A late tick catches up with the held duties, as the valves would; the sample is stamped on
        the 1 ms grid.
        """
        now_ns = time.monotonic_ns()
        now = now_ns * 1e-9
        due_steps = periods_elapsed(now_ns, self.realtime_origin_ns, self.plant.step_ns)
        if self.wall_origin_ns is None:
            # Wall time of the grid's origin: the samples' stamps are origin + plant time, on the
            # 1 ms grid.
            self.wall_origin_ns = (
                self.get_clock().now().nanoseconds - due_steps * self.plant.step_ns
            )
            self.last_duty_wall = [now, now]  # arm the command watchdogs
        first_sample = self.sent_step is None
        if not first_sample and due_steps <= self.steps:
            return  # this period's sensors are already out
        timeout_s = self.params["command_timeout_s"]
        for i in (0, 1):
            if self.commanding[i] and now - self.last_duty_wall[i] > timeout_s:
                self._go_safe(i, f"no duty command for {timeout_s:g} s")
        awaited = [i for i in (0, 1) if self.commanding[i]]
        duration_ns = int(round(self.params["duration_s"] * 1e9))
        missed = 0
        while self.steps < due_steps and not (duration_ns and self.plant.time_ns >= duration_ns):
            self._advance(self.wall_origin_ns + self.plant.time_ns)
            missed += 1
        # the periods passed without a sample of their own
        unsampled = missed if first_sample else missed - 1
        if awaited and unsampled > 0:
            self.timing.skipped(unsampled)
        stamp_ns = self.wall_origin_ns + self.plant.time_ns
        self._publish_step(stamp_ns)
        last = bool(duration_ns) and self.plant.time_ns >= duration_ns
        # The last sample closes the run: no period follows it for a duty to act in, so it is not
        # scored (it was, as one period too many, whenever the summary came a period after it).
        # Its latency runs from its instant on the grid, not from when it went out: a duty is in
        # time when it came before the next tick, which applies it (the plants of a driver with
        # several go out one after another, each later in the period).
        grid_s = (self.realtime_origin_ns + self.plant.time_ns) * 1e-9
        self.timing.sensors_sent(stamp_ns, grid_s, () if last else awaited)
        if last:
            self.finished = True
            self.stepping_ended = time.monotonic()
            self._publish_status(stamp_ns)

    def start_real_time(self, origin_ns: int) -> None:
        """Step on the grid whose first sample is due at ``origin_ns`` (time.monotonic_ns())."""
        self.stepping_started = time.monotonic()
        self.realtime_origin_ns = origin_ns

    def _refresh_health(self) -> None:
        h = self.health
        h.counters.update(
            steps=self.steps,
            simulated_s=round(self.plant.time_s, 3),
            lockstep_timeouts=self.lockstep_timeouts,
            command_watchdog_trips=self.command_watchdog_trips,
            rejected_duty_commands=self.rejected_duty_commands,
            ignored_duty_commands=self.ignored_duty_commands,
            max_pressure_kpa=round(self.plant.max_pressure_pa / 1e3, 2),
        )
        self.rejections.report(h)
        if time.monotonic() - self.last_timeout_wall <= 1.0:
            h.set("lockstep_timeout", WARN, "lockstep step timed out in the last second")
        else:
            h.clear("lockstep_timeout")

    def shutdown(self) -> None:
        wall_s = (
            (self.stepping_ended or time.monotonic()) - self.stepping_started
            if self.stepping_started
            else 0.0
        )
        if self.params["summary_path"]:
            summary = {
                "steps": self.steps,
                "simulated_s": self.plant.time_s,
                "stepping_wall_s": wall_s,
                "lockstep_timeouts": self.lockstep_timeouts,
                "rejected_duty_commands": self.rejected_duty_commands,
                "ignored_duty_commands": self.ignored_duty_commands,
                "max_pressure_pa": self.plant.max_pressure_pa,
                "clock_mode": self.params["clock_mode"],
                "final_pressures_pa": [m.pressure_pa for m in self.plant.muscles],
                "final_angle_rad": self.plant.angle_rad,
            }
            if not self.lockstep:
                summary["realtime"] = self.timing.summary(time.monotonic(), wall_s)
            with open(self.params["summary_path"], "w") as handle:
                json.dump(summary, handle, indent=2)
        self.get_logger().info(
            f"plant_simulator: {self.steps} steps ({self.plant.time_s:.3f} s) "
            f"in {wall_s:.2f} s wall, "
            f"{self.lockstep_timeouts} lockstep timeouts, "
            f"{self.rejected_duty_commands} duty commands rejected, "
            f"max pressure {self.plant.max_pressure_pa / 1e3:.1f} kPa"
        )


def run_in_real_time(simulators: list, executor, stop) -> int:
    """Step every simulator's plant on one wall-clock grid, in the first one's loop.

    One valve driver for every joint: one wake-up per control period samples every plant, in
    order, instead of one timer per joint waking the process N times a period. The others' loops
    must have been adopted by the first's (composed.py). Each plant's time starts once every
    simulator is active and every one's graph is connected; returns 2 if that takes longer than
    the first's startup_timeout_s, 0 otherwise.
    """
    loop = simulators[0].hot
    if not loop.run(executor, stop, until=lambda: all(s.active for s in simulators)):
        return 0
    if not loop.run(
        executor,
        stop,
        until=lambda: all(s._graph_connected() for s in simulators),
        timeout_s=simulators[0].params["startup_timeout_s"],
    ):
        return simulators[0]._never_connected(stop)
    periods = {s.params["control_period_s"] for s in simulators}
    if len(periods) != 1:
        raise ValueError(f"one grid, one control_period_s: not {sorted(periods)}")

    def tick_every_plant() -> None:
        for simulator in simulators:
            if not simulator.finished:
                simulator._on_realtime_tick()

    period_s = periods.pop()
    duties = {id(s) for simulator in simulators for s in simulator.duty_subscriptions}
    if all(id(subscription) in duties for subscription in loop.subscriptions):
        # A valve driver acts on its own grid: a duty that came meanwhile is applied at the next
        # tick whenever it is taken, so the loop need not wake for it. Waking for every duty cost
        # the simulator more CPU in the middleware's wait than the plant's step (py-spy: most of
        # its samples in rcl_wait); it sleeps from tick to tick instead and takes them there.
        loop.poll_every(period_s)
    origin_ns = loop.every(period_s, tick_every_plant)
    for simulator in simulators:
        simulator.start_real_time(origin_ns)
    simulators[0].get_logger().info(
        f"graph connected: real-time stepping started ({len(simulators)} plant(s))"
    )
    loop.run(executor, stop, until=lambda: all(s.finished for s in simulators))
    if stop.requested:
        stopping = [simulator for simulator in simulators if not simulator.finished]
        for simulator in stopping:  # every plant's valves safe first, then each runs on
            simulator._command_safe_state()
        for simulator in stopping:
            simulator._run_on_safe()
    return 0


def main(args=None) -> NoReturn:
    exit_process(run_node(PlantSimulator, args))


if __name__ == "__main__":
    main()
