"""The values that pass between the stages of the loop.

What the reference generator publishes (joint, impedance or per-muscle setpoints with their rates,
or the open-loop excitation of the valves for identification) and what the allocator asks of each
muscle.
"""

from __future__ import annotations

from typing import NamedTuple

SETPOINT_MODES = ("torque_stiffness", "muscle_force", "open_loop", "impedance")
SIGNALS_OF_MODE = {
    "torque_stiffness": ("torque", "stiffness"),
    "muscle_force": ("force_1", "force_2"),
    "open_loop": ("excitation_1", "excitation_2"),
    # Equilibrium angle theta_d, stiffness S_d, feed-forward torque T_ff (ImpedanceSetpoint).
    "impedance": ("angle", "stiffness", "torque"),
}

# The kind of a setpoint as the allocator's kernels take it (allocator.target_values). JOINT is 1
# and FORCES 0, so True and False of the former joint/force flag still mean the same.
SETPOINT_KIND_FORCES = 0
SETPOINT_KIND_JOINT = 1
SETPOINT_KIND_IMPEDANCE = 2


class JointSetpoint(NamedTuple):
    """T_d [N m], dT_d/dt [N m/s], S_d [N m/rad], dS_d/dt [N m/(rad s)]."""

    torque_nm: float
    torque_rate_nm_per_s: float
    stiffness_nm_per_rad: float
    stiffness_rate_nm_per_rad_s: float


class ImpedanceSetpoint(NamedTuple):
    """An equilibrium-point command: the joint as a spring of stiffness S_d about theta_d.

    theta_d [rad], dtheta_d/dt [rad/s], S_d [N m/rad], dS_d/dt [N m/(rad s)], and a feed-forward
    torque T_ff [N m] with dT_ff/dt [N m/s]. The allocator turns it, at the measured angle theta,
    into the joint setpoint T_d = S_d (theta_d - theta) + T_ff with stiffness S_d
    (allocator.impedance_joint_values). Fields come in (value, rate) pairs, as in JointSetpoint.
    """

    angle_rad: float
    angle_rate_rad_per_s: float
    stiffness_nm_per_rad: float
    stiffness_rate_nm_per_rad_s: float
    feedforward_torque_nm: float
    feedforward_torque_rate_nm_per_s: float


class MuscleForceSetpoint(NamedTuple):
    """F_d [N] and dF_d/dt [N/s] for both muscles (the Fig. 6 experiment drives one)."""

    forces_n: tuple
    force_rates_n_per_s: tuple


class Excitation(NamedTuple):
    """The open-loop drive of Fig. 5: average-model input u of each muscle and its frequency.

    u is the input of eq 12, in [0, 1]; the frequency is the one each sample measures [Hz] (0 while
    settling).
    """

    control_inputs: tuple
    frequencies_hz: tuple


class MuscleTarget(NamedTuple):
    """What the allocator asks of one muscle."""

    force_n: float
    pressure_pa: float
    pressure_rate_pa_per_s: float
    length_m: float
