"""Real-time tracking in a robot's layout: controllers in one process, the simulator in another.

The joint runs in real time (wall clock, 1 kHz) as a spring, mode impedance (scenario
impedance_stiffness: T_d = S_d (theta_d - theta) + T_ff, S_d = 10 N m/rad, theta_d = 0,
T_ff = 6.8 N m), on the ideal plant, recorded. How well it tracks depends on whether the machine
gave the loop its deadlines, and a shared 2-core machine does not always. So the same run measures
that, from plant/status (every 0.1 s of plant time): the valve driver's watchdog (a muscle without
commands for command_timeout_s, 50 ms, goes safe) and the late periods (a duty more than a period
after its sample, none, or a period stepped without a sample). The bound is on the 0.1 s windows
in which every muscle was commanded, in them and in the second before (a vented joint takes about
that to be back on its spring), and in which no step ran on a duty older than 20 ms, in them and
in the window before (a stall: a process or the machine did not run the loop, and the plant,
on the wall clock, went on with the valves as they were). Late periods alone are no reason to
leave a window out: this layout is late in 10-40 % of its periods on an idle machine and 60-70 %
beside two busy loops, with the error still under 0.04 N m.
"""

import numpy as np
from graph_runs import run_to_end, spring_error_where_commanded

from pam_joint_control.graph.bringup import GraphSpec

STIFFNESS_NM_PER_RAD, FEEDFORWARD_NM = 10.0, 6.8  # the impedance_stiffness scenario's S_d, T_ff
DURATION_S = 6.0
SETTLE_S = 1.0  # the step from the vented start to the spring's rest, left out
# Measured here, in real time: |T - T_d| after 1 s at most 0.02 N m on an idle machine, 0.04 N m
# beside two busy loops (the PWM ripple and late periods). Muscles left without commands (vented)
# put a joint off by more than 1 N m (the median of a starved two-joint run).
WINDOW_BOUND_NM = 0.1
# Half a second of the run: with fewer, the machine would be judged, not the loop. A host that
# takes both cores from the graph for 40 ms every 0.2-0.6 s left 16-25 of 50 windows.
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
    _, error, judged, windows = spring_error_where_commanded(
        tmp_path / "bag", STIFFNESS_NM_PER_RAD, 0.0, FEEDFORWARD_NM, SETTLE_S
    )
    percentiles = np.percentile(error[judged], [50, 99, 100]) if judged.any() else None
    print(f"windows judged {windows}; |T - T_d| there p50/p99/max {percentiles}")
    assert windows >= MIN_WINDOWS_COMMANDED, (
        f"every muscle was commanded in only {windows} windows of 0.1 s"
    )
    assert error[judged].max() <= WINDOW_BOUND_NM, np.percentile(error[judged], [50, 99, 100])
