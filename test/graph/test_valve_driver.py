"""The valve driver's (plant simulator's) safety policies, on a real-time graph.

The graph's nodes run as separate processes. What a dead controller does to the graph (stop with
every valve in its safe state, or restart it) and what a second publisher on a valve topic gets
(every command on that topic refused, reported). Each case is judged from the bag.
"""

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pam_joint_control.analysis.bag_reader import read_bag, read_diagnostics
from pam_joint_control.core.health import ERROR
from pam_joint_control.graph.bringup import Bringup, GraphSpec
from pam_joint_control.schema.config_file import default_config, parameters_for
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

START_TIMEOUT_S = 60.0
COMMAND_TIMEOUT_S = parameters_for("plant_simulator", PLANT_SIMULATOR, default_config())[
    "command_timeout_s"
]


@pytest.fixture
def start_graph(tmp_path):
    """Start a recorded real-time graph; every graph started is stopped at the end of the test."""
    started = []

    def start(**spec) -> Bringup:
        bringup = Bringup(
            GraphSpec(
                clock_mode="realtime",
                record=tmp_path / "bag",
                log_dir=tmp_path / "logs",
                **spec,
            )
        )
        started.append(bringup)
        bringup.start()
        wait_for(lambda: "stepping started" in log_of(bringup, "plant_simulator"), "stepping")
        return bringup

    yield start
    for bringup in started:
        bringup.stop()


def node_of(bringup: Bringup, name: str):
    return [p for p in bringup.processes if p.name == name][-1]


def log_of(bringup: Bringup, name: str) -> str:
    return node_of(bringup, name).log_path.read_text(errors="replace")


def wait_for(condition, what: str, timeout_s: float = START_TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        time.sleep(0.05)


def test_a_dead_controller_stops_the_graph_with_every_valve_vented(start_graph, tmp_path):
    bringup = start_graph(duration_s=0.0)  # on_node_exit stop, safe_valve_state vent: the defaults
    time.sleep(1.0)  # let the loop pressurise the muscles (not a synchronisation)
    node_of(bringup, "smc_1").process.kill()
    reason = bringup.wait()
    assert reason.startswith("/smc_1 exited with -9"), reason
    codes = bringup.stop()
    assert codes["/plant_simulator"] == 0 and codes["/recorder"] == 0, codes
    bag = read_bag(tmp_path / "bag")
    truth = bag.series("plant/true_state")
    vented = truth.values[-50:]  # the last of the 100 safe-stop steps, past the valve delays
    columns = bag.series("plant/true_state")
    # If the recorder lost the end of the safe stop, the stamps say so (the last 100 are 1 ms
    # apart when it did not).
    lost = f"last stamps, ms apart: {np.diff(truth.stamp_ns[-101:]) / 1e6}"
    for index in (1, 2):
        assert (columns.column(f"inlet_{index}_open")[-50:] == 0.0).all(), lost
        assert (columns.column(f"exhaust_{index}_open")[-50:] == 1.0).all(), lost
        pressure = columns.column(f"pressure_{index}_pa")[-50:]
        assert (np.diff(pressure) < 0).all() or pressure.max() == 0.0  # venting
    assert len(vented) == 50
    status = bag.series("plant/status")
    assert status.column("muscle_1_safe")[-1] == 1.0 and status.column("muscle_2_safe")[-1] == 1.0
    assert "stop requested: every valve vent" in log_of(bringup, "plant_simulator")
    for node in bringup.processes:  # at start: rclpy's costly first log call is not in the loop
        assert "discovery range LOCALHOST" in log_of(bringup, node.name), node.label


def test_with_hold_the_stopped_graph_keeps_its_air(start_graph, tmp_path):
    bringup = start_graph(
        duration_s=0.0, overrides={"plant_simulator": {"safe_valve_state": "hold"}}
    )
    time.sleep(1.0)  # let the loop pressurise the muscles (not a synchronisation)
    node_of(bringup, "smc_2").process.kill()
    assert bringup.wait().startswith("/smc_2 exited")
    bringup.stop()
    truth = read_bag(tmp_path / "bag").series("plant/true_state")
    for index in (1, 2):
        assert (truth.column(f"inlet_{index}_open")[-50:] == 0.0).all()
        assert (truth.column(f"exhaust_{index}_open")[-50:] == 0.0).all()
        pressure = truth.column(f"pressure_{index}_pa")[-50:]
        assert np.ptp(pressure) == 0.0 and pressure[0] > 10e3  # held, and there was air to hold


def test_the_restart_policy_starts_a_dead_controller_again_and_it_rejoins(start_graph, tmp_path):
    """A controller that exits is started again, and the simulator takes its commands back.

    It exits on SIGTERM here: after a SIGKILL, Fast DDS's shared memory left behind can keep a
    new participant of the same domain from ever matching (eProsima/Fast-DDS#1144, #5469), which
    would test the middleware, not the policy. test_faults kills one with SIGKILL in lockstep.
    """
    bringup = start_graph(duration_s=0.0, on_node_exit="restart")
    time.sleep(1.0)  # let the loop run (not a synchronisation)
    rejoined_before = log_of(bringup, "plant_simulator").count("muscle 1: commands back")
    node_of(bringup, "smc_1").process.send_signal(signal.SIGTERM)

    def rejoined() -> bool:
        return (
            log_of(bringup, "plant_simulator").count("muscle 1: commands back") > rejoined_before
        )

    deadline = time.monotonic() + START_TIMEOUT_S
    reason = bringup.wait(lambda: rejoined() or time.monotonic() > deadline)
    assert reason == "stop requested" and rejoined(), log_of(bringup, "plant_simulator")[-2000:]
    assert bringup.restarts == {"/smc_1": 1}
    bringup.stop()
    status = read_bag(tmp_path / "bag").series("plant/status")
    assert status.column("muscle_1_safe").max() == 1.0  # its valves went safe meanwhile


def test_a_stalled_valve_driver_shows_the_stall_in_its_status(start_graph, tmp_path):
    """SIGSTOP of the simulator for 25 ms, shorter than its command watchdog's 50 ms.

    Resumed, it catches up on the wall clock with the duties it held: its plant/status says how
    old the oldest of them was (what the real-time tracking tests leave out), or, had the machine
    made the stall longer than the watchdog's timeout, counts a trip.
    """
    bringup = start_graph(duration_s=0.0)
    time.sleep(1.0)  # let the loop run (not a synchronisation)
    simulator = node_of(bringup, "plant_simulator").process
    stopped_ns = time.time_ns()
    simulator.send_signal(signal.SIGSTOP)
    time.sleep(0.025)  # the stall's length (not a synchronisation)
    simulator.send_signal(signal.SIGCONT)
    time.sleep(0.5)  # run on, for the status of the windows after it
    bringup.stop()
    status = read_bag(tmp_path / "bag").series("plant/status")
    before, after = status.stamp_ns < stopped_ns, (
        (status.stamp_ns >= stopped_ns) & (status.stamp_ns < stopped_ns + 300_000_000)
    )
    trips = status.column("command_watchdog_trips")
    age_s = status.column("oldest_duty_age_s")
    assert after.sum() >= 2 and before.any(), status.stamp_ns
    tripped = trips[after].max() > trips[before].max()
    # The last duty before the stop answered a sample at most a period before it; the catch-up
    # steps run to at least 25 ms after it, less the period a step starts before its end.
    assert tripped or age_s[after].max() >= 0.023, (age_s[after], trips[after])
    # Whatever the machine did: a duty is taken at most command_timeout_s after its stamp (older
    # is stale, refused) and held at most command_timeout_s more (then the watchdog trips), give
    # or take the period a step starts before the tick. A clock mixed up would be far beyond.
    assert age_s.max() <= 2 * COMMAND_TIMEOUT_S + 0.002, age_s.max()


INTRUDER = r"""
import sys, time
import rclpy
from rclpy.node import Node
from pam_joint_msgs_py.endpoints import create_publisher
from pam_joint_msgs_py.topics import muscle_topics
rclpy.init()
node = Node("intruder")
topic = muscle_topics(1)["valve_duty"]
publisher = create_publisher(node, topic)
while publisher.get_subscription_count() < 2:   # the simulator and the recorder
    rclpy.spin_once(node, timeout_sec=0.01)
print("matched", flush=True)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:   # a fully open inlet, valid in every other respect, at about 300 Hz
    publisher.publish(topic.layout.serialize(node.get_clock().now().nanoseconds, (1.0, 0.0)))
    time.sleep(1 / 300)
node.destroy_node()
rclpy.shutdown()
print("done", flush=True)
"""


def test_a_second_publisher_on_a_valve_topic_is_refused_and_reported(start_graph, tmp_path):
    bringup = start_graph(duration_s=0.0)
    intruder = subprocess.run(
        [sys.executable, "-c", INTRUDER, "1.5"], capture_output=True, text=True, timeout=120
    )
    assert intruder.stdout.split() == ["matched", "done"], intruder.stderr
    log = log_of(bringup, "plant_simulator")
    wait_for(
        lambda: log_of(bringup, "plant_simulator").count("muscle 1: commands back") >= 1,
        "muscle 1 commanded again after the intruder left",
    )
    bringup.stop()
    assert "beside the accepted /smc_1: every command refused" in log_of(
        bringup, "plant_simulator"
    )
    bag = read_bag(tmp_path / "bag")
    status = bag.series("plant/status")
    safe_1 = status.column("muscle_1_safe")
    assert safe_1.max() == 1.0  # the watchdog closed muscle 1's valves while no command counted
    assert status.column("rejected_duty_commands")[-1] > 100
    truth = bag.series("plant/true_state")
    # Obeyed, a fully open inlet for 1.5 s fills the muscle towards the 400 kPa supply.
    assert truth.column("pressure_1_pa").max() < 300e3, truth.column("pressure_1_pa").max()
    records = [r for r in read_diagnostics(tmp_path / "bag") if r.node == "/plant_simulator"]
    assert any(r.level == ERROR and "rejecting input" in r.message for r in records)
    assert "accepted from /smc_1 only" in log
