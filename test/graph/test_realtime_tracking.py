"""Real-time tracking in a robot's layout: controllers in one process, the simulator in another.

The joint runs in real time (wall clock, 1 kHz) as a spring, mode impedance (scenario
impedance_stiffness: T_d = S_d (theta_d - theta) + T_ff, S_d = 10 N m/rad, theta_d = 0,
T_ff = 6.8 N m), on the ideal plant, recorded. How well it tracks depends on whether the machine
gave the loop its deadlines, and a shared 2-core machine does not always. So the same run measures
that, from plant/status (every 0.1 s of plant time): the valve driver's watchdog (a muscle without
commands for command_timeout_s, 50 ms, goes safe) and the late periods (a duty more than a period
after its sample, none, or a period stepped without a sample). The bound is on the 0.1 s windows
in which every muscle was commanded, in them and in the window before (the joint settles within
that). Late periods alone are no reason to leave a window out: this layout is late in 10-40 % of
its periods on an idle machine and 60-70 % beside two busy loops, with the error still under
0.04 N m.
"""

import numpy as np
from graph_runs import run_to_end

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.graph.bringup import GraphSpec

STIFFNESS_NM_PER_RAD, FEEDFORWARD_NM = 10.0, 6.8  # the impedance_stiffness scenario's S_d, T_ff
DURATION_S = 4.0
SETTLE_S = 1.0  # the step from the vented start to the spring's rest, left out
# Measured here, in real time: |T - T_d| after 1 s at most 0.02 N m on an idle machine, 0.04 N m
# beside two busy loops (the PWM ripple and late periods). Muscles left without commands (vented)
# put a joint off by more than 1 N m (the median of a starved two-joint run).
WINDOW_BOUND_NM = 0.1
# Half a second of the run: with fewer, the machine would be judged, not the loop.
MIN_WINDOWS_COMMANDED = 5


def test_realtime_tracking_is_bounded_wherever_every_muscle_was_commanded(tmp_path):
    run_to_end(
        GraphSpec(
            clock_mode="realtime",
            scenario="impedance_stiffness",
            controllers_composed=True,
            duration_s=DURATION_S,
            record=tmp_path / "bag",
            log_dir=tmp_path / "logs",
            overrides={"plant_simulator": {"plant_model": "ideal"}},
        )
    )
    bag = read_bag(tmp_path / "bag", ["plant/true_state", "plant/status"])
    status = bag.series("plant/status")
    # The status at plant time k x 0.1 s closes window k, (end k-1, end k].
    window_ends, first = np.unique(status.stamp_ns, return_index=True)
    safe = (status.column("muscle_1_safe") + status.column("muscle_2_safe"))[first]
    commanded = (safe == 0) & (np.roll(safe, 1) == 0)
    commanded[0] = False  # no window before the first
    truth = bag.series("plant/true_state")
    stamps, rows = np.unique(truth.stamp_ns, return_index=True)
    t_s = (stamps - stamps[0]) * 1e-9
    angle, torque = truth.column("angle_rad")[rows], truth.column("torque_nm")[rows]
    error = np.abs(torque - (STIFFNESS_NM_PER_RAD * (0.0 - angle) + FEEDFORWARD_NM))
    window_of_sample = np.searchsorted(window_ends, stamps)  # window k: (end k-1, end k]
    judged = (t_s >= SETTLE_S) & (window_of_sample < window_ends.size)
    judged[judged] &= commanded[window_of_sample[judged]]
    windows = np.unique(window_of_sample[judged])
    print(
        f"windows commanded {windows.size} of {window_ends.size}; late periods "
        f"{status.column('late_periods')[-1]:.0f}; error there p50/p99/max "
        f"{np.percentile(error[judged], [50, 99, 100]) if judged.any() else None}; overall "
        f"p50/p99 {np.percentile(error[t_s >= SETTLE_S], [50, 99])}"
    )
    assert windows.size >= MIN_WINDOWS_COMMANDED, (
        f"every muscle was commanded in only {windows.size} windows of 0.1 s"
    )
    assert error[judged].max() <= WINDOW_BOUND_NM, np.percentile(error[judged], [50, 99, 100])
