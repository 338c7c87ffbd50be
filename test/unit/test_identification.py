"""Frequency response and first-order-plus-delay fit (identification.py).

Also the stepped sine that feeds them, and the same pipeline on the plant itself (core objects, no
ROS).
"""

import math

import numpy as np
import pytest

from pam_joint_control.analysis.identification import (
    FirstOrderPlusDelay,
    FrequencyResponse,
    fit_first_order_plus_delay,
    frequency_response,
    sine_component,
)
from pam_joint_control.core.force_loop import MuscleForceLoop
from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.core.references import SteppedSine, make_reference, measurement_frequency_hz
from pam_joint_control.core.sliding_mode import SlidingModeGains
from pam_joint_sim.plant import JointPlant, LoadParameters, PlantParameters


def test_sine_component_is_amplitude_and_phase():
    t = np.arange(0.0, 2.0, 1e-3)
    value = sine_component(t, 3.0 + 2.0 * np.sin(2 * np.pi * 1.5 * t + 0.4), 1.5)
    assert abs(value) == pytest.approx(2.0, rel=1e-9)
    assert np.angle(value) == pytest.approx(0.4, abs=1e-9)


def test_fit_recovers_an_exact_first_order_plus_delay_model():
    truth = FirstOrderPlusDelay(4e5, 0.1, 0.003, 0.0)
    frequencies = np.logspace(-1, np.log10(5), 9)
    fit = fit_first_order_plus_delay(FrequencyResponse(frequencies, truth.response(frequencies)))
    assert fit.gain == pytest.approx(4e5, rel=1e-9)
    assert fit.time_constant_s == pytest.approx(0.1, rel=1e-9)
    assert fit.delay_s == pytest.approx(0.003, rel=1e-6)
    assert fit.rms_relative_error < 1e-9


def test_frequency_response_of_sampled_signals_groups_by_measured_frequency():
    truth = FirstOrderPlusDelay(2.0, 0.05, 0.01, 0.0)
    t = np.arange(0.0, 8.0, 1e-3)
    frequencies = np.where(t < 4.0, 0.5, 2.0)
    frequencies[(t > 3.9) & (t < 4.0)] = 0.0  # settling samples are not measured
    u = np.sin(2 * np.pi * frequencies * t)
    g = truth.response(frequencies)
    y = 1.0 + np.abs(g) * np.sin(2 * np.pi * frequencies * t + np.angle(g))
    measured = frequency_response(t, u, y, frequencies)
    assert measured.frequencies_hz.tolist() == [0.5, 2.0]
    assert np.allclose(measured.response, truth.response([0.5, 2.0]), rtol=1e-6)


def test_fit_refuses_what_is_not_a_lag():
    rising = FrequencyResponse(np.array([0.1, 1.0, 5.0]), np.array([1.0, 2.0, 4.0]) + 0j)
    with pytest.raises(ValueError):
        fit_first_order_plus_delay(rising)
    with pytest.raises(ValueError):
        frequency_response(np.arange(10.0), np.zeros(10), np.zeros(10), np.zeros(10))


def test_stepped_sine_steps_are_whole_periods_start_at_phase_zero_and_are_flagged():
    sweep = make_reference("stepped_sine", 0.75, 0.1, 0.1, 5.0, 0.5, 0.0, 9, 0.5, 2.0)
    assert isinstance(sweep, SteppedSine)
    assert sweep.steps[0].frequency_hz == pytest.approx(0.1) and sweep.steps[
        -1
    ].frequency_hz == pytest.approx(5.0)
    for step in sweep.steps:
        periods = (step.end_s - step.measure_start_s) * step.frequency_hz
        assert periods == pytest.approx(round(periods)) and round(periods) >= 1
        assert step.end_s - step.measure_start_s >= 2.0 - 1e-9 or round(periods) == 1
        assert sweep.value(step.start_s) == pytest.approx(0.75)  # phase zero at every switch
        assert sweep.value(step.end_s - 1e-9) == pytest.approx(
            sweep.value(step.measure_start_s), abs=1e-6
        )
        assert measurement_frequency_hz(sweep, step.start_s + 0.25) == 0.0  # settling
        assert measurement_frequency_hz(sweep, step.measure_start_s + 1e-6) == step.frequency_hz
    assert sweep.value(0.2) == sweep.value(sweep.end_s + 1.0) == 0.75
    assert measurement_frequency_hz(sweep, sweep.end_s + 1.0) == 0.0
    # analytic rate matches a finite difference
    t = sweep.steps[3].start_s + 0.3
    assert sweep.rate(t) == pytest.approx(
        (sweep.value(t + 1e-7) - sweep.value(t - 1e-7)) / 2e-7, rel=1e-5
    )


def test_zero_sweep_frequency_does_not_stall():
    sweep = SteppedSine(0.5, 0.1, 0.0, 0.0, 0)
    assert len(sweep.steps) == 1 and math.isfinite(sweep.end_s)


def test_open_loop_drive_identifies_the_plant_tau():
    """The identification pipeline on the core objects.

    It finds tau within 2 %, and the delay close to opening delay + hold.
    """
    plant = JointPlant(PlantParameters(load=LoadParameters(locked=True, locked_angle_rad=0.0)))
    loop = MuscleForceLoop(SlidingModeGains(), MuscleGeometry())
    sweep = SteppedSine(0.75, 0.1, 0.5, 5.0, 3, 0.5, 0.5, 1.0)
    steps = int(sweep.end_s / 1e-3)
    t, u, p, f = (np.zeros(steps) for _ in range(4))
    for k in range(steps):
        sensors = plant.read_sensors()
        t[k], u[k], p[k] = sensors.time_s, sweep.value(sensors.time_s), sensors.pressures_pa[0]
        f[k] = sweep.measurement_frequency_hz(sensors.time_s)
        command = loop.open_loop(u[k], p[k])
        assert not (command.inlet_duty > 0 and command.exhaust_duty > 0)
        plant.set_duties(0, command.inlet_duty, command.exhaust_duty)
        plant.step()
    fit = fit_first_order_plus_delay(frequency_response(t, u, p, f))
    assert fit.gain == pytest.approx(400e3, rel=0.02)
    assert fit.time_constant_s == pytest.approx(0.1, rel=0.02)
    assert fit.delay_s == pytest.approx(0.45e-3 + 0.5e-3, rel=0.15)


def test_open_loop_command_holds_on_nonfinite_input():
    loop = MuscleForceLoop(SlidingModeGains(), MuscleGeometry())
    assert (
        loop.open_loop(float("nan"), 1e5).inlet_duty,
        loop.open_loop(float("nan"), 1e5).exhaust_duty,
    ) == (0, 0)
    clamped = loop.open_loop(1.7, 1e5)
    assert (
        0.0 < clamped.inlet_duty <= 1.0 and clamped.exhaust_duty == 0.0 and clamped.law.saturated
    )
