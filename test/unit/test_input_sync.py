"""When a control step runs: exact stamps in lockstep, the trigger on the wall clock."""

from pam_joint_control.core.input_sync import NEW, OUT_OF_ORDER, REPEAT, WAIT, StampedInputs


def test_exact_waits_for_all_inputs_of_one_stamp_then_repeats():
    inputs = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=True)
    assert inputs.offer("measurement", 1000, "m1").verdict == WAIT
    assert inputs.offer("setpoint", 0, "s0").verdict == WAIT  # stamps differ
    result = inputs.offer("setpoint", 1000, "s1")
    assert result.verdict == NEW and result.values == {"measurement": "m1", "setpoint": "s1"}
    assert inputs.offer("measurement", 1000, "m1").verdict == REPEAT  # simulator re-sent the step
    assert inputs.offer("measurement", 500, "old").verdict == OUT_OF_ORDER


def test_latest_runs_on_every_trigger():
    inputs = StampedInputs(("target", "pressure"), trigger="target", exact=False)
    assert inputs.offer("target", 10, "t").verdict == WAIT  # nothing from pressure yet
    assert inputs.offer("pressure", 7, "p").verdict == WAIT  # not the trigger
    result = inputs.offer("target", 12, "t2")
    assert result.verdict == NEW and result.values == {"target": "t2", "pressure": "p"}


def test_latest_waits_for_a_same_instant_input_the_trigger_overtook():
    inputs = StampedInputs(
        ("target", "sensors"), trigger="target", exact=False, same_instant=("sensors",)
    )
    assert inputs.offer("sensors", 10, "s10").verdict == WAIT
    assert inputs.offer("target", 10, "t10").verdict == NEW  # sensors already there
    assert inputs.offer("target", 11, "t11").verdict == WAIT  # sensors of 11 still on their way
    result = inputs.offer("sensors", 11, "s11")
    assert (
        result.verdict == NEW
        and result.stamp_ns == 11
        and result.values == {"target": "t11", "sensors": "s11"}
    )


def test_latest_never_waits_past_the_next_trigger_nor_while_the_input_lags():
    inputs = StampedInputs(
        ("target", "sensors"), trigger="target", exact=False, same_instant=("sensors",)
    )
    inputs.offer("sensors", 10, "s10")
    inputs.offer("target", 10, "t10")
    assert inputs.offer("target", 11, "t11").verdict == WAIT
    result = inputs.offer("target", 12, "t12")  # sensors of 11 never came
    assert result.verdict == NEW and result.values == {"target": "t12", "sensors": "s10"}
    assert inputs.offer("target", 13, "t13").verdict == NEW  # lagging: no more waiting
    assert inputs.offer("sensors", 12, "s12").verdict == WAIT  # still behind the trigger
    assert inputs.offer("sensors", 13, "s13").verdict == WAIT  # caught up: waiting is back on
    assert inputs.offer("target", 14, "t14").verdict == WAIT
    assert inputs.offer("sensors", 14, "s14").verdict == NEW
    # Counted for diagnostics.
    assert (inputs.same_instant_waits, inputs.same_instant_given_up) == (2, 1)


def test_same_instant_allows_a_driver_that_stamps_the_sensors_a_little_earlier():
    inputs = StampedInputs(
        ("target", "sensors"),
        trigger="target",
        exact=False,
        same_instant=("sensors",),
        same_instant_tolerance_ns=500,
    )
    inputs.offer("sensors", 990, "s")  # 10 ns before the encoder's stamp
    assert inputs.offer("target", 1000, "t").verdict == NEW
    assert inputs.offer("target", 2000, "t2").verdict == WAIT  # a whole sample behind: wait


def test_exact_catches_up_on_every_step_a_stall_left_queued():
    """A node that stalled takes the queued messages input by input, and each step still runs.

    It takes all measurements, then all setpoints: each step still runs, in order, not only the
    newest.
    """
    inputs = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=True)
    for stamp in (230, 230, 231, 232):  # 230 re-sent once
        assert inputs.offer("measurement", stamp, f"m{stamp}").verdict == WAIT
    steps = [inputs.offer("setpoint", stamp, f"s{stamp}") for stamp in (230, 231, 232)]
    assert [(r.verdict, r.stamp_ns) for r in steps] == [(NEW, 230), (NEW, 231), (NEW, 232)]
    assert steps[1].values == {"measurement": "m231", "setpoint": "s231"}
    assert inputs.offer("measurement", 232, "m232").verdict == REPEAT


def test_exact_keeps_a_bounded_backlog_and_never_steps_back():
    from pam_joint_control.core.input_sync import BACKLOG

    inputs = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=True)
    for stamp in range(BACKLOG + 5):
        inputs.offer("measurement", stamp, stamp)
    assert len(inputs.recent["measurement"]) == BACKLOG
    assert inputs.offer("setpoint", 0, "lost").verdict == WAIT  # fell out of the backlog
    assert inputs.offer("setpoint", 10, "s10").verdict == NEW
    inputs.mark_done(12)  # a watchdog went on without it
    assert inputs.offer("setpoint", 11, "s11").verdict == WAIT  # a step already passed: ignored
    assert inputs.offer("setpoint", 12, "s12").verdict == REPEAT


def test_all_pending_lists_every_waiting_trigger_oldest_first():
    exact = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=True)
    exact.offer("measurement", 1, "m1")
    exact.offer("setpoint", 1, "s1")  # step 1 ran
    for stamp in (2, 3, 4):
        exact.offer("measurement", stamp, f"m{stamp}")
    assert exact.all_pending() == [(2, "m2"), (3, "m3"), (4, "m4")]
    exact.mark_done(3)
    assert exact.all_pending() == [(4, "m4")]
    latest = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=False)
    assert latest.all_pending() == []
    latest.offer("measurement", 5, "m5")
    latest.offer("measurement", 6, "m6")
    assert latest.all_pending() == [(6, "m6")]
