"""One muscle's force loop: a control law, duty map and valve dead-time compensation.

The control law is sliding mode, or a baseline: the PID law, or the paper's sliding mode as
printed (paper_sliding_mode.py); the same duty map and compensation are also
driven open loop (identification, Fig. 5).

``force_loop_update`` and ``open_loop_command`` are kernels (kernels.py): the nodes'
MuscleForceLoop and the compiled batch loop run the same code.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.core.duty_maps import (
    DUTY_MAP_CODES,
    DUTY_MAPS,
    compensate_valve_delays,
    duty_map_by_code,
)
from pam_joint_control.core.kernels import kernel, record, scalar_fields
from pam_joint_control.core.muscle import MuscleGeometry, force_per_pressure
from pam_joint_control.core.paper_sliding_mode import (
    PaperSlidingModeForceController,
    PaperSlidingModeGains,
    paper_sliding_mode_update,
)
from pam_joint_control.core.pid import PidForceController, PidGains, pid_update
from pam_joint_control.core.setpoints import MuscleTarget
from pam_joint_control.core.sliding_mode import (
    FILTERED_ERROR,
    INTEGRAL,
    SlidingModeForceController,
    SlidingModeGains,
    SlidingModeOutput,
    sliding_mode_update,
)

# Floor on phi(L) in the law: near full contraction phi -> 0 and the weighted
# force error would blow up; 1e-5 m^2 is 0.4 % of phi at the working length.
MIN_FORCE_PER_PRESSURE_M2 = 1e-5
# Compiled code picks a law by number.
SLIDING_MODE_LAW, PID_LAW, PAPER_SLIDING_MODE_LAW = 0, 1, 2
LAW_CODES = {
    SlidingModeGains: SLIDING_MODE_LAW,
    PidGains: PID_LAW,
    PaperSlidingModeGains: PAPER_SLIDING_MODE_LAW,
}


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
def valve_duties(
    duty_map_code: int, valves, control_input: float, pressure_pa: float, supply_pa: float
):
    """Return (inlet, exhaust) duty for u in [0, 1] at the measured pressure [Pa].

    Duty map, then compensation. ``valves``: anything with ValveTimingModel's fields.
    """
    inlet, exhaust = duty_map_by_code(duty_map_code, control_input, pressure_pa, supply_pa)
    if valves.compensate_delays:
        inlet = compensate_valve_delays(
            inlet, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s
        )
        exhaust = compensate_valve_delays(
            exhaust, valves.open_delay_s, valves.close_delay_s, valves.pwm_period_s
        )
    if not (math.isfinite(inlet) and math.isfinite(exhaust)):
        inlet = exhaust = 0.0  # hold the air; never pass a non-finite duty on
    return inlet, exhaust


def force_loop_constants(gains, duty_map: str, valves: ValveTimingModel, geometry: MuscleGeometry):
    """Return the record (kernels.record) force_loop_update reads.

    Its fields: law_code and duty_map_code, the law's gains under their own names (the other
    laws' fields at their defaults, so that every law's record has one layout and the kernels
    compile once), the valve timing's and the geometry's fields.
    """
    law_code = LAW_CODES[type(gains)]
    law_gains = {}
    for law in LAW_CODES:
        law_gains.update(scalar_fields(law()))
    law_gains.update(scalar_fields(gains))
    return record(
        {"law_code": law_code, "duty_map_code": DUTY_MAP_CODES[duty_map]},
        law_gains,
        scalar_fields(valves),
        scalar_fields(geometry),
    )


@kernel
def force_loop_update(
    constants,
    law_state,
    dt_s: float,
    force_target_n: float,
    pressure_target_pa: float,
    pressure_target_rate_pa_per_s: float,
    length_m: float,
    pressure_pa: float,
    force_n: float,
) -> ValveCommand:
    """Return the duties for this control step from the target and the measured pressure and force.

    The target is a MuscleTarget's fields; the measured pressure is in [Pa], the force in [N].

    ``constants``: the force_loop_constants record, whose law_code picks the law; ``law_state``:
    the law's state (sliding_mode.new_law_state), updated in place. A non-finite input, or one that
    overflows the law, gives the hold command (both valves closed) and leaves the state untouched,
    so one bad sample can neither open a valve nor poison the integral.
    """
    if not (
        math.isfinite(dt_s)
        and math.isfinite(force_target_n)
        and math.isfinite(pressure_target_pa)
        and math.isfinite(pressure_target_rate_pa_per_s)
        and math.isfinite(length_m)
        and math.isfinite(pressure_pa)
        and math.isfinite(force_n)
    ):
        return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
    # c has the fields of the law's gains, of ValveTimingModel and of MuscleGeometry.
    c = constants[0]
    phi = max(force_per_pressure(length_m, c), MIN_FORCE_PER_PRESSURE_M2)
    integral, filtered_error = law_state[INTEGRAL], law_state[FILTERED_ERROR]
    if c.law_code == SLIDING_MODE_LAW:
        law = sliding_mode_update(
            c,
            law_state,
            dt_s,
            force_target_n,
            pressure_target_pa,
            pressure_target_rate_pa_per_s,
            phi,
            pressure_pa,
            force_n,
        )
    elif c.law_code == PID_LAW:
        law = pid_update(
            c,
            law_state,
            dt_s,
            force_target_n,
            pressure_target_pa,
            pressure_target_rate_pa_per_s,
            phi,
            pressure_pa,
            force_n,
        )
    else:
        law = paper_sliding_mode_update(
            c,
            law_state,
            dt_s,
            force_target_n,
            pressure_target_pa,
            pressure_target_rate_pa_per_s,
            phi,
            pressure_pa,
            force_n,
        )
    # Finite inputs can still overflow the law's arithmetic (a reading of 1e307 Pa gives inf - inf,
    # or inf times a zero dt): the same hold, and the state as it was. (A NaN filtered error means
    # "not yet set".)
    if not (
        math.isfinite(law.control_input)
        and math.isfinite(law_state[INTEGRAL])
        and not math.isinf(law_state[FILTERED_ERROR])
        and (math.isnan(filtered_error) or not math.isnan(law_state[FILTERED_ERROR]))
    ):
        law_state[INTEGRAL], law_state[FILTERED_ERROR] = integral, filtered_error
        return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
    inlet, exhaust = valve_duties(
        c.duty_map_code, c, law.control_input, pressure_pa, c.supply_pressure_pa
    )
    return ValveCommand(inlet, exhaust, law)


@kernel
def open_loop_command(constants, control_input: float, pressure_pa: float) -> ValveCommand:
    """Return the duties for a given average-model input u (eq 12) without any law.

    This is the identification drive. It goes through the same duty map and dead-time compensation
    as closed-loop control, so the response identified from it is the one the law acts on.
    Non-finite input: hold.
    """
    if not (math.isfinite(control_input) and math.isfinite(pressure_pa)):
        return ValveCommand(0.0, 0.0, HOLD_OUTPUT)
    c = constants[0]
    u = min(max(control_input, 0.0), 1.0)
    inlet, exhaust = valve_duties(c.duty_map_code, c, u, pressure_pa, c.supply_pressure_pa)
    return ValveCommand(inlet, exhaust, SlidingModeOutput(u, u, 0.0, 0.0, u != control_input))


def control_law_for(gains):
    """Return the force-control law these gains belong to (a type of LAW_CODES)."""
    if isinstance(gains, SlidingModeGains):
        return SlidingModeForceController(gains)
    if isinstance(gains, PidGains):
        return PidForceController(gains)
    if isinstance(gains, PaperSlidingModeGains):
        return PaperSlidingModeForceController(gains)
    raise TypeError(f"no control law takes {type(gains).__name__}")


class MuscleForceLoop:
    """Force control of one muscle whose output is valve duties.

    The law is chosen by the type of ``gains``.
    """

    def __init__(
        self,
        gains,
        geometry: MuscleGeometry,
        duty_map: str = "averaging",
        valves: ValveTimingModel = ValveTimingModel(),
    ):
        if duty_map not in DUTY_MAPS:
            raise ValueError(f"duty_map {duty_map!r} not in {tuple(DUTY_MAPS)}")
        self.law = control_law_for(gains)
        self.geometry = geometry
        self.valves = valves
        self.constants = force_loop_constants(gains, duty_map, valves, geometry)

    def update(
        self, dt_s: float, target: MuscleTarget, pressure_pa: float, force_n: float
    ) -> ValveCommand:
        """Return the duties for this control step (force_loop_update)."""
        return force_loop_update(
            self.constants,
            self.law.state,
            float(dt_s),
            float(target.force_n),
            float(target.pressure_pa),
            float(target.pressure_rate_pa_per_s),
            float(target.length_m),
            float(pressure_pa),
            float(force_n),
        )

    def open_loop(self, control_input: float, pressure_pa: float) -> ValveCommand:
        """Return the duties for a given average-model input u without any law.

        See open_loop_command.
        """
        return open_loop_command(self.constants, float(control_input), float(pressure_pa))
