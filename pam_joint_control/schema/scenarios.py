"""The named scenarios of the paper's experiments, and of the impedance command mode.

Each is the parameter overrides, per node, that turn the default graph into one of the experiments.
"""

# The impedance scenarios' feed-forward torque T_ff [N m]. The default load (LoadParameters in
# pam_joint_sim/plant.py: a spring of 20 N m/rad about -0.34 rad, no offset or gravity torque)
# puts T_load(theta) = -20 (theta + 0.34) N m on the joint at rest. The muscles give
# T_d = S_d (theta_d - theta) + T_ff, so the joint rests where
#     S_d (theta_d - theta) + T_ff = 20 (theta + 0.34),
#     theta = (S_d theta_d + T_ff - 6.8) / (S_d + 20).
# At theta = theta_d = 0 the spring term of T_d vanishes and T_ff must hold the load alone:
# T_ff = 20 N m/rad x 0.34 rad = 6.8 N m, whatever S_d. Then theta = S_d theta_d / (S_d + 20), and
# about that rest angle the joint is as stiff as S_d (the actuator) + 20 N m/rad (the load spring).
_IMPEDANCE_FEEDFORWARD_TORQUE_NM = 20.0 * 0.34
_IMPEDANCE_STIFFNESS_NM_PER_RAD = 10.0


def impedance_command(
    stiffness_nm_per_rad: float,
    feedforward_torque_nm: float = 0.0,
    angle: dict | None = None,
) -> dict:
    """Return reference generator and allocator overrides of an impedance command.

    S_d and T_ff held, theta_d the reference ``angle`` ({kind, offset, amplitude, frequency_hz}
    of the angle reference; default a constant 0 rad).
    """
    angle = angle or {"kind": "constant", "offset": 0.0}
    return {
        "reference_generator": {
            "mode": "impedance",
            **{f"angle_{key}": value for key, value in angle.items()},
            "stiffness_kind": "constant",
            "stiffness_offset": float(stiffness_nm_per_rad),
            "torque_kind": "constant",
            "torque_offset": float(feedforward_torque_nm),
        },
        "allocator": {"mode": "impedance"},
    }


def _impedance(angle: dict) -> dict:
    """Return the overrides of an impedance scenario: S_d, T_ff constant, theta_d ``angle``."""
    return impedance_command(
        _IMPEDANCE_STIFFNESS_NM_PER_RAD, _IMPEDANCE_FEEDFORWARD_TORQUE_NM, angle
    )


SCENARIOS = {
    # Fig. 7: torque 6.8 +- 1 N m and stiffness 5 +- 0.5 N m/rad at 1.5 Hz, joint free.
    "fig7_torque_stiffness": {},
    # Fig. 6: muscle 1 force 440 +- 50 N at 1.5 Hz, joint locked at 0.
    "fig6_force": {
        "reference_generator": {"mode": "muscle_force"},
        "allocator": {"mode": "muscle_force"},
        "plant_simulator": {"joint_locked": True, "locked_angle_rad": 0.0},
    },
    # Fig. 5: muscle 1 driven open loop by a stepped sine u = 0.75 +- 0.1, 0.1-5 Hz, joint locked
    # at 0 (muscle 2 vented); no allocator. pam_joint_inspect identify fits the response from the
    # bag.
    "fig5_identification": {
        "reference_generator": {"mode": "open_loop"},
        "smc_1": {"control_law": "open_loop", "duty_map": "averaging"},  # eq 12 realised exactly
        "smc_2": {"control_law": "open_loop", "duty_map": "averaging"},
        "plant_simulator": {"joint_locked": True, "locked_angle_rad": 0.0},
    },
    # Static calibration of the force model (pam_joint_inspect calibrate): both muscles driven
    # open loop by a slow sine u = 0.5 +- 0.4 (pressure about 40-360 kPa and back), the joint
    # locked; the experiment repeats it at several locked angles.
    "static_calibration": {
        "reference_generator": {
            "mode": "open_loop",
            **{
                f"excitation_{i}_{key}": value
                for i in (1, 2)
                for key, value in (
                    ("kind", "sine"),
                    ("offset", 0.5),
                    ("amplitude", 0.4),
                    ("frequency_hz", 0.1),
                )
            },
        },
        "smc_1": {"control_law": "open_loop", "duty_map": "averaging"},
        "smc_2": {"control_law": "open_loop", "duty_map": "averaging"},
        "plant_simulator": {"joint_locked": True, "locked_angle_rad": 0.0},
    },
    # Impedance (equilibrium-point) command: a spring of S_d = 10 N m/rad about theta_d = 0, T_ff
    # = 6.8 N m holding the load spring there (see above), so the joint rests at 0. The joint is
    # free: its own load, not a test rig, sets where it goes.
    "impedance_stiffness": _impedance({"kind": "constant", "offset": 0.0}),
    # theta_d = 0.05 sin(2 pi 0.5 t) rad, S_d = 10 N m/rad, T_ff = 6.8 N m: the joint follows the
    # equilibrium of the two springs, theta = S_d theta_d / (S_d + 20) = theta_d / 3 (+- 0.0167
    # rad; 0.5 Hz is far below the joint's resonance, sqrt(30 / 0.01) rad/s = 8.7 Hz).
    "impedance_tracking": _impedance(
        {"kind": "sine", "offset": 0.0, "amplitude": 0.05, "frequency_hz": 0.5}
    ),
    # The test rig measures the joint's stiffness (pam_joint_inspect stiffness BAG): the rig
    # imposes theta = 0.02 sin(2 pi 2 t) rad, the joint is commanded as a spring of 10 N m/rad
    # about 0 (mode impedance, no feed-forward torque: the rig replaces the load).
    "stiffness_rig": {
        **impedance_command(_IMPEDANCE_STIFFNESS_NM_PER_RAD),
        "plant_simulator": {
            "rig_motion": "sine",
            "rig_center_rad": 0.0,
            "rig_amplitude_rad": 0.02,
            "rig_frequency_hz": 2.0,
        },
    },
}
