"""Fault injection against the real graph, each node its own process, in lockstep.

Each case records the run and checks, from the bag, what the loop did: a killed controller's
valves go safe while the other muscle carries on and the restarted one rejoins; a stopped reference
generator is held then ramped to the safe setpoint; a stalled simulator (/clock stops) trips the
controllers' watchdogs and the loop resumes; bad messages at 1 kHz are rejected, counted and
reported while every invariant holds; SIGTERM ends every node cleanly; a stopped node tears its
middleware down only under its DDS domain's teardown lock.
"""

import fcntl
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from graph_runs import Graph, send_hostile_messages, stop_graphs_left_running

from pam_joint_control.analysis.bag_reader import read_bag, read_diagnostics
from pam_joint_control.analysis.run_metrics import run_signals
from pam_joint_control.core.health import ERROR
from pam_joint_control.graph.bringup import Bringup, GraphSpec, NodeProcess
from pam_joint_control.ros.node_runtime import TEARDOWN_LOCK_WAIT_S, teardown_lock_path

SUPPLY_PA = 400e3
STATUS_PERIOD_NS = 100_000_000  # plant/status: every 0.1 s of simulated time


@pytest.fixture(autouse=True)
def _stop_graphs_left_running():
    yield
    stop_graphs_left_running()


def _assert_invariants(bag, injected: bool = False) -> None:
    """Assert what the plant did: pressure within [0, supply], a muscle's valves never both open.

    Also, unless an injector also published on the duty topics, every duty the controllers sent
    finite in [0, 1].
    """
    truth = bag.series("plant/true_state")
    assert (
        truth.column("pressure_1_pa").max() <= SUPPLY_PA
        and truth.column("pressure_2_pa").max() <= SUPPLY_PA
    )
    assert (
        truth.column("pressure_1_pa").min() >= 0.0 and truth.column("pressure_2_pa").min() >= 0.0
    )
    for index in (1, 2):
        # both-open *at the same instant* is counted by the plant (status below); the fractions can
        # both be non-zero in one 1 ms step when a PWM period boundary falls inside it
        assert (truth.column(f"inlet_{index}_open") <= 1).all() and (
            truth.column(f"exhaust_{index}_open") <= 1
        ).all()
        if injected:
            continue
        duties = bag.series(f"muscle_{index}/valve_duty").values
        assert np.isfinite(duties).all() and ((duties >= 0) & (duties <= 1)).all()
        assert ((duties[:, 0] == 0) | (duties[:, 1] == 0)).all()
    status = bag.series("plant/status")
    assert status.column("both_open_physical_steps").max() == 0


def test_killed_controller_goes_safe_the_other_carries_on_and_a_restart_rejoins(
    tmp_path, own_domain
):
    # A lockstep timeout of 2 s (4 s with the re-send): a loaded machine may keep smc_1 off the
    # CPU for a second while smc_2 starts again, and that alone would declare muscle 1 silent.
    timeout = {"lockstep_timeout_s": 2.0}
    graph = Graph(tmp_path, duration_s=14.0, overrides={"plant_simulator": timeout})
    time.sleep(3.0)  # let the loop run (Graph waited for its first step)
    graph.node("smc_2").process.kill()
    graph.wait_for_log("muscle 2: no duties", 60.0, "plant_simulator")
    graph.restart("smc_2")
    codes = graph.finish()
    graph.assert_recorded_without_gaps()
    assert codes["/smc_2"] == 0 and codes["/smc_1"] == 0, codes
    bag = read_bag(graph.bag)
    _assert_invariants(bag)
    status = bag.series("plant/status")
    safe_2 = status.column("muscle_2_safe")
    assert safe_2.max() == 1.0 and safe_2[-1] == 0.0  # went safe, then rejoined
    assert status.column("muscle_1_safe").max() == 0.0  # the other muscle never did
    assert status.column("command_watchdog_trips")[-1] >= 1
    # Muscle 1 commanded every step, through muscle 2's trip and rejoin (a stall of another node on
    # the way, such as the allocator's, is caught up on: test_stalled_allocator_...).
    steps = np.unique(bag.series("muscle_1/valve_duty").stamp_ns)
    missing = np.setdiff1d(np.arange(0, 14_000_000_001, 1_000_000), steps)
    assert missing.size == 0, missing[:5]
    run = run_signals(bag)
    tail = run.time_s > run.time_s[-1] - 1.0  # tracking again in the last second
    error = np.sqrt(
        np.mean((run.signals["true_torque_nm"][tail] - run.signals["torque_ref"][tail]) ** 2)
    )
    assert error < 0.1, error
    assert any(
        r.node == "/plant_simulator" and r.level == ERROR and "muscle 2" in r.message
        for r in read_diagnostics(graph.bag)
    )


def test_stalled_allocator_catches_up_on_every_step_it_missed(tmp_path):
    """SIGSTOP the allocator for 1.5 s: once resumed, it works through the steps it missed.

    The simulator goes on without its steps (lockstep timeouts, valves held); once resumed, the
    allocator works through the queued steps in order, so every step still gets its targets and
    duties (input_sync's backlog), not only the newest; a muscle the simulator meanwhile declared
    silent only has duties again once it rejoined.
    """
    graph = Graph(tmp_path, duration_s=5.0)
    time.sleep(2.0)
    graph.pause("allocator", 1.5)
    graph.finish()
    graph.assert_recorded_without_gaps()
    bag = read_bag(graph.bag)
    _assert_invariants(bag)
    # The stall did hold up steps: the simulator went on without the allocator's (lockstep
    # timeouts), or it was held up itself, publishing nothing for the stall (seen idle, once in
    # about 25 runs: its publish to the stopped allocator waited, decision 0023). Either way every
    # step must have its targets and duties below; only the first way tests the catch-up.
    status = bag.series("plant/status")
    if status.column("lockstep_timeouts")[-1] == 0:
        samples_ns = np.sort(bag.series("plant/true_state").receive_ns)
        assert np.diff(samples_ns).max() >= 1.0e9, "no lockstep timeout, and the simulator ran on"
    every_step = np.arange(0, 5_000_000_001, 1_000_000)
    duties_missing = []
    for index in (1, 2):
        missing = np.setdiff1d(every_step, bag.series(f"muscle_{index}/target").stamp_ns)
        assert missing.size == 0, (index, missing[:5])
        # Every step's duties too, but where the simulator had declared that muscle silent: seen
        # once idle, smc_2 sent no duties for 443 steps after the stall while smc_1 sent every
        # one (its inputs held back in the middleware, most likely: decision 0023). Then the
        # simulator goes on without it, as designed, and that smc catches up on the last
        # input_sync.BACKLOG steps only. Only steps within a status period of a status that says
        # that muscle was safe are let off.
        missing = np.setdiff1d(every_step, bag.series(f"muscle_{index}/valve_duty").stamp_ns)
        silent = status.stamp_ns[status.column(f"muscle_{index}_safe") == 1.0]
        near_silent = (np.abs(missing[:, None] - silent[None, :]) < STATUS_PERIOD_NS).any(axis=1)
        assert near_silent.all(), (index, missing[~near_silent][:5])
        # ... and back for good: commanded at the end, every step of the last 2 s (the stall
        # began about 2 s in) with its duties.
        assert status.column(f"muscle_{index}_safe")[-1] == 0.0, index
        assert (missing < 3_000_000_000).all(), (index, missing[-5:])
        duties_missing.append(missing.size)
    # The stall itself costs no muscle a step: one of them at least has every step's duties.
    assert min(duties_missing) == 0, duties_missing


def test_stopped_reference_generator_is_held_then_ramped_to_safe(tmp_path, own_domain):
    graph = Graph(tmp_path, duration_s=10.0)
    time.sleep(2.0)
    graph.node("reference_generator").process.kill()
    codes = graph.finish()
    graph.assert_recorded_without_gaps()
    assert codes["/allocator"] == 0, codes
    bag = read_bag(graph.bag)
    _assert_invariants(bag)
    run = run_signals(bag)
    last_setpoint_s = (bag.series("joint_setpoint").stamp_ns.max()) * 1e-9
    assert last_setpoint_s < 9.0
    # allocator: hold 0.05 + 0.5 s, ramp 2 s to 0 N m / 2 N m/rad; the plant follows the targets
    settled = run.time_s > last_setpoint_s + 0.05 + 0.5 + 2.0 + 1.0
    assert settled.any()
    assert np.abs(run.signals["true_torque_nm"][settled]).max() < 0.3
    assert np.abs(run.signals["true_stiffness_nm_per_rad"][settled] - 2.0).max() < 0.3
    # In lockstep no node gives up on the wall clock but the simulator: it declared the step after
    # the last setpoint silent, once (its lockstep timeout); that next sample told the allocator to
    # go on with the held setpoint, and every step after it had targets and duties again.
    assert bag.series("plant/status").column("lockstep_timeouts")[-1] == 1
    records = read_diagnostics(graph.bag)
    assert any(
        r.node == "/allocator" and r.level == ERROR and "ramping" in r.message for r in records
    )
    held = [int(r.values["steps_on_held_setpoint"]) for r in records if r.node == "/allocator"]
    assert max(held) >= 1000  # steps after the kill (1 Hz reports)


def test_stalled_clock_trips_the_controller_watchdogs_and_the_loop_resumes(tmp_path):
    # A lockstep timeout of 2 s (4 s with the re-send), not 0.5: seen beside a host-steal
    # emulation, smc_2's duties came 1 s late after the simulator resumed (its inputs held back in
    # the middleware, most likely: decision 0023), and the default declared muscle 2 silent. What
    # is tested here is the clock's stall, not that timeout (test_killed_controller_... is).
    timeout = {"lockstep_timeout_s": 2.0}
    graph = Graph(tmp_path, duration_s=6.0, overrides={"plant_simulator": timeout})
    time.sleep(2.0)
    graph.pause("plant_simulator", 1.0)
    graph.wait_for_log("sensor data back", 30.0, "smc_1")
    graph.finish()
    graph.assert_recorded_without_gaps()
    bag = read_bag(graph.bag)
    _assert_invariants(bag)
    records = read_diagnostics(graph.bag)
    assert any(
        r.node == "/smc_1" and r.level == ERROR and "watchdog" in r.message for r in records
    )
    # Lockstep freezes simulated time while the simulator is stopped, so the controllers' safe
    # commands (stamped with the last step) must not reach the valves, and the loop must go on as
    # if nothing happened: no muscle went safe, tracking as before.
    status = bag.series("plant/status")
    assert status.column("muscle_1_safe").max() == 0 and status.column("muscle_2_safe").max() == 0
    run = run_signals(bag)
    tail = run.time_s > 2.0
    error = np.sqrt(
        np.mean((run.signals["true_torque_nm"][tail] - run.signals["torque_ref"][tail]) ** 2)
    )
    assert error < 0.05, error


def test_bad_messages_at_1khz_are_rejected_counted_and_reported(tmp_path):
    graph = Graph(tmp_path, duration_s=20.0)
    sent = send_hostile_messages("--sim-time")  # every input topic in turn, 1000 each at 1 kHz
    assert len(sent) == 8, sent
    codes = graph.finish()  # (no sequence-gap check: two publishers share the flooded topics)
    assert all(code == 0 for code in codes.values()), codes
    bag = read_bag(graph.bag)
    _assert_invariants(bag, injected=True)
    records = read_diagnostics(graph.bag)
    for node in ("/allocator", "/smc_1", "/plant_simulator", "/reference_generator"):
        rejected = [
            int(r.values.get("rejected_messages", r.values.get("rejected_duty_commands", "0")))
            for r in records
            if r.node == node
        ]
        assert max(rejected) > 100, (node, rejected[-3:])
        assert any(
            r.level == ERROR and "rejecting input" in r.message for r in records if r.node == node
        ), node
    run = run_signals(bag)
    tail = run.time_s > run.time_s[-1] - 2.0
    error = np.sqrt(
        np.mean((run.signals["true_torque_nm"][tail] - run.signals["torque_ref"][tail]) ** 2)
    )
    assert error < 0.05, error  # the loop kept tracking on its good inputs


def test_sigterm_to_every_node_ends_all_cleanly(tmp_path):
    """Every node ends by itself on SIGTERM, exit 0, the bag closed.

    How fast is not a pass mark here (a loaded machine stretches it); the 30 s wait only bounds a
    hang, far beyond the bringup's 5 s grace period.
    """
    graph = Graph(tmp_path, duration_s=0.0, record=True)
    time.sleep(1.0)  # let the loop run (Graph waited for its first step)
    processes = [p.process for p in graph.bringup.processes]
    for process in processes:
        process.send_signal(signal.SIGTERM)
    for process in processes:
        process.wait(timeout=30)
    assert all(process.returncode == 0 for process in processes), [p.returncode for p in processes]
    # the bag was closed properly
    assert read_bag(graph.bag).series("plant/true_state").stamp_ns.size > 0


STUCK_NODE = """
import time
from rclpy.node import Node
from pam_joint_control.ros.node_runtime import run_node


class StuckInShutdown(Node):
    def __init__(self):
        super().__init__("stuck_in_shutdown")
        print("spinning", flush=True)

    def shutdown(self):
        time.sleep(60.0)


raise SystemExit(run_node(StuckInShutdown))
"""


def _start_spinning_node(tmp_path, name: str, source: str):
    """Run ``source``, a node script that prints "spinning" once it spins, as a process.

    Its output goes to ``<name>.log``; return (command, process, log path) once it spins.
    """
    script, log_path = tmp_path / f"{name}.py", tmp_path / f"{name}.log"
    script.write_text(source)
    command = [sys.executable, str(script)]
    with open(log_path, "w") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30.0
    while "spinning" not in log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    return command, process, log_path


def test_a_node_that_outlives_the_grace_period_leaves_its_stacks_in_its_log_and_is_killed(
    tmp_path, own_domain
):
    command, process, log_path = _start_spinning_node(tmp_path, "stuck", STUCK_NODE)
    bringup = Bringup(GraphSpec(log_dir=tmp_path / "logs"))
    node = NodeProcess("stuck", "/", command, log_path)
    node.process = process
    bringup.processes = [node]
    started = time.monotonic()
    codes = bringup.stop(grace_s=1.0)
    assert codes == {node.label: -signal.SIGKILL} and time.monotonic() - started < 5.0
    stacks = log_path.read_text()
    assert "in shutdown" in stacks and "in close_nodes" in stacks and "in run_node" in stacks


def test_a_node_that_crashes_leaves_its_stacks_in_its_log(tmp_path):
    """A fatal signal dumps every thread's Python stack into the node's log, then kills it.

    As a crash would: SIGABRT was seen in a node's teardown, and a segfault inside libfastrtps.
    """
    _, process, log_path = _start_spinning_node(tmp_path, "crashing", STUCK_NODE)
    process.send_signal(signal.SIGABRT)
    assert process.wait(timeout=30) == -signal.SIGABRT
    stacks = log_path.read_text()
    assert "Fatal Python error: Aborted" in stacks and "in run_node" in stacks, stacks[-2000:]


SLOW_TO_END = """
import signal, sys, time
delay_s = float(sys.argv[1])
signal.signal(signal.SIGINT, lambda *_: (time.sleep(delay_s), sys.exit(0)))
print("spinning", flush=True)
while True:
    time.sleep(1.0)
"""


def test_the_grace_period_restarts_at_each_exit_so_a_queue_of_teardowns_ends_cleanly(tmp_path):
    """Teardowns one at a time: each node ends within the grace period of the one before it.

    Grace 2.5 s; the nodes end 1, 2 and 3 s after the SIGINT. A grace period from the SIGINT
    killed the last; a node that ends nothing for the grace period is still killed (the test
    above).
    """
    script = tmp_path / "slow_to_end.py"
    script.write_text(SLOW_TO_END)
    bringup = Bringup(GraphSpec(log_dir=tmp_path / "logs"))
    nodes = []
    for index, delay_s in enumerate((1.0, 2.0, 3.0)):
        log_path = tmp_path / f"slow_{index}.log"
        command = [sys.executable, str(script), str(delay_s)]
        with open(log_path, "w") as log:
            process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        node = NodeProcess(f"slow_{index}", "/", command, log_path)
        node.process = process
        nodes.append(node)
    for node in nodes:  # each has its SIGINT handler in place
        deadline = time.monotonic() + 30.0
        while "spinning" not in node.log_path.read_text():
            assert time.monotonic() < deadline, node.log_path.read_text()
            time.sleep(0.05)
    bringup.processes = nodes
    assert bringup.stop(grace_s=2.5) == {node.label: 0 for node in nodes}


QUIET_NODE = """
from rclpy.node import Node
from pam_joint_control.ros.node_runtime import run_node


class Quiet(Node):
    def __init__(self):
        super().__init__("quiet")
        print("spinning", flush=True)


raise SystemExit(run_node(Quiet))
"""


@pytest.mark.parametrize("released_after_s", [1.0, None])
def test_a_node_tears_its_middleware_down_only_under_the_domain_teardown_lock(
    tmp_path, released_after_s
):
    """One participant deleted at a time (node_runtime.one_middleware_teardown_at_a_time).

    A stopped node waits while another process holds this domain's teardown lock, and goes on by
    itself if the lock never comes.
    """
    _, process, _ = _start_spinning_node(tmp_path, "quiet", QUIET_NODE)
    with open(teardown_lock_path(), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        process.send_signal(signal.SIGTERM)
        stopped = time.monotonic()
        if released_after_s is not None:
            with pytest.raises(subprocess.TimeoutExpired):
                process.wait(timeout=released_after_s)  # waiting for the lock, not ended
            fcntl.flock(lock, fcntl.LOCK_UN)
            assert process.wait(timeout=5.0) == 0
            assert time.monotonic() - stopped < released_after_s + 2.0
        else:
            assert process.wait(timeout=TEARDOWN_LOCK_WAIT_S + 5.0) == 0
            assert time.monotonic() - stopped >= TEARDOWN_LOCK_WAIT_S
