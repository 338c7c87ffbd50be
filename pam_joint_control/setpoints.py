"""What the reference generator publishes: joint or per-muscle setpoints with their rates, or the
open-loop excitation of the valves (identification)."""
from __future__ import annotations

from typing import NamedTuple

from pam_joint_control.references import make_reference, measurement_frequency_hz

SETPOINT_MODES = ("torque_stiffness", "muscle_force", "open_loop")
SIGNALS_OF_MODE = {"torque_stiffness": ("torque", "stiffness"), "muscle_force": ("force_1", "force_2"),
                   "open_loop": ("excitation_1", "excitation_2")}


class JointSetpoint(NamedTuple):
    """T_d [N m], dT_d/dt [N m/s], S_d [N m/rad], dS_d/dt [N m/(rad s)]."""

    torque_nm: float
    torque_rate_nm_per_s: float
    stiffness_nm_per_rad: float
    stiffness_rate_nm_per_rad_s: float


class MuscleForceSetpoint(NamedTuple):
    """F_d [N] and dF_d/dt [N/s] for both muscles (the Fig. 6 experiment drives one)."""

    forces_n: tuple
    force_rates_n_per_s: tuple


class Excitation(NamedTuple):
    """Average-model input u of each muscle (eq 12, in [0, 1]) and the frequency each sample measures
    [Hz] (0 while settling); the open-loop drive of Fig. 5."""

    control_inputs: tuple
    frequencies_hz: tuple


class SetpointGenerator:
    """Evaluates the configured references at a time.

    ``config`` holds, for each signal name (torque, stiffness, force_1,
    force_2), the keys ``<name>_kind``, ``<name>_offset``, ``<name>_amplitude``,
    ``<name>_frequency_hz``, plus the shared ``end_frequency_hz``,
    ``start_s``, ``duration_s`` (see node_parameters.REFERENCE_GENERATOR).
    """

    def __init__(self, mode: str, config: dict):
        if mode not in SETPOINT_MODES:
            raise ValueError(f"mode {mode!r} not in {SETPOINT_MODES}")
        self.mode = mode
        self.references = [make_reference(config[f"{name}_kind"], config[f"{name}_offset"],
                                          config[f"{name}_amplitude"], config[f"{name}_frequency_hz"],
                                          config["end_frequency_hz"], config["start_s"], config["duration_s"],
                                          config["sweep_steps"], config["sweep_settle_s"],
                                          config["sweep_min_measure_s"])
                           for name in SIGNALS_OF_MODE[mode]]

    def at(self, time_s: float):
        first, second = self.references
        if self.mode == "torque_stiffness":
            return JointSetpoint(first.value(time_s), first.rate(time_s), second.value(time_s), second.rate(time_s))
        if self.mode == "open_loop":
            return Excitation((first.value(time_s), second.value(time_s)),
                              (measurement_frequency_hz(first, time_s), measurement_frequency_hz(second, time_s)))
        return MuscleForceSetpoint((first.value(time_s), second.value(time_s)),
                                   (first.rate(time_s), second.rate(time_s)))
