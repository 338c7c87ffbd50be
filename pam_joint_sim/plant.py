"""The world the controller acts on: two muscles with PWM valves, the joint and its load, sensors.

This is what a hardware driver replaces. Its parameters may differ from the
controller's model (separate fill and vent time constants, valve delays,
sensor noise, encoder quantization) so model mismatch can be studied.

Joint: J theta'' = r (F1 - F2) - c theta' - k_load (theta - theta_rest)
                   - T_offset - m g l sin(theta) + T_end_stops,
or, on the test rig (RigParameters), J theta'' = r (F1 - F2) + T_rig + T_end_stops, the joint
driven by a stiff position source instead of its spring load (rig_torque); integrated with classic
RK4 at ``joint_substeps`` per control period using the
exact pressure trajectory inside the period. In the ideal model (plant_model ideal) the joint
does not feed back on the pressures (eq 4 neglects the volume change), so the pressure is exact
and only the joint carries an integration error of RK4 order. The physical model (air.py)
integrates joint and air together instead (advance_physical), and its muscles pull as braid.py
says (eq 1 corrected at the ends, less braid friction); it does not use the fill and vent time
constants nor joint_substeps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from pam_joint_control.core.kernels import kernel, record, records, scalar_fields
from pam_joint_control.core.muscle import (
    MuscleGeometry,
    force_per_pressure,
    joint_stiffness,
    joint_torque,
    muscle_force,
    muscle_lengths,
    muscle_stiffness,
)
from pam_joint_sim.air import (
    SUPPLY_PIPE_SEGMENTS,
    AirParameters,
    air_constant_fields,
    braid_volume,
    chamber_rates,
    dead_volume,
    gas_mass,
    supply_pipe_rates,
    tube_transport_delay_s,
)
from pam_joint_sim.braid import (
    BraidParameters,
    braid_tension,
    end_corrected_force_per_pressure,
    end_corrected_stiffness_per_pressure,
    friction_state_rate,
)
from pam_joint_sim.pneumatics import (
    END_S,
    EXHAUST,
    EXHAUST_OPEN,
    INLET,
    INLET_OPEN,
    PENDING,
    PHYSICALLY_OPEN,
    START_PA,
    START_S,
    MusclePneumatics,
    advance_pressure,
    buffer_sizes,
    command_valve_now,
    latch_pwm_period,
    open_fractions,
    pneumatics_constant_fields,
    pneumatics_state_fields,
    pop_transition,
    pressure_at,
)

# ideal: the controller's own eq 4 per valve segment, integrated exactly; physical: the air path
# of air.py (ISO 6358 valves, polytropic air, the volume moving with the joint), coupled with
# the joint and integrated by RK4 in air_substep_s steps.
PLANT_MODELS = ("ideal", "physical")


class LoadParameters(NamedTuple):
    """What the joint drives. The defaults stand for a spring-loaded test rig.

    A 6.8 N m torque on a bare inertia spins the joint into its stops
    (docs/design.md 2.5); a preloaded spring to ground (20 N m/rad, rest angle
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


# The test rig's commanded motion (RigParameters.motion), by its integer code in the constants:
# off: the joint drives its load (LoadParameters); sine and steps: a position-controlled motor
# moves it (rig_command_angle).
RIG_MOTIONS = ("off", "sine", "steps")
RIG_OFF, RIG_SINE, RIG_STEPS = 0, 1, 2
# The longest RK4 step the rig's servo may take, as h |lambda| of its fastest mode (rig_check):
# RK4's error per step on that mode is about (h |lambda|)^5 / 120, 2.6e-4 at 0.5.
RIG_MAX_STEP_PHASE = 0.5


class RigParameters(NamedTuple):
    """A test rig that imposes the joint angle, to measure the joint's dynamic stiffness.

    The joint is disconnected from its spring load (the spring, viscous friction, offset and
    gravity of LoadParameters drop out; its end stops stay) and coupled to a position-controlled
    motor, a stiff spring-damper to a commanded angle (rig_torque):

        T_rig = K_rig (theta_cmd - theta) + D_rig (theta_cmd' - theta').

    The damper acts on the velocity relative to the command's (the servo's velocity feed-forward):
    damping to ground, -D_rig theta', would make the joint lag its command by D_rig / K_rig = 1 ms,
    2 pi f x 1 ms of phase (3.6 degrees at 10 Hz; the stiffness, torque against the measured
    angle, would not see it, a command-referenced one would); this way the joint is off its
    command only by the torque it meets, theta_cmd - theta =
    (J theta'' - r (F1 - F2)) / K_rig, less D_rig / K_rig times that difference's rate.

    Defaults: K_rig = 2e4 N m/rad, 1000 times the load spring; with the 0.01 kg m^2 inertia the
    servo's natural frequency is sqrt(K_rig / J) = 1414 rad/s (225 Hz), and D_rig = 20 N m s/rad
    gives a damping ratio D_rig / (2 sqrt(K_rig J)) = 0.707, poles at -1000 +- 1000j 1/s. The
    RK4 steps see h |lambda| = 0.18 (physical, 0.125 ms) and 0.35 (ideal, 1 ms / 4 substeps),
    below RIG_MAX_STEP_PHASE; the muscles' stiffness (tens of N m/rad) moves them by 0.05 %.

    motion: off (the load of LoadParameters), sine: theta_cmd = center + amplitude
    sin(2 pi frequency t), steps: a square wave from center to center + step and back, period
    step_period_s, the first step up at half a period. The command is sampled at each control
    period's ends and followed linearly between them (a first-order hold, as a servo drive
    interpolates its setpoints): a step becomes a ramp over the control period that reaches its
    new level at the edge, and a sine's chords lie inside it by |theta_cmd''| dt^2 / 12 on average
    (4e-6 rad at 5 Hz and 0.05 rad), which the servo follows. The fed-forward rate puts a zero at
    -K_rig / D_rig in the servo's response, so a step overshoots by 19 % (not the 4 % of damping to
    ground) and settles within 15 ms. With the rig on, the joint starts at the command
    (initial_angle_rad is not used) at the command's rate.
    """

    motion: str = "off"  # RIG_MOTIONS
    stiffness_nm_per_rad: float = 2e4
    damping_nm_s_per_rad: float = 20.0
    center_rad: float = 0.0
    amplitude_rad: float = 0.02
    frequency_hz: float = 1.0
    step_rad: float = 0.02
    step_period_s: float = 1.0
    # Damp the joint's own velocity, -D_rig theta', not the one relative to the command: the rig
    # as a load (a spring and a damper to ground whose anchor moves), so that a step of the
    # anchor adds a torque step K_rig step and no impulse D_rig step / dt.
    damping_to_ground: bool = False


class SensorParameters(NamedTuple):
    """Encoder, pressure sensors and load cells; noise is Gaussian, seeded.

    The time constants make each pressure sensor and each load cell a first-order low-pass on the
    true signal, ahead of the noise (read_sensors); 0 is an ideal sensor. They act only in the
    physical model (plant_model physical): the ideal model's sensors stay ideal.
    """

    encoder_counts_per_rev: int = 8000
    pressure_noise_std_pa: float = 300.0
    force_noise_std_n: float = 0.5
    noise_enabled: bool = True
    seed: int = 1
    pressure_sensor_time_constant_s: float = 1e-3
    load_cell_time_constant_s: float = 0.5e-3


@dataclass(frozen=True)
class PlantParameters:
    """Everything the simulated joint is, in SI units."""

    geometry: MuscleGeometry = field(default_factory=MuscleGeometry)
    supply_pressure_pa: float = 400e3
    fill_time_constant_s: float = 0.1
    vent_time_constant_s: float = 0.1
    valve_open_delay_s: float = 0.45e-3
    valve_close_delay_s: float = 0.2e-3
    # Physical model only: the four valves' delays spread over +- this (VALVE_SPREAD_PATTERN).
    valve_delay_spread_s: float = 0.05e-3
    pwm_frequency_hz: float = 400.0
    control_period_s: float = 1e-3
    joint_substeps: int = 4
    initial_pressures_pa: tuple = (0.0, 0.0)
    initial_angle_rad: float = -0.34
    load: LoadParameters = field(default_factory=LoadParameters)
    sensors: SensorParameters = field(default_factory=SensorParameters)
    model: str = "ideal"  # PLANT_MODELS
    air: AirParameters = field(default_factory=AirParameters)  # the physical model's air path
    braid: BraidParameters = field(default_factory=BraidParameters)  # and its muscles' force
    air_substep_s: float = 1.25e-4  # its RK4 step, at most
    rig: RigParameters = field(default_factory=RigParameters)  # the test rig (off: the load)


def effective_valve_delays(params: PlantParameters) -> tuple:
    """Return (opening, closing) delay [s] from a command's edge to its effect in the muscle.

    The configured valve delays; the physical model adds the tube's transport time to both
    (air.tube_transport_delay_s, 0.44 ms for the paper's 0.15 m tube).
    """
    transport = tube_transport_delay_s(params.air) if params.model == "physical" else 0.0
    return params.valve_open_delay_s + transport, params.valve_close_delay_s + transport


def valve_delay_spread_s(params: PlantParameters) -> float:
    """Return how far the four valves' delays spread around effective_valve_delays [s].

    The physical model's valves are four parts, each a little different; the ideal model's alike.
    """
    if params.model != "physical":
        return 0.0
    if params.valve_delay_spread_s > min(effective_valve_delays(params)):
        raise ValueError(
            f"plant: a valve delay spread of {params.valve_delay_spread_s * 1e3:g} ms would make "
            f"a valve act before its command (shortest delay "
            f"{min(effective_valve_delays(params)) * 1e3:g} ms)"
        )
    return params.valve_delay_spread_s


# How far past its end stops the joint may be pushed when the air volume is checked [rad].
END_STOP_MARGIN_RAD = 0.1


def _check_air_volume(params: PlantParameters) -> None:
    """Raise ValueError unless each muscle keeps a positive air volume over the joint's range.

    A filler larger than the braid's volume would leave none (negative pressures, NaN after).
    The volume is V(L) plus the dead volume; V rises, then falls with L, so the ends of the
    reachable lengths bound it.
    """
    geometry, load, dead = params.geometry, params.load, dead_volume(params.air)
    swing = geometry.pulley_radius_m * (
        max(abs(load.lower_limit_rad), abs(load.upper_limit_rad)) + END_STOP_MARGIN_RAD
    )
    for length in (geometry.working_length_m - swing, geometry.working_length_m + swing):
        volume = braid_volume(length, geometry.braid_length_m, geometry.braid_turns) + dead
        if not volume > 0.0:
            raise ValueError(
                f"plant: a muscle of length {length:.4f} m would hold {volume * 1e6:.1f} cm^3 of "
                "air (braid minus filler plus tube): reduce the filler or the joint's range"
            )


def rig_step_s(params: PlantParameters) -> float:
    """Return the longest RK4 step the joint takes [s].

    air_substep_s in the physical model, the control period over joint_substeps in the ideal one.
    """
    if params.model == "physical":
        return float(params.air_substep_s)
    return params.control_period_s / params.joint_substeps


def rig_fastest_rate(params: PlantParameters) -> float:
    """Return |lambda| of the rig servo's fastest mode [1/s]: a root of J s^2 + D s + K.

    sqrt(K / J) when underdamped (1414 1/s at the defaults), (D + sqrt(D^2 - 4 J K)) / (2 J) when
    not. The muscles' own stiffness is left out (it is about a thousandth of K_rig).
    """
    rig, inertia = params.rig, params.load.inertia_kg_m2
    discriminant = rig.damping_nm_s_per_rad**2 - 4.0 * inertia * rig.stiffness_nm_per_rad
    if discriminant < 0.0:
        return math.sqrt(rig.stiffness_nm_per_rad / inertia)
    return (rig.damping_nm_s_per_rad + math.sqrt(discriminant)) / (2.0 * inertia)


def rig_check(params: PlantParameters) -> None:
    """Raise ValueError, with a one-line reason, unless the test rig's settings make sense.

    The rig excludes a locked joint; its command must stay inside the end stops (which the air
    volume check assumes, and against which the rig would only fight); its servo must be one
    the RK4 step follows (RIG_MAX_STEP_PHASE).
    """
    rig, load = params.rig, params.load
    if rig.motion not in RIG_MOTIONS:
        raise ValueError(f"plant: rig motion {rig.motion!r} not in {RIG_MOTIONS}")
    if rig.motion == "off":
        return
    if load.locked:
        raise ValueError(
            f"plant: rig_motion {rig.motion} and joint_locked exclude each other (a locked joint "
            "cannot follow the rig's motor): unlock the joint or set rig_motion off"
        )
    if not (rig.stiffness_nm_per_rad > 0.0 and rig.damping_nm_s_per_rad >= 0.0):
        raise ValueError(
            f"plant: the rig needs a stiffness > 0 and a damping >= 0, not "
            f"{rig.stiffness_nm_per_rad:g} N m/rad and {rig.damping_nm_s_per_rad:g} N m s/rad"
        )
    if rig.motion == "sine":
        if not rig.frequency_hz >= 0.0:
            raise ValueError(f"plant: rig frequency {rig.frequency_hz:g} Hz must be >= 0")
        low = rig.center_rad - abs(rig.amplitude_rad)
        high = rig.center_rad + abs(rig.amplitude_rad)
    else:
        if not round(rig.step_period_s * 1e9) >= 2:
            raise ValueError(f"plant: rig step period {rig.step_period_s:g} s must be > 0")
        low = min(rig.center_rad, rig.center_rad + rig.step_rad)
        high = max(rig.center_rad, rig.center_rad + rig.step_rad)
    if low < load.lower_limit_rad or high > load.upper_limit_rad:
        raise ValueError(
            f"plant: the rig's command spans [{low:g}, {high:g}] rad, outside the end stops "
            f"[{load.lower_limit_rad:g}, {load.upper_limit_rad:g}] rad"
        )
    phase = rig_step_s(params) * rig_fastest_rate(params)
    if phase > RIG_MAX_STEP_PHASE:
        raise ValueError(
            f"plant: the rig's servo is too fast for the RK4 step (h |lambda| = {phase:.3g} > "
            f"{RIG_MAX_STEP_PHASE:g}): lower rig_stiffness_nm_per_rad or shorten the step"
        )


def rig_constant_fields(rig: RigParameters) -> dict:
    """Return the rig's constants: its motion as an integer code (RIG_OFF ...) and its numbers.

    The step period in integer nanoseconds (rig_step_period_ns), on the plant's clock.
    """
    return {
        "rig_motion": int(RIG_MOTIONS.index(rig.motion)),
        "rig_stiffness_nm_per_rad": float(rig.stiffness_nm_per_rad),
        "rig_damping_nm_s_per_rad": float(rig.damping_nm_s_per_rad),
        "rig_center_rad": float(rig.center_rad),
        "rig_amplitude_rad": float(rig.amplitude_rad),
        "rig_frequency_hz": float(rig.frequency_hz),
        "rig_step_rad": float(rig.step_rad),
        "rig_step_period_ns": max(int(round(rig.step_period_s * 1e9)), 1),
        "rig_damping_to_ground": bool(rig.damping_to_ground),
    }


def sensor_lag_weight(time_constant_s: float, period_s: float) -> float:
    """Return 1 - exp(-period / tau), the weight of one sample in a first-order lag (read_sensors).

    It is 1 for tau = 0 (an ideal sensor). Raise ValueError for a negative or non-finite tau.
    """
    tau = float(time_constant_s)
    if not (math.isfinite(tau) and tau >= 0.0):
        raise ValueError(f"plant: a sensor time constant must be finite and >= 0, not {tau!r}")
    return 1.0 if tau == 0.0 else -math.expm1(-float(period_s) / tau)


def plant_constants(params: PlantParameters) -> np.ndarray:
    """Return the record (kernels.record) the plant kernels read.

    It holds the pneumatics' constants (pneumatics_constant_fields), the geometry's and the load's
    fields under their own names, the sensor deviations and lag weights (sensor_lag_weight), and
    the clock: step_ns (control period) and pwm_period_ns [ns], joint_substeps, control_period_s,
    encoder_resolution_rad; and the test rig's (rig_constant_fields, checked by rig_check).
    """
    if params.model not in PLANT_MODELS:
        raise ValueError(f"plant model {params.model!r} not in {PLANT_MODELS}")
    rig_check(params)
    sensors = params.sensors
    pneumatics = pneumatics_constant_fields(
        params.supply_pressure_pa,
        params.fill_time_constant_s,
        params.vent_time_constant_s,
        *effective_valve_delays(params),
        valve_delay_spread_s(params),
    )
    sensing_and_clock = {
        "pressure_noise_std_pa": float(sensors.pressure_noise_std_pa),
        "force_noise_std_n": float(sensors.force_noise_std_n),
        "noise_enabled": bool(sensors.noise_enabled),
        "pressure_sensor_lag_weight": sensor_lag_weight(
            sensors.pressure_sensor_time_constant_s, params.control_period_s
        ),
        "load_cell_lag_weight": sensor_lag_weight(
            sensors.load_cell_time_constant_s, params.control_period_s
        ),
        "step_ns": int(round(params.control_period_s * 1e9)),
        "pwm_period_ns": int(round(1e9 / params.pwm_frequency_hz)),
        "joint_substeps": int(params.joint_substeps),
        "control_period_s": float(params.control_period_s),
        "encoder_resolution_rad": 2.0 * math.pi / sensors.encoder_counts_per_rev,
    }
    if params.model == "physical":
        _check_air_volume(params)
    physical = {
        **air_constant_fields(params.air, params.supply_pressure_pa),
        **scalar_fields(params.braid),
        "physical": params.model == "physical",
        "air_substep_s": float(params.air_substep_s),
    }
    return record(
        pneumatics,
        scalar_fields(params.geometry),
        scalar_fields(params.load),
        sensing_and_clock,
        physical,
        rig_constant_fields(params.rig),
    )


# The plant's state record: both muscles' pneumatics (pneumatics_state_fields) and
#   joint: [3]: ANGLE [rad], VELOCITY [rad/s], ENCODER_ANGLE (the last encoder reading) [rad];
#   clock_ns: int64[2]: TIME and NEXT_PWM (the next PWM period start) [ns];
#   duties: [2, 2]: the held (inlet, exhaust) duty of each muscle;
#   valve_open_fractions: [4]: inlet 1, exhaust 1, inlet 2, exhaust 2 over the last period;
#   both_open_steps: periods in which both valves of a muscle were physically open;
#   max_pressure_pa: the highest pressure so far [Pa];
#   sensed_pressures_pa, sensed_forces_n: [2]: each pressure sensor's and load cell's lagged
#   output before noise (read_sensors; the physical model only) [Pa], [N];
#   rig_command: [2]: the test rig's commanded angle now [rad] and its rate over the control
#   period being advanced [rad/s] (plant_step writes it; zero with the rig off);
#   supply_air_kg: the air drawn from the supply so far, net of any backflow [kg] (the physical
#   model; NaN in the ideal one, whose eq 4 has no mass);
#   and, from the pneumatics, valve_switchings: int64[4]: the physical transitions of inlet 1,
#   exhaust 1, inlet 2, exhaust 2 so far, opening or closing (pop_transition).
def plant_state_dtype(params: PlantParameters) -> np.dtype:
    """Return the plant state layout (PLANT_STATE_FIELDS, below) and the pneumatics' buffers.

    The buffers are sized for this plant's periods.
    """
    sizes = buffer_sizes(
        params.control_period_s,
        1.0 / params.pwm_frequency_hz,
        max(effective_valve_delays(params)) + valve_delay_spread_s(params),
    )
    return np.dtype(pneumatics_state_fields(2, sizes) + PLANT_STATE_FIELDS)


PLANT_STATE_FIELDS = [
    ("joint", np.float64, (3,)),
    ("clock_ns", np.int64, (2,)),
    ("duties", np.float64, (2, 2)),
    ("valve_open_fractions", np.float64, (4,)),
    ("both_open_steps", np.int64),
    ("max_pressure_pa", np.float64),
    ("gas_mass_kg", np.float64, (2,)),  # the physical model's air in each muscle [kg]
    ("friction_state", np.float64, (2,)),  # and its braid friction z in [-1, 1] (braid.py)
    # and its supply pipe: each lump's gauge pressure [Pa], then the flow into it [kg/s]
    ("supply_pipe", np.float64, (2 * SUPPLY_PIPE_SEGMENTS,)),
    ("sensed_pressures_pa", np.float64, (2,)),
    ("sensed_forces_n", np.float64, (2,)),
    ("rig_command", np.float64, (2,)),
    ("supply_air_kg", np.float64),
]
ANGLE, VELOCITY, ENCODER_ANGLE = 0, 1, 2
TIME, NEXT_PWM = 0, 1


class TrueState(NamedTuple):
    """The plant's noise-free state at one instant (for analysis, not control)."""

    time_s: float
    angle_rad: float
    velocity_rad_per_s: float
    pressures_pa: tuple
    forces_n: tuple
    lengths_m: tuple
    torque_nm: float
    stiffness_nm_per_rad: float
    valve_open_fractions: tuple  # (inlet 1, exhaust 1, inlet 2, exhaust 2) over the last period
    # -dT/dtheta with the valves closed, the gas masses fixed (the physical model's air spring,
    # which eq 3 and eq 6 leave out); the ideal model's air does not feel the volume: eq 6.
    closed_valve_stiffness_nm_per_rad: float
    # Physical valve transitions so far, either way: (inlet 1, exhaust 1, inlet 2, exhaust 2).
    valve_switchings: tuple
    supply_air_kg: float  # the air drawn from the supply so far [kg]; NaN in the ideal model


class SensorReadings(NamedTuple):
    """What real sensors would give.

    Encoder angle, its difference quotient, pressures, load cells.
    """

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


DUTY_ACCEPTED, NON_FINITE_DUTY, BOTH_VALVES_OPEN, DUTY_OUT_OF_RANGE = 0, 1, 2, 3
DUTY_REASONS = ("", "non-finite duty", "both valves commanded open", "duty outside [0, 1]")
# A duty this close outside [0, 1] is arithmetic rounding (a compensated duty of
# 1 - 1e-16 + 2e-16, say) and is clamped; anything further out is a command this driver does not
# understand, refused like NaN.
DUTY_ROUNDING_TOLERANCE = 1e-9


@kernel
def safe_valve_duties(inlet: float, exhaust: float):
    """Check one muscle's duty command as a valve driver must; return (inlet, exhaust, verdict).

    The verdict is one of DUTY_*. A non-finite duty, both valves non-zero, or a duty outside [0, 1]
    by more than DUTY_ROUNDING_TOLERANCE is refused: both valves close (the muscle holds its air).
    A duty within the tolerance of [0, 1] is clamped into it and accepted.
    """
    if not (math.isfinite(inlet) and math.isfinite(exhaust)):
        return 0.0, 0.0, NON_FINITE_DUTY
    low, high = -DUTY_ROUNDING_TOLERANCE, 1.0 + DUTY_ROUNDING_TOLERANCE
    if not (low <= inlet <= high and low <= exhaust <= high):
        return 0.0, 0.0, DUTY_OUT_OF_RANGE
    if inlet > 0.0 and exhaust > 0.0:
        return 0.0, 0.0, BOTH_VALVES_OPEN
    return min(max(inlet, 0.0), 1.0), min(max(exhaust, 0.0), 1.0), DUTY_ACCEPTED


def check_valve_duties(inlet: float, exhaust: float) -> DutyCheck:
    """Check a duty command as safe_valve_duties does; the verdict in words (empty if accepted)."""
    clamped_inlet, clamped_exhaust, verdict = safe_valve_duties(float(inlet), float(exhaust))
    return DutyCheck(clamped_inlet, clamped_exhaust, DUTY_REASONS[verdict])


@kernel
def external_torque(load, angle: float, velocity: float) -> float:
    """Return the torque of the load on the joint [N m].

    Friction, spring, offset, gravity and the end stops. ``load``: anything with LoadParameters'
    fields (the plant's constants record).
    """
    torque = (
        -load.viscous_friction_nm_s_per_rad * velocity
        - load.spring_stiffness_nm_per_rad * (angle - load.spring_rest_angle_rad)
        - load.offset_torque_nm
        - load.gravity_torque_nm * math.sin(angle)
    )
    return torque + end_stop_torque(load, angle, velocity)


@kernel
def end_stop_torque(load, angle: float, velocity: float) -> float:
    """Return the end stops' torque on the joint [N m]: 0 between them.

    A spring beyond each limit, and a damper that only resists going further in.
    """
    if angle > load.upper_limit_rad:
        return -(
            load.end_stop_stiffness_nm_per_rad * (angle - load.upper_limit_rad)
            + load.end_stop_damping_nm_s_per_rad * max(velocity, 0.0)
        )
    if angle < load.lower_limit_rad:
        return -(
            load.end_stop_stiffness_nm_per_rad * (angle - load.lower_limit_rad)
            + load.end_stop_damping_nm_s_per_rad * min(velocity, 0.0)
        )
    return 0.0


@kernel
def rig_command_angle(constants, time_ns) -> float:
    """Return the test rig's commanded angle at ``time_ns`` [rad] (RigParameters); NaN when off.

    ``constants``: the plant's record element. Steps: up from the second half of each period on
    (at half a period first), on the integer-nanosecond clock so that an edge on the control
    grid is not split by rounding.
    """
    c = constants
    if c.rig_motion == RIG_SINE:
        phase = 2.0 * math.pi * c.rig_frequency_hz * (time_ns * 1e-9)
        return c.rig_center_rad + c.rig_amplitude_rad * math.sin(phase)
    if c.rig_motion == RIG_STEPS:
        if 2 * (time_ns % c.rig_step_period_ns) >= c.rig_step_period_ns:
            return c.rig_center_rad + c.rig_step_rad
        return c.rig_center_rad
    return math.nan


@kernel
def rig_torque(
    constants, angle: float, velocity: float, command_rad: float, command_rate: float
) -> float:
    """Return the rig's torque on the joint [N m]: K_rig (cmd - theta) + D_rig (cmd' - theta').

    With rig_damping_to_ground, D_rig damps theta' alone (the rig as a load, RigParameters).
    """
    reference_rate = 0.0 if constants.rig_damping_to_ground else command_rate
    return constants.rig_stiffness_nm_per_rad * (
        command_rad - angle
    ) + constants.rig_damping_nm_s_per_rad * (reference_rate - velocity)


@kernel
def load_torque(
    constants, angle: float, velocity: float, command_rad: float, command_rate: float
) -> float:
    """Return what drives the joint besides its muscles [N m].

    The load (external_torque), or on the test rig the rig's motor (rig_torque) and the end stops;
    ``command_rad``, ``command_rate``: the rig's command now and its rate (unused when off).
    """
    if constants.rig_motion == RIG_OFF:
        return external_torque(constants, angle, velocity)
    return rig_torque(constants, angle, velocity, command_rad, command_rate) + end_stop_torque(
        constants, angle, velocity
    )


@kernel
def joint_acceleration(
    constants,
    flexor_pressure_pa: float,
    extensor_pressure_pa: float,
    angle: float,
    velocity: float,
    command_rad: float,
    command_rate: float,
) -> float:
    """Return theta'' from eq 1 and 5 and the load, or the rig (load_torque) [rad/s^2].

    ``constants``: the plant's record element, which has the geometry's, the load's and the
    rig's fields; ``command_rad``, ``command_rate``: the rig's command now (unused when off).
    """
    length_1, length_2 = muscle_lengths(angle, constants)
    torque = joint_torque(
        muscle_force(flexor_pressure_pa, length_1, constants),
        muscle_force(extensor_pressure_pa, length_2, constants),
        constants,
    )
    drive = load_torque(constants, angle, velocity, command_rad, command_rate)
    return (torque + drive) / constants.inertia_kg_m2


@kernel
def integrate_joint(state, constants, start_s: float, end_s: float) -> None:
    """Integrate the joint with classic RK4 over [start_s, end_s] in joint_substeps steps.

    It runs on the exact pressures of the interval, each stage time's pressures looked up once (RK4
    asks for t + h/2 twice), and on the rig's command, which moves from rig_command's angle at
    ``start_s`` at its rate.
    """
    pneumatics, joint, c = state, state[0].joint, constants[0]
    command, rate = state[0].rig_command[0], state[0].rig_command[1]
    substeps = c.joint_substeps
    h = (end_s - start_s) / substeps
    angle, velocity = joint[ANGLE], joint[VELOCITY]
    for i in range(substeps):
        t = start_s + i * h
        p1_start, p2_start = pressure_at(pneumatics, 0, t), pressure_at(pneumatics, 1, t)
        p1_mid, p2_mid = (
            pressure_at(pneumatics, 0, t + 0.5 * h),
            pressure_at(pneumatics, 1, t + 0.5 * h),
        )
        p1_end, p2_end = pressure_at(pneumatics, 0, t + h), pressure_at(pneumatics, 1, t + h)
        cmd_start = command + rate * (i * h)
        cmd_mid, cmd_end = cmd_start + rate * (0.5 * h), cmd_start + rate * h
        k1v = velocity
        k1a = joint_acceleration(c, p1_start, p2_start, angle, velocity, cmd_start, rate)
        k2v = velocity + 0.5 * h * k1a
        k2a = joint_acceleration(c, p1_mid, p2_mid, angle + 0.5 * h * k1v, k2v, cmd_mid, rate)
        k3v = velocity + 0.5 * h * k2a
        k3a = joint_acceleration(c, p1_mid, p2_mid, angle + 0.5 * h * k2v, k3v, cmd_mid, rate)
        k4v = velocity + h * k3a
        k4a = joint_acceleration(c, p1_end, p2_end, angle + h * k3v, k4v, cmd_end, rate)
        angle += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        velocity += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
    joint[ANGLE], joint[VELOCITY] = angle, velocity


@kernel
def physical_joint_acceleration(
    constants,
    gauge_1: float,
    friction_1: float,
    gauge_2: float,
    friction_2: float,
    angle,
    velocity,
    command_rad,
    command_rate,
) -> float:
    """Return theta'' of the physical plant [rad/s^2]: its muscles' tensions (braid.py), the load.

    ``constants``: the plant's record element; gauge pressures [Pa], friction states z; the rig's
    command and its rate (load_torque; unused when off).
    """
    length_1, length_2 = muscle_lengths(angle, constants)
    torque = joint_torque(
        braid_tension(gauge_1, length_1, friction_1, constants),
        braid_tension(gauge_2, length_2, friction_2, constants),
        constants,
    )
    drive = load_torque(constants, angle, velocity, command_rad, command_rate)
    return (torque + drive) / constants.inertia_kg_m2


# The physical plant's state vector: angle [rad], velocity [rad/s], then per muscle its absolute
# pressure [Pa], gas mass [kg] and braid friction state z, then the supply pipe from PIPE: its
# lumps' absolute pressures [Pa] and the mass flows into them [kg/s] (air.supply_pipe_rates).
# That is COUPLED_STATES, what the references integrate (bench/plant_reference.py). The plant's
# own vector has PLANT_VECTOR_STATES: after those, the rig's commanded angle [rad] (its rate the
# next entry), its rate [rad/s] (constant over the control period: the command is piecewise
# linear), and the air drawn from the supply so far [kg] (its rate the flow out of the supply),
# none of which feeds back on the first COUPLED_STATES unless the rig is on.
PIPE = 8
COUPLED_STATES = PIPE + 2 * SUPPLY_PIPE_SEGMENTS
RIG_ANGLE, RIG_RATE, SUPPLY_AIR = COUPLED_STATES, COUPLED_STATES + 1, COUPLED_STATES + 2
PLANT_VECTOR_STATES = COUPLED_STATES + 3


@kernel
def coupled_derivatives(constants, x, valves_open, rates) -> None:
    """Write the rates of the physical plant's state x into ``rates`` (as long as x).

    ``x``: COUPLED_STATES entries, or PLANT_VECTOR_STATES with the rig's command and the supply's
    draw (which a plant on the rig needs); ``valves_open``: (inlet 1, exhaust 1, inlet 2,
    exhaust 2). The muscles' lengths, and so their volumes, follow the joint; a locked joint does
    not move. Both inlets draw on the supply pipe's last lump (the supply itself when the pipe
    has no length).
    """
    c = constants[0]
    extended = x.shape[0] >= PLANT_VECTOR_STATES
    on_rig = c.rig_motion != RIG_OFF
    if on_rig and not extended:
        raise ValueError("plant: on the test rig the state vector holds the rig's command")
    angle, velocity = x[0], x[1]
    length_1, length_2 = muscle_lengths(angle, c)
    contraction_1 = c.pulley_radius_m * velocity  # L1 = L0 - r theta, L2 = L0 + r theta
    if c.locked:
        contraction_1 = 0.0
    piped = c.supply_pipe_length_m > 0.0
    upstream = x[PIPE + SUPPLY_PIPE_SEGMENTS - 1] if piped else c.supply_abs_pa
    dp1, dm1, drawn_1 = chamber_rates(
        x[2], x[3], length_1, -contraction_1, valves_open[0], valves_open[1], upstream, constants
    )
    dp2, dm2, drawn_2 = chamber_rates(
        x[5], x[6], length_2, contraction_1, valves_open[2], valves_open[3], upstream, constants
    )
    rates[2], rates[3], rates[5], rates[6] = dp1, dm1, dp2, dm2
    rates[4] = friction_state_rate(x[4], contraction_1, dp1, c)
    rates[7] = friction_state_rate(x[7], -contraction_1, dp2, c)
    if piped:
        supply_pipe_rates(x, PIPE, drawn_1 + drawn_2, constants, rates)
    else:
        for i in range(PIPE, COUPLED_STATES):
            rates[i] = 0.0
    command, command_rate = 0.0, 0.0
    if extended:
        command, command_rate = x[RIG_ANGLE], x[RIG_RATE]
        rates[RIG_ANGLE], rates[RIG_RATE] = command_rate, 0.0
        # What leaves the supply: into the pipe's first lump, or straight into the inlets.
        rates[SUPPLY_AIR] = x[PIPE + SUPPLY_PIPE_SEGMENTS] if piped else drawn_1 + drawn_2
    if c.locked:
        rates[0], rates[1] = 0.0, 0.0
        return
    atmosphere = c.atmosphere_pa
    rates[0] = velocity
    rates[1] = physical_joint_acceleration(
        c, x[2] - atmosphere, x[4], x[5] - atmosphere, x[7], angle, velocity, command, command_rate
    )


def coupled_rates(constants, x, valves_open) -> np.ndarray:
    """Return coupled_derivatives' rates as a new array as long as x (for references and tests)."""
    rates = np.empty(len(x))
    coupled_derivatives(constants, np.asarray(x, dtype=np.float64), tuple(valves_open), rates)
    return rates


@kernel
def _record_segment(state, muscle: int, start_s: float, end_s: float) -> None:
    """Note that a muscle's valves held their physical state over [start_s, end_s].

    Joined to the previous segment when the valves did not change (open_fractions reads these).
    """
    s = state[0]
    inlet = 1.0 if s.valve_flags[muscle, INLET, PHYSICALLY_OPEN] == 1 else 0.0
    exhaust = 1.0 if s.valve_flags[muscle, EXHAUST, PHYSICALLY_OPEN] == 1 else 0.0
    count = s.segment_count[muscle]
    if count > 0:
        last = s.segments[muscle, count - 1]
        if last[INLET_OPEN] == inlet and last[EXHAUST_OPEN] == exhaust:
            last[END_S] = end_s
            return
    if count == s.segments.shape[1]:
        raise RuntimeError("plant: too many valve transitions in one control period")
    segment = s.segments[muscle, count]
    segment[START_S], segment[END_S], segment[START_PA] = start_s, end_s, s.pressure_pa[muscle]
    segment[INLET_OPEN], segment[EXHAUST_OPEN] = inlet, exhaust
    s.segment_count[muscle] = count + 1


@kernel
def rk4_step(constants, x, h: float, valves, work) -> None:
    """Advance the physical plant's state ``x`` in place by one classic RK4 step of h [s].

    The valves stay fixed; ``work``: a (5, COUPLED_STATES) scratch array (four slopes, one
    stage point).
    """
    # Element by element: array expressions would allocate a temporary at every stage.
    k1, k2, k3, k4, point = work[0], work[1], work[2], work[3], work[4]
    n = x.shape[0]
    coupled_derivatives(constants, x, valves, k1)
    for i in range(n):
        point[i] = x[i] + 0.5 * h * k1[i]
    coupled_derivatives(constants, point, valves, k2)
    for i in range(n):
        point[i] = x[i] + 0.5 * h * k2[i]
    coupled_derivatives(constants, point, valves, k3)
    for i in range(n):
        point[i] = x[i] + h * k3[i]
    coupled_derivatives(constants, point, valves, k4)
    for i in range(n):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@kernel
def physical_state(state, constants, x) -> None:
    """Copy the plant state record's physical part into the vector x (as much as it holds).

    COUPLED_STATES entries, or PLANT_VECTOR_STATES with the rig's command and the supply's draw.
    """
    s, atmosphere = state[0], constants[0].atmosphere_pa
    x[0], x[1] = s.joint[ANGLE], s.joint[VELOCITY]
    for muscle in range(2):
        x[2 + 3 * muscle] = s.pressure_pa[muscle] + atmosphere
        x[3 + 3 * muscle] = s.gas_mass_kg[muscle]
        x[4 + 3 * muscle] = s.friction_state[muscle]
    for j in range(SUPPLY_PIPE_SEGMENTS):
        x[PIPE + j] = s.supply_pipe[j] + atmosphere
        x[PIPE + SUPPLY_PIPE_SEGMENTS + j] = s.supply_pipe[SUPPLY_PIPE_SEGMENTS + j]
    if x.shape[0] >= PLANT_VECTOR_STATES:
        x[RIG_ANGLE], x[RIG_RATE] = s.rig_command[0], s.rig_command[1]
        x[SUPPLY_AIR] = s.supply_air_kg


@kernel
def store_physical_state(state, constants, x) -> None:
    """Copy the vector x (as physical_state fills it) back into the plant state record."""
    s, atmosphere = state[0], constants[0].atmosphere_pa
    s.joint[ANGLE], s.joint[VELOCITY] = x[0], x[1]
    for muscle in range(2):
        s.pressure_pa[muscle] = x[2 + 3 * muscle] - atmosphere
        s.gas_mass_kg[muscle] = x[3 + 3 * muscle]
        s.friction_state[muscle] = x[4 + 3 * muscle]
    for j in range(SUPPLY_PIPE_SEGMENTS):
        s.supply_pipe[j] = x[PIPE + j] - atmosphere
        s.supply_pipe[SUPPLY_PIPE_SEGMENTS + j] = x[PIPE + SUPPLY_PIPE_SEGMENTS + j]
    if x.shape[0] >= PLANT_VECTOR_STATES:
        s.rig_command[0] = x[RIG_ANGLE]
        s.supply_air_kg = x[SUPPLY_AIR]


@kernel
def integrate_coupled(state, constants, start_s: float, end_s: float) -> None:
    """Integrate joint, air and supply pipe of the physical plant over [start_s, end_s].

    The valves stay fixed. Classic RK4 in equal steps of at most air_substep_s, on the plant's
    whole vector (PLANT_VECTOR_STATES: the rig's command and the supply's draw with the rest); the
    highest gauge pressure is noted at every step.
    """
    s, c = state[0], constants[0]
    for muscle in range(2):
        _record_segment(state, muscle, start_s, end_s)
    flags = s.valve_flags
    valves = (
        flags[0, INLET, PHYSICALLY_OPEN] == 1,
        flags[0, EXHAUST, PHYSICALLY_OPEN] == 1,
        flags[1, INLET, PHYSICALLY_OPEN] == 1,
        flags[1, EXHAUST, PHYSICALLY_OPEN] == 1,
    )
    steps = max(1, int(math.ceil((end_s - start_s) / c.air_substep_s - 1e-9)))
    h = (end_s - start_s) / steps
    atmosphere = c.atmosphere_pa
    x = np.empty(PLANT_VECTOR_STATES)
    work = np.empty((5, PLANT_VECTOR_STATES))
    physical_state(state, constants, x)
    highest = s.max_pressure_pa
    for _ in range(steps):
        rk4_step(constants, x, h, valves, work)
        highest = max(highest, x[2] - atmosphere, x[5] - atmosphere)
    store_physical_state(state, constants, x)
    s.max_pressure_pa = highest


@kernel
def advance_physical(state, constants, start_s: float, end_s: float) -> None:
    """Advance the physical plant from ``start_s`` to ``end_s`` [s], transition by transition.

    Both muscles' physical valve transitions are taken in time order (at one instant: muscle 1
    first, an inlet before an exhaust), and joint and air are integrated between them.
    """
    s = state[0]
    s.segment_count[0], s.segment_count[1] = 0, 0
    time_s = start_s
    while True:
        due_s, due_muscle, due_valve = end_s, -1, -1
        for muscle in range(2):
            for valve in range(2):
                if s.valve_flags[muscle, valve, PENDING] > 0:
                    when = s.pending[muscle, valve, 0, 0]
                    if when <= end_s and (due_muscle < 0 or when < due_s):
                        due_s, due_muscle, due_valve = when, muscle, valve
        if due_muscle < 0:
            break
        if due_s > time_s:
            integrate_coupled(state, constants, time_s, due_s)
            time_s = due_s
        pop_transition(state, due_muscle, due_valve)
    if end_s > time_s:
        integrate_coupled(state, constants, time_s, end_s)


@kernel
def plant_step(state, constants) -> None:
    """Advance one control period with the duties held.

    PWM periods start on an integer-nanosecond grid and latch the duties held at that instant.
    On the test rig the command is sampled at the period's start and end and followed linearly
    between them (rig_command). ``state``: a one-element plant_state_dtype array; ``constants``:
    the plant_constants record.
    """
    s, c = state[0], constants[0]
    clock = s.clock_ns
    start_ns, end_ns = clock[TIME], clock[TIME] + c.step_ns
    on_rig = c.rig_motion != RIG_OFF
    command_end = 0.0
    if on_rig:
        command_start = rig_command_angle(c, start_ns)
        command_end = rig_command_angle(c, end_ns)
        s.rig_command[0] = command_start
        s.rig_command[1] = (command_end - command_start) / c.control_period_s
    period_s = c.pwm_period_ns * 1e-9
    while clock[NEXT_PWM] < end_ns:
        latch_s = clock[NEXT_PWM] * 1e-9
        for muscle in range(2):
            latch_pwm_period(
                state,
                muscle,
                constants,
                latch_s,
                period_s,
                s.duties[muscle, 0],
                s.duties[muscle, 1],
            )
        clock[NEXT_PWM] += c.pwm_period_ns
    start_s, end_s = start_ns * 1e-9, end_ns * 1e-9
    if c.physical:
        advance_physical(state, constants, start_s, end_s)
    both_open = False
    for muscle in range(2):
        if not c.physical:
            advance_pressure(state, muscle, constants, start_s, end_s)
            highest = s.max_pressure_pa
            for j in range(s.segment_count[muscle]):
                highest = max(highest, s.segments[muscle, j, START_PA])
            s.max_pressure_pa = max(highest, s.pressure_pa[muscle])
        inlet, exhaust, both = open_fractions(state, muscle)
        s.valve_open_fractions[2 * muscle], s.valve_open_fractions[2 * muscle + 1] = inlet, exhaust
        both_open = both_open or both > 0.0
    if both_open:
        s.both_open_steps += 1
    if not c.locked and not c.physical:
        integrate_joint(state, constants, start_s, end_s)
    if on_rig:
        s.rig_command[0] = command_end  # what the integration reached, but exactly
    clock[TIME] = end_ns


@kernel
def physical_joint_stiffness(constants, gauge_pressures, lengths):
    """Return the physical plant's joint stiffness (at fixed pressures, valves closed) [N m/rad].

    At fixed pressures it is eq 6 of its own muscles, r^2 sum(p dphi_T/dL) with the end-corrected
    phi_T of braid.py. With the valves closed, the gas masses fixed, a stretch dL also shrinks
    the volume by phi_b dL (phi_b = -dV/dL, eq 1's phi of the bare braid) and raises the pressure
    by k p_abs phi_b dL / V, which adds phi_T k p_abs phi_b / V per muscle: the air spring that
    eq 3 and eq 6 leave out. Braid friction is left out of both: its pre-sliding stiffness
    depends on the direction and the history of the motion.
    """
    c = constants[0]
    at_fixed_pressure, closed = 0.0, 0.0
    for i in range(2):
        length, gauge = lengths[i], gauge_pressures[i]
        pressure_term = end_corrected_stiffness_per_pressure(length, c) * gauge
        phi_tension = max(end_corrected_force_per_pressure(length, c), 0.0)
        phi_braid = max(force_per_pressure(length, c), 0.0)
        volume = braid_volume(length, c.braid_length_m, c.braid_turns) + c.dead_volume_m3
        air_spring = (
            c.polytropic_exponent * (gauge + c.atmosphere_pa) * phi_tension * phi_braid / volume
        )
        at_fixed_pressure += pressure_term
        closed += pressure_term + air_spring
    r_squared = c.pulley_radius_m * c.pulley_radius_m
    return r_squared * at_fixed_pressure, r_squared * closed


@kernel
def true_state(state, constants) -> TrueState:
    """Return the noise-free state now.

    The ideal model's muscles are eq 1 and 3 of the plant's geometry; the physical model's are
    braid.py's, and its closed-valve stiffness holds the air spring (physical_joint_stiffness).
    """
    s, c = state[0], constants[0]
    angle = s.joint[ANGLE]
    pressures = (s.pressure_pa[0], s.pressure_pa[1])
    lengths = muscle_lengths(angle, c)
    if c.physical:
        friction = s.friction_state
        forces = (
            braid_tension(pressures[0], lengths[0], friction[0], c),
            braid_tension(pressures[1], lengths[1], friction[1], c),
        )
        stiffness, closed_valve_stiffness = physical_joint_stiffness(constants, pressures, lengths)
    else:
        forces = (
            muscle_force(pressures[0], lengths[0], c),
            muscle_force(pressures[1], lengths[1], c),
        )
        stiffness = joint_stiffness(
            muscle_stiffness(pressures[0], lengths[0], c),
            muscle_stiffness(pressures[1], lengths[1], c),
            c,
        )
        closed_valve_stiffness = stiffness
    fractions, switchings = s.valve_open_fractions, s.valve_switchings
    return TrueState(
        s.clock_ns[TIME] * 1e-9,
        angle,
        s.joint[VELOCITY],
        pressures,
        forces,
        lengths,
        joint_torque(forces[0], forces[1], c),
        stiffness,
        (fractions[0], fractions[1], fractions[2], fractions[3]),
        closed_valve_stiffness,
        (switchings[0], switchings[1], switchings[2], switchings[3]),
        s.supply_air_kg,
    )


@kernel
def encoder_angle(angle_rad: float, resolution_rad: float) -> float:
    """Return the incremental encoder's reading of an angle: whole counts below it [rad]."""
    return math.floor(angle_rad / resolution_rad) * resolution_rad


@kernel
def sensor_lag(output: float, value: float, weight: float) -> float:
    """Return a first-order lag's output one sample later: output + weight (value - output).

    ``weight``: sensor_lag_weight; 1 (tau = 0) returns ``value`` itself, bit for bit.
    """
    if weight >= 1.0:
        return value
    return output + weight * (value - output)


@kernel
def read_sensors(state, constants, noise) -> SensorReadings:
    """Sample the encoder, the pressure sensors and the load cells, once per control period.

    ``noise``: four standard normal draws (pressure 1, pressure 2, force 1, force 2), scaled here
    by the sensors' deviations when noise is on.

    In the physical model each pressure sensor and each load cell is a first-order low-pass of
    time constant tau on the true signal, and the noise is added to its output. The lag is
    advanced here by one control period dt, y += (1 - exp(-dt / tau)) (x - y): exact for a true
    signal x held at its value now over the period just ended. The true signal is sampled at the
    period, not integrated inside it, so the lag lives on the control grid (a ramp is read about
    tau - dt/2 late instead of tau). Like the encoder's difference quotient this assumes one call
    per control period, as the node and the batch loop make. The ideal model reads the true state.
    """
    s, sensors = state[0], constants[0]
    joint = s.joint
    truth = true_state(state, constants)
    angle = encoder_angle(joint[ANGLE], sensors.encoder_resolution_rad)
    velocity = (angle - joint[ENCODER_ANGLE]) / sensors.control_period_s
    joint[ENCODER_ANGLE] = angle
    pressures, forces = truth.pressures_pa, truth.forces_n
    if sensors.physical:
        sensed_p, sensed_f = s.sensed_pressures_pa, s.sensed_forces_n
        weight_p, weight_f = sensors.pressure_sensor_lag_weight, sensors.load_cell_lag_weight
        for i in range(2):
            sensed_p[i] = sensor_lag(sensed_p[i], pressures[i], weight_p)
            sensed_f[i] = sensor_lag(sensed_f[i], forces[i], weight_f)
        pressures = (sensed_p[0], sensed_p[1])
        forces = (sensed_f[0], sensed_f[1])
    if sensors.noise_enabled:
        pressures = (
            pressures[0] + sensors.pressure_noise_std_pa * noise[0],
            pressures[1] + sensors.pressure_noise_std_pa * noise[1],
        )
        forces = (
            forces[0] + sensors.force_noise_std_n * noise[2],
            forces[1] + sensors.force_noise_std_n * noise[3],
        )
    return SensorReadings(truth.time_s, angle, velocity, pressures, forces)


def new_plant_state(params: PlantParameters, constants: np.ndarray) -> np.ndarray:
    """Return a one-element plant_state_dtype array at the plant's initial state."""
    state = records(np.zeros(1, plant_state_dtype(params)))
    load = params.load
    angle = float(load.locked_angle_rad if load.locked else params.initial_angle_rad)
    velocity = 0.0
    if params.rig.motion != "off":
        # On the rig the joint starts at the command, moving with it.
        c, step_ns = constants[0], int(constants["step_ns"][0])
        angle = float(rig_command_angle(c, 0))
        velocity = (float(rig_command_angle(c, step_ns)) - angle) / params.control_period_s
        state["rig_command"][0] = (angle, velocity)
    state["pressure_pa"][0] = params.initial_pressures_pa
    state["joint"][0] = (
        angle,
        velocity,
        encoder_angle(angle, float(constants["encoder_resolution_rad"][0])),
    )
    # The physical model counts the air it draws from the supply; eq 4 has no mass to count.
    state["supply_air_kg"][0] = 0.0 if params.model == "physical" else math.nan
    state["max_pressure_pa"][0] = max(params.initial_pressures_pa)
    lengths = muscle_lengths(angle, params.geometry)
    state["gas_mass_kg"][0] = [
        gas_mass(
            pressure + params.air.atmosphere_pa,
            braid_volume(length, params.geometry.braid_length_m, params.geometry.braid_turns)
            + float(constants["dead_volume_m3"][0]),
            params.air.supply_temperature_k,
        )
        for pressure, length in zip(params.initial_pressures_pa, lengths, strict=True)
    ]
    # The sensors' lags start settled on the true state.
    truth = true_state(state, constants)
    state["sensed_pressures_pa"][0] = truth.pressures_pa
    state["sensed_forces_n"][0] = truth.forces_n
    # The supply pipe stands at the supply, nothing flowing.
    state["supply_pipe"][0][:SUPPLY_PIPE_SEGMENTS] = params.supply_pressure_pa
    state["supply_pipe"][0][SUPPLY_PIPE_SEGMENTS:] = 0.0
    return state


NO_NOISE = np.zeros(4)
# Sensor noise is drawn this many samples at a time: the same numbers, in the same order, as one
# draw per sample (numpy's Generator fills a block from the stream in order), at a fraction of a
# draw's cost each.
NOISE_BLOCK_SAMPLES = 1024


class JointPlant:
    """Two PWM-driven muscles on a pulley, a loaded joint, and the sensors.

    Time advances in control periods (``step``). PWM periods are counted in
    integer nanoseconds so that 2.5 ms and 1 ms grids never drift apart; at
    each PWM period start the most recent duty command is latched. The state
    is a one-element plant_state_dtype array advanced by the kernels above (the compiled batch loop
    calls them directly); this class is the object view the node uses.
    """

    def __init__(self, params: PlantParameters):
        self.params = params
        self.geometry = params.geometry
        self.constants = plant_constants(params)
        self.state = new_plant_state(params, self.constants)
        self.muscles = [MusclePneumatics.view(self.state, self.constants, i) for i in range(2)]
        self.step_ns = int(self.constants["step_ns"][0])
        self.rng = np.random.default_rng(params.sensors.seed)
        self._noise_block, self._noise_row = np.empty((0, 4)), 0
        self._noise_samples = 0
        # Views of the fields read on every step (a field lookup builds a new view each time).
        self._clock_ns, self._duties = self.state["clock_ns"][0], self.state["duties"][0]

    @property
    def time_ns(self) -> int:
        return int(self._clock_ns[TIME])

    @property
    def time_s(self) -> float:
        return self.time_ns * 1e-9

    @property
    def angle_rad(self) -> float:
        return float(self.state["joint"][0, ANGLE])

    @property
    def velocity_rad_per_s(self) -> float:
        return float(self.state["joint"][0, VELOCITY])

    @property
    def both_open_steps(self) -> int:
        return int(self.state["both_open_steps"][0])

    @property
    def max_pressure_pa(self) -> float:
        return float(self.state["max_pressure_pa"][0])

    @property
    def valve_switchings(self) -> tuple:
        """Physical transitions so far, either way: (inlet 1, exhaust 1, inlet 2, exhaust 2)."""
        return tuple(int(n) for n in self.state["valve_switchings"][0])

    @property
    def supply_air_kg(self) -> float:
        """The air drawn from the supply so far, net of backflow [kg]; NaN in the ideal model.

        air.normal_litres converts it to normal litres.
        """
        return float(self.state["supply_air_kg"][0])

    @property
    def rig_command_rad(self) -> float:
        """The test rig's commanded angle now [rad]; NaN with the rig off."""
        if self.params.rig.motion == "off":
            return math.nan
        return float(self.state["rig_command"][0, 0])

    def set_duties(self, muscle_index: int, inlet: float, exhaust: float) -> DutyCheck:
        """Hold a muscle's duty command (muscle_index 0 or 1) until the next one."""
        check = check_valve_duties(inlet, exhaust)
        self.hold_checked_duties(muscle_index, check)
        return check

    def hold_checked_duties(self, muscle_index: int, check: DutyCheck) -> None:
        """Hold what check_valve_duties made of a command (both closed if it refused it)."""
        self._duties[muscle_index] = (check.inlet, check.exhaust)

    def set_valves_now(self, muscle_index: int, inlet: float, exhaust: float) -> DutyCheck:
        """Hold duties of 0 or 1 (a safe state) and apply them now, not at the next PWM period.

        Each valve is commanded open (1) or closed (0) at the plant's time, dropping the edges of
        the PWM period under way that come after: it reaches the state within its own delay.
        """
        if inlet not in (0.0, 1.0) or exhaust not in (0.0, 1.0):
            raise ValueError(f"set_valves_now takes duties of 0 or 1, not {inlet}, {exhaust}")
        check = self.set_duties(muscle_index, inlet, exhaust)
        now_s = self.time_ns * 1e-9
        for valve, duty in ((INLET, check.inlet), (EXHAUST, check.exhaust)):
            command_valve_now(
                self.state, muscle_index, valve, now_s, bool(duty == 1.0), self.constants
            )
        return check

    def _external_torque(self, angle: float, velocity: float) -> float:
        return external_torque(self.constants[0], float(angle), float(velocity))

    def step(self) -> None:
        """Advance one control period with the duties held."""
        plant_step(self.state, self.constants)

    def true_state(self) -> TrueState:
        return true_state(self.state, self.constants)

    def read_sensors(self) -> SensorReadings:
        """Sample the encoder, the pressure sensors and the load cells.

        This advances the noise stream.
        """
        return read_sensors(self.state, self.constants, self._next_noise())

    @property
    def noise_samples_drawn(self) -> int:
        """How many samples' sensor noise has been drawn.

        It is the position in the seeded noise stream.
        """
        return self._noise_samples

    def _next_noise(self):
        if not self.params.sensors.noise_enabled:
            return NO_NOISE
        if self._noise_row == len(self._noise_block):
            self._noise_block, self._noise_row = (
                self.rng.standard_normal((NOISE_BLOCK_SAMPLES, 4)),
                0,
            )
        self._noise_row += 1
        self._noise_samples += 1
        return self._noise_block[self._noise_row - 1]
