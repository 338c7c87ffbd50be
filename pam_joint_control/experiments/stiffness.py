"""Stiffness measured, not computed: the joint on the test rig, in torque mode and impedance mode.

The plant's test rig (plant_simulator ``rig_motion``) imposes the joint angle through a stiff
position servo, theta = theta0 + A sin(2 pi f t), and the joint torque is read from the load
cells; its dynamic stiffness K(f) = -T_hat / theta_hat at f (analysis/dynamic_stiffness.py) is
what a rig on the bench would measure. Two ways to command the same S_d:

- torque mode (the paper's): T_d held, S_d held. The allocator re-solves T_d at each measured
  angle, so a slow push meets almost no stiffness; only faster than the pressure loop can follow
  does the pair's intrinsic stiffness hold.
- impedance mode: the torque reference is S_d (theta_d - theta) + T_ff at the measured angle,
  and S_d is the stiffness reference too, so the joint should be a spring of S_d at every
  frequency.
"""

from __future__ import annotations

import itertools

from pam_joint_control.experiments.batch_jobs import Job, sine_run_s
from pam_joint_control.schema.scenarios import impedance_command

STIFFNESS_FREQUENCIES_HZ = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
COMMANDED_STIFFNESSES_NM_PER_RAD = (5.0, 10.0, 20.0)
# Small enough that the pair stays near one operating point (eq 6 changes little over
# +-0.02 rad), large enough that the load cells' 0.5 N noise averages out over whole periods.
RIG_AMPLITUDE_RAD = 0.02
COMMAND_MODES = ("torque", "impedance")
RIG_SETTLE_S = 1.0
MIN_MEASURE_S, MIN_MEASURE_PERIODS = 2.0, 3
# Small steps of the imposed angle, up and down every second, eight after settling: the torque
# steps by S_d x 0.05 rad, several times the loop's own wander about its reference.
RIG_STEP_RAD, RIG_STEP_PERIOD_S, RIG_STEP_RUN_S = 0.05, 2.0, RIG_SETTLE_S + 8.0


def command_overrides(mode: str, stiffness_nm_per_rad: float) -> dict:
    """Return the reference generator and allocator overrides that command S_d about theta = 0.

    Torque mode: T_d = 0 and S_d held. Impedance mode: theta_d = 0, S_d, no feed-forward torque
    (scenarios.impedance_command).
    """
    if mode == "impedance":
        return impedance_command(stiffness_nm_per_rad)
    if mode != "torque":
        raise ValueError(f"command mode {mode!r} not in {COMMAND_MODES}")
    return {
        "reference_generator": {
            "mode": "torque_stiffness",
            "torque_kind": "constant",
            "torque_offset": 0.0,
            "stiffness_kind": "constant",
            "stiffness_offset": float(stiffness_nm_per_rad),
        },
        "allocator": {"mode": "torque_stiffness"},
    }


def rig_sine(frequency_hz: float, amplitude_rad: float = RIG_AMPLITUDE_RAD) -> dict:
    """Return the plant_simulator overrides of the rig's sine about theta = 0."""
    return {
        "rig_motion": "sine",
        "rig_center_rad": 0.0,
        "rig_amplitude_rad": float(amplitude_rad),
        "rig_frequency_hz": float(frequency_hz),
    }


def rig_duration_s(frequency_hz: float) -> float:
    """Return the run's length [s]: the settling time, then whole periods, >= 3 and >= 2 s."""
    return sine_run_s(frequency_hz, RIG_SETTLE_S, MIN_MEASURE_S, MIN_MEASURE_PERIODS)


def stiffness_jobs(
    configs,
    plants: dict,
    controller: dict,
    modes=COMMAND_MODES,
    stiffnesses=COMMANDED_STIFFNESSES_NM_PER_RAD,
    frequencies=STIFFNESS_FREQUENCIES_HZ,
) -> list:
    """Return the rig runs: every plant x mode x S_d x frequency, as dynamic_stiffness Jobs.

    ``plants``: name -> plant_simulator overrides (the rig's are added); ``controller``: smc_1
    overrides. Each row is tagged with plant, mode, S_d and the frequency.
    """
    jobs = []
    for (plant, plant_overrides), mode, stiffness, frequency in itertools.product(
        plants.items(), modes, stiffnesses, frequencies
    ):
        overrides = {
            **command_overrides(mode, stiffness),
            "plant_simulator": {**plant_overrides, **rig_sine(frequency)},
            "smc_1": dict(controller),
        }
        jobs.append(
            Job(
                label=f"rig {plant} {mode} S_d {stiffness:g} at {frequency:g} Hz",
                configs=tuple(str(path) for path in configs),
                overrides=overrides,
                duration_s=rig_duration_s(frequency),
                settle_s=RIG_SETTLE_S,
                tags={
                    "plant": plant,
                    "mode": mode,
                    "commanded_stiffness_nm_per_rad": float(stiffness),
                    "frequency_hz": float(frequency),
                },
                measure="dynamic_stiffness",
                measure_args={"frequency_hz": float(frequency)},
            )
        )
    return jobs


def rig_steps(step_rad: float = RIG_STEP_RAD) -> dict:
    """Return the plant_simulator overrides of the rig's square wave of steps about theta = 0."""
    return {
        "rig_motion": "steps",
        "rig_center_rad": -0.5 * float(step_rad),
        "rig_step_rad": float(step_rad),
        "rig_step_period_s": RIG_STEP_PERIOD_S,
    }


def step_stiffness_jobs(
    configs, plants: dict, controller: dict, modes=COMMAND_MODES, stiffnesses=(10.0,)
) -> list:
    """Return the rig's step runs: every plant x mode x S_d, as step_stiffness Jobs.

    The rig steps the angle by RIG_STEP_RAD up and down; the rows give -delta T / delta theta a
    few delays after each step (the fast intrinsic stiffness first, then what the loop makes of
    it).
    """
    jobs = []
    for (plant, plant_overrides), mode, stiffness in itertools.product(
        plants.items(), modes, stiffnesses
    ):
        jobs.append(
            Job(
                label=f"rig steps {plant} {mode} S_d {stiffness:g}",
                configs=tuple(str(path) for path in configs),
                overrides={
                    **command_overrides(mode, stiffness),
                    "plant_simulator": {**plant_overrides, **rig_steps()},
                    "smc_1": dict(controller),
                },
                duration_s=RIG_STEP_RUN_S,
                settle_s=RIG_SETTLE_S,
                tags={
                    "plant": plant,
                    "mode": mode,
                    "commanded_stiffness_nm_per_rad": float(stiffness),
                },
                measure="step_stiffness",
            )
        )
    return jobs
