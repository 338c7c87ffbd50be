"""From the average-model input u to the duty cycles of a muscle's two valves.

The average model (paper eq 12) is dP/dt = (-P + Ps u) / tau with u in [0, 1].
Two maps turn u into (inlet duty, exhaust duty); at most one of the two is
ever non-zero, so the valves of one muscle are never both commanded open.
"""

from __future__ import annotations

import math

from pam_joint_control.core.kernels import kernel


@kernel
def average_pressure_rate(
    pressure_pa: float, control_input: float, supply_pa: float, time_constant_s: float
) -> float:
    """dP/dt of the average valve-muscle model, eq 12 [Pa/s]."""
    return (supply_pa * control_input - pressure_pa) / time_constant_s


@kernel
def _clamp_unit(value: float) -> float:
    return 0.0 if value < 0.0 else (1.0 if value > 1.0 else value)


@kernel
def paper_duty_map(control_input: float, pressure_pa: float, supply_pa: float):
    """Apply the paper's map, eq 13: fill at duty u below u Ps, vent at 1 - u above.

    Faithful to the paper; it is not the average of eq 4 (docs/design.md 2.3): near
    equilibrium it fills at duty u instead of the small duty needed.
    Returns (inlet_duty, exhaust_duty), each in [0, 1].
    """
    u = _clamp_unit(control_input)
    target = u * supply_pa
    if pressure_pa < target:
        return u, 0.0
    if pressure_pa > target:
        return 0.0, 1.0 - u
    return 0.0, 0.0


@kernel
def averaging_duty_map(control_input: float, pressure_pa: float, supply_pa: float):
    """Apply the map whose PWM average equals eq 12 exactly (docs/design.md 2.3).

    Filling at duty d1 averages eq 4 to d1 (Ps - P)/tau; equating that to
    (u Ps - P)/tau gives d1 = (u Ps - P)/(Ps - P). Venting: d2 = (P - u Ps)/P.
    Returns (inlet_duty, exhaust_duty), each in [0, 1].
    """
    u = _clamp_unit(control_input)
    target = u * supply_pa
    if pressure_pa < target:
        headroom = supply_pa - pressure_pa
        return (_clamp_unit((target - pressure_pa) / headroom) if headroom > 0.0 else 0.0), 0.0
    if pressure_pa > target:
        return 0.0, _clamp_unit((pressure_pa - target) / pressure_pa)
    return 0.0, 0.0


DUTY_MAPS = {"paper": paper_duty_map, "averaging": averaging_duty_map}
# Compiled code picks a map by number.
PAPER_MAP, AVERAGING_MAP = 0, 1
DUTY_MAP_CODES = {"paper": PAPER_MAP, "averaging": AVERAGING_MAP}


@kernel
def duty_map_by_code(
    duty_map_code: int, control_input: float, pressure_pa: float, supply_pa: float
):
    """(inlet, exhaust) duty of the map numbered ``duty_map_code`` (DUTY_MAP_CODES)."""
    if duty_map_code == PAPER_MAP:
        return paper_duty_map(control_input, pressure_pa, supply_pa)
    if duty_map_code == AVERAGING_MAP:
        return averaging_duty_map(control_input, pressure_pa, supply_pa)
    raise ValueError("duty_map_by_code: no such duty map")


@kernel
def compensate_valve_delays(
    duty: float, open_delay_s: float, close_delay_s: float, pwm_period_s: float
) -> float:
    """Lengthen a non-zero duty by the valve's net dead time.

    A valve commanded open for d T opens open_delay late and closes
    close_delay late, so it passes air for d T - (open_delay - close_delay).
    Adding that difference back makes the physical opening match the duty.
    Zero stays zero (a closed valve is not pulsed). Result in [0, 1].
    """
    if duty <= 0.0 or not math.isfinite(duty):
        return 0.0
    return _clamp_unit(duty + (open_delay_s - close_delay_s) / pwm_period_s)
