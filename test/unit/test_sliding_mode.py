"""The sliding-mode law (eq 14'-19) by hand, its unit invariance and its anti-windup."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pam_joint_control.core.force_loop import MuscleForceLoop
from pam_joint_control.core.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.core.setpoints import MuscleTarget
from pam_joint_control.core.sliding_mode import SlidingModeForceController, SlidingModeGains

PHI = force_per_pressure(0.2, MuscleGeometry())
GAINS = SlidingModeGains(
    supply_pressure_pa=400e3,
    time_constant_s=0.1,
    switching_gain=0.1,
    smoothing_factor_per_pa=1e-4,
    integral_time_s=0.05,
)


def test_law_by_hand():
    # u_eq = (tau/Ps)[dPd/dt + P/tau + (Fd-F)/(phi Ti)] = 0.25e-6 * (20e3 + 1.4e6 + 200e3) = 0.405
    # u = u_eq + lambda tanh(Y s), s = Pd - P = 10 kPa -> 0.405 + 0.1 tanh(1) = 0.4811594
    law = SlidingModeForceController(GAINS)
    out = law.update(0.0, PHI * 150e3, 150e3, 20e3, PHI, 140e3, PHI * 140e3)
    assert out.equivalent_input == pytest.approx(0.405, rel=1e-12)
    assert out.control_input == pytest.approx(0.48115941559557646, rel=1e-12)
    assert out.surface_pa == pytest.approx(10e3)


def test_integral_accumulates_the_weighted_force_error():
    law = SlidingModeForceController(GAINS)
    law.update(0.001, PHI * 150e3, 150e3, 0.0, PHI, 140e3, PHI * 140e3)
    # (Fd - F)/(phi Ti) dt = 10e3 / 0.05 * 1e-3 = 200 Pa
    assert law.integral_pa == pytest.approx(200.0)


def _scaled(gains: SlidingModeGains, pascal_per_unit: float) -> SlidingModeGains:
    return SlidingModeGains(
        gains.supply_pressure_pa / pascal_per_unit,
        gains.time_constant_s,
        gains.switching_gain,
        gains.smoothing_factor_per_pa * pascal_per_unit,
        gains.integral_time_s,
    )


@given(st.floats(0, 400e3), st.floats(-1e6, 1e6), st.floats(0, 400e3), st.floats(-100.0, 100.0))
def test_same_duty_whether_configured_in_pa_or_kpa(
    pressure_target, pressure_rate, pressure, force_error
):
    """Gains and signals written in kPa give the very same u, step after step.

    That is, phi in N/kPa and Y per kPa.
    """
    in_pa = SlidingModeForceController(GAINS)
    in_kpa = SlidingModeForceController(_scaled(GAINS, 1e3))
    for _ in range(3):
        force = PHI * pressure
        a = in_pa.update(
            1e-3, force + force_error, pressure_target, pressure_rate, PHI, pressure, force
        )
        b = in_kpa.update(
            1e-3,
            force + force_error,
            pressure_target / 1e3,
            pressure_rate / 1e3,
            PHI * 1e3,
            pressure / 1e3,
            force,
        )
        assert b.control_input == pytest.approx(a.control_input, rel=1e-9, abs=1e-12)
        assert b.surface_pa * 1e3 == pytest.approx(a.surface_pa, rel=1e-9, abs=1e-6)


def test_the_papers_unweighted_surface_would_not_be_unit_invariant():
    """Why the weight: the paper's unweighted surface depends on the pressure unit.

    With s = e_P + integral e_F (paper eq 14) a kPa config changes s by far more than 1000x.
    """
    error_pa, integral_n_s = 10e3, 50.0
    in_pa = error_pa + integral_n_s
    in_kpa = error_pa / 1e3 + integral_n_s
    assert in_kpa * 1e3 != pytest.approx(in_pa, rel=1e-3)


def test_anti_windup_stops_integrating_into_saturation():
    law = SlidingModeForceController(GAINS)
    for _ in range(1000):  # a target far above supply: u saturates at 1
        out = law.update(1e-3, 1e5, 390e3, 0.0, PHI, 390e3, 0.0)
    assert out.control_input == 1.0 and out.saturated
    assert law.integral_pa == 0.0


@given(
    st.floats(allow_nan=False, allow_infinity=False, min_value=-1e9, max_value=1e9),
    st.floats(0.0, 1e6),
    st.floats(-1e8, 1e8),
    st.floats(-1e6, 1e6),
    st.floats(-1e5, 1e5),
)
def test_force_loop_outputs_are_safe_for_any_finite_input(
    force_target, pressure_target, rate, pressure, force
):
    loop = MuscleForceLoop(GAINS, MuscleGeometry())
    command = loop.update(
        1e-3, MuscleTarget(force_target, pressure_target, rate, 0.2), pressure, force
    )
    assert 0.0 <= command.inlet_duty <= 1.0 and 0.0 <= command.exhaust_duty <= 1.0
    assert command.inlet_duty == 0.0 or command.exhaust_duty == 0.0
    assert math.isfinite(command.law.control_input)


def test_without_the_rate_feedforward_u_eq_loses_exactly_tau_rate_over_ps():
    # The by-hand case above without dPd/dt: u_eq = 0.25e-6 * (1.4e6 + 200e3) = 0.4, and the
    # switching term is unchanged: 0.4 + 0.1 tanh(1) = 0.4761594.
    law = SlidingModeForceController(GAINS._replace(rate_feedforward=False))
    out = law.update(0.0, PHI * 150e3, 150e3, 20e3, PHI, 140e3, PHI * 140e3)
    assert out.equivalent_input == pytest.approx(0.4, rel=1e-12)
    assert out.control_input == pytest.approx(0.4 + 0.1 * math.tanh(1.0), rel=1e-12)
