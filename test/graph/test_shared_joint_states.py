"""Two joints on one shared /joint_states: each tracks its own reference, ignoring the other's.

The robot-stack layout of the issue: both joints' joint_states remapped onto /joint_states
(bringup --joints 2 --shared-joint-states, real time), each node reading its own joint by name
(joint_1, joint_2 from the namespaces). Both run mode impedance, T_d = S_d (theta_d - theta) + T_ff
with S_d = 10 N m/rad and T_ff = 6.8 N m (scenario impedance_stiffness), about theta_d = 0 for
joint_1 and 0.3 rad for joint_2. With the load spring, 20 N m/rad about -0.34 rad, the joints rest
at theta = S_d theta_d / (S_d + 20): 0 and 0.1 rad. An allocator that took the other joint's angle
would make T_d off its own reference by S_d |theta_1 - theta_2| = 1 N m.
"""


import numpy as np
import pytest
from graph_runs import run_to_end

from pam_joint_control.analysis.bag_reader import read_bag, read_diagnostics
from pam_joint_control.graph.bringup import GraphSpec

STIFFNESS_NM_PER_RAD, FEEDFORWARD_NM = 10.0, 6.8  # the impedance_stiffness scenario's S_d, T_ff
EQUILIBRIA_RAD = {"/joint_1": 0.0, "/joint_2": 0.3}
DURATION_S = 3.0
SETTLE_S = 1.0  # the step from the vented start to the spring's rest, left out
# One joint alone on this machine (2 cores, shared), real time, ideal plant, same reference,
# recorded: RMS 0.01-0.02 N m, largest 0.04-0.08 N m of |T - T_d(theta)| after 1 s. Two joints on
# the same cores, beside the other graphs a shared machine runs, are sometimes starved for over
# 50 ms: the driver's watchdog vents the muscles (as it should) and the joint drops for a while.
# So the bound is on the median, which such stalls move only if they take half the run: 0.2 N m,
# 2.5 times one joint's largest error, and a fifth of the 1 N m a joint reading the other's angle
# would be off all the time.
MEDIAN_BOUND_NM = 0.2


def torque_error_nm(bag_path, equilibrium_rad: float, settle_s: float = SETTLE_S):
    """Return |T - T_d| [N m] and the angle theta [rad] of a bag's true state after ``settle_s``.

    T_d = S_d (theta_d - theta) + T_ff at the true angle theta; T the muscles' true torque.
    """
    truth = read_bag(bag_path, ["plant/true_state"]).series("plant/true_state")
    stamps, first = np.unique(truth.stamp_ns, return_index=True)
    keep = first[(stamps - stamps[0]) * 1e-9 >= settle_s]
    angle = truth.column("angle_rad")[keep]
    torque = truth.column("torque_nm")[keep]
    error = torque - (STIFFNESS_NM_PER_RAD * (equilibrium_rad - angle) + FEEDFORWARD_NM)
    return np.abs(error), angle


def test_two_joints_on_one_joint_states_each_track_their_own_reference(tmp_path):
    spec = GraphSpec(
        clock_mode="realtime",
        scenario="impedance_stiffness",
        joints=2,
        shared_joint_states=True,
        # A robot's layout (a controller process beside each joint's driver): half the processes
        # of one per node, which two joints' worth on two shared cores could not keep at 1 kHz.
        controllers_composed=True,
        duration_s=DURATION_S,
        record=tmp_path / "bag",
        log_dir=tmp_path / "logs",
        overrides={"/joint_2/reference_generator": {"angle_offset": EQUILIBRIA_RAD["/joint_2"]}},
    )
    run_to_end(spec)
    rest_angles = []
    for namespace, equilibrium in EQUILIBRIA_RAD.items():
        bag = tmp_path / "bag" / namespace.strip("/")
        error, angle = torque_error_nm(bag, equilibrium)
        rest_angles.append(float(np.median(angle)))
        assert error.size >= 1000, namespace  # samples after the settling second
        assert np.median(error) <= MEDIAN_BOUND_NM, (namespace, np.percentile(error, [50, 90]))
        # Its allocator stepped on its own samples and ignored the other joint's, about one each
        # per millisecond (1 Hz diagnostics: the last report is up to a second before the end).
        (last,) = [r for r in read_diagnostics(bag) if r.node == f"{namespace}/allocator"][-1:]
        steps, ignored = int(last.values["steps"]), int(last.values["ignored_joint_states"])
        assert steps >= 1000 and ignored >= 0.5 * steps, (namespace, steps, ignored)
        assert last.values["rejected_messages"] == "0"
        # The bag holds both joints' JointStates (one shared topic): read as this joint's, the
        # encoder angle is this joint's own, at rest where its true angle is.
        measured = read_bag(bag, ["joint_states"]).series("joint_states")
        assert measured.stamp_ns.size >= 1000, namespace
        assert np.median(measured.column("position")[-500:]) == pytest.approx(
            np.median(angle), abs=0.005
        )
    # Each rests where its own spring puts it, theta_d / 3 (0 and 0.1 rad): T_d at the other
    # joint's angle would be off by S_d |theta_1 - theta_2|, five times the bound.
    assert rest_angles == pytest.approx([0.0, 0.1], abs=0.01)
    assert STIFFNESS_NM_PER_RAD * abs(rest_angles[1] - rest_angles[0]) >= 4 * MEDIAN_BOUND_NM
