"""Two joints on one shared /joint_states: each allocator uses its own joint's angle only.

The robot-stack layout of the issue: both joints' joint_states remapped onto /joint_states
(bringup --joints 2 --shared-joint-states, real time), each node reading its own joint by name
(joint_1, joint_2 from the namespaces). Both run mode impedance, T_d = S_d (theta_d - theta) + T_ff
with S_d = 10 N m/rad and T_ff = 6.8 N m (scenario impedance_stiffness), about theta_d = 0 for
joint_1 and 0.3 rad for joint_2, so the joints stand apart (at 0 and 0.1 rad while they keep time).

What is judged does not depend on how well a loaded machine keeps real time: each target the
allocator sent, r (F1d - F2d), is the spring's torque at the angle of its own joint's sample of the
same stamp (to rounding), and not at the other joint's angle. How well real time tracks is judged
on one joint, where the same run measures what the machine gave (test_realtime_tracking.py).
"""


import numpy as np
from graph_runs import commanded_torque_nm, run_to_end

from pam_joint_control.analysis.bag_reader import read_bag, read_diagnostics
from pam_joint_control.graph.bringup import GraphSpec

STIFFNESS_NM_PER_RAD, FEEDFORWARD_NM = 10.0, 6.8  # the impedance_stiffness scenario's S_d, T_ff
EQUILIBRIA_RAD = {"/joint_1": 0.0, "/joint_2": 0.3}
DURATION_S = 3.0
# r (F1d - F2d) against S_d (theta_d - theta) + T_ff: the same sums in another order, so rounding
# only (measured: below 1e-14 N m).
ROUNDING_NM = 1e-9
# A stamp tells the joints apart where their springs' torques differ by this much.
APART_NM = 0.1
# The setpoint is constant: a timeout longer than the run keeps the allocator from holding it and
# ramping to safe (then blending back) when a loaded machine delays it, so every target is the
# spring at the angle the allocator used.
SETPOINT_TIMEOUT_S = 10.0


def spring_torque_nm(equilibrium_rad: float, angle_rad):
    """T_d = S_d (theta_d - theta) + T_ff [N m] at the angle theta [rad]."""
    return STIFFNESS_NM_PER_RAD * (equilibrium_rad - angle_rad) + FEEDFORWARD_NM


def test_each_joint_on_one_shared_joint_states_uses_its_own_angle(tmp_path):
    spec = GraphSpec(
        clock_mode="realtime",
        scenario="impedance_stiffness",
        joints=2,
        shared_joint_states=True,
        controllers_composed=True,  # a robot's layout: a controller process beside each driver
        duration_s=DURATION_S,
        record=tmp_path / "bag",
        log_dir=tmp_path / "logs",
        overrides={
            "/joint_2/reference_generator": {"angle_offset": EQUILIBRIA_RAD["/joint_2"]},
            "allocator": {"setpoint_timeout_s": SETPOINT_TIMEOUT_S},
        },
    )
    run_to_end(spec)
    encoders = {
        namespace: read_bag(tmp_path / "bag" / namespace.strip("/"), ["joint_states"]).series(
            "joint_states"
        )
        for namespace in EQUILIBRIA_RAD
    }
    for namespace, equilibrium in EQUILIBRIA_RAD.items():
        bag = tmp_path / "bag" / namespace.strip("/")
        (other,) = [n for n in EQUILIBRIA_RAD if n != namespace]
        stamps, torque = commanded_torque_nm(bag, complete=False)  # a real-time recorder
        # The bag holds both joints' JointStates (one shared topic); read as this joint's, it has
        # this joint's samples only: each target's stamp is one of them.
        own = encoders[namespace]
        assert np.unique(own.stamp_ns).size == own.stamp_ns.size >= 1000, namespace
        common, at_target, at_sample = np.intersect1d(stamps, own.stamp_ns, return_indices=True)
        assert common.size == stamps.size >= 500, (namespace, common.size, stamps.size)
        own_angle = own.column("position")[at_sample]
        other_angle = np.interp(
            common, encoders[other].stamp_ns, encoders[other].column("position")
        )
        torque = torque[at_target]
        own_error = np.abs(torque - spring_torque_nm(equilibrium, own_angle))
        other_error = np.abs(torque - spring_torque_nm(equilibrium, other_angle))
        assert own_error.max() <= ROUNDING_NM, (namespace, np.sort(own_error)[-5:])
        apart = STIFFNESS_NM_PER_RAD * np.abs(own_angle - other_angle) >= APART_NM
        assert apart.sum() >= 100, (namespace, apart.sum())  # the check below can tell them apart
        assert (other_error[apart] > ROUNDING_NM).all(), namespace
        # Its allocator stepped on its own samples and ignored the other joint's, about one each
        # per sample (1 Hz diagnostics: the last report is up to a second before the end).
        (last,) = [r for r in read_diagnostics(bag) if r.node == f"{namespace}/allocator"][-1:]
        steps, ignored = int(last.values["steps"]), int(last.values["ignored_joint_states"])
        assert steps >= 500 and ignored >= 0.5 * steps, (namespace, steps, ignored)
        assert last.values["rejected_messages"] == "0"
