"""Real-time lateness as the simulator scores it (command_timing.py)."""

import pytest

from pam_joint_sim.command_timing import CommandTiming


def test_late_missing_and_unawaited_periods_are_scored_once_old_enough():
    timing = CommandTiming(control_period_s=1e-3, horizon_s=0.01)
    timing.sensors_sent(0, 0.000, (0, 1))
    timing.duty_arrived(0, 0, 0.0004)
    timing.duty_arrived(0, 1, 0.0006)  # on time
    timing.sensors_sent(1, 0.001, (0, 1))
    timing.duty_arrived(1, 0, 0.0015)
    timing.duty_arrived(1, 1, 0.0030)  # 2 ms: late
    timing.sensors_sent(2, 0.002, (0,))  # muscle 0 never answers: late
    timing.sensors_sent(3, 0.003, ())  # no muscle commanding: not a control period
    timing.duty_arrived(0, 0, 0.009)  # a repeat for stamp 0 counts once
    assert timing.periods == 0  # nothing older than the horizon yet
    timing.sensors_sent(4, 0.0135, (0, 1))
    assert (timing.periods, timing.late_periods) == (3, 2)
    summary = timing.summary(now_s=0.02, wall_s=0.02)
    assert (summary["periods"], summary["late_periods"]) == (4, 3)  # stamp 4 unanswered
    assert summary["late_fraction"] == pytest.approx(0.75)
    assert summary["latency_max_ms"] == pytest.approx(2.0)


def test_skipped_periods_are_late_and_not_measured():
    timing = CommandTiming(control_period_s=1e-3, horizon_s=0.01)
    timing.sensors_sent(0, 0.000, (0, 1))
    timing.duty_arrived(0, 0, 0.0002)
    timing.duty_arrived(0, 1, 0.0003)
    timing.skipped(2)  # the simulator stepped two periods it never sampled
    timing.sensors_sent(3, 0.003, (0, 1))
    timing.duty_arrived(3, 0, 0.0032)
    timing.duty_arrived(3, 1, 0.0034)
    summary = timing.summary(now_s=0.1, wall_s=0.004)
    assert (summary["periods"], summary["late_periods"], summary["skipped_periods"]) == (4, 2, 2)
    assert summary["achieved_rate_hz"] == pytest.approx(2 / 0.004)
