"""The paper's law as printed (eq 14, 17-19), by hand in both readings of Table I's Y."""

import math

import pytest

from pam_joint_control.core.force_loop import MuscleForceLoop
from pam_joint_control.core.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.core.paper_sliding_mode import (
    PaperSlidingModeForceController,
    PaperSlidingModeGains,
)
from pam_joint_control.core.setpoints import MuscleTarget

PHI = force_per_pressure(0.2, MuscleGeometry())
KPA = PaperSlidingModeGains()  # Table I: tau 0.1 s, lambda 0.1, Y 0.01 per kPa
PA = KPA._replace(paper_pressure_unit_pa=1.0)  # Y 0.01 per Pa


def test_law_by_hand_in_kilopascals():
    # P = 140 kPa, Pd = 150 kPa, Fd - F = 10 N, no integral yet: s = 10 (kPa).
    # u_eq = (tau/Ps)[(1/tau - phi) P + Fd] = (0.1/400)[1400 + 10] = 0.3525 (the model force
    # phi P cancels F's part of Fd: Fd - phi P = 10 N), u = 0.3525 + 0.1 tanh(0.01 * 10).
    law = PaperSlidingModeForceController(KPA)
    force = PHI * 140e3
    out = law.update(0.0, force + 10.0, 150e3, 5e6, PHI, 140e3, force)
    assert out.equivalent_input == pytest.approx(0.3525, rel=1e-12)
    assert out.control_input == pytest.approx(0.3525 + 0.1 * math.tanh(0.1), rel=1e-12)
    assert out.surface_pa == pytest.approx(10.0)


def test_law_by_hand_in_pascals_differs():
    # The same state in Pa: u_eq = (0.1/400e3)[1.4e6 + 10] = 0.3500025, s = 10e3 Pa,
    # tanh(0.01 * 10e3) = tanh(100): the printed law's duty depends on the unit.
    law = PaperSlidingModeForceController(PA)
    force = PHI * 140e3
    out = law.update(0.0, force + 10.0, 150e3, 0.0, PHI, 140e3, force)
    assert out.equivalent_input == pytest.approx(0.350_002_5, rel=1e-12)
    assert out.control_input == pytest.approx(0.350_002_5 + 0.1 * math.tanh(100.0), rel=1e-12)


def test_integral_is_of_the_force_error_in_newton_seconds_and_bounded():
    law = PaperSlidingModeForceController(KPA)
    law.update(0.002, 110.0, 150e3, 0.0, PHI, 140e3, 100.0)
    assert law.integral_pa == pytest.approx(10.0 * 0.002)  # 10 N for 2 ms
    for _ in range(10_000):
        law.update(0.01, 1e6, 150e3, 0.0, PHI, 140e3, 0.0)
    assert law.integral_pa == pytest.approx(400.0)  # held at +Ps, in kPa


def test_force_loop_runs_the_printed_law_through_the_duty_map():
    loop = MuscleForceLoop(KPA, MuscleGeometry(), "averaging")
    direct = PaperSlidingModeForceController(KPA)
    force = PHI * 140e3
    command = loop.update(1e-3, MuscleTarget(force + 10.0, 150e3, 0.0, 0.2), 140e3, force)
    expected = direct.update(1e-3, force + 10.0, 150e3, 0.0, PHI, 140e3, force)
    assert command.law.control_input == pytest.approx(expected.control_input, rel=1e-12)
    assert command.inlet_duty > 0.0 and command.exhaust_duty == 0.0
