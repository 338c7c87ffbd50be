"""The exact PWM plant against a fine numerical integration of eq 4, valve delays, safety."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pam_joint_sim.plant import (
    JointPlant,
    LoadParameters,
    PlantParameters,
    SensorParameters,
    check_valve_duties,
)
from pam_joint_sim.pneumatics import INLET, MusclePneumatics

PS = 400e3


def _fine_integration(pressure, schedule, supply, tau_fill, tau_vent, end_s, step_s=1e-6):
    """RK4 on eq 4 with the valve state from ``schedule(t) -> (inlet_open, exhaust_open)``."""

    def rate(p, inlet, exhaust):
        return (supply - p) / tau_fill * inlet - p / tau_vent * exhaust

    t = 0.0
    steps = int(round(end_s / step_s))
    for _ in range(steps):
        # valve state is constant within each 1 us cell
        inlet, exhaust = schedule(t + 0.5 * step_s)
        k1 = rate(pressure, inlet, exhaust)
        k2 = rate(pressure + 0.5 * step_s * k1, inlet, exhaust)
        k3 = rate(pressure + 0.5 * step_s * k2, inlet, exhaust)
        k4 = rate(pressure + step_s * k3, inlet, exhaust)
        pressure += step_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += step_s
    return pressure


def test_exact_pressure_matches_fine_integration_within_1e_9():
    """The closed form per valve segment against RK4 at 1 us on the same switched eq 4.

    Tolerance 1e-9 relative: RK4's local error at h = 1 us with tau = 0.08 s is ~1e-21 of P, so
    what remains is rounding. The valve schedule (with 0.45/0.2 ms delays, separate fill and vent
    time constants) is the one the plant computed; its timing is tested on its own below.
    """
    period = 2.5e-3
    duties = [
        (0.6, 0.0),
        (0.3, 0.0),
        (0.0, 0.5),
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 0.0),
        (0.0, 1.0),
        (0.2, 0.0),
        (0.04, 0.0),
        (0.0, 0.1),
    ] * 2
    muscle = MusclePneumatics(PS, 0.08, 0.12, 0.45e-3, 0.2e-3, initial_pressure_pa=50e3)
    segments = []
    for k, (inlet, exhaust) in enumerate(duties):
        muscle.latch_pwm_period(k * period, period, inlet, exhaust)
        muscle.advance(k * period, (k + 1) * period)
        segments += muscle.segments

    def schedule(t):
        for segment in segments:
            if segment.start_s <= t < segment.end_s:
                return segment.inlet_open, segment.exhaust_open
        return False, False

    fine = _fine_integration(50e3, schedule, PS, 0.08, 0.12, len(duties) * period)
    assert muscle.pressure_pa == pytest.approx(fine, rel=1e-9)
    assert any(s.inlet_open for s in segments) and any(s.exhaust_open for s in segments)


def test_valve_edges_are_delayed_by_the_opening_and_closing_times():
    muscle = MusclePneumatics(PS, 0.1, 0.1, 0.45e-3, 0.2e-3, 100e3)
    muscle.latch_pwm_period(0.0, 2.5e-3, 0.4, 0.0)  # commanded open [0, 1.0 ms)
    muscle.advance(0.0, 2.5e-3)
    open_segments = [s for s in muscle.segments if s.inlet_open]
    assert len(open_segments) == 1
    assert open_segments[0].start_s == pytest.approx(0.45e-3)
    assert open_segments[0].end_s == pytest.approx(1.0e-3 + 0.2e-3)
    # Full duty twice in a row: one continuous opening, no closing edge at the period boundary.
    muscle.latch_pwm_period(2.5e-3, 2.5e-3, 1.0, 0.0)
    muscle.advance(2.5e-3, 5e-3)
    muscle.latch_pwm_period(5e-3, 2.5e-3, 1.0, 0.0)
    muscle.advance(5e-3, 7.5e-3)
    assert all(s.inlet_open for s in muscle.segments)


def test_pulse_shorter_than_the_delay_difference_never_opens():
    valves = MusclePneumatics(PS, 0.1, 0.1, 0.45e-3, 0.2e-3, 100e3)
    valves.command_valve(INLET, 0.0, True)
    assert valves.pending_transitions(INLET) == [(0.45e-3, True)]
    valves.command_valve(INLET, 0.1e-3, False)  # 0.1 ms pulse + 0.2 ms closing < 0.45 ms opening
    assert valves.pending_transitions(INLET) == []
    muscle = MusclePneumatics(PS, 0.1, 0.1, 0.45e-3, 0.2e-3, 100e3)
    muscle.latch_pwm_period(0.0, 2.5e-3, 0.04, 0.0)
    muscle.advance(0.0, 2.5e-3)
    assert muscle.pressure_pa == 100e3


def test_check_valve_duties_rejects_both_open_and_non_finite():
    assert check_valve_duties(0.3, 0.2).rejected_reason == "both valves commanded open"
    assert (check_valve_duties(0.3, 0.2).inlet, check_valve_duties(0.3, 0.2).exhaust) == (0.0, 0.0)
    assert check_valve_duties(float("nan"), 0.0).rejected_reason == "non-finite duty"


@pytest.mark.parametrize(
    "inlet, exhaust", [(5.0, -3.0), (1.5, 0.0), (0.0, -0.01), (1.0 + 1e-6, 0.0)]
)
def test_a_duty_outside_0_1_is_refused_with_both_valves_closed(inlet, exhaust):
    """An out-of-range duty is not a command to open fully: it closes both valves, as NaN does."""
    check = check_valve_duties(inlet, exhaust)
    assert (check.inlet, check.exhaust, check.rejected_reason) == (0.0, 0.0, "duty outside [0, 1]")


def test_a_duty_off_by_rounding_is_clamped_and_accepted():
    check = check_valve_duties(1.0 + 1e-12, -1e-12)
    assert (check.inlet, check.exhaust, check.rejected_reason) == (1.0, 0.0, "")


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.0, 2.0), st.floats(-1.0, 2.0)), min_size=5, max_size=40))
def test_pressure_stays_within_supply_and_valves_never_both_open(commands):
    plant = JointPlant(PlantParameters(sensors=SensorParameters(noise_enabled=False)))
    for inlet, exhaust in commands:
        for muscle in (0, 1):
            plant.set_duties(muscle, inlet, exhaust)
        plant.step()
        for muscle in plant.muscles:
            assert 0.0 <= muscle.pressure_pa <= PS
    assert plant.both_open_steps == 0
    assert plant.max_pressure_pa <= PS


def test_locked_joint_stays_put_and_encoder_quantizes():
    params = PlantParameters(load=LoadParameters(locked=True, locked_angle_rad=0.01))
    plant = JointPlant(params)
    plant.set_duties(0, 1.0, 0.0)
    for _ in range(50):
        plant.step()
    assert plant.angle_rad == 0.01
    reading = plant.read_sensors()
    resolution = 2 * math.pi / 8000
    assert reading.angle_rad == pytest.approx(math.floor(0.01 / resolution) * resolution)


def test_end_stop_holds_the_joint_near_its_limit():
    load = LoadParameters(spring_stiffness_nm_per_rad=0.0, spring_rest_angle_rad=0.0)
    plant = JointPlant(
        PlantParameters(load=load, initial_angle_rad=0.0, initial_pressures_pa=(300e3, 0.0))
    )
    for _ in range(2000):
        plant.step()
    assert load.upper_limit_rad < plant.angle_rad < load.upper_limit_rad + 0.02


def test_joint_integration_matches_the_muscle_model_exactly():
    """One RK4 step written with muscle.py gives the same numbers as the plant.

    The plant inlines eq 1 and 5 for speed.
    """
    from pam_joint_control.core.muscle import joint_torque, muscle_force, muscle_lengths
    from pam_joint_sim.plant import JointPlant, PlantParameters

    plant = JointPlant(PlantParameters(initial_pressures_pa=(150e3, 40e3)))
    plant.set_duties(0, 0.3, 0.0)
    plant.set_duties(1, 0.0, 0.2)
    for _ in range(7):
        plant.step()
    angle, velocity, start_ns = plant.angle_rad, plant.velocity_rad_per_s, plant.time_ns
    plant.step()
    g, h = plant.geometry, 1e-3 / plant.params.joint_substeps

    def acceleration(t, a, v):
        l1, l2 = muscle_lengths(a, g)
        torque = joint_torque(
            muscle_force(plant.muscles[0].pressure_at(t), l1, g),
            muscle_force(plant.muscles[1].pressure_at(t), l2, g),
            g,
        )
        return (torque + plant._external_torque(a, v)) / plant.params.load.inertia_kg_m2

    for i in range(plant.params.joint_substeps):
        t = start_ns * 1e-9 + i * h
        k1v, k1a = velocity, acceleration(t, angle, velocity)
        k2v = velocity + 0.5 * h * k1a
        k2a = acceleration(t + 0.5 * h, angle + 0.5 * h * k1v, k2v)
        k3v = velocity + 0.5 * h * k2a
        k3a = acceleration(t + 0.5 * h, angle + 0.5 * h * k2v, k3v)
        k4v = velocity + h * k3a
        k4a = acceleration(t + h, angle + h * k3v, k4v)
        angle += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        velocity += h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
    assert (plant.angle_rad, plant.velocity_rad_per_s) == (angle, velocity)


@pytest.mark.parametrize(
    "control_period_s, pwm_frequency_hz, delay_s", [(0.05, 1000.0, 0.45e-3), (0.001, 400.0, 0.01)]
)
def test_long_steps_and_long_valve_delays_give_the_pressure_of_short_steps(
    control_period_s, pwm_frequency_hz, delay_s
):
    """Control periods spanning many PWM periods, or valve delays spanning several, change nothing.

    Within the schema's bounds the pressure is exact whatever the step, so it equals the same
    duties stepped at 1 ms.
    """

    def pressures_after(period_s: float) -> tuple:
        params = PlantParameters(
            control_period_s=period_s,
            pwm_frequency_hz=pwm_frequency_hz,
            valve_open_delay_s=delay_s,
            valve_close_delay_s=delay_s,
            load=LoadParameters(locked=True),
            initial_pressures_pa=(50e3, 300e3),
        )
        plant = JointPlant(params)
        plant.set_duties(0, 0.3, 0.0)
        plant.set_duties(1, 0.0, 0.5)
        for _ in range(int(round(0.5 / period_s))):
            plant.step()
        return tuple(muscle.pressure_pa for muscle in plant.muscles)

    long, short = (
        pressures_after(control_period_s),
        pressures_after(0.001 if control_period_s > 0.001 else 0.0005),
    )
    assert long == pytest.approx(short, rel=1e-9)
    assert 50e3 < long[0] < PS and long[1] < 300e3


def test_an_empty_interval_leaves_the_pressure_as_it_was():
    muscle = MusclePneumatics(PS, 0.1, 0.1, 0.45e-3, 0.2e-3, 100e3)
    muscle.latch_pwm_period(0.0, 2.5e-3, 1.0, 0.0)
    muscle.advance(0.0, 1e-3)
    before = muscle.pressure_pa
    muscle.advance(1e-3, 1e-3)
    muscle.advance(1e-3, 0.5e-3)
    assert muscle.pressure_pa == before > 100e3


def test_sensor_noise_drawn_in_blocks_is_the_per_sample_stream():
    """Block draws (NOISE_BLOCK_SAMPLES at a time) give the numbers of one draw per sample.

    Each sample gets the numbers one draw per sample gives, across block boundaries, so runs and
    their seeds stay what they were.
    """
    from pam_joint_sim.plant import NOISE_BLOCK_SAMPLES

    params = PlantParameters(sensors=SensorParameters(seed=11))
    plant = JointPlant(params)
    one_at_a_time = np.random.default_rng(11)
    for _ in range(2 * NOISE_BLOCK_SAMPLES + 3):
        assert np.array_equal(plant._next_noise(), one_at_a_time.standard_normal(4))
