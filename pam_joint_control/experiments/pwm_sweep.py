"""The paper's own concerns: PWM frequency against tracking error, valve switchings and air.

The paper says the 400 Hz PWM bounds the tracking error, and that a faster PWM shortens the
valves' life. Each run sets the same PWM frequency on the plant's valves and in the controller's
dead-time compensation, and records the Fig. 7 tracking error, the valves' switchings per second
(their life is counted in switchings) and the air drawn from the supply (normal litres per
minute).
"""

from __future__ import annotations

import itertools

from pam_joint_control.experiments.batch_jobs import Job

PWM_FREQUENCIES_HZ = (100.0, 200.0, 300.0, 400.0, 600.0, 800.0, 1000.0)


def pwm_jobs(
    configs, laws: dict, duty_maps, plant: dict, duration_s: float, frequencies=PWM_FREQUENCIES_HZ
) -> list:
    """Return one tracking Job per law, duty map and PWM frequency on the ``plant`` overrides.

    ``laws``: name -> smc_1 overrides.
    """
    jobs = []
    for (law, settings), duty_map, frequency in itertools.product(
        laws.items(), duty_maps, frequencies
    ):
        jobs.append(
            Job(
                label=f"pwm {law} {duty_map} {frequency:g} Hz",
                configs=tuple(str(path) for path in configs),
                overrides={
                    "plant_simulator": {**plant, "plant_pwm_frequency_hz": float(frequency)},
                    "smc_1": {
                        **settings,
                        "duty_map": duty_map,
                        "pwm_frequency_hz": float(frequency),
                    },
                },
                duration_s=float(duration_s),
                tags={"law": law, "duty_map": duty_map, "pwm_frequency_hz": float(frequency)},
                measure_args={"pwm_period_s": 1.0 / float(frequency)},
            )
        )
    return jobs
