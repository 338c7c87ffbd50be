"""One muscle's force loop: sliding-mode law, duty map, valve dead-time compensation."""
from __future__ import annotations

import math
from dataclasses import dataclass

from pam_joint_control.duty_maps import DUTY_MAPS, compensate_valve_delays
from pam_joint_control.muscle import MuscleGeometry
from pam_joint_control.sliding_mode import SlidingModeForceController, SlidingModeGains, SlidingModeOutput


@dataclass(frozen=True)
class MuscleTarget:
    """What the allocator asks of one muscle."""

    force_n: float
    pressure_pa: float
    pressure_rate_pa_per_s: float
    length_m: float


@dataclass(frozen=True)
class ValveTimingModel:
    """The controller's belief about its valves (may differ from the plant's)."""

    pwm_period_s: float = 2.5e-3
    open_delay_s: float = 0.45e-3
    close_delay_s: float = 0.2e-3
    compensate_delays: bool = True


@dataclass(frozen=True)
class ValveCommand:
    """Inlet and exhaust duty in [0, 1] (never both > 0) and the law's internals."""

    inlet_duty: float
    exhaust_duty: float
    law: SlidingModeOutput


class MuscleForceLoop:
    """Sliding-mode force control of one muscle whose output is valve duties."""

    def __init__(self, gains: SlidingModeGains, geometry: MuscleGeometry, duty_map: str = "averaging",
                 valves: ValveTimingModel = ValveTimingModel()):
        if duty_map not in DUTY_MAPS:
            raise ValueError(f"duty_map {duty_map!r} not in {tuple(DUTY_MAPS)}")
        self.law = SlidingModeForceController(gains, geometry)
        self.duty_map = DUTY_MAPS[duty_map]
        self.valves = valves

    def update(self, dt_s: float, target: MuscleTarget, pressure_pa: float, force_n: float) -> ValveCommand:
        """Duties for this control step from the target and the measured pressure [Pa] and force [N]."""
        law = self.law.update(dt_s, target.force_n, target.pressure_pa, target.pressure_rate_pa_per_s,
                              target.length_m, pressure_pa, force_n)
        inlet, exhaust = self.duty_map(law.control_input, pressure_pa, self.law.gains.supply_pressure_pa)
        valves = self.valves
        if valves.compensate_delays:
            inlet = compensate_valve_delays(inlet, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s)
            exhaust = compensate_valve_delays(exhaust, valves.open_delay_s, valves.close_delay_s,
                                              valves.pwm_period_s)
        if not (math.isfinite(inlet) and math.isfinite(exhaust)):
            inlet = exhaust = 0.0   # hold the air; never pass a non-finite duty on
        return ValveCommand(inlet, exhaust, law)
