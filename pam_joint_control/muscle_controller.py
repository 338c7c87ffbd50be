"""One muscle's force loop: sliding-mode law, duty map, valve dead-time compensation."""
from __future__ import annotations

import math
from dataclasses import dataclass

from pam_joint_control.duty_maps import DUTY_MAPS, compensate_valve_delays
from pam_joint_control.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.sliding_mode import SlidingModeForceController, SlidingModeGains, SlidingModeOutput


# Floor on phi(L) in the law: near full contraction phi -> 0 and the weighted
# force error would blow up; 1e-5 m^2 is 0.4 % of phi at the working length.
MIN_FORCE_PER_PRESSURE_M2 = 1e-5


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


HOLD_OUTPUT = SlidingModeOutput(0.0, 0.0, 0.0, 0.0, False)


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
        self.law = SlidingModeForceController(gains)
        self.geometry = geometry
        self.duty_map = DUTY_MAPS[duty_map]
        self.valves = valves

    def update(self, dt_s: float, target: MuscleTarget, pressure_pa: float, force_n: float) -> ValveCommand:
        """Duties for this control step from the target and the measured pressure [Pa] and force [N].

        A non-finite input gives the hold command (both valves closed) and leaves the law's state
        untouched, so one bad sample can neither open a valve nor poison the integral.
        """
        if not all(math.isfinite(v) for v in (dt_s, target.force_n, target.pressure_pa,
                                               target.pressure_rate_pa_per_s, target.length_m, pressure_pa,
                                               force_n)):
            return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
        phi = max(force_per_pressure(target.length_m, self.geometry), MIN_FORCE_PER_PRESSURE_M2)
        law = self.law.update(dt_s, target.force_n, target.pressure_pa, target.pressure_rate_pa_per_s,
                              phi, pressure_pa, force_n)
        inlet, exhaust = self.duty_map(law.control_input, pressure_pa, self.law.gains.supply_pressure_pa)
        valves = self.valves
        if valves.compensate_delays:
            inlet = compensate_valve_delays(inlet, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s)
            exhaust = compensate_valve_delays(exhaust, valves.open_delay_s, valves.close_delay_s,
                                              valves.pwm_period_s)
        if not (math.isfinite(inlet) and math.isfinite(exhaust)):
            inlet = exhaust = 0.0   # hold the air; never pass a non-finite duty on
        return ValveCommand(inlet, exhaust, law)
