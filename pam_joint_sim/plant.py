"""The world the controller acts on: two muscles with PWM valves, the joint and its load, sensors.

This is what a hardware driver replaces. Its parameters may differ from the
controller's model (separate fill and vent time constants, valve delays,
sensor noise, encoder quantization) so model mismatch can be studied.

Joint: J theta'' = r (F1 - F2) - c theta' - k_load (theta - theta_rest)
                   - T_offset - m g l sin(theta) + T_end_stops,
integrated with classic RK4 at ``joint_substeps`` per control period using the
exact pressure trajectory inside the period. The joint does not feed back on
the pressures (eq 4 neglects the volume change), so the pressure is exact and
only the joint carries an integration error of RK4 order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pam_joint_control.muscle import (MuscleGeometry, joint_stiffness, joint_torque, muscle_force,
                                      muscle_lengths, muscle_stiffness)
from pam_joint_sim.pneumatics import MusclePneumatics


@dataclass(frozen=True)
class LoadParameters:
    """What the joint drives. The defaults stand for a spring-loaded test rig.

    A 6.8 N m torque on a bare inertia spins the joint into its stops
    (DESIGN.md 2.5); a preloaded spring to ground (20 N m/rad, rest angle
    -0.34 rad) balances the Fig. 7 offset torque near theta = 0, so the joint
    moves freely by about +-0.05 rad under the +-1 N m sine.
    """

    inertia_kg_m2: float = 0.01
    viscous_friction_nm_s_per_rad: float = 0.5
    spring_stiffness_nm_per_rad: float = 20.0
    spring_rest_angle_rad: float = -0.34
    offset_torque_nm: float = 0.0
    gravity_torque_nm: float = 0.0
    lower_limit_rad: float = -0.6
    upper_limit_rad: float = 0.6
    end_stop_stiffness_nm_per_rad: float = 2000.0
    end_stop_damping_nm_s_per_rad: float = 5.0
    locked: bool = False
    locked_angle_rad: float = 0.0


@dataclass(frozen=True)
class SensorParameters:
    """Encoder, pressure sensors and load cells; noise is Gaussian, seeded."""

    encoder_counts_per_rev: int = 8000
    pressure_noise_std_pa: float = 300.0
    force_noise_std_n: float = 0.5
    noise_enabled: bool = True
    seed: int = 1


@dataclass(frozen=True)
class PlantParameters:
    """Everything the simulated joint is, in SI units."""

    geometry: MuscleGeometry = field(default_factory=MuscleGeometry)
    supply_pressure_pa: float = 400e3
    fill_time_constant_s: float = 0.1
    vent_time_constant_s: float = 0.1
    valve_open_delay_s: float = 0.45e-3
    valve_close_delay_s: float = 0.2e-3
    pwm_frequency_hz: float = 400.0
    control_period_s: float = 1e-3
    joint_substeps: int = 4
    initial_pressures_pa: tuple = (0.0, 0.0)
    initial_angle_rad: float = -0.34
    load: LoadParameters = field(default_factory=LoadParameters)
    sensors: SensorParameters = field(default_factory=SensorParameters)


@dataclass
class TrueState:
    """The plant's noise-free state at one instant (for analysis, not control)."""

    time_s: float
    angle_rad: float
    velocity_rad_per_s: float
    pressures_pa: tuple
    forces_n: tuple
    lengths_m: tuple
    torque_nm: float
    stiffness_nm_per_rad: float
    valve_open_fractions: tuple   # (inlet 1, exhaust 1, inlet 2, exhaust 2) over the last period


@dataclass
class SensorReadings:
    """What real sensors would give: encoder angle, its difference quotient, pressures, load cells."""

    time_s: float
    angle_rad: float
    velocity_rad_per_s: float
    pressures_pa: tuple
    forces_n: tuple


@dataclass
class DutyCheck:
    """The valve driver's verdict on one muscle's duty command."""

    inlet: float
    exhaust: float
    rejected_reason: str = ""


def sanitize_duties(inlet: float, exhaust: float) -> DutyCheck:
    """Valve-driver safety: finite, in [0, 1], never both valves open.

    A non-finite duty, or both non-zero, is rejected: both valves close
    (the muscle holds its air). An out-of-range finite duty is clamped.
    """
    if not (math.isfinite(inlet) and math.isfinite(exhaust)):
        return DutyCheck(0.0, 0.0, "non-finite duty")
    if inlet > 0.0 and exhaust > 0.0:
        return DutyCheck(0.0, 0.0, "both valves commanded open")
    clamped_inlet = min(max(inlet, 0.0), 1.0)
    clamped_exhaust = min(max(exhaust, 0.0), 1.0)
    reason = "" if (clamped_inlet == inlet and clamped_exhaust == exhaust) else "duty outside [0, 1] clamped"
    return DutyCheck(clamped_inlet, clamped_exhaust, reason)


class JointPlant:
    """Two PWM-driven muscles on a pulley, a loaded joint, and the sensors.

    Time advances in control periods (``step``). PWM periods are counted in
    integer nanoseconds so that 2.5 ms and 1 ms grids never drift apart; at
    each PWM period start the most recent duty command is latched.
    """

    def __init__(self, params: PlantParameters):
        self.params = params
        self.geometry = params.geometry
        self.muscles = [MusclePneumatics(params.supply_pressure_pa, params.fill_time_constant_s,
                                         params.vent_time_constant_s, params.valve_open_delay_s,
                                         params.valve_close_delay_s, params.initial_pressures_pa[i])
                        for i in range(2)]
        self.step_ns = int(round(params.control_period_s * 1e9))
        self.pwm_period_ns = int(round(1e9 / params.pwm_frequency_hz))
        self.time_ns = 0
        self.next_pwm_ns = 0
        load = params.load
        self.angle_rad = load.locked_angle_rad if load.locked else params.initial_angle_rad
        self.velocity_rad_per_s = 0.0
        self.duties = [(0.0, 0.0), (0.0, 0.0)]
        self.rng = np.random.default_rng(params.sensors.seed)
        resolution = 2.0 * math.pi / params.sensors.encoder_counts_per_rev
        self.encoder_resolution_rad = resolution
        self.previous_encoder_angle = self._encoder_angle()
        self.last_open_fractions = (0.0, 0.0, 0.0, 0.0)
        self.both_open_steps = 0
        self.max_pressure_pa = max(params.initial_pressures_pa)

    @property
    def time_s(self) -> float:
        return self.time_ns * 1e-9

    def set_duties(self, muscle_index: int, inlet: float, exhaust: float) -> DutyCheck:
        """Hold a muscle's duty command (muscle_index 0 or 1) until the next one."""
        check = sanitize_duties(inlet, exhaust)
        self.duties[muscle_index] = (check.inlet, check.exhaust)
        return check

    def _external_torque(self, angle: float, velocity: float) -> float:
        load = self.params.load
        torque = (-load.viscous_friction_nm_s_per_rad * velocity
                  - load.spring_stiffness_nm_per_rad * (angle - load.spring_rest_angle_rad)
                  - load.offset_torque_nm - load.gravity_torque_nm * math.sin(angle))
        if angle > load.upper_limit_rad:
            torque -= (load.end_stop_stiffness_nm_per_rad * (angle - load.upper_limit_rad)
                       + load.end_stop_damping_nm_s_per_rad * max(velocity, 0.0))
        elif angle < load.lower_limit_rad:
            torque -= (load.end_stop_stiffness_nm_per_rad * (angle - load.lower_limit_rad)
                       + load.end_stop_damping_nm_s_per_rad * min(velocity, 0.0))
        return torque

    def step(self) -> None:
        """Advance one control period with the duties held."""
        start_ns, end_ns = self.time_ns, self.time_ns + self.step_ns
        period_s = self.pwm_period_ns * 1e-9
        while self.next_pwm_ns < end_ns:
            latch_s = self.next_pwm_ns * 1e-9
            for muscle, (inlet, exhaust) in zip(self.muscles, self.duties):
                muscle.latch_pwm_period(latch_s, period_s, inlet, exhaust)
            self.next_pwm_ns += self.pwm_period_ns
        start_s, end_s = start_ns * 1e-9, end_ns * 1e-9
        for muscle in self.muscles:
            muscle.advance(start_s, end_s)
            self.max_pressure_pa = max(self.max_pressure_pa, max(s.start_pa for s in muscle.segments),
                                       muscle.pressure_pa)
        fractions = [muscle.open_fractions() for muscle in self.muscles]
        self.last_open_fractions = (fractions[0][0], fractions[0][1], fractions[1][0], fractions[1][1])
        if fractions[0][2] > 0.0 or fractions[1][2] > 0.0:
            self.both_open_steps += 1
        if not self.params.load.locked:
            self._integrate_joint(start_s, end_s)
        self.time_ns = end_ns

    def _integrate_joint(self, start_s: float, end_s: float) -> None:
        substeps = self.params.joint_substeps
        h = (end_s - start_s) / substeps
        angle, velocity = self.angle_rad, self.velocity_rad_per_s
        # J theta'' from eq 1 and 5 and the load, with each stage time's pressures looked up once (RK4 asks
        # for t + h/2 twice) and the muscle model inlined: muscle.py's arithmetic in its order.
        geometry, external, inertia = self.geometry, self._external_torque, self.params.load.inertia_kg_m2
        r, working_length, b = geometry.pulley_radius_m, geometry.working_length_m, geometry.braid_length_m
        n = geometry.braid_turns
        per_pressure = 4.0 * math.pi * n * n
        flexor, extensor = self.muscles

        def acceleration(p1: float, p2: float, angle: float, velocity: float) -> float:
            offset = r * angle
            length_1, length_2 = working_length - offset, working_length + offset
            force_1 = max((3.0 * length_1 * length_1 - b * b) / per_pressure, 0.0) * p1
            force_2 = max((3.0 * length_2 * length_2 - b * b) / per_pressure, 0.0) * p2
            return (r * (force_1 - force_2) + external(angle, velocity)) / inertia

        for i in range(substeps):
            t = start_s + i * h
            p1_start, p2_start = flexor.pressure_at(t), extensor.pressure_at(t)
            p1_mid, p2_mid = flexor.pressure_at(t + 0.5 * h), extensor.pressure_at(t + 0.5 * h)
            p1_end, p2_end = flexor.pressure_at(t + h), extensor.pressure_at(t + h)
            k1v, k1a = velocity, acceleration(p1_start, p2_start, angle, velocity)
            k2v = velocity + 0.5 * h * k1a
            k2a = acceleration(p1_mid, p2_mid, angle + 0.5 * h * k1v, k2v)
            k3v = velocity + 0.5 * h * k2a
            k3a = acceleration(p1_mid, p2_mid, angle + 0.5 * h * k2v, k3v)
            k4v = velocity + h * k3a
            k4a = acceleration(p1_end, p2_end, angle + h * k3v, k4v)
            angle += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            velocity += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        self.angle_rad, self.velocity_rad_per_s = angle, velocity

    def true_state(self) -> TrueState:
        pressures = (self.muscles[0].pressure_pa, self.muscles[1].pressure_pa)
        lengths = muscle_lengths(self.angle_rad, self.geometry)
        forces = tuple(muscle_force(p, length, self.geometry) for p, length in zip(pressures, lengths))
        stiffness = joint_stiffness(muscle_stiffness(pressures[0], lengths[0], self.geometry),
                                    muscle_stiffness(pressures[1], lengths[1], self.geometry), self.geometry)
        return TrueState(self.time_s, self.angle_rad, self.velocity_rad_per_s, pressures, forces, lengths,
                         joint_torque(forces[0], forces[1], self.geometry), stiffness, self.last_open_fractions)

    def _encoder_angle(self) -> float:
        return math.floor(self.angle_rad / self.encoder_resolution_rad) * self.encoder_resolution_rad

    def read_sensors(self) -> SensorReadings:
        """Sample the encoder, the pressure sensors and the load cells (advances the noise stream)."""
        sensors = self.params.sensors
        state = self.true_state()
        encoder_angle = self._encoder_angle()
        velocity = (encoder_angle - self.previous_encoder_angle) / self.params.control_period_s
        self.previous_encoder_angle = encoder_angle
        if sensors.noise_enabled:
            noise = self.rng.standard_normal(4)
            pressures = (state.pressures_pa[0] + sensors.pressure_noise_std_pa * noise[0],
                         state.pressures_pa[1] + sensors.pressure_noise_std_pa * noise[1])
            forces = (state.forces_n[0] + sensors.force_noise_std_n * noise[2],
                      state.forces_n[1] + sensors.force_noise_std_n * noise[3])
        else:
            pressures, forces = state.pressures_pa, state.forces_n
        return SensorReadings(state.time_s, encoder_angle, velocity, pressures, forces)

