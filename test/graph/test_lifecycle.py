"""Managed nodes on a real, recorded lockstep graph: what each transition leaves the valves doing.

The bringup starts every node unconfigured and brings it up through its lifecycle services. The
test then deactivates and activates the simulator (the valve driver's place) and one smc through
lifecycle_msgs/srv/ChangeState, as ``ros2 lifecycle set`` would, synchronised on the simulator's
/clock and on the services' replies, and judges from the bag: plant/true_state (each valve's open
fraction over the last control period, the true pressures) and plant/status (per-muscle safe
flags).
"""

import json
import re

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.analysis.run_metrics import run_signals
from pam_joint_control.graph.bringup import Bringup, GraphSpec
from pam_joint_control.graph.lifecycle_manager import LifecycleManager

DURATION_S = 7.0
MS = 1_000_000
INACTIVE_S = 0.3  # simulated time a node stays inactive


@pytest.fixture
def graph(tmp_path):
    started = []

    def start(safe_valve_state: str) -> Bringup:
        bringup = Bringup(
            GraphSpec(
                duration_s=DURATION_S,
                record=tmp_path / "bag",
                log_dir=tmp_path / "logs",
                overrides={
                    "plant_simulator": {
                        "safe_valve_state": safe_valve_state,
                        "summary_path": str(tmp_path / "summary.json"),
                    }
                },
            )
        )
        started.append(bringup)
        bringup.start()
        return bringup

    yield start
    for bringup in started:
        bringup.stop()


class SimulatedTime:
    """The simulator's /clock, seen from the test's own lifecycle client."""

    def __init__(self, manager: LifecycleManager):
        self.manager = manager
        self.now_ns = -1
        self.subscription = manager.node.create_subscription(
            Clock,
            "/clock",
            self._on_clock,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
        )

    def _on_clock(self, message) -> None:
        self.now_ns = max(self.now_ns, message.clock.sec * 10**9 + message.clock.nanosec)

    def fresh(self) -> int:
        """Take every /clock tick already delivered, then return the newest.

        The executor runs one callback per spin: after a service's reply, ticks can still sit in
        the queue, and the view would be stale by as many.
        """
        while (taken := self.subscription.handle.take_message(Clock, False)) is not None:
            self._on_clock(taken[0])
        return self.now_ns

    def wait_until(self, time_ns: int) -> int:
        self.manager.spin_until(
            lambda: self.now_ns >= time_ns, 120.0, f"/clock at {time_ns * 1e-9:.3f} s"
        )
        return self.now_ns


def simulator_time_of(log: str, what: str) -> list:
    """Return the plant times [ns] the simulator logged for its transitions to ``what``."""
    return [int(t) for t in re.findall(rf"\]: {what} at t=(\d+) ns", log)]


def in_window(series, start_ns: int, end_ns: int) -> np.ndarray:
    return (series.stamp_ns >= start_ns) & (series.stamp_ns < end_ns)


@pytest.mark.parametrize("safe_valve_state", ["vent", "hold"])
def test_transitions_put_the_valves_safe_and_back_under_control(graph, tmp_path, safe_valve_state):
    # Made first, so that it sees /clock from the simulator's first steps on.
    manager = LifecycleManager("lifecycle_test")
    clock = SimulatedTime(manager)
    try:
        bringup = graph(safe_valve_state)
        # The bringup left every managed node active.
        states = manager.states(
            ["/reference_generator", "/allocator", "/smc_1", "/smc_2", "/plant_simulator"]
        )
        assert set(states.values()) == {"active"}, states
        clock.wait_until(1000 * MS)
        deactivate_request_ns = clock.fresh()
        manager.change_state(["/plant_simulator"], "deactivate")
        deactivated_ns = clock.fresh()
        clock.wait_until(deactivated_ns + int(INACTIVE_S * 1e9))
        manager.change_state(["/plant_simulator"], "activate")
        active_again_ns = clock.now_ns
        # The smc phase, once control has settled again.
        clock.wait_until(active_again_ns + 700 * MS)
        before_smc_ns = clock.fresh()
        manager.change_state(["/smc_2"], "deactivate")
        smc_deactivated_ns = clock.fresh()  # a lower bound of the time at the reply: 10 ms ticks
        assert manager.states(["/smc_2", "/smc_1"]) == {"/smc_2": "inactive", "/smc_1": "active"}
        clock.wait_until(smc_deactivated_ns + int(INACTIVE_S * 1e9))
        smc_activate_request_ns = clock.now_ns
        manager.change_state(["/smc_2"], "activate")
        assert clock.now_ns < (DURATION_S - 1.5) * 1e9, "the run ended too soon for the phases"
    finally:
        manager.close()
    simulator = [p for p in bringup.processes if p.name == "plant_simulator"][-1]
    assert simulator.process.wait(timeout=300) == 0, bringup.tail(simulator)
    codes = bringup.stop()
    assert all(code == 0 for code in codes.values()), codes
    bag = read_bag(tmp_path / "bag")
    log = simulator.log_path.read_text(errors="replace")
    truth = bag.series("plant/true_state")
    status = bag.series("plant/status")
    exhaust_safe = 1.0 if safe_valve_state == "vent" else 0.0

    # -- the simulator inactive: every valve safe within one control period ----------------------
    (t_off,) = simulator_time_of(log, "inactive")
    t_on = simulator_time_of(log, "active")[-1]  # the first one is the bringup's activation at 0
    # Served at once (the HotLoop waits on the change_state service beside its subscriptions), not
    # at the executor's next spin (up to 100 ms later): t_off lies between the plant's time at the
    # request, which the /clock the test saw before it does not exceed, and its time at the reply,
    # which the /clock the test saw after it (every tick delivered taken) trails by less than one
    # tick (10 ms) plus the few steps the plant makes while a tick is on its way (ticks and reply
    # go the same loopback way).
    assert deactivate_request_ns <= t_off <= deactivated_ns + 15 * MS, (
        deactivate_request_ns,
        t_off,
        deactivated_ns,
    )
    assert t_on - t_off >= INACTIVE_S * 1e9 - 10 * MS
    # Commanded at t_off: the period ending at t_off + 1 ms holds the valves' own delays (an inlet
    # closes 0.2 ms later); from the next on each is exactly in its safe state.
    first = truth.stamp_ns == t_off + MS
    assert first.sum() == 1
    for i in (1, 2):
        assert truth.column(f"inlet_{i}_open")[first][0] <= 0.25
    safe = in_window(truth, t_off + 2 * MS, t_on + MS)
    assert safe.sum() >= INACTIVE_S * 1000 - 10
    for i in (1, 2):
        assert (truth.column(f"inlet_{i}_open")[safe] == 0.0).all()
        assert (truth.column(f"exhaust_{i}_open")[safe] == exhaust_safe).all()
        pressure = truth.column(f"pressure_{i}_pa")[safe]
        if safe_valve_state == "vent":
            assert (np.diff(pressure) <= 0.0).all() and pressure[-1] < 0.5 * pressure[0], i
        else:  # the ideal plant: both valves closed, the air mass and so the pressure stay put
            assert np.ptp(pressure) < 1.0, (i, np.ptp(pressure))
    flags = in_window(status, t_off + MS, t_on)
    assert flags.sum() >= 2
    assert (status.column("muscle_1_safe")[flags] == 1.0).all()
    assert (status.column("muscle_2_safe")[flags] == 1.0).all()
    # Commands ignored, each counted: every duty the (active) controllers sent meanwhile, as the
    # recorder saw them (one per stamp and muscle). Not all: a controller lagging the simulator by
    # a few steps sends duties stamped before the activation after it, and those are applied.
    summary = json.loads((tmp_path / "summary.json").read_text())
    sent = 0
    for i in (1, 2):
        duties = bag.series(f"muscle_{i}/valve_duty")
        sent += np.unique(duties.stamp_ns[in_window(duties, t_off, t_on + MS)]).size
    assert sent >= INACTIVE_S * 1000
    assert sent - 20 <= summary["ignored_duty_commands"] <= sent, (sent, summary)
    # Activated again: control resumes. Each muscle's valves leave the safe state within 50 ms
    # (the controllers refill or trim at once) and both are under command again. (The joint,
    # limp or held meanwhile, takes longer than this run's next phase to track as before: the
    # run's last second is checked below.)
    resumed = in_window(truth, t_on + MS, t_on + 50 * MS)
    for i in (1, 2):
        assert (truth.column(f"inlet_{i}_open")[resumed] > 0.0).any() or (
            truth.column(f"exhaust_{i}_open")[resumed] != exhaust_safe
        ).any(), i
    back = in_window(status, t_on + 50 * MS, before_smc_ns)
    assert back.sum() >= 2
    assert (status.column("muscle_1_safe")[back] == 0.0).all()
    assert (status.column("muscle_2_safe")[back] == 0.0).all()

    # -- smc_2 inactive: no duties from it, its muscle safe, muscle 1 carries on ----------------
    duties_2 = np.unique(bag.series("muscle_2/valve_duty").stamp_ns)
    # Its last duty before the activation came about the deactivation (the /clock the test sees
    # ticks every 10 ms), none in the INACTIVE_S after it; then every step from its first duty
    # after the activation on. That one can be stamped a little before the request: not waited
    # for, the smc may trail the simulator by a few steps, and it is activated at once (prompt
    # service), so it commands the samples it is given from then on.
    (gap,) = np.flatnonzero(np.diff(duties_2) > MS)
    last_2, back_2 = duties_2[gap], duties_2[gap + 1]
    assert before_smc_ns - 20 * MS <= last_2 <= smc_deactivated_ns + 10 * MS, last_2
    assert back_2 - last_2 >= INACTIVE_S * 1e9 - 20 * MS
    assert back_2 >= smc_activate_request_ns - 50 * MS, (back_2, smc_activate_request_ns)
    # Deactivated, smc_2 withdrew its last duty: one safe duty (its safe_valve_state, hold by
    # default) at its last step's stamp, after that step's own duty.
    all_duties_2 = bag.series("muscle_2/valve_duty")
    at_last = all_duties_2.stamp_ns == last_2
    assert at_last.sum() == 2, at_last.sum()
    assert all_duties_2.column("inlet_duty")[at_last][-1] == 0.0
    assert all_duties_2.column("exhaust_duty")[at_last][-1] == 0.0
    # Lockstep: the step after its last duty waits 2 x lockstep_timeout_s (wall) for it, then the
    # simulator puts muscle 2 safe and goes on; the command reaches the valves at the next PWM
    # period start (2.5 ms), the valves' delays within the period after.
    assert "muscle 2: no duties for t=" in log
    safe_2 = in_window(truth, last_2 + 6 * MS, back_2)
    assert safe_2.sum() >= INACTIVE_S * 1000 - 20
    assert (truth.column("inlet_2_open")[safe_2] == 0.0).all()
    assert (truth.column("exhaust_2_open")[safe_2] == exhaust_safe).all()
    flags_2 = in_window(status, last_2 + 2 * MS, back_2)
    assert (status.column("muscle_2_safe")[flags_2] == 1.0).all() and flags_2.sum() >= 2
    # Muscle 1 commanded every step of the whole run, through both phases.
    duties_1 = np.unique(bag.series("muscle_1/valve_duty").stamp_ns)
    missing = np.setdiff1d(np.arange(0, int(DURATION_S * 1e9) + 1, MS), duties_1)
    assert missing.size == 0, missing[:5]
    assert (status.column("muscle_1_safe")[in_window(status, t_on + 50 * MS, 10**12)] == 0).all()
    # Activated: smc_2 rejoins, commanding every step to the end, its muscle no longer safe.
    rejoined = duties_2[duties_2 >= back_2]
    expected = np.arange(back_2, int(DURATION_S * 1e9) + 1, MS)
    assert np.setdiff1d(expected, rejoined).size == 0
    assert status.column("muscle_2_safe")[-1] == 0.0
    run = run_signals(bag)
    tail = run.time_s > DURATION_S - 1.0
    torque_error = run.signals["true_torque_nm"][tail] - run.signals["torque_ref"][tail]
    assert np.sqrt(np.mean(torque_error**2)) < 0.1
