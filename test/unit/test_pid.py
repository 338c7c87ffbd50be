"""The PID baseline (pid.py) and its selection in place of the sliding-mode law."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pam_joint_control.core.force_loop import MuscleForceLoop
from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.core.paper_sliding_mode import PaperSlidingModeForceController
from pam_joint_control.core.pid import PidForceController, PidGains
from pam_joint_control.core.setpoints import MuscleTarget
from pam_joint_control.core.sliding_mode import SlidingModeForceController
from pam_joint_control.schema.node_parameters import SMC, force_loop_from

PHI = 0.01  # N/Pa


def test_no_error_gives_the_static_feedforward():
    pid = PidForceController(PidGains(proportional_gain_per_pa=1e-5, integral_time_s=0.02))
    out = pid.update(1e-3, 1000.0, 1e5, 0.0, PHI, 1e5, 1000.0)
    assert out.control_input == pytest.approx(0.25) and pid.integral_pa == 0.0


def test_proportional_and_integral_act_on_the_force_error_as_pressure():
    gains = PidGains(proportional_gain_per_pa=1e-5, integral_time_s=0.02)
    pid = PidForceController(gains)
    out = pid.update(1e-3, 1100.0, 1e5, 0.0, PHI, 1e5, 1000.0)  # 100 N = 10 kPa short
    assert out.surface_pa == pytest.approx(1e4)
    assert out.control_input == pytest.approx(0.25 + 1e-5 * 1e4)
    assert pid.integral_pa == pytest.approx(1e4 * 1e-3 / 0.02)


def test_switching_the_integral_off_drops_it():
    pid = PidForceController(PidGains(proportional_gain_per_pa=1e-5, integral_time_s=0.02))
    pid.update(1e-3, 1100.0, 1e5, 0.0, PHI, 1e5, 1000.0)
    assert pid.integral_pa > 0.0
    pid.gains = PidGains(proportional_gain_per_pa=1e-5, integral_time_s=0.0)
    out = pid.update(1e-3, 1000.0, 1e5, 0.0, PHI, 1e5, 1000.0)
    assert pid.integral_pa == 0.0 and out.control_input == pytest.approx(0.25)


def test_integral_does_not_wind_up_in_saturation():
    pid = PidForceController(PidGains(proportional_gain_per_pa=1e-3, integral_time_s=0.02))
    for _ in range(100):
        out = pid.update(1e-3, 5000.0, 3.9e5, 0.0, PHI, 1e5, 1000.0)
    assert out.saturated and out.control_input == 1.0 and pid.integral_pa == 0.0


@given(
    st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)
)
def test_loop_with_pid_never_opens_both_valves(force, pressure):
    loop = MuscleForceLoop(PidGains(), MuscleGeometry())
    command = loop.update(1e-3, MuscleTarget(400.0, 1.5e5, 0.0, 0.2), pressure, force)
    assert 0.0 <= command.inlet_duty <= 1.0 and 0.0 <= command.exhaust_duty <= 1.0
    assert command.inlet_duty == 0.0 or command.exhaust_duty == 0.0
    assert math.isfinite(loop.law.integral_pa)


def test_control_law_parameter_selects_the_law():
    values = SMC.defaults()
    assert isinstance(force_loop_from(values).law, SlidingModeForceController)
    values["control_law"] = "pid"
    loop = force_loop_from(values)
    assert isinstance(loop.law, PidForceController)
    assert loop.law.gains.proportional_gain_per_pa == values["pid_proportional_gain_per_pa"]
    assert SMC.check("control_law", "bang_bang")


def test_model_feedforward_is_the_sliding_modes_model_terms():
    # u = (tau dPd/dt + P)/Ps + Kp e: (0.1 * 20e3 + 140e3)/400e3 + 1e-5 * (10 N / 0.01 N/Pa)
    #   = 0.355 + 0.01 = 0.365; with the static feed-forward it is Pd/Ps + Kp e = 0.385.
    gains = PidGains(proportional_gain_per_pa=1e-5, integral_time_s=0.0)
    step = (0.0, 150e3 * PHI, 150e3, 20e3, PHI, 140e3, 150e3 * PHI - 10.0)  # 10 N short
    model = PidForceController(gains._replace(model_feedforward=True, time_constant_s=0.1))
    static = PidForceController(gains)
    assert model.update(*step).control_input == pytest.approx(0.365, rel=1e-12)
    assert static.update(*step).control_input == pytest.approx(0.385, rel=1e-12)


def test_control_law_parameter_selects_every_law():
    values = SMC.defaults()
    values.update(control_law="paper_sliding_mode", paper_pressure_unit_pa=1.0)
    loop = force_loop_from(values)
    assert isinstance(loop.law, PaperSlidingModeForceController)
    assert loop.law.gains.paper_pressure_unit_pa == 1.0
    values.update(control_law="pid", pid_model_feedforward=True)
    assert force_loop_from(values).law.gains.model_feedforward
