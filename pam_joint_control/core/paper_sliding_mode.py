"""The paper's sliding-mode force law exactly as printed (eq 14, 17-19): a baseline, not ours.

    s = (Pd - P) + integral (Fd - F) dt                                   (eq 14)
    u_eq = (tau/Ps) [(1/tau - phi(L)) P + Fd]                             (eq 17)
    u = u_eq + lambda tanh(Y s)                                           (eq 19)

Eq 14 adds a pressure to a force times a time, and eq 17 a pressure rate to a force, so the law
gives a different duty for each unit the pressures are written in (docs/design.md 2.1). Table I
does not say which; ``pressure_unit_pa`` is that unit (1e3 for kPa, 1 for Pa), and Table I's
Y = 0.01 is per that unit. The force terms are in newtons whatever the unit, phi(L) P is the
model's force (eq 1) at the measured pressure, and dPd/dt is left out, as in eq 17. This is the
law the project's eq 14'-17' (sliding_mode.py) replaces; it is kept to measure what the
replacement is worth.

The paper gives the integral no bound. Left unbounded, a force error the valves cannot close
(a saturated muscle) would wind it up without end, so it is held within +-Ps in the chosen unit,
the most the surface's pressure part can span; that is the only addition.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.core.kernels import kernel
from pam_joint_control.core.sliding_mode import INTEGRAL, ForceLaw, SlidingModeOutput

KILOPASCAL_PA = 1e3


class PaperSlidingModeGains(NamedTuple):
    """Parameters of eq 14-19 as printed.

    Attributes:
        supply_pressure_pa: Ps [Pa].
        time_constant_s: tau [s] (Table I: 0.1).
        switching_gain: lambda [duty] (Table I: 0.1).
        paper_smoothing_factor: Y per ``paper_pressure_unit_pa`` (Table I: 0.01).
        paper_pressure_unit_pa: the unit the pressures are written in [Pa] (1e3: kPa, 1: Pa).
        max_step_s: longest dt integrated in one step [s].
    """

    supply_pressure_pa: float = 400e3
    time_constant_s: float = 0.1
    switching_gain: float = 0.1
    paper_smoothing_factor: float = 0.01
    paper_pressure_unit_pa: float = KILOPASCAL_PA
    max_step_s: float = 0.01


@kernel
def paper_sliding_mode_update(
    gains: PaperSlidingModeGains,
    state,
    dt_s: float,
    force_target_n: float,
    pressure_target_pa: float,
    pressure_target_rate_pa_per_s: float,
    force_per_pressure_m2: float,
    pressure_pa: float,
    force_n: float,
) -> SlidingModeOutput:
    """Eq 14, 17-19 as printed: advance the integral of Fd - F [N s] and return u.

    Same arguments as sliding_mode.sliding_mode_update; the rate is unused (eq 17 has none).
    ``state[INTEGRAL]`` holds integral (Fd - F) dt [N s]. surface_pa in the output is s in the
    law's own mixed unit.
    """
    g = gains
    unit = g.paper_pressure_unit_pa
    dt = min(max(dt_s, 0.0), g.max_step_s)
    pressure, target, supply = pressure_pa / unit, pressure_target_pa / unit, (
        g.supply_pressure_pa / unit
    )
    model_force = force_per_pressure_m2 * pressure_pa  # eq 1, N in every unit
    surface = (target - pressure) + state[INTEGRAL]
    equivalent = (g.time_constant_s / supply) * (
        pressure / g.time_constant_s - model_force + force_target_n
    )
    switching = g.switching_gain * math.tanh(g.paper_smoothing_factor * surface)
    raw = equivalent + switching
    control = 0.0 if raw < 0.0 else (1.0 if raw > 1.0 else raw)
    state[INTEGRAL] = min(
        max(state[INTEGRAL] + (force_target_n - force_n) * dt, -supply), supply
    )
    return SlidingModeOutput(control, equivalent, switching, surface, control != raw)


class PaperSlidingModeForceController(ForceLaw):
    """Eq 14-19 as printed for one muscle; holds integral (Fd - F) dt [N s]."""

    kernel = staticmethod(paper_sliding_mode_update)
