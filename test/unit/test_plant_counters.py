"""The plant's counters: valve switchings (both models) and the air drawn from the supply."""

import math

import numpy as np
import pytest

from pam_joint_sim.air import (
    GAS_CONSTANT_AIR_J_PER_KG_K,
    HEAT_CAPACITY_RATIO_AIR,
    ISO_REFERENCE_DENSITY_KG_PER_M3,
    NORMAL_DENSITY_KG_PER_M3,
    SUPPLY_PIPE_SEGMENTS,
    AirParameters,
    normal_litres,
)
from pam_joint_sim.plant import (
    COUPLED_STATES,
    PLANT_VECTOR_STATES,
    SUPPLY_AIR,
    JointPlant,
    LoadParameters,
    PlantParameters,
    SensorParameters,
    coupled_rates,
    physical_state,
)
from pam_joint_sim.pneumatics import EXHAUST, INLET, MusclePneumatics

QUIET = SensorParameters(noise_enabled=False)
MODELS = ("ideal", "physical")


def _plant(model: str, **changes) -> JointPlant:
    return JointPlant(PlantParameters(model=model, sensors=QUIET, **changes))


def _hold(plant: JointPlant, steps: int, duties_1, duties_2=(0.0, 0.0)) -> None:
    for _ in range(steps):
        plant.set_duties(0, *duties_1)
        plant.set_duties(1, *duties_2)
        plant.step()


@pytest.mark.parametrize("model", MODELS)
def test_half_duty_on_one_inlet_for_one_second_switches_it_800_times(model):
    """400 Hz for 1 s is 400 PWM periods, each an opening and a closing: 800, by hand.

    The last period starts at 0.9975 s; its closing, commanded at 0.99875 s, happens 0.2 ms
    (ideal) or 0.2 + 0.44 +- 0.05 ms (physical: the tube's transport, the spread) later, before
    1 s; the next period starts at 1 s, the start of the step that is not taken.
    """
    plant = _plant(model, initial_pressures_pa=(1e5, 1e5))
    _hold(plant, 1000, (0.5, 0.0))
    assert plant.time_s == pytest.approx(1.0, abs=1e-12)
    assert plant.valve_switchings == (800, 0, 0, 0)
    assert plant.true_state().valve_switchings == (800, 0, 0, 0)
    assert plant.muscles[0].valve_switchings == (800, 0)
    assert plant.muscles[1].valve_switchings == (0, 0)


@pytest.mark.parametrize("model", MODELS)
def test_a_duty_of_1_is_one_opening_and_a_duty_of_0_none(model):
    """A duty of 1 held opens the valve once and keeps it open across PWM periods.

    latch_pwm_period commands no closing at a duty of 1, so there is no edge pair per period;
    a duty of 0 held never opens it.
    """
    plant = _plant(model, initial_pressures_pa=(1e5, 3e5))
    _hold(plant, 10, (1.0, 0.0), (0.0, 0.0))
    assert plant.valve_switchings == (1, 0, 0, 0)  # the first edge
    _hold(plant, 500, (1.0, 0.0), (0.0, 0.0))  # 200 more PWM periods
    assert plant.valve_switchings == (1, 0, 0, 0)
    _hold(plant, 500, (0.0, 0.0), (0.0, 1.0))  # inlet 1 closes once, exhaust 2 opens once
    assert plant.valve_switchings == (2, 0, 0, 1)
    _hold(plant, 100, (0.0, 0.0), (0.0, 0.0))
    assert plant.valve_switchings == (2, 0, 0, 2)
    _hold(plant, 100, (0.0, 0.0), (0.0, 0.0))
    assert plant.valve_switchings == (2, 0, 0, 2)


def test_a_pulse_the_delays_swallow_is_not_counted():
    """A pulse shorter than the delay difference never opens the valve (test_plant), nor counts."""
    muscle = MusclePneumatics(400e3, 0.1, 0.1, 2e-3, 0.5e-3)
    muscle.command_valve(INLET, 0.0, True)
    muscle.command_valve(INLET, 1e-3, False)  # closes at 1.5 ms, before it would open at 2 ms
    muscle.advance(0.0, 5e-3)
    assert muscle.valve_switchings == (0, 0)
    muscle.command_valve(EXHAUST, 5e-3, True)
    muscle.advance(5e-3, 10e-3)
    assert muscle.valve_switchings == (0, 1)


def _pipe_mass_kg(plant: JointPlant) -> float:
    """Return the air in the supply pipe's lumps beyond a constant [kg], from their pressures.

    Each lump is compressed adiabatically at the supply temperature (air.supply_pipe_rates):
    dp/dt = gamma R T (in - out) / V, so its mass is V p / (gamma R T) plus a constant.
    """
    air = plant.params.air
    volume = (
        0.25 * math.pi * air.supply_pipe_diameter_m**2 * air.supply_pipe_length_m
    ) / SUPPLY_PIPE_SEGMENTS
    pressures = plant.state["supply_pipe"][0][:SUPPLY_PIPE_SEGMENTS]
    r_t = GAS_CONSTANT_AIR_J_PER_KG_K * air.supply_temperature_k
    return float(np.sum(pressures)) * volume / (HEAT_CAPACITY_RATIO_AIR * r_t)


@pytest.mark.parametrize("pipe_m", (1.5, 0.0))
def test_the_air_drawn_is_what_the_muscles_and_the_pipe_gained(pipe_m):
    """Fill both muscles from empty for 0.5 s, hold 0.5 s: supply = muscles + pipe lumps.

    The three are linear in the state and their rates balance exactly, so RK4 keeps the balance
    to rounding (measured 1.4e-15 relative); with no pipe, the inlets draw on the supply itself.
    """
    plant = _plant("physical", air=AirParameters(supply_pipe_length_m=pipe_m))
    assert plant.supply_air_kg == 0.0
    muscles, pipe = plant.state["gas_mass_kg"][0].sum(), _pipe_mass_kg(plant)
    _hold(plant, 500, (1.0, 0.0), (1.0, 0.0))
    _hold(plant, 500, (0.0, 0.0), (0.0, 0.0))
    gained = plant.state["gas_mass_kg"][0].sum() - muscles + _pipe_mass_kg(plant) - pipe
    drawn = plant.supply_air_kg
    assert drawn == pytest.approx(gained, rel=1e-10)
    assert plant.true_state().supply_air_kg == drawn
    # About 0.86 g: two muscles of 1.1e-4 m^3 brought to 4 bar (0.73 NL).
    assert 0.8e-3 < drawn < 0.9e-3
    assert normal_litres(drawn) == pytest.approx(drawn / 1.18837e-3, rel=1e-5)
    if pipe_m == 0.0:
        assert _pipe_mass_kg(plant) == pipe == 0.0


def test_venting_draws_nothing_from_the_supply():
    plant = _plant("physical", initial_pressures_pa=(3e5, 2e5))
    _hold(plant, 300, (0.0, 1.0), (0.0, 0.6))
    assert plant.muscles[0].pressure_pa < 1e5 and plant.muscles[1].pressure_pa < 1.5e5
    assert plant.supply_air_kg == 0.0
    assert plant.valve_switchings[INLET] == plant.valve_switchings[2 + INLET] == 0


def test_air_a_muscle_returns_through_its_inlet_is_taken_off_the_count():
    """The count is net: a muscle above the supply gives air back through its open inlet."""
    plant = _plant(
        "physical",
        initial_pressures_pa=(4.2e5, 0.0),  # above the 4 bar supply
        load=LoadParameters(locked=True),
        air=AirParameters(supply_pipe_length_m=0.0),
    )
    muscles = plant.state["gas_mass_kg"][0].sum()
    _hold(plant, 200, (1.0, 0.0), (0.0, 0.0))
    assert plant.supply_air_kg < 0.0  # it gave air back to the supply
    assert plant.supply_air_kg == pytest.approx(
        plant.state["gas_mass_kg"][0].sum() - muscles, rel=1e-10
    )


def test_the_ideal_model_has_no_air_mass_to_count():
    plant = _plant("ideal")
    _hold(plant, 100, (1.0, 0.0), (1.0, 0.0))
    assert math.isnan(plant.supply_air_kg) and math.isnan(plant.true_state().supply_air_kg)


def test_the_supply_draw_is_a_state_of_the_plants_vector_only():
    """The references' vector (COUPLED_STATES) integrates the same rates without it."""
    plant = _plant("physical", initial_pressures_pa=(1e5, 2e5))
    long, short = np.zeros(PLANT_VECTOR_STATES), np.zeros(COUPLED_STATES)
    physical_state(plant.state, plant.constants, long)
    physical_state(plant.state, plant.constants, short)
    assert (long[:COUPLED_STATES] == short).all()
    valves = (True, False, True, False)
    rates = coupled_rates(plant.constants, long, valves)
    assert (rates[:COUPLED_STATES] == coupled_rates(plant.constants, short, valves)).all()
    # The pipe stands at the supply: nothing yet flows out of the supply into it.
    assert rates[SUPPLY_AIR] == long[COUPLED_STATES - SUPPLY_PIPE_SEGMENTS] == 0.0


def test_normal_litres_are_at_iso_8778s_reference_atmosphere():
    assert NORMAL_DENSITY_KG_PER_M3 == pytest.approx(100e3 / (287.05 * 293.15), rel=1e-15)
    assert NORMAL_DENSITY_KG_PER_M3 == pytest.approx(1.18837, rel=1e-5)
    assert normal_litres(NORMAL_DENSITY_KG_PER_M3 * 1e-3) == pytest.approx(1.0, rel=1e-15)
    assert normal_litres(1e-3) == pytest.approx(0.841487, rel=1e-6)  # 1 g
    # Moist reference air (65 % RH, ISO 6358's rho_0) is 0.3 % lighter.
    assert ISO_REFERENCE_DENSITY_KG_PER_M3 / NORMAL_DENSITY_KG_PER_M3 == pytest.approx(
        0.9972, abs=1e-4
    )
