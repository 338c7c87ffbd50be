"""One muscle's force loop: a control law (sliding mode, or the PID baseline), duty map, valve dead-time
compensation; and the same duty map and compensation driven open loop (identification, Fig. 5).

``force_loop_update`` and ``open_loop_command`` are kernels (compiled.py): the nodes' MuscleForceLoop and
the compiled batch loop run the same code.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.compiled import kernel
from pam_joint_control.duty_maps import DUTY_MAP_CODES, DUTY_MAPS, compensate_valve_delays, duty_map_by_code
from pam_joint_control.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.pid import PidForceController, PidGains, pid_update
from pam_joint_control.sliding_mode import (SlidingModeForceController, SlidingModeGains, SlidingModeOutput,
                                            sliding_mode_update)


# Floor on phi(L) in the law: near full contraction phi -> 0 and the weighted
# force error would blow up; 1e-5 m^2 is 0.4 % of phi at the working length.
MIN_FORCE_PER_PRESSURE_M2 = 1e-5
# Compiled code picks a law by number.
SLIDING_MODE_LAW, PID_LAW = 0, 1


class MuscleTarget(NamedTuple):
    """What the allocator asks of one muscle."""

    force_n: float
    pressure_pa: float
    pressure_rate_pa_per_s: float
    length_m: float


class ValveTimingModel(NamedTuple):
    """The controller's belief about its valves (may differ from the plant's)."""

    pwm_period_s: float = 2.5e-3
    open_delay_s: float = 0.45e-3
    close_delay_s: float = 0.2e-3
    compensate_delays: bool = True


HOLD_OUTPUT = SlidingModeOutput(0.0, 0.0, 0.0, 0.0, False)


class ValveCommand(NamedTuple):
    """Inlet and exhaust duty in [0, 1] (never both > 0) and the law's internals."""

    inlet_duty: float
    exhaust_duty: float
    law: SlidingModeOutput


@kernel
def valve_duties(duty_map_code: int, valves: ValveTimingModel, control_input: float, pressure_pa: float,
                 supply_pa: float):
    """(inlet, exhaust) duty for u in [0, 1] at the measured pressure [Pa]: duty map, then compensation."""
    inlet, exhaust = duty_map_by_code(duty_map_code, control_input, pressure_pa, supply_pa)
    if valves.compensate_delays:
        inlet = compensate_valve_delays(inlet, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s)
        exhaust = compensate_valve_delays(exhaust, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s)
    if not (math.isfinite(inlet) and math.isfinite(exhaust)):
        inlet = exhaust = 0.0   # hold the air; never pass a non-finite duty on
    return inlet, exhaust


@kernel
def force_loop_update(law_code: int, sliding_mode_gains: SlidingModeGains, pid_gains: PidGains, law_state,
                      duty_map_code: int, valves: ValveTimingModel, geometry: MuscleGeometry, dt_s: float,
                      target: MuscleTarget, pressure_pa: float, force_n: float) -> ValveCommand:
    """Duties for this control step from the target and the measured pressure [Pa] and force [N].

    ``law_code`` picks the law (SLIDING_MODE_LAW or PID_LAW) and so which of the two gains is used;
    ``law_state`` is the law's state (sliding_mode.new_law_state), updated in place. A non-finite input
    gives the hold command (both valves closed) and leaves the state untouched, so one bad sample can
    neither open a valve nor poison the integral.
    """
    if not (math.isfinite(dt_s) and math.isfinite(target.force_n) and math.isfinite(target.pressure_pa)
            and math.isfinite(target.pressure_rate_pa_per_s) and math.isfinite(target.length_m)
            and math.isfinite(pressure_pa) and math.isfinite(force_n)):
        return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
    phi = max(force_per_pressure(target.length_m, geometry), MIN_FORCE_PER_PRESSURE_M2)
    if law_code == SLIDING_MODE_LAW:
        supply_pa = sliding_mode_gains.supply_pressure_pa
        law = sliding_mode_update(sliding_mode_gains, law_state, dt_s, target.force_n, target.pressure_pa,
                                  target.pressure_rate_pa_per_s, phi, pressure_pa, force_n)
    else:
        supply_pa = pid_gains.supply_pressure_pa
        law = pid_update(pid_gains, law_state, dt_s, target.force_n, target.pressure_pa,
                         target.pressure_rate_pa_per_s, phi, pressure_pa, force_n)
    inlet, exhaust = valve_duties(duty_map_code, valves, law.control_input, pressure_pa, supply_pa)
    return ValveCommand(inlet, exhaust, law)


@kernel
def open_loop_command(duty_map_code: int, valves: ValveTimingModel, supply_pa: float, control_input: float,
                      pressure_pa: float) -> ValveCommand:
    """Duties for a given average-model input u (eq 12) without any law: the identification drive.

    Goes through the same duty map and dead-time compensation as closed-loop control, so the
    response identified from it is the one the law acts on. Non-finite input: hold.
    """
    if not (math.isfinite(control_input) and math.isfinite(pressure_pa)):
        return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
    u = min(max(control_input, 0.0), 1.0)
    inlet, exhaust = valve_duties(duty_map_code, valves, u, pressure_pa, supply_pa)
    return ValveCommand(inlet, exhaust, SlidingModeOutput(u, u, 0.0, 0.0, u != control_input))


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
        self.duty_map_code = DUTY_MAP_CODES[duty_map]
        self.valves = valves
        # force_loop_update takes both laws' gains; the other law's are unused defaults.
        if isinstance(gains, SlidingModeGains):
            self.law_code, self.law_gains = SLIDING_MODE_LAW, (gains, PidGains())
        else:
            self.law_code, self.law_gains = PID_LAW, (SlidingModeGains(), gains)

    def update(self, dt_s: float, target: MuscleTarget, pressure_pa: float, force_n: float) -> ValveCommand:
        """Duties for this control step (force_loop_update)."""
        target = MuscleTarget(float(target.force_n), float(target.pressure_pa), float(target.pressure_rate_pa_per_s),
                              float(target.length_m))
        return force_loop_update(self.law_code, self.law_gains[0], self.law_gains[1], self.law.state,
                                 self.duty_map_code, self.valves, self.geometry, float(dt_s), target,
                                 float(pressure_pa), float(force_n))

    def open_loop(self, control_input: float, pressure_pa: float) -> ValveCommand:
        """Duties for a given average-model input u without any law (open_loop_command)."""
        return open_loop_command(self.duty_map_code, self.valves, float(self.law.gains.supply_pressure_pa),
                                 float(control_input), float(pressure_pa))
