"""The layout a robot runs, for two joints: one controller process, one valve-driver process.

``bringup --deployment --joints 2``: both joints' reference generator, allocator and both smc in
one process, both plants in one more, stepped on one 1 kHz wall-clock grid. Each joint is a spring
of its own, mode impedance (scenario impedance_stiffness, S_d = 10 N m/rad, T_ff = 6.8 N m) about
its own equilibrium (0 and 0.3 rad), on the ideal plant, recorded. Each joint is judged from its
own bag, twice:

- every target its allocator sent is its own spring at its own joint's sample of the same stamp,
  to rounding (as test_shared_joint_states.py judges it; whatever the machine's load);
- |T - T_d| of its plant, in the 0.1 s windows in which its muscles were commanded and the loop
  not stalled (what a loaded machine does to the deadlines is measured by the same run and left
  out, not judged, as in test_realtime_tracking.py).

A joint that read another's angle, or whose plant got another joint's duties, would be 3 N m off
its spring (10 N m/rad x 0.3 rad); a vented one more than 1 N m.
"""

import json
from pathlib import Path

import numpy as np
from graph_runs import commanded_torque_nm, run_to_end, spring_error_where_commanded

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.graph.bringup import CONTROLLERS, SIMULATORS, Bringup, GraphSpec

STIFFNESS_NM_PER_RAD, FEEDFORWARD_NM = 10.0, 6.8  # the impedance_stiffness scenario's S_d, T_ff
EQUILIBRIA_RAD = {"/joint_1": 0.0, "/joint_2": 0.3}
DURATION_S = 6.0
SETTLE_S = 1.0  # the step from the vented start to the spring's rest, left out
# Measured in commanded windows: at most 0.04-0.07 N m idle and 0.09 N m beside two busy loops
# with two joints; 0.14 N m idle with three, where the controller process falls behind in more
# periods and each late one holds a duty for a period more. Windows with a stall of the loop are
# left out: a shared machine's CI run measured 0.32 N m with them; a host that takes both cores
# from the graph for 40 ms every 0.2-0.6 s, 0.23 N m with them and 0.025 N m without. A joint on
# another's spring is off by S_d x 0.3 rad = 3 N m.
WINDOW_BOUND_NM = 0.3
# A disturbed host can starve the loop for most of a run (seen: 7 windows of 50 commanded, and
# 734 samples stepped in 6 s, beside a test run on a host whose bare sleep loop missed 2-4 % of its
# periods; 15-24 judged with the cores taken as above): a few windows judge the tracking, every
# target the wiring.
MIN_WINDOWS_COMMANDED = 3
MIN_TARGETS = 200
# r (F1d - F2d) against S_d (theta_d - theta) + T_ff: the same sums in another order (rounding).
ROUNDING_NM = 1e-9
# The setpoint is constant: a timeout longer than the run keeps the allocator from holding it and
# ramping to safe (then blending back) when a loaded machine delays it, so every target is the
# spring at the angle the allocator used (as in test_shared_joint_states.py).
SETPOINT_TIMEOUT_S = 10.0


def deployment_spec(tmp_path) -> GraphSpec:
    return GraphSpec(
        clock_mode="realtime",
        scenario="impedance_stiffness",
        joints=len(EQUILIBRIA_RAD),
        deployment=True,
        duration_s=DURATION_S,
        record=tmp_path / "bag",
        log_dir=tmp_path / "logs",
        overrides={
            "plant_simulator": {
                "plant_model": "ideal",
                "summary_path": str(tmp_path / "summary_{namespace}.json"),
            },
            "allocator": {"setpoint_timeout_s": SETPOINT_TIMEOUT_S},
            **{
                f"{namespace}/reference_generator": {"angle_offset": equilibrium}
                for namespace, equilibrium in EQUILIBRIA_RAD.items()
            },
        },
    )


def test_the_deployment_layout_is_two_processes_holding_every_joints_nodes(tmp_path):
    controllers, plants = Bringup(deployment_spec(tmp_path)).deployment_processes()
    assert (controllers.name, plants.name) == (CONTROLLERS, SIMULATORS)

    def members(process) -> list:
        """(node remap, namespace remap) of each node in the process, in order."""
        entries = json.loads(Path(process.command[-1]).read_text())
        return [(entry["ros_args"][2], entry["ros_args"][4]) for entry in entries]

    assert members(plants) == [
        ("__node:=plant_simulator", f"__ns:={namespace}") for namespace in EQUILIBRIA_RAD
    ]
    assert members(controllers) == [
        (f"__node:={node}", f"__ns:={namespace}")
        for namespace in EQUILIBRIA_RAD
        for node in ("reference_generator", "allocator", "smc_1", "smc_2")
    ]


def test_every_joint_of_the_deployment_layout_tracks_its_own_spring(tmp_path):
    run_to_end(deployment_spec(tmp_path))
    for namespace, equilibrium in EQUILIBRIA_RAD.items():
        label = namespace.strip("/")
        bag = tmp_path / "bag" / label
        summary = json.loads((tmp_path / f"summary_{label}.json").read_text())
        assert summary["steps"] == DURATION_S * 1000, (namespace, summary["steps"])
        # Judged where the bag holds both targets and the sample: a real-time recorder beside four
        # busy processes on two cores loses some (seen: about 100 of 2300 targets, on an otherwise
        # idle machine), and that is not this test's subject.
        stamps, torque = commanded_torque_nm(bag, complete=False)
        encoder = read_bag(bag, ["joint_states"]).series("joint_states")
        common, at_target, at_sample = np.intersect1d(
            stamps, encoder.stamp_ns, return_indices=True
        )
        assert common.size >= MIN_TARGETS, (namespace, common.size, stamps.size)
        spring = STIFFNESS_NM_PER_RAD * (equilibrium - encoder.column("position")[at_sample])
        target_error = np.abs(torque[at_target] - spring - FEEDFORWARD_NM)
        assert target_error.max() <= ROUNDING_NM, (namespace, np.sort(target_error)[-5:])
        _, error, judged, windows = spring_error_where_commanded(
            bag, STIFFNESS_NM_PER_RAD, equilibrium, FEEDFORWARD_NM, SETTLE_S
        )
        percentiles = np.percentile(error[judged], [50, 99, 100]) if judged.any() else None
        print(f"{namespace}: windows judged {windows}; |T - T_d| p50/p99/max {percentiles}")
        assert windows >= MIN_WINDOWS_COMMANDED, (namespace, windows)
        assert error[judged].max() <= WINDOW_BOUND_NM, (namespace, percentiles)
