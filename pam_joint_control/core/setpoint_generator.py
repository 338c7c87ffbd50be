"""The reference generator's core: the configured references evaluated at a time, as setpoints."""

from __future__ import annotations

from pam_joint_control.core.references import make_reference, measurement_frequency_hz
from pam_joint_control.core.setpoints import (
    SETPOINT_MODES,
    SIGNALS_OF_MODE,
    Excitation,
    ImpedanceSetpoint,
    JointSetpoint,
    MuscleForceSetpoint,
)


class SetpointGenerator:
    """Evaluates the configured references at a time.

    ``config`` holds, for each signal name of its mode (SIGNALS_OF_MODE: torque, stiffness,
    force_1, force_2, excitation_1, excitation_2, angle), the keys ``<name>_kind``,
    ``<name>_offset``, ``<name>_amplitude``, ``<name>_frequency_hz``, plus the shared
    ``end_frequency_hz``, ``start_s``, ``duration_s`` (see node_parameters.REFERENCE_GENERATOR).
    """

    def __init__(self, mode: str, config: dict):
        if mode not in SETPOINT_MODES:
            raise ValueError(f"mode {mode!r} not in {SETPOINT_MODES}")
        self.mode = mode
        self.references = [
            make_reference(
                config[f"{name}_kind"],
                config[f"{name}_offset"],
                config[f"{name}_amplitude"],
                config[f"{name}_frequency_hz"],
                config["end_frequency_hz"],
                config["start_s"],
                config["duration_s"],
                config["sweep_steps"],
                config["sweep_settle_s"],
                config["sweep_min_measure_s"],
            )
            for name in SIGNALS_OF_MODE[mode]
        ]

    def at(self, time_s: float):
        if self.mode == "impedance":
            angle, stiffness, torque = self.references
            return ImpedanceSetpoint(
                angle.value(time_s),
                angle.rate(time_s),
                stiffness.value(time_s),
                stiffness.rate(time_s),
                torque.value(time_s),
                torque.rate(time_s),
            )
        first, second = self.references
        if self.mode == "torque_stiffness":
            return JointSetpoint(
                first.value(time_s), first.rate(time_s), second.value(time_s), second.rate(time_s)
            )
        if self.mode == "open_loop":
            return Excitation(
                (first.value(time_s), second.value(time_s)),
                (
                    measurement_frequency_hz(first, time_s),
                    measurement_frequency_hz(second, time_s),
                ),
            )
        return MuscleForceSetpoint(
            (first.value(time_s), second.value(time_s)), (first.rate(time_s), second.rate(time_s))
        )
