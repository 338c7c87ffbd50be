"""Eq 12, the paper's map (eq 13) and the exact averaging map (docs/design.md 2.3)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pam_joint_control.core.duty_maps import (
    DUTY_MAPS,
    average_pressure_rate,
    averaging_duty_map,
    compensate_valve_delays,
    paper_duty_map,
)

PS = 400e3
TAU = 0.1


def test_average_model_eq12():
    assert average_pressure_rate(100e3, 0.5, PS, TAU) == pytest.approx((200e3 - 100e3) / 0.1)


def test_paper_map_eq13_by_hand():
    assert paper_duty_map(0.5, 100e3, PS) == (0.5, 0.0)  # P < u Ps: fill at u
    assert paper_duty_map(0.2, 100e3, PS) == (0.0, pytest.approx(0.8))  # P > u Ps: vent at 1 - u
    assert paper_duty_map(0.25, 100e3, PS) == (0.0, 0.0)  # equal: hold


def test_averaging_map_by_hand():
    inlet, exhaust = averaging_duty_map(0.48115941559557646, 140e3, PS)
    assert inlet == pytest.approx(0.20178371630, rel=1e-9) and exhaust == 0.0
    inlet, exhaust = averaging_duty_map(0.2, 100e3, PS)
    assert inlet == 0.0 and exhaust == pytest.approx((100e3 - 80e3) / 100e3)


@given(st.floats(0.0, 1.0), st.floats(0.0, PS * 0.999))
def test_averaging_map_reproduces_eq12_on_average(control, pressure):
    """Fill at d1 averages eq 4 to d1 (Ps - P)/tau; vent at d2 to -d2 P/tau: both equal eq 12."""
    inlet, exhaust = averaging_duty_map(control, pressure, PS)
    averaged = (inlet * (PS - pressure) - exhaust * pressure) / TAU
    assert averaged == pytest.approx(
        average_pressure_rate(pressure, control, PS, TAU), rel=1e-9, abs=1e-6
    )


@given(
    st.sampled_from(sorted(DUTY_MAPS)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e6, 1e6),
)
def test_maps_never_open_both_valves_and_stay_in_unit_interval(name, control, pressure):
    inlet, exhaust = DUTY_MAPS[name](control if math.isfinite(control) else 0.0, pressure, PS)
    assert 0.0 <= inlet <= 1.0 and 0.0 <= exhaust <= 1.0
    assert inlet == 0.0 or exhaust == 0.0


def test_dead_time_compensation():
    assert compensate_valve_delays(0.0, 0.45e-3, 0.2e-3, 2.5e-3) == 0.0
    assert compensate_valve_delays(0.2, 0.45e-3, 0.2e-3, 2.5e-3) == pytest.approx(0.3)
    assert compensate_valve_delays(0.95, 0.45e-3, 0.2e-3, 2.5e-3) == 1.0
    assert compensate_valve_delays(float("nan"), 0.45e-3, 0.2e-3, 2.5e-3) == 0.0
