"""The real node graph, each node its own process, in lockstep.

Tracking, safety, determinism, the bag.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import DEMO_DURATION_S as DURATION_S
from graph_runs import assert_every_step_is_the_batch_loops, on_batch_steps, run_to_end

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.analysis.metrics import joint_metrics
from pam_joint_control.analysis.run_metrics import run_metrics
from pam_joint_control.graph.bringup import GraphSpec
from pam_joint_control.schema.config_file import default_config
from pam_joint_control.schema.scenarios import SCENARIOS
from pam_joint_sim.batch import run_from_config


@pytest.fixture(scope="module")
def lockstep_bag(demo_run):
    return demo_run / "bag"


def test_lockstep_graph_tracks_the_fig7_profile_safely(lockstep_bag):
    """Make demo: the physical plant, the controller on parameters identified from it.

    Measured over 3 s: torque 7.9 %, stiffness (eq 6 of the true pressures) 19 %; braid friction
    is most of it (README). The ideal plant's, under 5 %, is checked in test_reproduce.py.
    """
    metrics = run_metrics(read_bag(lockstep_bag))
    assert metrics["control_steps"] == int(DURATION_S * 1000)
    assert metrics["torque_rms_error_pct"] <= 10.0
    assert metrics["stiffness_rms_error_pct"] <= 25.0
    assert metrics["stiffness_air_spring_share"] > 0.5  # the physical plant's air spring
    assert metrics["max_pressure_kpa"] <= metrics["supply_pressure_kpa"]
    assert metrics["valves_both_open_steps"] == 0
    assert metrics["lockstep_timeouts"] == 0
    # Lockstep steps the plant on the duties for the sample it stepped from, never an older one:
    # the status's stall measure is 0 (real time: a period per late duty, see test_valve_driver).
    status = read_bag(lockstep_bag, ["plant/status"]).series("plant/status")
    assert status.stamp_ns.size >= DURATION_S * 10
    assert status.column("oldest_duty_age_s").max() == 0.0


def test_lockstep_graph_equals_the_batch_loop_bit_for_bit(lockstep_bag, demo_run):
    """Same core objects, same order, same seed: the distributed run is the batch run.

    Also on the demo's plant and parameters: the physical plant, the identified file.
    """
    graph = run_metrics(read_bag(lockstep_bag))
    files = [default_config(), demo_run / "identified_controller.yaml"]
    physical = {"plant_simulator": {"plant_model": "physical"}}
    batch = joint_metrics(run_from_config(files, DURATION_S, physical), 1.0, 1.0 / 400.0)
    for key, value in batch.items():
        assert graph[key] == pytest.approx(value, rel=1e-12), key


def test_bag_holds_every_step_of_every_topic(lockstep_bag):
    bag = read_bag(lockstep_bag)
    steps = int(DURATION_S * 1000) + 1
    for name in (
        "/joint_states",
        "/joint_setpoint",
        "/plant/true_state",
        "/muscle_1/sensors",
        "/muscle_2/sensors",
        "/muscle_1/target",
    ):
        # A step may be re-sent (byte for byte: step 0 while discovery connects the graph, any step
        # whose duties were late), so count distinct stamps.
        assert np.unique(bag.topics[name].stamp_ns).size == steps, name
    # Every clock_period_s (0.01 s) of simulated time.
    clock_ticks = np.unique(bag.topics["/clock"].stamp_ns)
    assert np.array_equal(clock_ticks, np.arange(0, steps, 10) * 1_000_000)
    # Every step; after the last, the hold command of the watchdog and of shutdown.
    for index in (1, 2):
        duty = bag.series(f"muscle_{index}/valve_duty")
        assert np.unique(duty.stamp_ns).size == steps
        assert tuple(duty.values[np.argmax(duty.receive_ns)]) == (0.0, 0.0)
    duties = bag.series("muscle_1/valve_duty").values
    assert ((duties >= 0) & (duties <= 1)).all() and (
        (duties[:, 0] == 0) | (duties[:, 1] == 0)
    ).all()
    assert bag.types["/muscle_1/sensors"] == "std_msgs/msg/Float64MultiArray"


def test_bringup_stops_every_node_on_sigint(tmp_path):
    """The bringup command itself, Ctrl-C mid-run: every node exits, within the grace period."""
    command = [
        sys.executable,
        "-m",
        "pam_joint_control.graph.bringup",
        "--log-dir",
        str(tmp_path / "logs"),
        "--record",
        str(tmp_path / "bag"),
    ]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    simulator_log = tmp_path / "logs" / "root_plant_simulator.log"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not (
        simulator_log.exists()
        and "first lockstep step closed" in simulator_log.read_text(errors="replace")
    ):
        time.sleep(0.1)
    time.sleep(1.0)  # let the loop run (the condition above is the synchronisation)
    started = time.monotonic()
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, output
    assert time.monotonic() - started < 10.0
    assert "stop requested" in output
    assert read_bag(tmp_path / "bag").series("plant/true_state").stamp_ns.size > 0
    leftovers = subprocess.run(
        ["pgrep", "-f", str(tmp_path)], capture_output=True, text=True
    ).stdout.split()
    assert [p for p in leftovers if int(p) != os.getpid()] == []


def test_realtime_mode_runs_on_the_wall_clock_with_overrides_applied(tmp_path):
    """Real time: the simulator steps on the wall clock (stamps are wall time) and stays safe."""
    import json

    summary_path = tmp_path / "summary.json"
    run_to_end(
        GraphSpec(
            clock_mode="realtime",
            duration_s=2.0,
            record=tmp_path / "bag",
            log_dir=tmp_path / "logs",
            overrides={
                "smc_1": {"switching_gain": 0.2},
                "plant_simulator": {"summary_path": str(summary_path)},
            },
        )
    )
    bag = read_bag(tmp_path / "bag")
    truth = bag.series("plant/true_state")
    assert truth.stamp_ns.min() > 1_600_000_000 * 10**9  # wall-clock stamps, not simulated time
    assert (np.diff(np.unique(truth.stamp_ns)) % 1_000_000 == 0).all()  # samples on the 1 ms grid
    summary = json.loads(summary_path.read_text())
    # The plant keeps wall time even when a tick comes late (it steps the missed periods): 2 s
    # simulated took 2 s of the simulator's monotonic clock from its first step to its last, give
    # or take the last tick's lateness. A plant at 0.85 of wall time takes 2.35 s. (Not judged
    # from when the recorder got each sample: beside busy loops the recorder, at nice 10, trails
    # the run by a quarter of a second and more.)
    assert summary["steps"] == 2000 and summary["simulated_s"] == pytest.approx(2.0, abs=1e-9)
    assert summary["stepping_wall_s"] == pytest.approx(2.0, abs=0.1)
    # Periods: those with a commanding muscle (a watchdog trip leaves some out).
    timing = summary["realtime"]
    assert 0 < timing["periods"] <= 2000
    assert timing["skipped_periods"] <= timing["late_periods"] <= timing["periods"]
    assert "/clock" not in bag.topics or bag.topics["/clock"].stamp_ns.size == 0
    assert truth.column("pressure_1_pa").max() <= 400e3
    for index in (1, 2):
        duties = bag.series(f"muscle_{index}/valve_duty").values
        assert ((duties >= 0) & (duties <= 1)).all() and (
            (duties[:, 0] == 0) | (duties[:, 1] == 0)
        ).all()
    assert "switching_gain: 0.2" in (tmp_path / "logs" / "root_smc_1.params.yaml").read_text()


def test_composed_graph_with_a_recorder_still_records_every_step(tmp_path):
    """Composed, messages take the in-process route; a recorder outside still gets every step.

    The recorder matches every topic, so they go through the middleware instead and the bag still
    has every step.
    """
    run_to_end(
        GraphSpec(
            duration_s=1.0, composed=True, record=tmp_path / "bag", log_dir=tmp_path / "logs"
        )
    )
    bag = read_bag(tmp_path / "bag")
    for name in (
        "/joint_states",
        "/joint_setpoint",
        "/muscle_1/sensors",
        "/muscle_2/target",
        "/muscle_1/valve_duty",
        "/plant/true_state",
    ):
        assert np.unique(bag.topics[name].stamp_ns).size == 1001, name


@pytest.mark.parametrize(
    "layout, plant_model",
    [("composed", "ideal"), ("controllers_composed", "ideal"), ("composed", "physical")],
)
def test_composed_graph_equals_the_batch_loop_bit_for_bit(tmp_path, layout, plant_model):
    """Bringup --composed and --composed-controllers: the same steps as the batch loop.

    --composed runs every node in one process and one loop; --composed-controllers the controllers
    in one, the simulator in another. Either plant model: the node and the batch loop call the
    same plant kernels.
    """
    import json

    summary = tmp_path / "summary.json"
    plant = {"plant_model": plant_model}
    run_to_end(
        GraphSpec(
            duration_s=2.0,
            log_dir=tmp_path / "logs",
            **{layout: True},
            overrides={"plant_simulator": {"summary_path": str(summary), **plant}},
        )
    )
    result = json.loads(summary.read_text())
    batch = run_from_config(default_config(), 2.0, {"plant_simulator": plant})
    assert result["steps"] == 2000 and result["lockstep_timeouts"] == 0
    # While it stepped, no node's clock fell behind the stamps: nothing refused as from the future,
    # no watchdog tripped (after the simulator's end the controllers' sensor watchdogs rightly do).
    lines = [
        line
        for path in (tmp_path / "logs").glob("*.log")
        for line in path.read_text().splitlines()
        if line.startswith("[")
    ]

    def stamp(line):
        return float(line.split("] [")[1])  # "[LEVEL] [seconds] [node]: ..."

    ended = max(stamp(line) for line in lines if "plant_simulator: 2000 steps" in line)
    stepping = [line for line in lines if stamp(line) <= ended]
    assert not [
        line
        for line in stepping
        if any(
            text in line
            for text in ("stamp too far in the future", "no sensor data", "no setpoint")
        )
    ]
    assert result["final_pressures_pa"] == [batch.columns["p1"][-1], batch.columns["p2"][-1]]
    assert result["final_angle_rad"] == batch.columns["angle"][-1]


def test_lockstep_graph_equals_the_batch_loop_in_mode_impedance(tmp_path):
    """Scenario impedance_tracking, each node its own process: every step is the batch loop's.

    The reference generator publishes impedance_setpoint; the allocator turns each into T_d =
    S_d (theta_d - theta) + T_ff at the step's measured angle, with the kernel the batch loop
    calls. The graph has no torque_ref topic, so the per-step series are compared: the true state
    and every target and duty, bit for bit.
    """
    plant = {"plant_model": "ideal"}
    run_to_end(
        GraphSpec(
            duration_s=1.0,
            scenario="impedance_tracking",
            record=tmp_path / "bag",
            log_dir=tmp_path / "logs",
            overrides={"plant_simulator": plant},
        )
    )
    overrides = {node: dict(values) for node, values in SCENARIOS["impedance_tracking"].items()}
    batch = run_from_config(default_config(), 1.0, {**overrides, "plant_simulator": plant})
    bag = read_bag(tmp_path / "bag")
    assert not bag.has("joint_setpoint")

    def on_steps(name, column):
        return on_batch_steps(bag, name, column, batch)

    theta_d = on_steps("impedance_setpoint", "angle_rad")
    assert theta_d == pytest.approx(0.05 * np.sin(np.pi * batch.time_s), abs=1e-12)
    assert (on_steps("impedance_setpoint", "stiffness_nm_per_rad") == 10.0).all()
    assert_every_step_is_the_batch_loops(bag, batch)
    assert on_steps("muscle_1/target", "projected").sum() == batch.projected_steps == 0
