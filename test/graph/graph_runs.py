"""Graphs for the tests: run one to its end, or hold one running to inject faults, and judge it."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.graph.bringup import CONTROLLER_NODES, Bringup, GraphSpec
from pam_joint_control.schema.config_file import default_config, parameters_for
from pam_joint_control.schema.node_parameters import ALLOCATOR, geometry_from


def run_to_end(spec: GraphSpec, timeout_s: float = 120.0) -> dict:
    """Run ``spec`` until its simulator finishes; assert it did and every node exited 0.

    Returns each node's exit code. ``timeout_s`` bounds a hang, it is no pass mark.
    """
    bringup = Bringup(spec)
    try:
        bringup.start()
        deadline = time.monotonic() + timeout_s
        reason = bringup.wait(lambda: time.monotonic() > deadline)
    finally:
        codes = bringup.stop()
    assert reason == "finished", reason
    assert all(code == 0 for code in codes.values()), codes
    return codes


_GRAPHS_STARTED: list = []


def stop_graphs_left_running() -> None:
    """Stop every Graph a test left running (call it from an autouse fixture).

    A test that fails before Graph.finish would leave its graph running, in this session's domain,
    beside the next test's graph (its stamps would reach every graph after it).
    """
    while _GRAPHS_STARTED:
        _GRAPHS_STARTED.pop().bringup.stop()


class Graph:
    """A recorded graph (lockstep unless told), running: its first step closed, or stepping."""

    def __init__(self, tmp_path, duration_s: float, record: bool = True, **spec):
        """Start the graph; return once it steps (see the class).

        A test that SIGKILLs a node runs on Fast DDS's shared memory like every other: under the
        LOCALHOST discovery range no setting tried takes it away (docs/decisions/0023), and a node
        killed while it holds its port's lock stalls the writers to that port for a second or more.
        """
        self.bag = tmp_path / "bag"
        self.spec = GraphSpec(
            duration_s=duration_s,
            record=self.bag if record else None,
            log_dir=tmp_path / "logs",
            **spec,
        )
        self.bringup = Bringup(self.spec, dict(os.environ))
        self.stop_requested_ns = None  # time.time_ns() of stop() or finish(), the bag's time axis
        _GRAPHS_STARTED.append(self)
        self.bringup.start()
        if self.spec.clock_mode == "realtime":
            for simulator in self.bringup.simulators():
                self.wait_for_log("real-time stepping started", 60.0, simulator)
        else:
            # "stepping started" only says the graph matched: step 0 may be re-sent for seconds
            # while discovery completes, and a fault injected then would never meet a running loop
            self.wait_for_log("first lockstep step closed", 60.0, self.node("plant_simulator"))

    def node(self, name: str, namespace: str = "/"):
        return [p for p in self.bringup.processes if p.name == name and p.namespace == namespace][
            -1
        ]

    def log(self, name: str) -> str:
        return self.node(name).log_path.read_text(errors="replace")

    def wait_for_log(self, text: str, timeout_s: float, process, count: int = 1) -> None:
        """Wait until ``process`` (node name or NodeProcess) logged ``text`` ``count`` times."""
        if isinstance(process, str):
            process = self.node(process)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if process.log_path.read_text(errors="replace").count(text) >= count:
                return
            time.sleep(0.05)
        raise AssertionError(
            f"{process.label} never logged {text!r}: {self.bringup.tail(process)}"
        )

    def pause(self, name: str, seconds: float) -> None:
        """Stop a node's process (SIGSTOP) for ``seconds``, then let it go on (SIGCONT)."""
        process = self.node(name).process
        process.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        process.send_signal(signal.SIGCONT)

    def restart(self, name: str) -> None:
        """Start a controller node again, in its own process (it activates itself)."""
        module = dict(CONTROLLER_NODES)[name]
        self.bringup._launch(self.bringup.node_process(name, module, "/"))

    def stop(self) -> dict:
        # On the bag's time axis in real time (wall-clock stamps): what follows is the stop.
        self.stop_requested_ns = time.time_ns()
        codes = self.bringup.stop()
        _GRAPHS_STARTED.remove(self)
        return codes

    def assert_recorded_without_gaps(self) -> None:
        """Every recorder closed its bag and counted no message lost between sequence numbers."""
        recorders = [p for p in self.bringup.processes if p.name == "recorder"]
        assert recorders
        for recorder in recorders:
            log = recorder.log_path.read_text(errors="replace")
            (closed,) = [line for line in log.splitlines() if line.startswith("recorder: closed")]
            assert " 0 sequence gaps" in closed, closed[:200]

    def finish(self, timeout_s: float = 120.0) -> dict:
        simulator = self.node("plant_simulator")
        try:
            assert simulator.process.wait(timeout=timeout_s) == 0, self.bringup.tail(simulator)
        finally:
            self.stop_requested_ns = time.time_ns()
            codes = self.bringup.stop()
        return codes


def send_hostile_messages(*arguments: str, rate_hz: float = 1000.0) -> dict:
    """Run hostile_messages.py at ``rate_hz``; return {topic: (sent, s, start ns, end ns)}.

    Asserts it kept at least half that rate on every topic (the issue's floor is 500 Hz) and 0.8
    of it over all: a stall of the machine may stretch one topic, the schedule then catches up.
    """
    script = Path(__file__).with_name("hostile_messages.py")
    run = subprocess.run(
        [sys.executable, str(script), "--rate-hz", str(rate_hz), *arguments],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    lines = [line for line in run.stdout.splitlines() if line]
    assert lines[0] == "matched", run.stdout
    sent = {}
    for line in lines[1:]:
        topic, count, seconds, start_ns, end_ns = line.split()
        sent[topic] = (int(count), float(seconds), int(start_ns), int(end_ns))
    rates = {topic: count / seconds for topic, (count, seconds, *_) in sent.items()}
    total = sum(v[0] for v in sent.values()) / sum(v[1] for v in sent.values())
    assert min(rates.values()) >= 0.5 * rate_hz and total >= 0.8 * rate_hz, rates
    return sent


# Plant time per plant/status message: the windows of spring_error_where_commanded.
STATUS_PERIOD_S = 0.1


# A step on a duty older than this is a stall of the loop (of a process, or of the machine: the
# plant catches up on the wall clock with the duties it holds). On an idle machine the oldest duty
# of a 0.1 s window is 2-8 ms old, now and then 12 ms with two joints; a host that takes both
# cores from the graph for 40 ms makes it 40-50 ms, and |T - T_d| 0.23 N m.
STALL_S = 0.02


def spring_error_where_commanded(
    bag_path,
    stiffness_nm_per_rad,
    equilibrium_rad,
    feedforward_nm,
    settle_s=1.0,
    recovery_s=1.0,
    stall_s=STALL_S,
):
    """|T - T_d| [N m] of a spring-commanded joint, and where it may be judged.

    T_d = S_d (theta_d - theta) + T_ff at the true angle, T the true torque. Judged: after
    ``settle_s`` of the bag, in the 0.1 s windows of plant/status in which no muscle was in the
    safe state, nor in the ``recovery_s`` before (a vented joint takes about a second to be back
    on its spring: the start-up's settling), nor in the window after; and in which no step ran on
    a duty older than ``stall_s``, nor in the window after one that did (the joint, kicked by the
    stall, settles in about 0.07 s). What the machine did to the loop is measured by the same run,
    from its plant/status, and left out. ``stall_s`` None: stalls are judged too (a test whose
    fault might stall the loop it judges). Returns (the samples' stamps [ns], error, judged mask,
    windows judged).
    """
    bag = read_bag(bag_path, ["plant/true_state", "plant/status"])
    status = bag.series("plant/status")
    window_ends, first = np.unique(status.stamp_ns, return_index=True)
    # Safe at the window's end, or at any time in it: a trip and the commands' return can both
    # fall between two status messages; the watchdog's trip count says so.
    trips = np.diff(status.column("command_watchdog_trips")[first], prepend=0.0)
    safe = ((status.column("muscle_1_safe") + status.column("muscle_2_safe"))[first] > 0) | (
        trips > 0
    )
    before = int(round(recovery_s / STATUS_PERIOD_S))
    # safe in this window or any of the `before` windows before it; none before the first
    recent = np.convolve(safe, np.ones(before + 1), mode="full")[: safe.size] > 0
    # nor in the next one: a muscle goes safe command_timeout_s after its commands stopped, and
    # meanwhile its last command holds
    commanded = ~recent & ~np.append(safe[1:], True)
    commanded[:before] = False
    if stall_s is not None:
        stalled = status.column("oldest_duty_age_s")[first] > stall_s
        commanded &= ~stalled & ~np.insert(stalled[:-1], 0, False)
    truth = bag.series("plant/true_state")
    stamps, rows = np.unique(truth.stamp_ns, return_index=True)
    t_s = (stamps - stamps[0]) * 1e-9
    angle, torque = truth.column("angle_rad")[rows], truth.column("torque_nm")[rows]
    error = np.abs(torque - (stiffness_nm_per_rad * (equilibrium_rad - angle) + feedforward_nm))
    window = np.searchsorted(window_ends, stamps)  # window k: (end k-1, end k]
    judged = (t_s >= settle_s) & (window < window_ends.size)
    judged[judged] &= commanded[window[judged]]
    return stamps, error, judged, np.unique(window[judged]).size


def commanded_torque_nm(bag_path, complete: bool = True):
    """Return (stamps [ns], r (F1d - F2d) [N m]) of every step's targets in a bag.

    The allocator stamps both muscles' targets with the sample they were computed from.
    ``complete``: the bag holds both targets of every step (a lockstep recorder loses none), which
    is asserted; otherwise (a real-time recorder on a loaded machine may lose some) only the steps
    whose two targets it holds.
    """
    bag = read_bag(bag_path, ["muscle_1/target", "muscle_2/target"])
    first, second = bag.series("muscle_1/target"), bag.series("muscle_2/target")
    if complete:
        assert np.array_equal(first.stamp_ns, second.stamp_ns)
        rows_1 = rows_2 = slice(None)
    else:
        _, rows_1, rows_2 = np.intersect1d(
            first.stamp_ns, second.stamp_ns, return_indices=True
        )
    assert first.column("projected").sum() == 0  # T_d is inside the feasible set throughout
    geometry = geometry_from(parameters_for("allocator", ALLOCATOR, default_config()))
    radius_m = geometry.pulley_radius_m
    force_1, force_2 = first.column("force_n")[rows_1], second.column("force_n")[rows_2]
    return first.stamp_ns[rows_1], radius_m * (force_1 - force_2)


# The per-step series of a lockstep bag and the batch loop's columns they must equal.
BATCH_COMPARED = (
    ("plant/true_state", "angle_rad", "angle"),
    ("plant/true_state", "pressure_1_pa", "p1"),
    ("plant/true_state", "pressure_2_pa", "p2"),
    ("muscle_1/target", "force_n", "f1_ref"),
    ("muscle_2/target", "force_n", "f2_ref"),
    ("muscle_1/target", "pressure_pa", "p1_ref"),
    ("muscle_2/target", "pressure_pa", "p2_ref"),
    ("muscle_1/valve_duty", "inlet_duty", "inlet_1"),
    ("muscle_1/valve_duty", "exhaust_duty", "exhaust_1"),
    ("muscle_2/valve_duty", "inlet_duty", "inlet_2"),
    ("muscle_2/valve_duty", "exhaust_duty", "exhaust_2"),
)


def on_batch_steps(bag, name: str, column: str, batch) -> np.ndarray:
    """Return ``column`` of topic ``name`` once per step, asserting the bag has every batch step.

    Re-sends are identical, so the first message of each stamp stands for it.
    """
    series = bag.series(name)
    stamps, first = np.unique(series.stamp_ns, return_index=True)
    expected = np.round(batch.time_s * 1e9).astype(np.int64)
    missing, extra = np.setdiff1d(expected, stamps), np.setdiff1d(stamps, expected)
    assert not missing.size and not extra.size, (
        f"{name}: {missing.size} steps missing (first {missing[:5] * 1e-9} s), "
        f"{extra.size} not the batch loop's (first {extra[:5] * 1e-9} s)"
    )
    return series.column(column)[first]


def assert_every_step_is_the_batch_loops(bag, batch) -> None:
    """Every step of BATCH_COMPARED in the bag equals the batch loop's, bit for bit."""
    for name, column, batch_column in BATCH_COMPARED:
        assert np.array_equal(
            on_batch_steps(bag, name, column, batch), batch.columns[batch_column]
        ), (name, column)
