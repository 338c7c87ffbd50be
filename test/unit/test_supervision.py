"""Watchdogs, the setpoint supervisor, and the core's invariants for any input (hypothesis)."""

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pam_joint_control.core.allocator import allocate
from pam_joint_control.core.force_loop import MuscleForceLoop
from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.core.pid import PidGains
from pam_joint_control.core.setpoints import JointSetpoint, MuscleTarget
from pam_joint_control.core.sliding_mode import FILTERED_ERROR, SlidingModeGains
from pam_joint_control.core.supervision import (
    FRESH,
    HOLDING,
    RAMPING_TO_SAFE,
    RECOVERING,
    SetpointSupervisor,
    Watchdog,
    safe_duties,
)

SAFE = JointSetpoint(0.0, 0.0, 2.0, 0.0)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)


def test_watchdog_trips_once_and_recovers():
    dog = Watchdog(0.1)
    assert not dog.check(10.0)  # not armed before the first input
    dog.feed(0.0)
    assert not dog.check(0.1)
    assert dog.check(0.11) and dog.tripped
    assert not dog.check(0.5)  # trips once
    assert dog.feed(0.6) and not dog.tripped and dog.trips == 1


def test_safe_duties():
    assert safe_duties("hold") == (0.0, 0.0) and safe_duties("vent") == (0.0, 1.0)
    with pytest.raises(ValueError):
        safe_duties("open")


def test_supervisor_holds_then_ramps_to_safe_then_recovers_without_jumps():
    supervisor = SetpointSupervisor(timeout_s=0.05, hold_s=0.15, ramp_s=1.0, safe=SAFE)
    live = JointSetpoint(7.0, 3.0, 5.0, 1.0)
    assert supervisor.effective(0.0, live, 0.0) == live and supervisor.state == FRESH
    assert supervisor.effective(0.04, live, 0.0) == live and supervisor.state == FRESH
    held = supervisor.effective(0.1, live, 0.0)
    assert (
        supervisor.state == HOLDING and held.torque_nm == 7.0 and held.torque_rate_nm_per_s == 0.0
    )
    middle = supervisor.effective(0.7, live, 0.0)
    assert supervisor.state == RAMPING_TO_SAFE and 0.0 < middle.torque_nm < 7.0
    end = supervisor.effective(2.0, live, 0.0)
    assert end.torque_nm == pytest.approx(0.0) and end.stiffness_nm_per_rad == pytest.approx(2.0)
    previous = end.torque_nm
    back = JointSetpoint(6.0, 0.0, 5.0, 0.0)
    states = set()
    for k in range(1, 1200):  # 1 ms steps: each output within a small step of the last
        now = 2.0 + k * 1e-3
        output = supervisor.effective(now, back, now)
        assert abs(output.torque_nm - previous) < 0.02
        previous = output.torque_nm
        states.add(supervisor.state)
    assert supervisor.state == FRESH and previous == 6.0 and RECOVERING in states


@settings(max_examples=200, deadline=None)
@given(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT)
def test_allocator_raises_only_its_validation_error_and_targets_stay_in_the_box(
    torque, torque_rate, stiffness, stiffness_rate, angle
):
    finite = all(map(math.isfinite, (torque, torque_rate, stiffness, stiffness_rate, angle)))
    if not finite:
        with pytest.raises(ValueError, match="non-finite"):
            allocate(
                torque, torque_rate, stiffness, stiffness_rate, angle, 400e3, MuscleGeometry()
            )
        return
    allocation = allocate(
        torque,
        torque_rate,
        stiffness,
        stiffness_rate,
        max(min(angle, 3.0), -3.0),
        400e3,
        MuscleGeometry(),
    )
    assert all(0.0 <= p <= 400e3 for p in allocation.pressures_pa)
    assert all(f >= 0.0 and math.isfinite(f) for f in allocation.forces_n)
    assert all(map(math.isfinite, allocation.pressure_rates_pa_per_s))


@settings(max_examples=300, deadline=None)
@given(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT)
# Finite, but overflowing the law: the sliding-mode integral became inf * 0 = NaN before the loop
# caught it.
@example(0.0, 0.0, 0.0, 0.0, 0.0, 1.797693134862316e307, 8.988465674311581e301)
@example(1e-3, 0.0, 0.0, 0.0, 0.0, 1.797693134862316e307, 8.988465674311581e301)
def test_force_loop_for_any_input_at_all(
    dt, force_target, pressure_target, rate, length, pressure, force
):
    """Any floats, NaN and infinities included, for both laws: no exception.

    Duties finite in [0, 1], never both open, the law's state finite.
    """
    for gains in (SlidingModeGains(), PidGains(derivative_time_s=0.01)):
        loop = MuscleForceLoop(gains, MuscleGeometry())
        for _ in range(2):
            command = loop.update(
                dt, MuscleTarget(force_target, pressure_target, rate, length), pressure, force
            )
            assert 0.0 <= command.inlet_duty <= 1.0 and 0.0 <= command.exhaust_duty <= 1.0
            assert command.inlet_duty == 0.0 or command.exhaust_duty == 0.0
            assert math.isfinite(loop.law.integral_pa)
            assert not math.isinf(loop.law.state[FILTERED_ERROR])


def test_supervisor_returns_from_a_brief_hold_in_about_the_time_it_lasted():
    """A 60 ms gap (a loaded machine's hiccup) holds the output, and tracking resumes soon after.

    Fresh setpoints are tracked again within about that time, not after the whole safe_ramp_s.
    """
    supervisor = SetpointSupervisor(timeout_s=0.05, hold_s=0.5, ramp_s=2.0, safe=SAFE)

    def sine(t):
        return JointSetpoint(6.8 + math.sin(3.0 * t), 3.0 * math.cos(3.0 * t), 5.0, 0.0)

    for k in range(1000):  # fresh, 1 ms steps
        supervisor.effective(k * 1e-3, sine(k * 1e-3), k * 1e-3)
    outputs = []
    for k in range(1000, 1060):  # setpoints stop for 60 ms
        outputs.append(supervisor.effective(k * 1e-3, sine(0.999), 0.999).torque_nm)
    assert supervisor.state == HOLDING
    previous = outputs[-1]
    for k in range(1060, 1400):  # back
        output = supervisor.effective(k * 1e-3, sine(k * 1e-3), k * 1e-3)
        assert abs(output.torque_nm - previous) < 0.02  # no jump
        previous = output.torque_nm
        if k * 1e-3 >= 1.060 + 0.12:
            assert supervisor.state == FRESH and output == sine(k * 1e-3), k
