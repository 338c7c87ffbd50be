"""JointPlant.set_valves_now: a safe state within one control period, whatever the PWM phase.

set_duties alone waits for the next PWM period start (2.5 ms on a 1 ms control grid); the valve
driver's deactivation must not (plant_simulator.lifecycle_changed).
"""

import pytest

from pam_joint_sim.plant import JointPlant, PlantParameters

SAFE = {"vent": (0.0, 1.0), "hold": (0.0, 0.0)}


def fractions_after_going_safe(model: str, steps_before: int, state: str, at_once: bool):
    """Return muscle 1's (inlet, exhaust) open fractions over the two periods after going safe."""
    plant = JointPlant(PlantParameters(model=model))
    plant.set_duties(0, 0.9, 0.0)
    plant.set_duties(1, 0.9, 0.0)
    for _ in range(steps_before):
        plant.step()
    if at_once:
        plant.set_valves_now(0, *SAFE[state])
    else:
        plant.set_duties(0, *SAFE[state])
    result = []
    for _ in range(2):
        plant.step()
        result.append(tuple(round(f, 9) for f in plant.true_state().valve_open_fractions[:2]))
    return result


@pytest.mark.parametrize("model", ["ideal", "physical"])
@pytest.mark.parametrize("state", ["vent", "hold"])
def test_valves_are_safe_from_the_second_period_at_every_pwm_phase(model, state):
    for steps_before in range(100, 105):  # five phases of the 1 ms grid in the 2.5 ms PWM period
        first, second = fractions_after_going_safe(model, steps_before, state, at_once=True)
        assert second == SAFE[state], (steps_before, first, second)
        assert first[0] < 1.0  # the inlet closes within the first period, after its own delay


def test_set_duties_alone_would_leave_a_valve_open_past_the_period():
    # What the test above guards against: a command waits for the next PWM period start.
    late = [
        fractions_after_going_safe("ideal", steps_before, "vent", at_once=False)[1]
        for steps_before in range(100, 105)
    ]
    assert any(fractions != SAFE["vent"] for fractions in late), late


def test_set_valves_now_takes_only_open_or_closed():
    with pytest.raises(ValueError):
        JointPlant(PlantParameters()).set_valves_now(0, 0.5, 0.0)
