"""Sliding-mode force controller of one muscle (paper eq 14-19), SI units.

The paper's surface s = (Pd - P) + integral (Fd - F) dt adds Pa to N s. We
weight the integral so that s is a pressure [Pa]:

    s = (Pd - P) + integral (Fd - F) / (phi(L) T_i) dt                (eq 14')

phi(L) [N/Pa] turns the force error into a pressure error and T_i [s] is the
integral time: a constant pressure-equivalent force error e closes as e/T_i.
Differentiating with the average model (eq 12) and solving ds/dt = 0:

    u_eq = (tau/Ps) [dPd/dt + P/tau + (Fd - F)/(phi(L) T_i)]          (eq 17')

which keeps the dPd/dt term the paper drops (docs/design.md 2.2). The robust term
is u = u_eq + lambda tanh(Y s) (eq 19): lambda is in duty units, Y in 1/Pa
(1/Y is the boundary-layer width). Then ds/dt = -(Ps/tau) lambda tanh(Y s) on
the model. Table I's Y = 0.01 read per kPa is 1e-5 per Pa.

Every term is a ratio of like quantities, so the duty does not depend on the
pressure unit: with gains and signals written in kPa (phi in N/kPa, Y per kPa)
the law gives the same duty as in Pa (tested). The paper's unweighted
surface would not pass that test.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pam_joint_control.core.kernels import kernel

# A force law's state is a float64[2] array, so that the compiled loop and the nodes share it: the
# integral [Pa] (both laws), and the PID's filtered error [Pa] (nan until its first sample).
INTEGRAL, FILTERED_ERROR = 0, 1


def new_law_state() -> np.ndarray:
    return np.array([0.0, math.nan])


class SlidingModeGains(NamedTuple):
    """Parameters of eq 14'-19 in SI units.

    Attributes:
        supply_pressure_pa: Ps [Pa].
        time_constant_s: tau of the controller's average model [s].
        switching_gain: lambda [duty, 0..1].
        smoothing_factor_per_pa: Y [1/Pa].
        integral_time_s: T_i [s]; larger means a weaker force-error integral.
        max_step_s: longest dt integrated in one step [s] (guards pauses).
        rate_feedforward: keep tau dPd/dt in u_eq (eq 17'); False drops it as eq 17 does (a
            baseline that shows what the term is worth).
    """

    supply_pressure_pa: float = 400e3
    time_constant_s: float = 0.1
    switching_gain: float = 0.1
    smoothing_factor_per_pa: float = 1e-4
    integral_time_s: float = 0.05
    max_step_s: float = 0.01
    rate_feedforward: bool = True


class SlidingModeOutput(NamedTuple):
    """One step of the law: u in [0, 1], its parts and the surface s [Pa]."""

    control_input: float
    equivalent_input: float
    switching_input: float
    surface_pa: float
    saturated: bool


@kernel
def sliding_mode_update(
    gains: SlidingModeGains,
    state,
    dt_s: float,
    force_target_n: float,
    pressure_target_pa: float,
    pressure_target_rate_pa_per_s: float,
    force_per_pressure_m2: float,
    pressure_pa: float,
    force_n: float,
) -> SlidingModeOutput:
    """Eq 14'-19: advance the integral by dt and return the control input u.

    The integral is ``state[INTEGRAL]``, advanced in place.

    Args:
        dt_s: time since the previous step [s] (clamped to [0, max_step_s]).
        force_target_n: Fd [N]; pressure_target_pa: Pd [Pa];
        pressure_target_rate_pa_per_s: dPd/dt [Pa/s];
        force_per_pressure_m2: phi(L) at the muscle's length, eq 18 [N/Pa],
            floored by the caller away from zero;
        pressure_pa: measured P [Pa]; force_n: measured F [N].
    """
    g = gains
    dt = min(max(dt_s, 0.0), g.max_step_s)
    force_error_as_pressure = (force_target_n - force_n) / (
        force_per_pressure_m2 * g.integral_time_s
    )

    surface = (pressure_target_pa - pressure_pa) + state[INTEGRAL]
    rate = pressure_target_rate_pa_per_s if g.rate_feedforward else 0.0
    equivalent = (g.time_constant_s / g.supply_pressure_pa) * (
        rate + pressure_pa / g.time_constant_s + force_error_as_pressure
    )
    switching = g.switching_gain * math.tanh(g.smoothing_factor_per_pa * surface)
    raw = equivalent + switching
    control = 0.0 if raw < 0.0 else (1.0 if raw > 1.0 else raw)
    saturated = control != raw
    # Conditional integration (anti-windup): do not integrate further into saturation.
    if not (saturated and (raw - control) * force_error_as_pressure > 0.0):
        limit = g.supply_pressure_pa
        state[INTEGRAL] = min(max(state[INTEGRAL] + force_error_as_pressure * dt, -limit), limit)
    return SlidingModeOutput(control, equivalent, switching, surface, saturated)


class ForceLaw:
    """What a force law holds: its gains and its state (new_law_state); its step, ``update``.

    A law is its kernel (``kernel``: gains, state and the arguments of sliding_mode_update ->
    SlidingModeOutput). The state's integral is readable and settable (a rebuilt law keeps it:
    bumpless).
    """

    kernel = None

    def __init__(self, gains):
        self.gains = gains
        self.state = new_law_state()

    @property
    def integral_pa(self) -> float:
        return float(self.state[INTEGRAL])

    @integral_pa.setter
    def integral_pa(self, value: float) -> None:
        self.state[INTEGRAL] = value

    def update(
        self,
        dt_s: float,
        force_target_n: float,
        pressure_target_pa: float,
        pressure_target_rate_pa_per_s: float,
        force_per_pressure_m2: float,
        pressure_pa: float,
        force_n: float,
    ) -> SlidingModeOutput:
        """Advance the law's state by dt and return the control input u.

        Arguments and units: see sliding_mode_update.
        """
        return self.kernel(
            self.gains,
            self.state,
            float(dt_s),
            float(force_target_n),
            float(pressure_target_pa),
            float(pressure_target_rate_pa_per_s),
            float(force_per_pressure_m2),
            float(pressure_pa),
            float(force_n),
        )


class SlidingModeForceController(ForceLaw):
    """Eq 14'-19 for one muscle; holds the integral of the weighted force error."""

    kernel = staticmethod(sliding_mode_update)
