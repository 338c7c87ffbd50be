"""What a batch job's row measures, on synthetic runs whose answers are known by hand."""

import math

import numpy as np
import pytest

from pam_joint_control.experiments.batch_jobs import (
    Job,
    frequency_response,
    valve_wear_and_air,
)
from pam_joint_sim.air import normal_litres
from pam_joint_sim.batch import BatchResult


def _result(time_s, **columns):
    return BatchResult(np.asarray(time_s), {k: np.asarray(v) for k, v in columns.items()}, 0.0, 0)


def test_switchings_and_air_are_rates_after_the_settling_time():
    # 1 kHz for 3 s; 10 switchings per ms before 1 s (left out), 4 per ms after; the supply gives
    # 1 g per second after 1 s: 2 g over the 2 s scored -> 60 g/min.
    time_s = np.arange(3001) * 1e-3
    switchings = np.where(time_s < 1.0, 10.0 * time_s * 1e3, 1e4 + 4.0 * (time_s - 1.0) * 1e3)
    air_kg = np.where(time_s < 1.0, 0.0, 1e-3 * (time_s - 1.0))
    row = valve_wear_and_air(
        _result(time_s, valve_switchings=switchings, supply_air_kg=air_kg), settle_s=1.0
    )
    assert row["valve_switchings_per_s"] == pytest.approx(4000.0)
    # 60 g/min of air at 1.18837 kg/m^3 (20 degC, 100 kPa): 50.49 NL/min
    assert row["air_normal_litres_per_min"] == pytest.approx(normal_litres(0.06))
    assert normal_litres(0.06) == pytest.approx(60e-3 / 1.18837 * 1e3, rel=1e-5)


def test_no_air_measured_on_the_ideal_plant_gives_nan():
    time_s = np.arange(2001) * 1e-3
    row = valve_wear_and_air(
        _result(
            time_s, valve_switchings=np.zeros_like(time_s), supply_air_kg=np.full(2001, math.nan)
        ),
        settle_s=1.0,
    )
    assert row["valve_switchings_per_s"] == 0.0 and math.isnan(row["air_normal_litres_per_min"])


def test_frequency_response_of_a_known_lag():
    # response = 0.5 sin(w t - 30 deg) against sin(w t), 4 Hz: gain 0.5, phase -30 deg.
    time_s = np.arange(4001) * 1e-3
    w = 2 * math.pi * 4.0
    reference = 7.0 + np.sin(w * time_s)
    response = 7.0 + 0.5 * np.sin(w * time_s - math.radians(30.0))
    job = Job(
        "lag",
        (),
        {},
        4.0,
        settle_s=1.0,
        measure="frequency_response",
        measure_args={"frequency_hz": 4.0, "reference": "ref", "response": "out"},
    )
    row = frequency_response(_result(time_s, ref=reference, out=response), job)
    assert row["gain"] == pytest.approx(0.5, rel=1e-6)
    assert row["phase_deg"] == pytest.approx(-30.0, abs=1e-4)


def test_the_pwm_period_mean_removes_the_valves_ripple_and_keeps_a_step():
    from pam_joint_control.experiments.responses import pwm_period_mean

    time_s = np.arange(2001) * 1e-3
    step = np.where(time_s >= 1.0, 1.0, 0.0)
    ripple = 0.05 * np.sin(2 * math.pi * 400.0 * time_s + 0.3)
    smoothed = pwm_period_mean(time_s, step + ripple)
    assert smoothed.shape == time_s.shape
    settled = (np.abs(time_s - 1.0) > 0.004) & (time_s > 0.004) & (time_s < 1.996)
    assert np.max(np.abs(smoothed - step)[settled]) < 1e-12  # 2 whole ripple periods averaged
