"""When a control step runs: exact stamps in lockstep, the trigger on the wall clock."""
from pam_joint_control.input_sync import NEW, OUT_OF_ORDER, REPEAT, WAIT, StampedInputs


def test_exact_waits_for_all_inputs_of_one_stamp_then_repeats():
    inputs = StampedInputs(("measurement", "setpoint"), trigger="measurement", exact=True)
    assert inputs.offer("measurement", 1000, "m1").verdict == WAIT
    assert inputs.offer("setpoint", 0, "s0").verdict == WAIT            # stamps differ
    result = inputs.offer("setpoint", 1000, "s1")
    assert result.verdict == NEW and result.values == {"measurement": "m1", "setpoint": "s1"}
    assert inputs.offer("measurement", 1000, "m1").verdict == REPEAT    # simulator re-sent the step
    assert inputs.offer("measurement", 500, "old").verdict == OUT_OF_ORDER


def test_latest_runs_on_every_trigger():
    inputs = StampedInputs(("target", "pressure"), trigger="target", exact=False)
    assert inputs.offer("target", 10, "t").verdict == WAIT              # nothing from pressure yet
    assert inputs.offer("pressure", 7, "p").verdict == WAIT             # not the trigger
    result = inputs.offer("target", 12, "t2")
    assert result.verdict == NEW and result.values == {"target": "t2", "pressure": "p"}
