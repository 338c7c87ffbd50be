"""The test rig (plant.RigParameters): a stiff position source imposes the joint angle.

The load-cell torque r (F1 - F2) against the angle it imposes is the joint's dynamic stiffness;
each figure here is checked against one computed another way: eq 6 by hand (ideal plant), the
plant's closed-valve stiffness (physical plant), the servo's own equation, a finer integration.
"""

import dataclasses
import math

import numpy as np
import pytest

from pam_joint_sim.braid import BraidParameters
from pam_joint_sim.plant import (
    PLANT_VECTOR_STATES,
    RIG_OFF,
    JointPlant,
    LoadParameters,
    PlantParameters,
    RigParameters,
    SensorParameters,
    coupled_rates,
    end_stop_torque,
    load_torque,
    plant_constants,
    rig_check,
)
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR, plant_parameters_from

QUIET = SensorParameters(noise_enabled=False)
MODELS = ("ideal", "physical")
RIG_K, RIG_D, INERTIA = 2e4, 20.0, 0.01  # RigParameters' and LoadParameters' defaults


def _params(model: str, rig: RigParameters, **changes) -> PlantParameters:
    return PlantParameters(model=model, sensors=QUIET, rig=rig, **changes)


def _record(params: PlantParameters, seconds: float) -> dict:
    """Run the plant with its valves closed; return the true state at every control period."""
    plant = JointPlant(params)
    steps = int(round(seconds / params.control_period_s))
    rows = []
    for k in range(steps + 1):
        truth = plant.true_state()
        rows.append((truth.time_s, truth.angle_rad, truth.torque_nm, plant.rig_command_rad))
        if k < steps:
            plant.step()
    time_s, angle, torque, command = np.array(rows).T
    return {"t": time_s, "angle": angle, "torque": torque, "command": command, "plant": plant}


def _fundamental(time_s, values, frequency_hz) -> complex:
    """Return the complex amplitude of ``values`` at ``frequency_hz`` (least squares, + offset)."""
    omega = 2 * np.pi * frequency_hz
    basis = np.column_stack([np.sin(omega * time_s), np.cos(omega * time_s), np.ones_like(time_s)])
    (sine, cosine, _), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return complex(sine, cosine)


def _measured_stiffness(run: dict, frequency_hz: float, start_s: float, end_s: float) -> complex:
    """Return -T / theta at the fundamental over [start_s, end_s) (whole periods) [N m/rad]."""
    window = (run["t"] >= start_s - 1e-9) & (run["t"] < end_s - 1e-9)
    torque = _fundamental(run["t"][window], run["torque"][window], frequency_hz)
    angle = _fundamental(run["t"][window], run["angle"][window], frequency_hz)
    return -torque / angle


SLOW_SINE = RigParameters(motion="sine", amplitude_rad=0.02, frequency_hz=0.5)


def test_the_ideal_plant_on_a_slow_sine_shows_eq_6():
    """Both muscles held at fixed pressures: |T| / |theta| at 0.5 Hz is eq 6 by hand.

    Eq 1: F = phi(L) P, phi(L) = (3 L^2 - b^2) / (4 pi n^2); eq 5: T = r (F1 - F2) with
    L1 = L0 - r theta, L2 = L0 + r theta; so -dT/dtheta = r^2 (P1 phi'(L1) + P2 phi'(L2)),
    phi'(L) = 6 L / (4 pi n^2), which is eq 3 and eq 6. With P1 != P2 the torque also has a
    theta^2 term, which has no fundamental.
    """
    pressures = (2e5, 1.5e5)
    run = _record(_params("ideal", SLOW_SINE, initial_pressures_pa=pressures), 3.0)
    measured = _measured_stiffness(run, 0.5, 1.0, 3.0)
    geometry = run["plant"].geometry
    b, n, r, length = (
        geometry.braid_length_m,
        geometry.braid_turns,
        geometry.pulley_radius_m,
        geometry.working_length_m,
    )
    assert b == 0.24 and n == 1.4 and r == 0.024 and length == 0.20  # the centre is theta = 0

    def phi(length_m):
        return (3 * length_m**2 - b**2) / (4 * math.pi * n**2)

    def torque(theta):
        flexor, extensor = length - r * theta, length + r * theta
        return r * (phi(flexor) * pressures[0] - phi(extensor) * pressures[1])

    by_hand = r**2 * (pressures[0] + pressures[1]) * 6 * length / (4 * math.pi * n**2)
    assert by_hand == pytest.approx(-(torque(1e-6) - torque(-1e-6)) / 2e-6, rel=1e-8)
    assert abs(measured) == pytest.approx(by_hand, rel=0.01)  # measured 9.82211 vs 9.82213
    assert abs(measured) == pytest.approx(by_hand, rel=1e-5)
    assert abs(np.angle(measured)) < 1e-6  # no dynamics in the ideal plant's air
    # The pressures stayed where they were: the valves never opened.
    assert run["plant"].true_state().pressures_pa == pressures


def test_the_physical_plant_on_a_slow_sine_shows_its_closed_valve_stiffness():
    """Valves closed: |T| / |theta| is physical_joint_stiffness's -dT/dtheta at fixed masses.

    That is an analytic derivative (the air spring k p V^-k included); this is a simulated
    perturbation. Braid friction is off here, as physical_joint_stiffness leaves it out: with it
    on, its pre-sliding stiffens the joint by about a tenth (38.3 against 34.8 N m/rad here).
    """
    pressures = (2e5, 1.5e5)
    frictionless = BraidParameters(friction_ratio=0.0)
    params = _params("physical", SLOW_SINE, initial_pressures_pa=pressures, braid=frictionless)
    run = _record(params, 3.0)
    analytic = JointPlant(params).true_state()
    measured = _measured_stiffness(run, 0.5, 1.0, 3.0)
    closed = analytic.closed_valve_stiffness_nm_per_rad
    assert abs(measured) == pytest.approx(closed, rel=0.02)  # measured 34.847 vs 34.840
    assert abs(measured) == pytest.approx(closed, rel=1e-3)
    assert closed > 3 * analytic.stiffness_nm_per_rad  # the air spring, eq 6 leaves it out
    with_friction = _measured_stiffness(
        _record(dataclasses.replace(params, braid=BraidParameters()), 3.0), 0.5, 1.0, 3.0
    )
    assert 1.05 < abs(with_friction) / closed < 1.15
    assert np.angle(with_friction) > 1e-3  # and a loss: the friction's loop


@pytest.mark.parametrize("model", MODELS)
def test_the_joint_follows_the_command_within_its_torque_over_the_rig_stiffness(model):
    """J theta'' = T + K (cmd - theta) + D (cmd' - theta'): off by T / K_rig, plus the lag.

    The muscles pull hard one way (3 and 0.5 bar); 5 Hz, +-0.05 rad. With e = theta - cmd,
    K e = T - J cmd'' - D e' - J e'', so quasi-statically e = (T - J cmd'') / K (the inertia's
    2.5e-5 rad here) less D (T' - J cmd''') / K^2 (the damper's, 1e-8 to 2e-6 rad). And the rig
    follows the command's chord between control instants, whose mean lies inside the sine by
    |cmd''| dt^2 / 12 (4e-6 rad here): the servo, at 225 Hz, follows that mean, mostly.
    """
    frequency, amplitude, dt = 5.0, 0.05, 1e-3
    rig = RigParameters(motion="sine", amplitude_rad=amplitude, frequency_hz=frequency)
    run = _record(_params(model, rig, initial_pressures_pa=(3e5, 0.5e5)), 1.0)
    settled = run["t"] >= 0.05  # the start: the joint at the command, not yet pushed off it
    omega = 2 * np.pi * frequency
    # The command at the control instants is the sine itself (followed linearly between).
    assert run["command"] == pytest.approx(amplitude * np.sin(omega * run["t"]), abs=1e-15)
    off, torque = run["angle"] - run["command"], run["torque"]
    acceleration = -(omega**2) * run["command"]  # cmd''
    jerk = -amplitude * omega**3 * np.cos(omega * run["t"])  # cmd'''
    damper = RIG_D * (np.gradient(torque, run["t"]) - INERTIA * jerk) / RIG_K**2
    hold = acceleration * dt**2 / 12
    lag = (
        INERTIA * amplitude * omega**2 / RIG_K
        + amplitude * omega**2 * dt**2 / 12
        + np.max(np.abs(damper))
    )
    assert np.max(np.abs(off[settled])) <= np.max(np.abs(torque)) / RIG_K + lag
    assert np.max(np.abs(torque)) / RIG_K > 5e-4 > 10 * lag  # the torque's share dominates
    predicted = (torque - INERTIA * acceleration) / RIG_K + hold - damper
    # What is left: the chord's ripple about its mean, at 1 kHz, which the servo at 225 Hz does
    # not quite filter out, a few % of the hold's share at the control instants (measured 1.4e-7).
    assert np.max(np.abs(off - predicted)[settled]) < 0.05 * np.max(np.abs(hold)) + 3e-8


@pytest.mark.parametrize("model", MODELS)
def test_steps_make_a_square_wave(model):
    """Steps: the command is the square wave; the joint settles on it (+ T / K) within 15 ms.

    The command's rate is fed forward through the damper (the servo has a zero at -K/D), so a
    step, a 1 ms ramp here, overshoots by 19 % before it settles; the crossing of the half-way
    level is at the edge (the ramp reaches the new level there).
    """
    low, step, period = -0.02, 0.05, 0.2
    rig = RigParameters(motion="steps", center_rad=low, step_rad=step, step_period_s=period)
    run = _record(_params(model, rig, initial_pressures_pa=(2e5, 1.5e5)), 0.6)
    time_ns = np.round(run["t"] * 1e9).astype(np.int64)
    up = 2 * (time_ns % 200_000_000) >= 200_000_000
    assert (run["command"] == np.where(up, low + step, low)).all()
    assert up[100] and not up[99] and not up[200] and up[300]  # up at 0.1 s first, down at 0.2
    off = run["angle"] - run["command"] - run["torque"] / RIG_K
    settled = np.zeros(run["t"].shape, bool)
    for edge in np.arange(0.0, 0.6, 0.1):
        settled |= (run["t"] >= edge + 0.015 - 1e-9) & (run["t"] < edge + 0.1 - 1e-9)
    assert np.max(np.abs(off[settled])) < 1e-7
    for edge_index in (100, 300, 500):  # up edges: half-way crossed at the edge
        assert run["angle"][edge_index - 1] < low + step / 2 < run["angle"][edge_index]
    for edge_index in (200, 400):
        assert run["angle"][edge_index - 1] > low + step / 2 > run["angle"][edge_index]
    overshoot = (np.max(run["angle"][100:200]) - run["angle"][199]) / step
    assert 0.15 < overshoot < 0.23  # measured 0.187


@pytest.mark.parametrize("model", MODELS)
def test_the_rk4_steps_follow_the_rig_servo(model):
    """The default steps against ten times finer ones, through a step and a sine.

    The servo's poles are at -1000 +- 1000j 1/s: h |lambda| 0.18 (physical) and 0.35 (ideal).
    Measured: 1.3e-7 and 2.6e-6 rad at worst, just after a 0.05 rad step.
    """
    for rig, tolerance in (
        (RigParameters(motion="steps", center_rad=-0.02, step_rad=0.05, step_period_s=0.2), 5e-6),
        (RigParameters(motion="sine", amplitude_rad=0.05, frequency_hz=5.0), 1e-7),
    ):
        params = _params(model, rig, initial_pressures_pa=(2e5, 1.5e5))
        fine = dataclasses.replace(params, joint_substeps=40, air_substep_s=1.25e-5)
        default, finer = _record(params, 0.3), _record(fine, 0.3)
        assert np.max(np.abs(default["angle"] - finer["angle"])) < tolerance


@pytest.mark.parametrize("model", MODELS)
def test_the_rig_replaces_the_spring_load_but_keeps_the_end_stops(model):
    """A rig holding still at the spring's far side: no spring, friction or gravity pulls."""
    rig = RigParameters(motion="sine", center_rad=0.3, amplitude_rad=0.0)
    load = LoadParameters(offset_torque_nm=2.0, gravity_torque_nm=3.0)
    plant = JointPlant(_params(model, rig, load=load))  # empty muscles: no torque of theirs
    for _ in range(200):
        plant.step()
    # Its load would pull with 20 N m/rad x 0.64 rad + 2 + 3 sin 0.3 N m, 7.6e-4 rad off the rig.
    assert plant.angle_rad == pytest.approx(0.3, abs=1e-12)
    c = plant.constants[0]
    for angle, velocity in ((0.65, 0.3), (-0.7, -0.2), (0.1, 1.0)):
        assert load_torque(c, angle, velocity, 0.3, 0.5) == pytest.approx(
            RIG_K * (0.3 - angle) + RIG_D * (0.5 - velocity) + end_stop_torque(c, angle, velocity),
            rel=1e-15,
        )
    assert end_stop_torque(c, 0.65, 0.3) == pytest.approx(-(2000 * 0.05 + 5 * 0.3))


def test_the_rig_is_off_by_default_and_the_parameters_reach_it():
    defaults = plant_parameters_from(PLANT_SIMULATOR.defaults())
    assert defaults.rig == RigParameters() and defaults.rig.motion == "off"
    assert int(plant_constants(defaults)["rig_motion"][0]) == RIG_OFF
    assert math.isnan(JointPlant(defaults).rig_command_rad)
    values = PLANT_SIMULATOR.resolve(
        {
            "rig_motion": "steps",
            "rig_center_rad": 0.1,
            "rig_step_rad": -0.05,
            "rig_step_period_s": 0.5,
            "rig_stiffness_nm_per_rad": 1e4,
            "rig_damping_nm_s_per_rad": 14.0,
        }
    )
    rig = plant_parameters_from(values).rig
    assert rig == RigParameters("steps", 1e4, 14.0, 0.1, 0.02, 1.0, -0.05, 0.5)
    assert all(PLANT_SIMULATOR.specs[name].read_only for name in values if name.startswith("rig"))
    assert PLANT_SIMULATOR.check("rig_motion", "ramp")  # a choice: refused with its reason
    plant = JointPlant(plant_parameters_from(values))
    assert plant.angle_rad == 0.1 and plant.rig_command_rad == 0.1  # starts at the command


def test_a_rig_that_cannot_run_is_refused_with_its_reason():
    sine = RigParameters(motion="sine")
    cases = (
        (dict(rig=sine, load=LoadParameters(locked=True)), "exclude each other"),
        (dict(rig=RigParameters(motion="wobble")), "rig motion"),
        (dict(rig=sine._replace(center_rad=0.59)), "outside the end stops"),
        (dict(rig=sine._replace(stiffness_nm_per_rad=1e6)), "too fast for the RK4 step"),
        (dict(rig=sine, joint_substeps=1), "too fast for the RK4 step"),
        (dict(rig=sine._replace(stiffness_nm_per_rad=0.0)), "stiffness > 0"),
    )
    for changes, reason in cases:
        params = PlantParameters(**changes)
        for check in (rig_check, plant_constants, JointPlant):
            with pytest.raises(ValueError, match=reason) as error:
                check(params)
            assert "\n" not in str(error.value)
    locked = PLANT_SIMULATOR.resolve({"rig_motion": "sine", "joint_locked": True})
    with pytest.raises(ValueError, match="exclude each other"):
        plant_parameters_from(locked)
    # Off, the rig's numbers are not looked at; locked stays locked.
    plant = JointPlant(PlantParameters(load=LoadParameters(locked=True, locked_angle_rad=0.1)))
    plant.set_duties(0, 1.0, 0.0)
    for _ in range(50):
        plant.step()
    assert plant.angle_rad == 0.1


def test_the_physical_rates_need_the_rig_command_on_the_rig():
    """The references' vector (COUPLED_STATES) has no rig command: refused on the rig."""
    plant = JointPlant(_params("physical", SLOW_SINE))
    x = np.zeros(PLANT_VECTOR_STATES)
    from pam_joint_sim.plant import physical_state

    physical_state(plant.state, plant.constants, x)
    rates = coupled_rates(plant.constants, x, (False,) * 4)
    assert rates[-3] == x[-2] != 0.0  # the command moves at its rate, which stays
    assert rates[-2] == 0.0
    with pytest.raises(ValueError, match="rig's command"):
        coupled_rates(plant.constants, x[:-3], (False,) * 4)


@pytest.mark.parametrize("to_ground", (False, True))
def test_the_rigs_damper_acts_on_the_relative_or_on_the_joints_own_velocity(to_ground):
    """The rig's torque by hand, damping relative to the command or to ground.

    K (cmd - theta) + D (cmd' - theta'), or K (cmd - theta) - D theta' to ground, so that a step
    of the anchor (cmd' = step / dt for one period) adds no impulse.
    """
    rig = RigParameters(
        motion="steps",
        stiffness_nm_per_rad=20.0,
        damping_nm_s_per_rad=0.5,
        damping_to_ground=to_ground,
    )
    c = plant_constants(_params("ideal", rig))[0]
    torque = load_torque(c, 0.01, 0.2, 0.05, 50.0)
    expected = 20.0 * (0.05 - 0.01) + 0.5 * ((0.0 if to_ground else 50.0) - 0.2)
    assert torque == pytest.approx(expected, rel=1e-12)
