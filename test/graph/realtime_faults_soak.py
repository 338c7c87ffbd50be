"""Faults against the real-time graph, as a valve driver next to people meets them.

Run by `make test-realtime-faults`, not by `make test` (this file's name keeps it out of the
suite): on two shared cores a busy neighbour breaks their real-time premise. Beside one busy loop
three of its nine cases failed in one run: two joints' graphs were late in every period and tripped
their watchdogs before any fault (no fault-free tracking to compare with); a killed controllers'
process stalled the driver for 4 s (Fast DDS shared memory, docs/decisions/0023); the restarted
allocator's case, judged up to the stop then, now only until it.

Wall clock, 1 kHz, each node its own process or the controllers composed in one process beside
the simulator (a robot's layout), recorded. Each case is judged from the bag: every valve's state
and every pressure through the fault, and the tracking where the loop was whole again. The bag's
stamps are wall-clock time (the simulator stamps its samples from the system clock), so a fault's
time, taken here with time.time_ns(), is on the bag's time axis.

The joint is commanded as a spring (scenario impedance_stiffness: S_d = 10 N m/rad about 0,
T_ff = 6.8 N m), so T_d is known at every angle; tracking is judged where every muscle was
commanded (graph_runs.spring_error_where_commanded), to the bound test_realtime_tracking.py
measured for the fault-free loop.
"""

import signal
import time

import numpy as np
import pytest
from graph_runs import (
    STATUS_PERIOD_S,
    Graph,
    send_hostile_messages,
    spring_error_where_commanded,
    stop_graphs_left_running,
)

from pam_joint_control.analysis.bag_reader import read_bag, read_diagnostics
from pam_joint_control.core.health import ERROR

SUPPLY_PA = 400e3
SPRING = (10.0, 0.0, 6.8)  # S_d [N m/rad], theta_d [rad], T_ff [N m]: scenario impedance_stiffness
COMMAND_TIMEOUT_S = 0.05  # the simulator's default command watchdog
# From the kill to the valves, beyond the watchdog's timeout (counted from the last command's
# arrival): that command's delivery (a few ms on a loaded machine), the next PWM period start
# (2.5 ms), the valve's delay (under 1 ms), a period or two of the simulator's own tick.
VALVE_MARGIN_S = 0.02
# As test_realtime_tracking.py: measured at most 0.04 N m on a loaded machine.
TRACKING_BOUND_NM = 0.1
# Under a flood the machine has less CPU for the loop (the flood's sender is on the same two cores,
# beside a busy loop in the loaded test run): measured up to 0.15 N m there.
FLOODED_TRACKING_BOUND_NM = 0.25
IDEAL = {"plant_model": "ideal"}
VACUUM_FLOOR_PA = -10e3  # gauge


@pytest.fixture(autouse=True)
def _stop_graphs_left_running():
    yield
    stop_graphs_left_running()


def realtime_graph(tmp_path, plant=None, **spec) -> Graph:
    return Graph(
        tmp_path,
        duration_s=0.0,  # until stopped
        clock_mode="realtime",
        scenario="impedance_stiffness",
        overrides={"plant_simulator": plant or IDEAL, **spec.pop("overrides", {})},
        **spec,
    )


def assert_plant_invariants(bag) -> None:
    """Pressures at most the supply, no valve over fully open, a muscle's valves never both open.

    And no deep vacuum: the physical plant's air is polytropic in a moving volume, so a closed or
    venting muscle that the joint stretches dips a little below atmosphere (seen: -1.8 kPa gauge).
    """
    truth = bag.series("plant/true_state")
    for index in (1, 2):
        pressure = truth.column(f"pressure_{index}_pa")
        assert pressure.min() >= VACUUM_FLOOR_PA and pressure.max() <= SUPPLY_PA
        for valve in ("inlet", "exhaust"):
            assert (truth.column(f"{valve}_{index}_open") <= 1.0).all()
    assert bag.series("plant/status").column("both_open_physical_steps").max() == 0


def tracking_after(graph, start_ns: int, min_windows: int = 5, excluded=()) -> np.ndarray:
    """|T - T_d| [N m] where every muscle was commanded after ``start_ns`` (min_windows+).

    Until the stop was requested: the controllers end first, and the samples before the driver's
    watchdog puts their muscles safe are no tracking (seen: 0.12 N m in the last window before
    the stop). Left out too: the ``excluded`` (start ns, end ns) intervals.
    """
    stamps, error, judged, _ = spring_error_where_commanded(graph.bag, *SPRING)
    judged &= (stamps > start_ns) & (stamps < graph.stop_requested_ns)
    for start, end in excluded:
        judged &= (stamps < start) | (stamps > end)
    t_s = (stamps - stamps[0]) * 1e-9
    windows = np.unique(np.floor(t_s[judged] / STATUS_PERIOD_S)).size
    assert windows >= min_windows, f"every muscle commanded in only {windows} windows of 0.1 s"
    worst_s = t_s[judged][np.argmax(error[judged])]
    stop_s = (graph.stop_requested_ns - stamps[0]) * 1e-9
    print(
        f"|T - T_d| p50/p99/max {np.percentile(error[judged], [50, 99, 100])} N m in {windows} "
        f"windows; the max at {worst_s:.2f} s, the stop at {stop_s:.2f} s"
    )
    return error[judged]


@pytest.mark.parametrize("layout", ["separate", "controllers_composed"])
@pytest.mark.parametrize("safe_state", ["vent", "hold"])
def test_a_killed_controller_leaves_its_muscles_safe_within_the_command_timeout(
    tmp_path, layout, safe_state
):
    """SIGKILL to smc_1 (separate) or to the controllers' process (composed).

    Within command_timeout_s (+20 ms) of the kill each of its muscles has both valves closed (hold)
    or only the exhaust open (vent): held, the air stays in (the pressure stays put); vented, it
    falls to atmosphere. Separate, the other muscle stays under control throughout.
    """
    composed = layout == "controllers_composed"
    graph = realtime_graph(
        tmp_path,
        {"plant_model": "physical", "safe_valve_state": safe_state},
        controllers_composed=composed,
    )
    time.sleep(1.5)  # let the loop pressurise the muscles (not a synchronisation)
    killed = (1, 2) if composed else (1,)
    killed_ns = time.time_ns()
    graph.node("controllers" if composed else "smc_1").process.kill()
    for index in killed:
        graph.wait_for_log(f"muscle {index}: no duty command", 30.0, "plant_simulator")
    time.sleep(1.0)  # the safe state plays out (not a synchronisation)
    stopped_ns = time.time_ns()
    graph.stop()
    graph.assert_recorded_without_gaps()
    bag = read_bag(graph.bag)
    assert_plant_invariants(bag)
    truth = bag.series("plant/true_state")
    stamps, rows = np.unique(truth.stamp_ns, return_index=True)
    # The driver sampled on through the fault: a driver whose loop stalls (a crash can block its
    # writes for seconds, docs/decisions/0023) publishes nothing meanwhile and keeps its valves as
    # they were, so a gap longer than the watchdog's promise is that promise broken.
    around = stamps[(stamps > killed_ns - 0.1e9) & (stamps < stopped_ns)]
    longest_gap_s = np.diff(around).max() * 1e-9
    assert longest_gap_s <= COMMAND_TIMEOUT_S + VALVE_MARGIN_S, f"no sample for {longest_gap_s} s"
    for index in killed:
        safe = rows[stamps > killed_ns + (COMMAND_TIMEOUT_S + VALVE_MARGIN_S) * 1e9]
        assert safe.size >= 500, safe.size  # the half second judged below, at least
        inlet = truth.column(f"inlet_{index}_open")[safe]
        exhaust = truth.column(f"exhaust_{index}_open")[safe]
        pressure = truth.column(f"pressure_{index}_pa")[safe]
        assert (inlet == 0.0).all()
        if safe_state == "vent":
            assert (exhaust == 1.0).all()
            assert pressure[0] > 20e3 and pressure[-1] < 2e3, (pressure[0], pressure[-1])
        else:
            assert (exhaust == 0.0).all()
            assert pressure[0] > 20e3
            # The air mass stays; the pressure moves only with the muscle's volume (the joint).
            assert np.ptp(pressure) < 0.1 * pressure[0], (pressure.min(), pressure.max())
    if not composed:
        status = bag.series("plant/status")
        running = status.stamp_ns < stopped_ns  # before the stop put every valve safe
        assert status.column("muscle_2_safe")[running].max() == 0.0
        assert status.column("muscle_1_safe")[running].max() == 1.0


def test_a_killed_allocator_restarted_rejoins(tmp_path):
    graph = realtime_graph(tmp_path)
    time.sleep(1.5)  # let the loop run (not a synchronisation)
    graph.node("allocator").process.kill()
    for index in (1, 2):  # no targets, no duties: the driver's watchdog
        graph.wait_for_log(f"muscle {index}: no duty command", 30.0, "plant_simulator")
    restarted_ns = time.time_ns()
    graph.restart("allocator")
    for index in (1, 2):
        graph.wait_for_log(f"muscle {index}: commands back", 60.0, "plant_simulator")
    time.sleep(5.0)  # back on its spring, a second after the vent (not a synchronisation)
    graph.stop()
    graph.assert_recorded_without_gaps()
    bag = read_bag(graph.bag)
    assert_plant_invariants(bag)
    assert tracking_after(graph, restarted_ns).max() <= TRACKING_BOUND_NM


def test_a_simulator_stopped_for_a_second_resumes_safely(tmp_path):
    """SIGSTOP of the valve driver for 1 s, then SIGCONT.

    The controllers' sensor watchdogs trip meanwhile (their safe command); on resuming, the driver
    refuses the commands it finds queued (stamped a second ago: stale), puts both muscles safe for
    the periods it missed, and takes the controllers' new commands: the loop tracks again.
    """
    graph = realtime_graph(tmp_path)
    time.sleep(1.5)  # let the loop run (not a synchronisation)
    paused_ns = time.time_ns()
    graph.pause("plant_simulator", 1.0)
    for index in (1, 2):
        graph.wait_for_log(f"muscle {index}: commands back", 60.0, "plant_simulator")
    time.sleep(4.0)  # back on its spring, a second after the vent (not a synchronisation)
    graph.stop()
    graph.assert_recorded_without_gaps()
    for name in ("smc_1", "smc_2"):
        assert "no sensor data for 0.25 s: valves to hold" in graph.log(name), name
    bag = read_bag(graph.bag)
    assert_plant_invariants(bag)
    truth = bag.series("plant/true_state")
    stamps, rows = np.unique(truth.stamp_ns, return_index=True)
    assert (np.diff(stamps) % 1_000_000 == 0).all()  # on the 1 ms grid throughout
    assert np.diff(stamps).max() >= 0.9e9  # the second without samples
    # The missed periods were stepped with both muscles safe: no inlet open in them.
    stalled = rows[(stamps > paused_ns + 0.1e9) & (stamps < paused_ns + 0.9e9)]
    for index in (1, 2):
        assert (truth.column(f"inlet_{index}_open")[stalled] == 0.0).all()
    assert tracking_after(graph, paused_ns + 1.5e9).max() <= TRACKING_BOUND_NM


@pytest.mark.parametrize("layout", ["separate", "controllers_composed"])
def test_hostile_messages_at_1khz_on_every_input_are_refused_and_the_loop_tracks(tmp_path, layout):
    """1000 messages at 1 kHz on each input topic in turn (hostile_messages.py).

    NaN, infinity, implausible values, wrong length, wrong label, both valves on, stamps 10 s in
    the future and in the past: each node refuses them, counts them and reports ERROR; no invariant
    breaks; while the valve topics are flooded (a second publisher there: every command refused)
    the driver's watchdog keeps those muscles safe, and wherever every muscle was commanded the
    loop tracks to the fault-free bound.
    """
    graph = realtime_graph(tmp_path, controllers_composed=layout == "controllers_composed")
    started_ns = time.time_ns()
    sent = send_hostile_messages("--setpoint", "impedance_setpoint")
    assert len(sent) == 8, sent
    graph.stop()
    # The recorder lost nothing, and counted nothing lost where the injector's sequence numbers
    # interleaved with the genuine publisher's.
    graph.assert_recorded_without_gaps()
    bag = read_bag(graph.bag)
    assert_plant_invariants(bag)
    # The bag holds the hostile messages as they came, and reads: those not of the contract's
    # layout (wrong length or label; and the empty JointState, which rosbags cannot decode) are
    # left out of the series and counted.
    # (The recorder may match a flood's publisher only after its first messages: volatile
    # topics, those are not its to get. So the count is over all topics.)
    assert sum(bag.malformed.values()) > 100, bag.malformed
    records = read_diagnostics(graph.bag)
    # The simulator's count from plant/status (10 Hz of plant time): on a loaded machine its 1 Hz
    # diagnostics come late, the last of them before its count is up.
    duty_rejections = bag.series("plant/status").column("rejected_duty_commands")[-1]
    assert duty_rejections > 1000, duty_rejections  # the valve topics' 2000, but some
    for node in ("/allocator", "/smc_1", "/smc_2", "/plant_simulator"):
        rejected = [int(r.values["rejected_messages"]) for r in records if r.node == node]
        assert max(rejected) > (0 if node == "/plant_simulator" else 100), (node, rejected[-3:])
        assert any(
            r.level == ERROR and "rejecting input" in r.message for r in records if r.node == node
        ), node
    # A valve topic's flood leaves the valves closed by each bad duty (refused: both valves
    # closed), between the controller's own commands until the driver sees the second publisher:
    # its slot, and the second after it, are no tracking to judge.
    valve_slots = [
        (start, end + 1_000_000_000)
        for topic, (_, _, start, end) in sent.items()
        if topic.endswith("valve_duty")
    ]
    error = tracking_after(graph, started_ns, min_windows=20, excluded=valve_slots)
    assert error.max() <= FLOODED_TRACKING_BOUND_NM, np.percentile(error, [50, 99, 100])


def test_a_fault_in_one_joint_leaves_the_other_tracking_as_before(tmp_path):
    """Two joints, each its controllers' process beside its simulator; joint 1's controllers hang.

    SIGSTOP of joint 1's controllers' process for 3 s (a hung process: no commands, no exit), on
    the default transports. Joint 2's error meanwhile stays within what it was before, in the same
    run, and joint 2 stays under control.
    """
    graph = realtime_graph(tmp_path, joints=2, controllers_composed=True)
    time.sleep(6.0)  # fault-free tracking to compare with (not a synchronisation)
    hung = graph.node("controllers", "/joint_1").process
    hung_ns = time.time_ns()
    hung.send_signal(signal.SIGSTOP)
    try:
        simulator_1 = graph.node("plant_simulator", "/joint_1")
        for index in (1, 2):
            graph.wait_for_log(f"muscle {index}: no duty command", 30.0, simulator_1)
        time.sleep(4.0)  # joint 2 carries on (not a synchronisation)
        stopped_ns = time.time_ns()
    finally:
        hung.send_signal(signal.SIGCONT)
    graph.stop()
    graph.assert_recorded_without_gaps()
    joint_2 = graph.bag / "joint_2"
    # Stalls of joint 2's loop judged too: a fault in joint 1 that stalled it would be the finding.
    stamps, error, judged, _ = spring_error_where_commanded(joint_2, *SPRING, stall_s=None)
    before = error[judged & (stamps < hung_ns)]
    after = error[judged & (stamps > hung_ns) & (stamps < stopped_ns)]
    assert before.size >= 300 and after.size >= 500, (before.size, after.size)
    print(
        f"joint 2 |T - T_d| p99 before {np.percentile(before, 99):.4f}, after "
        f"{np.percentile(after, 99):.4f} N m"
    )
    assert np.percentile(after, 99) <= 2.0 * np.percentile(before, 99) + 0.005
    assert after.max() <= TRACKING_BOUND_NM
    # Joint 2 under control throughout the fault: a loaded machine may trip its watchdog now and
    # then (it did once beside two busy loops, before the kill), a fault that reached it would
    # keep it safe.
    status = read_bag(joint_2, ["plant/status"]).series("plant/status")
    during = (status.stamp_ns > hung_ns) & (status.stamp_ns < stopped_ns)
    safe = status.column("muscle_1_safe")[during] + status.column("muscle_2_safe")[during]
    assert (safe == 0).mean() >= 0.8, safe
    joint_1 = read_bag(graph.bag / "joint_1", ["plant/status"]).series("plant/status")
    assert joint_1.column("muscle_1_safe")[joint_1.stamp_ns < stopped_ns].max() == 1.0
