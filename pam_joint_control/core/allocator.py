"""Torque/stiffness to muscle force and pressure targets (paper eq 7-11).

An impedance (equilibrium-point) command becomes such a torque/stiffness setpoint at the measured
angle first (impedance_joint_values).

Both joint quantities are linear in the two pressures at fixed lengths:

    T = r (phi1 P1 - phi2 P2)                 (eq 1, 5)
    S = c (L1 P1 + L2 P2),  c = 3 r^2/(2 pi n^2)   (eq 3, 6)

so eq 9 is a 2x2 linear system. Rather than inverting Q (singular when both
muscles are fully contracted) we walk along the line of pressures that give
the wanted torque: the point on that line whose stiffness is nearest the
wanted one, restricted to the box 0 <= P <= Ps, is the exact eq 9 solution
whenever that is feasible, and otherwise the projection with the stated
priority: **torque first** (clamped to what the box can give), then stiffness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pam_joint_control.core.kernels import kernel
from pam_joint_control.core.muscle import MuscleGeometry, force_per_pressure, muscle_lengths
from pam_joint_control.core.setpoints import (
    SETPOINT_KIND_FORCES,
    SETPOINT_KIND_IMPEDANCE,
    SETPOINT_KIND_JOINT,
    ImpedanceSetpoint,
    JointSetpoint,
    MuscleTarget,
)

_EPS = 1e-12
# |dPd/dt| is clamped to this many supply pressures per second: far beyond what any valve can do
# (the supply is reached in a few time constants, 0.1 s), and keeps an absurd rate finite.
MAX_RATE_SUPPLIES_PER_S = 100.0


@dataclass(frozen=True)
class Allocation:
    """Per-muscle targets and what the projection had to change.

    Attributes:
        pressures_pa: (P1d, P2d) [Pa], each in [0, supply].
        pressure_rates_pa_per_s: (dP1d/dt, dP2d/dt) [Pa/s].
        forces_n: (F1d, F2d) = phi(L) Pd, eq 11 [N], each >= 0.
        lengths_m: (L1, L2) the targets were computed at [m].
        torque_nm, stiffness_nm_per_rad: what the targets actually give.
        torque_clamped: the wanted torque was outside the reachable range.
        stiffness_clamped: the wanted stiffness was not reachable at that torque.
    """

    pressures_pa: tuple
    pressure_rates_pa_per_s: tuple
    forces_n: tuple
    lengths_m: tuple
    torque_nm: float
    stiffness_nm_per_rad: float
    torque_clamped: bool
    stiffness_clamped: bool

    @property
    def projected(self) -> bool:
        return self.torque_clamped or self.stiffness_clamped


@kernel
def _stiffness_coefficient(geometry: MuscleGeometry) -> float:
    r = geometry.pulley_radius_m
    n = geometry.braid_turns
    return 3.0 * r * r / (2.0 * math.pi * n * n)


@kernel
def _all_finite(values) -> bool:
    for value in values:
        if not math.isfinite(value):
            return False
    return True


@kernel
def allocate_pressures(
    torque_nm: float,
    stiffness_nm_per_rad: float,
    lengths_m,
    supply_pa: float,
    geometry: MuscleGeometry,
):
    """Solve eq 9 for (P1d, P2d) in [0, supply]^2, torque first.

    Args:
        torque_nm: wanted joint torque T_d [N m].
        stiffness_nm_per_rad: wanted joint stiffness S_d [N m/rad].
        lengths_m: current muscle lengths (L1, L2) [m].
        supply_pa: supply pressure Ps [Pa].
    Returns:
        ((P1d, P2d), torque_clamped, stiffness_clamped)
    """
    length_1, length_2 = lengths_m
    phi_1 = max(force_per_pressure(length_1, geometry), 0.0)
    phi_2 = max(force_per_pressure(length_2, geometry), 0.0)
    r = geometry.pulley_radius_m
    c = _stiffness_coefficient(geometry)

    torque_max = r * phi_1 * supply_pa
    torque_min = -r * phi_2 * supply_pa
    torque_reachable = min(max(torque_nm, torque_min), torque_max)
    torque_clamped = abs(torque_reachable - torque_nm) > 1e-9 * max(1.0, abs(torque_nm))
    per_radius = torque_reachable / r  # phi1 P1 - phi2 P2 on the torque line

    if phi_1 <= _EPS and phi_2 <= _EPS:
        # No muscle can pull: torque is zero whatever the pressures; use equal
        # pressures for the stiffness, which is all that is left to choose.
        equal = stiffness_nm_per_rad / (c * (length_1 + length_2))
        equal_clamped = min(max(equal, 0.0), supply_pa)
        return (equal_clamped, equal_clamped), torque_clamped, equal_clamped != equal

    # Torque line: base + t * (phi2, phi1); base on a box edge.
    if phi_1 >= phi_2:
        base_1, base_2 = per_radius / phi_1, 0.0
    else:
        base_1, base_2 = 0.0, -per_radius / phi_2
    direction_1, direction_2 = phi_2, phi_1
    t_low, t_high = -math.inf, math.inf
    if direction_1 > _EPS:
        t_low = max(t_low, (0.0 - base_1) / direction_1)
        t_high = min(t_high, (supply_pa - base_1) / direction_1)
    if direction_2 > _EPS:
        t_low = max(t_low, (0.0 - base_2) / direction_2)
        t_high = min(t_high, (supply_pa - base_2) / direction_2)
    if t_low > t_high:  # only by rounding, torque_reachable lies on the box
        t_low = t_high = 0.5 * (t_low + t_high)

    stiffness_at_base = c * (length_1 * base_1 + length_2 * base_2)
    stiffness_per_t = c * (length_1 * direction_1 + length_2 * direction_2)
    t_wanted = (stiffness_nm_per_rad - stiffness_at_base) / stiffness_per_t
    t_chosen = min(max(t_wanted, t_low), t_high)
    stiffness_clamped = abs(t_chosen - t_wanted) * stiffness_per_t > 1e-9 * max(
        1.0, abs(stiffness_nm_per_rad)
    )
    pressures = (
        min(max(base_1 + t_chosen * direction_1, 0.0), supply_pa),
        min(max(base_2 + t_chosen * direction_2, 0.0), supply_pa),
    )
    return pressures, torque_clamped, stiffness_clamped


@kernel
def pressure_rates_for_setpoint_rates(
    torque_rate_nm_per_s: float,
    stiffness_rate_nm_per_rad_s: float,
    lengths_m,
    geometry: MuscleGeometry,
):
    """dPd/dt from the setpoint rates at fixed lengths, eq 9 differentiated [Pa/s].

    The lengths' own rate (dQ/dt) is left out on purpose: it needs the joint
    velocity, which an incremental encoder only gives noisily, and the
    sliding-mode switching term covers the rest (docs/design.md 2.2).
    """
    length_1, length_2 = lengths_m
    phi_1 = max(force_per_pressure(length_1, geometry), 0.0)
    phi_2 = max(force_per_pressure(length_2, geometry), 0.0)
    r = geometry.pulley_radius_m
    c = _stiffness_coefficient(geometry)
    determinant = phi_1 * length_2 + phi_2 * length_1
    if determinant <= _EPS:
        return 0.0, 0.0
    torque_term = torque_rate_nm_per_s / r
    stiffness_term = stiffness_rate_nm_per_rad_s / c
    return (
        (length_2 * torque_term + phi_2 * stiffness_term) / determinant,
        (phi_1 * stiffness_term - length_1 * torque_term) / determinant,
    )


@kernel
def _limited_rate(rate: float, rate_limit: float) -> float:
    if math.isfinite(rate):
        return min(max(rate, -rate_limit), rate_limit)
    return math.copysign(rate_limit, rate)


@kernel
def allocation_values(
    torque_nm: float,
    torque_rate_nm_per_s: float,
    stiffness_nm_per_rad: float,
    stiffness_rate_nm_per_rad_s: float,
    joint_angle_rad: float,
    supply_pa: float,
    geometry: MuscleGeometry,
):
    """:func:`allocate` as plain numbers (what the compiled batch loop calls).

    Returns ((P1d, P2d), (dP1d/dt, dP2d/dt), (F1d, F2d), (L1, L2), torque_nm, stiffness_nm_per_rad,
    torque_clamped, stiffness_clamped).
    """
    if not _all_finite(
        (
            torque_nm,
            torque_rate_nm_per_s,
            stiffness_nm_per_rad,
            stiffness_rate_nm_per_rad_s,
            joint_angle_rad,
            supply_pa,
        )
    ):
        raise ValueError("allocate: non-finite setpoint, angle or supply")
    lengths = muscle_lengths(joint_angle_rad, geometry)
    pressures, torque_clamped, stiffness_clamped = allocate_pressures(
        torque_nm, stiffness_nm_per_rad, lengths, supply_pa, geometry
    )
    rate_1, rate_2 = pressure_rates_for_setpoint_rates(
        torque_rate_nm_per_s, stiffness_rate_nm_per_rad_s, lengths, geometry
    )
    if torque_clamped or stiffness_clamped:
        if pressures[0] <= 0.0 or pressures[0] >= supply_pa:
            rate_1 = 0.0
        if pressures[1] <= 0.0 or pressures[1] >= supply_pa:
            rate_2 = 0.0
    rate_limit = MAX_RATE_SUPPLIES_PER_S * supply_pa
    rates = (_limited_rate(rate_1, rate_limit), _limited_rate(rate_2, rate_limit))
    forces = (
        max(force_per_pressure(lengths[0], geometry), 0.0) * pressures[0],
        max(force_per_pressure(lengths[1], geometry), 0.0) * pressures[1],
    )
    r = geometry.pulley_radius_m
    c = _stiffness_coefficient(geometry)
    return (
        pressures,
        rates,
        forces,
        lengths,
        r * (forces[0] - forces[1]),
        c * (lengths[0] * pressures[0] + lengths[1] * pressures[1]),
        torque_clamped,
        stiffness_clamped,
    )


def allocate(
    torque_nm: float,
    torque_rate_nm_per_s: float,
    stiffness_nm_per_rad: float,
    stiffness_rate_nm_per_rad_s: float,
    joint_angle_rad: float,
    supply_pa: float,
    geometry: MuscleGeometry,
) -> Allocation:
    """Per-muscle force and pressure targets for a torque/stiffness setpoint (eq 7-11).

    Args:
        torque_nm, torque_rate_nm_per_s: T_d [N m] and dT_d/dt [N m/s].
        stiffness_nm_per_rad, stiffness_rate_nm_per_rad_s: S_d [N m/rad], dS_d/dt [N m/(rad s)].
        joint_angle_rad: measured joint angle [rad]; gives the lengths.
        supply_pa: supply pressure [Pa].
    A pressure held at a bound by the projection gets rate zero.

    Raises:
        ValueError: if any argument is not finite (the nodes reject such input before this).
    """
    return Allocation(
        *allocation_values(
            float(torque_nm),
            float(torque_rate_nm_per_s),
            float(stiffness_nm_per_rad),
            float(stiffness_rate_nm_per_rad_s),
            float(joint_angle_rad),
            float(supply_pa),
            geometry,
        )
    )


@kernel
def muscle_force_targets(
    force_n: float,
    force_rate_n_per_s: float,
    length_m: float,
    supply_pa: float,
    geometry: MuscleGeometry,
):
    """Pressure target and its rate for a direct force setpoint (Fig. 6 mode).

    Returns (force_n, pressure_pa, pressure_rate_pa_per_s, clamped): the force
    is clamped to [0, phi(L) Ps], what the muscle can pull at this length.
    Raises ValueError on a non-finite argument.
    """
    if not _all_finite((force_n, force_rate_n_per_s, length_m, supply_pa)):
        raise ValueError("muscle_force_targets: non-finite force, rate, length or supply")
    phi = max(force_per_pressure(length_m, geometry), 0.0)
    if phi <= _EPS:
        return 0.0, 0.0, 0.0, force_n != 0.0
    reachable = min(max(force_n, 0.0), phi * supply_pa)
    clamped = reachable != force_n
    rate_limit = MAX_RATE_SUPPLIES_PER_S * supply_pa
    rate = 0.0 if clamped else min(max(force_rate_n_per_s / phi, -rate_limit), rate_limit)
    return reachable, reachable / phi, rate, clamped


@kernel
def impedance_joint_values(
    angle_rad: float,
    angle_rate_rad_per_s: float,
    stiffness_nm_per_rad: float,
    stiffness_rate_nm_per_rad_s: float,
    feedforward_torque_nm: float,
    feedforward_torque_rate_nm_per_s: float,
    joint_angle_rad: float,
):
    """Return the joint setpoint of an impedance command at the measured angle theta.

    The joint is to be a spring of stiffness S_d about the equilibrium angle theta_d, plus the
    feed-forward torque T_ff:

        T_d = S_d (theta_d - theta) + T_ff
        dT_d/dt = dS_d/dt (theta_d - theta) + S_d dtheta_d/dt + dT_ff/dt

    and S_d is also the stiffness setpoint of eq 7-11. The rate leaves out -S_d dtheta/dt: it
    needs the joint velocity, which the allocator does not have and an incremental encoder gives
    only as a noisy difference quotient; the force loops' feedback covers it, as it covers the
    lengths' own rate (pressure_rates_for_setpoint_rates).

    Args:
        angle_rad, angle_rate_rad_per_s: theta_d [rad], dtheta_d/dt [rad/s].
        stiffness_nm_per_rad, stiffness_rate_nm_per_rad_s: S_d [N m/rad], dS_d/dt [N m/(rad s)].
        feedforward_torque_nm, feedforward_torque_rate_nm_per_s: T_ff [N m], dT_ff/dt [N m/s].
        joint_angle_rad: measured joint angle theta [rad].
    Returns:
        (T_d, dT_d/dt, S_d, dS_d/dt), a JointSetpoint's fields.
    """
    deflection = angle_rad - joint_angle_rad
    return (
        stiffness_nm_per_rad * deflection + feedforward_torque_nm,
        stiffness_rate_nm_per_rad_s * deflection
        + stiffness_nm_per_rad * angle_rate_rad_per_s
        + feedforward_torque_rate_nm_per_s,
        stiffness_nm_per_rad,
        stiffness_rate_nm_per_rad_s,
    )


def joint_setpoint_at(setpoint: ImpedanceSetpoint, joint_angle_rad: float) -> JointSetpoint:
    """Return the JointSetpoint an impedance command asks for at the measured angle.

    See impedance_joint_values, which computes it.
    """
    return JointSetpoint(
        *impedance_joint_values(
            float(setpoint.angle_rad),
            float(setpoint.angle_rate_rad_per_s),
            float(setpoint.stiffness_nm_per_rad),
            float(setpoint.stiffness_rate_nm_per_rad_s),
            float(setpoint.feedforward_torque_nm),
            float(setpoint.feedforward_torque_rate_nm_per_s),
            float(joint_angle_rad),
        )
    )


@kernel
def target_values(
    kind: int,
    first: float,
    second: float,
    third: float,
    fourth: float,
    fifth: float,
    sixth: float,
    joint_angle_rad: float,
    supply_pa: float,
    geometry: MuscleGeometry,
):
    """Both muscles' targets as plain numbers, for any kind of setpoint.

    Args:
        kind: setpoints.SETPOINT_KIND_JOINT for (T_d, dT_d/dt, S_d, dS_d/dt) = (first, second,
            third, fourth), eq 7-11; SETPOINT_KIND_FORCES for muscle forces (F1d, F2d, dF1d/dt,
            dF2d/dt), passed per muscle; both ignore fifth and sixth. SETPOINT_KIND_IMPEDANCE for
            (theta_d, dtheta_d/dt, S_d, dS_d/dt, T_ff, dT_ff/dt): turned into the joint setpoint at
            ``joint_angle_rad`` (impedance_joint_values), then as a joint one.
    Returns:
        ((F1d, P1d, dP1d/dt, L1), (F2d, P2d, dP2d/dt, L2), projected)
    """
    if kind == SETPOINT_KIND_FORCES:
        length_1, length_2 = muscle_lengths(joint_angle_rad, geometry)
        force_1, pressure_1, rate_1, clamped_1 = muscle_force_targets(
            first, third, length_1, supply_pa, geometry
        )
        force_2, pressure_2, rate_2, clamped_2 = muscle_force_targets(
            second, fourth, length_2, supply_pa, geometry
        )
        return (
            (force_1, pressure_1, rate_1, length_1),
            (force_2, pressure_2, rate_2, length_2),
            clamped_1 or clamped_2,
        )
    if kind == SETPOINT_KIND_IMPEDANCE:
        first, second, third, fourth = impedance_joint_values(
            first, second, third, fourth, fifth, sixth, joint_angle_rad
        )
    pressures, rates, forces, lengths, _, _, torque_clamped, stiffness_clamped = (
        allocation_values(first, second, third, fourth, joint_angle_rad, supply_pa, geometry)
    )
    return (
        (forces[0], pressures[0], rates[0], lengths[0]),
        (forces[1], pressures[1], rates[1], lengths[1]),
        torque_clamped or stiffness_clamped,
    )


def target_inputs(setpoint):
    """Return a JointSetpoint, ImpedanceSetpoint or MuscleForceSetpoint as target_values takes it.

    That is (kind, (first, second, third, fourth, fifth, sixth)): the kind's code
    (setpoints.SETPOINT_KIND_*) and six numbers, the last two zero for joint and force setpoints.
    """
    if isinstance(setpoint, JointSetpoint):
        return SETPOINT_KIND_JOINT, (
            float(setpoint.torque_nm),
            float(setpoint.torque_rate_nm_per_s),
            float(setpoint.stiffness_nm_per_rad),
            float(setpoint.stiffness_rate_nm_per_rad_s),
            0.0,
            0.0,
        )
    if isinstance(setpoint, ImpedanceSetpoint):
        return SETPOINT_KIND_IMPEDANCE, tuple(float(value) for value in setpoint)
    forces, rates = setpoint.forces_n, setpoint.force_rates_n_per_s
    return SETPOINT_KIND_FORCES, (
        float(forces[0]),
        float(forces[1]),
        float(rates[0]),
        float(rates[1]),
        0.0,
        0.0,
    )


def targets_for_setpoint(
    setpoint, joint_angle_rad: float, supply_pa: float, geometry: MuscleGeometry
):
    """Both muscles' targets for any kind of setpoint, and whether it was projected.

    Args:
        setpoint: a JointSetpoint (eq 7-11), an ImpedanceSetpoint (its joint setpoint at
            ``joint_angle_rad``, then eq 7-11) or a MuscleForceSetpoint (forces passed per muscle).
        joint_angle_rad: measured joint angle [rad].
    Returns:
        (MuscleTarget for muscle 1, MuscleTarget for muscle 2, projected: bool)
    """
    kind, values = target_inputs(setpoint)
    first, second, projected = target_values(
        kind, *values, float(joint_angle_rad), float(supply_pa), geometry
    )
    return MuscleTarget(*first), MuscleTarget(*second), projected
