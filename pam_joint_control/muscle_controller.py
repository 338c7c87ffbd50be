"""One muscle's force loop: a control law (sliding mode, or the PID baseline), duty map, valve dead-time
compensation; and the same duty map and compensation driven open loop (identification, Fig. 5)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from pam_joint_control.duty_maps import DUTY_MAPS, compensate_valve_delays
from pam_joint_control.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.pid import PidForceController, PidGains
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


def control_law_for(gains):
    """The force-control law these gains belong to: SlidingModeGains or PidGains."""
    if isinstance(gains, SlidingModeGains):
        return SlidingModeForceController(gains)
    if isinstance(gains, PidGains):
        return PidForceController(gains)
    raise TypeError(f"no control law takes {type(gains).__name__}")


class MuscleForceLoop:
    """Force control of one muscle whose output is valve duties (law chosen by the type of ``gains``)."""

    def __init__(self, gains, geometry: MuscleGeometry, duty_map: str = "averaging",
                 valves: ValveTimingModel = ValveTimingModel()):
        if duty_map not in DUTY_MAPS:
            raise ValueError(f"duty_map {duty_map!r} not in {tuple(DUTY_MAPS)}")
        self.law = control_law_for(gains)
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
        inlet, exhaust = self.valve_duties(law.control_input, pressure_pa)
        return ValveCommand(inlet, exhaust, law)

    def open_loop(self, control_input: float, pressure_pa: float) -> ValveCommand:
        """Duties for a given average-model input u (eq 12) without any law: the identification drive.

        Goes through the same duty map and dead-time compensation as closed-loop control, so the
        response identified from it is the one the law acts on. Non-finite input: hold.
        """
        if not (math.isfinite(control_input) and math.isfinite(pressure_pa)):
            return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
        u = min(max(control_input, 0.0), 1.0)
        inlet, exhaust = self.valve_duties(u, pressure_pa)
        return ValveCommand(inlet, exhaust, SlidingModeOutput(u, u, 0.0, 0.0, u != control_input))

    def valve_duties(self, control_input: float, pressure_pa: float):
        """(inlet, exhaust) duty for u in [0, 1] at the measured pressure [Pa]: duty map, then compensation."""
        inlet, exhaust = self.duty_map(control_input, pressure_pa, self.law.gains.supply_pressure_pa)
        valves = self.valves
        if valves.compensate_delays:
            inlet = compensate_valve_delays(inlet, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s)
            exhaust = compensate_valve_delays(exhaust, valves.open_delay_s, valves.close_delay_s,
                                              valves.pwm_period_s)
        if not (math.isfinite(inlet) and math.isfinite(exhaust)):
            inlet = exhaust = 0.0   # hold the air; never pass a non-finite duty on
        return inlet, exhaust
