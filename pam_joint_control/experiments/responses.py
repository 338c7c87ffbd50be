"""Responses: torque and stiffness steps, an external torque step, a large motion, projection.

Each is one batch-loop run whose time series the report shows, scored by what it tests:

- torque step 6.8 -> 7.8 N m and stiffness step 5 -> 7 N m/rad (the other held): rise time,
  overshoot and 5 % settling of the true value over two PWM periods (step_response.py);
- an external torque step: the test rig stands in for the load (a spring of the load's 20 N m/rad
  with the load's 0.5 N m s/rad about the load's rest angle), and its anchor steps by 0.05 rad,
  which adds a 1 N m step to the torque on the joint. In torque mode the muscles' torque should
  not move; in impedance mode the joint should settle where the two springs balance, a deflection
  of 1 N m / (S_d + 20 N m/rad);
- a larger motion against a softer load: a 2 N m/rad spring and a 6.8 N m constant load torque,
  so that the Fig. 7 torque sine swings the joint by about +-0.3 rad, where the muscles' lengths
  change the pressures eq 9 needs (the dQ/dt part of dPd/dt the allocator leaves out);
- an out-of-phase torque and stiffness profile that leaves the feasible set part of the time: the
  allocator's projected steps, counted and drawn on the Fig. 1 map.
"""

from __future__ import annotations

import numpy as np

from pam_joint_control.analysis.metrics import joint_metrics
from pam_joint_control.analysis.run_metrics import PWM_PERIOD_S
from pam_joint_control.analysis.step_response import step_response_metrics
from pam_joint_control.schema.config_file import parameters_for
from pam_joint_control.schema.scenarios import impedance_command
from pam_joint_sim.batch import run_from_config
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

STEP_AT_S = 1.5
STEP_RUN_S = 3.0
TORQUE_STEP = (6.8, 7.8)  # N m
STIFFNESS_STEP = (5.0, 7.0)  # N m/rad
ANCHOR_STEP_RAD = 0.05  # 1 N m on the default load's 20 N m/rad spring
IMPEDANCE_STIFFNESS_NM_PER_RAD = 10.0
SOFT_SPRING_NM_PER_RAD = 2.0
LARGE_MOTION_TORQUE_AMPLITUDE_NM = 0.65
LARGE_MOTION_FREQUENCY_HZ = 0.25
LARGE_MOTION_RUN_S = 9.0
# Torque and stiffness in opposition, 6.8 +- 4 N m against 5 -+ 4 N m/rad at 0.5 Hz: the high
# torque asks the low stiffness, which the pressure box cannot give.
INFEASIBLE_PROFILE = {
    "torque_amplitude": 4.0,
    "stiffness_amplitude": -4.0,
    "torque_frequency_hz": 0.5,
    "stiffness_frequency_hz": 0.5,
}
INFEASIBLE_RUN_S = 5.0


def _smooth_step(name: str, levels: tuple) -> dict:
    """Return reference overrides of a step of ``name`` from levels[0] to levels[1] at STEP_AT_S.

    A zero-length smooth_step is a true step (rate 0).
    """
    return {
        f"{name}_kind": "smooth_step",
        f"{name}_offset": levels[0],
        f"{name}_amplitude": levels[1] - levels[0],
        "start_s": STEP_AT_S,
        "duration_s": 0.0,
    }


def _run(configs, duration_s: float, overrides: dict):
    return run_from_config(list(configs), duration_s, overrides)


# The step metrics read the response averaged over two PWM periods (5 samples at 1 kHz: a
# boxcar with nulls at 200 and 400 Hz), so that the valves' ripple, which is no part of the
# loop's response, cannot hold the settling band open for ever. The band is 5 % of the step: the
# joint's own wander under the loop (friction, the load spring) is about 1 % of these steps.
RIPPLE_WINDOW_S = 2.0 * PWM_PERIOD_S
SETTLING_BAND = 0.05


def pwm_period_mean(time_s, signal) -> np.ndarray:
    """Return ``signal`` averaged over a centred window of RIPPLE_WINDOW_S (edges: shorter)."""
    step_s = float(np.median(np.diff(time_s)))
    width = max(1, int(round(RIPPLE_WINDOW_S / step_s)))
    kernel = np.ones(width) / width
    padded = np.pad(np.asarray(signal, dtype=float), (width // 2, width - 1 - width // 2), "edge")
    return np.convolve(padded, kernel, mode="valid")


def _step_metrics(result, column: str, levels: tuple) -> dict:
    """Return the step metrics of ``column`` for a step of levels[1] - levels[0] at STEP_AT_S.

    From where the response stood before the step (its mean over the 0.5 s before), so that a
    static bias of the loop is not read as overshoot or as a band never reached; the steady-state
    error is then against the commanded final level.
    """
    time_s = result.time_s
    response = pwm_period_mean(time_s, result.columns[column])
    before = (time_s >= STEP_AT_S - 0.5) & (time_s < STEP_AT_S)
    start = float(np.mean(response[before]))
    metrics = step_response_metrics(
        time_s,
        response,
        STEP_AT_S,
        start,
        start + levels[1] - levels[0],
        settle_band=SETTLING_BAND,
    )._asdict()
    metrics["steady_state_error"] = levels[1] - metrics["steady_state_value"]
    return metrics


def reference_steps(configs, controller: dict, plant: dict) -> list:
    """Return the torque step's and the stiffness step's (series, metrics), each a dict."""
    cases = (
        (
            "torque step",
            {
                **_smooth_step("torque", TORQUE_STEP),
                "stiffness_kind": "constant",
                "stiffness_offset": STIFFNESS_STEP[0],
            },
            "torque_ref",
            "true_torque_nm",
            TORQUE_STEP,
            "N m",
        ),
        (
            "stiffness step",
            {
                **_smooth_step("stiffness", STIFFNESS_STEP),
                "torque_kind": "constant",
                "torque_offset": TORQUE_STEP[0],
            },
            "stiffness_ref",
            "true_stiffness_nm_per_rad",
            STIFFNESS_STEP,
            "N m/rad",
        ),
    )
    series = []
    for name, reference, reference_column, column, levels, unit in cases:
        result = _run(
            configs,
            STEP_RUN_S,
            {"reference_generator": reference, "plant_simulator": plant, "smc_1": controller},
        )
        series.append(
            {
                "name": name,
                "time_s": result.time_s,
                "reference": result.columns[reference_column],
                "response": result.columns[column],
                "unit": unit,
                "metrics": _step_metrics(result, column, levels),
            }
        )
    return series


def load_of(configs) -> dict:
    """Return the configured load's spring [N m/rad], damper [N m s/rad] and rest angle [rad]."""
    plant = parameters_for("plant_simulator", PLANT_SIMULATOR, list(configs))
    return {
        "spring_nm_per_rad": plant["load_spring_stiffness_nm_per_rad"],
        "damping_nm_s_per_rad": plant["load_viscous_friction_nm_s_per_rad"],
        "rest_rad": plant["load_spring_rest_angle_rad"],
    }


def rig_as_load(load: dict, step_rad: float) -> dict:
    """Return plant overrides: the rig as the load's spring and damper, its anchor stepping.

    The anchor sits at the load's rest angle and steps up by ``step_rad`` at STEP_AT_S (a square
    wave of period 2 STEP_AT_S, which steps back at its end); the damper acts to ground, as the
    load's does.
    """
    return {
        "rig_motion": "steps",
        "rig_stiffness_nm_per_rad": load["spring_nm_per_rad"],
        "rig_damping_nm_s_per_rad": load["damping_nm_s_per_rad"],
        "rig_center_rad": load["rest_rad"],
        "rig_step_rad": step_rad,
        "rig_step_period_s": 2.0 * STEP_AT_S,
        "rig_damping_to_ground": True,
    }


def disturbance_rejection(configs, controller: dict, plant: dict) -> list:
    """Return the external torque step in torque mode and in impedance mode: (series, metrics).

    Torque mode: T_d 6.8 N m and S_d 5 N m/rad held; scored by the largest deviation of the
    muscles' true torque from T_d after the step and its RMS over the last second. Impedance
    mode: theta_d 0, S_d 10 N m/rad, T_ff 6.8 N m (which holds the load spring at 0); scored by
    the joint's final deflection against the two springs' balance, 1 N m / (S_d + 20 N m/rad).
    """
    load = load_of(configs)
    torque_step_nm = load["spring_nm_per_rad"] * ANCHOR_STEP_RAD
    plant_overrides = {**plant, **rig_as_load(load, ANCHOR_STEP_RAD)}
    torque_mode = _run(
        configs,
        2.0 * STEP_AT_S - PWM_PERIOD_S,
        {
            "reference_generator": {
                "torque_kind": "constant",
                "torque_offset": TORQUE_STEP[0],
                "stiffness_kind": "constant",
                "stiffness_offset": STIFFNESS_STEP[0],
            },
            "plant_simulator": plant_overrides,
            "smc_1": controller,
        },
    )
    impedance_mode = _run(
        configs,
        2.0 * STEP_AT_S - PWM_PERIOD_S,
        {
            **impedance_command(
                IMPEDANCE_STIFFNESS_NM_PER_RAD, load["spring_nm_per_rad"] * -load["rest_rad"]
            ),
            "plant_simulator": plant_overrides,
            "smc_1": controller,
        },
    )
    time_s = torque_mode.time_s
    after = time_s >= STEP_AT_S
    last_second = time_s >= time_s[-1] - 1.0
    deviation = torque_mode.columns["true_torque_nm"] - torque_mode.columns["torque_ref"]
    predicted_deflection = torque_step_nm / (
        IMPEDANCE_STIFFNESS_NM_PER_RAD + load["spring_nm_per_rad"]
    )
    angle = impedance_mode.columns["angle"]
    before = (time_s >= STEP_AT_S - 0.5) & (time_s < STEP_AT_S)
    deflection = float(np.mean(angle[last_second]) - np.mean(angle[before]))
    return [
        {
            "name": "external 1 N m step, torque mode",
            "time_s": time_s,
            "reference": torque_mode.columns["torque_ref"],
            "response": torque_mode.columns["true_torque_nm"],
            "unit": "N m",
            "metrics": {
                "torque_step_nm": torque_step_nm,
                "peak_torque_deviation_nm": float(np.max(np.abs(deviation[after]))),
                "final_rms_torque_deviation_nm": float(
                    np.sqrt(np.mean(deviation[last_second] ** 2))
                ),
            },
        },
        {
            "name": "external 1 N m step, impedance mode",
            "time_s": impedance_mode.time_s,
            "reference": np.where(impedance_mode.time_s >= STEP_AT_S, predicted_deflection, 0.0),
            "response": angle,
            "unit": "rad",
            "metrics": {
                "predicted_deflection_rad": predicted_deflection,
                "deflection_rad": deflection,
                "deflection_error_pct": 100.0 * (deflection / predicted_deflection - 1.0),
            },
        },
    ]


def large_motion(configs, controller: dict, plant: dict, settle_s: float) -> dict:
    """Return the Fig. 7 profile against a 2 N m/rad load: (series of the angle, metrics).

    The spring rests at 0 and an offset torque of the load balances the 6.8 N m there (a
    gravity-like constant load, which a 2 N m/rad spring alone could only give 3.4 rad away).
    """
    result = _run(
        configs,
        LARGE_MOTION_RUN_S,
        {
            "reference_generator": {
                "torque_amplitude": LARGE_MOTION_TORQUE_AMPLITUDE_NM,
                "torque_frequency_hz": LARGE_MOTION_FREQUENCY_HZ,
                "stiffness_frequency_hz": LARGE_MOTION_FREQUENCY_HZ,
            },
            "plant_simulator": {
                **plant,
                "load_spring_stiffness_nm_per_rad": SOFT_SPRING_NM_PER_RAD,
                "load_spring_rest_angle_rad": 0.0,
                "load_offset_torque_nm": TORQUE_STEP[0],
                "initial_angle_rad": 0.0,
            },
            "smc_1": controller,
        },
    )
    window = result.time_s >= settle_s
    angle = result.columns["angle"][window]
    tracking = joint_metrics(result, settle_s, PWM_PERIOD_S)
    return {
        "name": "large motion, soft load",
        "time_s": result.time_s,
        "reference": result.columns["torque_ref"],
        "response": result.columns["true_torque_nm"],
        "unit": "N m",
        "metrics": {
            "torque_rms_error_pct": tracking["torque_rms_error_pct"],
            "stiffness_rms_error_pct": tracking["stiffness_rms_error_pct"],
            "angle_min_rad": float(np.min(angle)),
            "angle_max_rad": float(np.max(angle)),
        },
    }


def projection_run(configs, controller: dict, plant: dict) -> dict:
    """Return the partly infeasible profile's run: references, angle, the steps projected, metrics.

    ``projected`` is the allocator's own flag at each step (the batch loop records it).
    """
    result = _run(
        configs,
        INFEASIBLE_RUN_S,
        {
            "reference_generator": dict(INFEASIBLE_PROFILE),
            "plant_simulator": plant,
            "smc_1": controller,
        },
    )
    return {
        "time_s": result.time_s,
        "torque_ref": result.columns["torque_ref"],
        "stiffness_ref": result.columns["stiffness_ref"],
        "angle_rad": result.columns["angle"],
        "projected": result.columns["projected"] > 0.5,
        "projected_steps": result.projected_steps,
        "samples": int(result.time_s.size),
    }
