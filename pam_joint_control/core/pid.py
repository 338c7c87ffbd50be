"""PID force controller of one muscle: the baseline of the paper's references [13]-[15].

The error is the force error expressed as a pressure, e = (Fd - F)/phi(L) [Pa],
so the gains are in duty per pascal like the sliding-mode law's. The output
adds the static feed-forward of the average model (eq 12 at rest: P = u Ps,
so u_ff = Pd/Ps) to the PID term:

    u = Pd/Ps + Kp [e + (1/T_i) integral e dt + T_d de_f/dt]

with the derivative taken on a first-order filtered error (time constant
T_d/N, N = 10) and the integral frozen while the output is saturated in the
direction the error pushes (conditional integration). The feed-forward makes
the baseline stronger than a bare PID. With ``model_feedforward`` it is the
sliding-mode law's model terms instead, u_ff = (tau dPd/dt + P)/Ps (eq 17'
without its force integral), so that the two laws compare with the same
feed-forward and differ only in their feedback.
It returns the same output record as the sliding-mode law (equivalent_input
holds the feed-forward, switching_input the PID term, surface_pa the error).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pam_joint_control.core.kernels import kernel
from pam_joint_control.core.sliding_mode import (
    FILTERED_ERROR,
    INTEGRAL,
    ForceLaw,
    SlidingModeOutput,
)

DERIVATIVE_FILTER_RATIO = 10.0


class PidGains(NamedTuple):
    """Gains of the PID force controller.

    Attributes:
        supply_pressure_pa: Ps [Pa].
        proportional_gain_per_pa: Kp [duty/Pa].
        integral_time_s: T_i [s] (0: no integral).
        derivative_time_s: T_d [s] (0: no derivative).
        max_step_s: longest dt integrated in one step [s].
        model_feedforward: feed forward (tau dPd/dt + P)/Ps instead of Pd/Ps.
        time_constant_s: the average model's tau [s] (eq 12), for that feed-forward.
    """

    supply_pressure_pa: float = 400e3
    proportional_gain_per_pa: float = 1e-5
    integral_time_s: float = 0.05
    derivative_time_s: float = 0.0
    max_step_s: float = 0.01
    model_feedforward: bool = False
    time_constant_s: float = 0.1


@kernel
def pid_update(
    gains: PidGains,
    state,
    dt_s: float,
    force_target_n: float,
    pressure_target_pa: float,
    pressure_target_rate_pa_per_s: float,
    force_per_pressure_m2: float,
    pressure_pa: float,
    force_n: float,
) -> SlidingModeOutput:
    """Compute u from the force error.

    ``state`` (sliding_mode.new_law_state) holds integral e/T_i dt [Pa] and the filtered error
    [Pa], updated in place. Same arguments as sliding_mode_update; the rate is used only by the
    model feed-forward.
    """
    g = gains
    dt = min(max(dt_s, 0.0), g.max_step_s)
    error = (force_target_n - force_n) / force_per_pressure_m2
    derivative = 0.0
    if g.derivative_time_s > 0.0:
        if math.isnan(state[FILTERED_ERROR]):
            state[FILTERED_ERROR] = error
        filter_time_s = g.derivative_time_s / DERIVATIVE_FILTER_RATIO
        previous = state[FILTERED_ERROR]
        state[FILTERED_ERROR] += (error - previous) * (
            dt / (filter_time_s + dt) if dt > 0.0 else 0.0
        )
        derivative = (state[FILTERED_ERROR] - previous) / dt if dt > 0.0 else 0.0
    if g.model_feedforward:
        feedforward = (
            g.time_constant_s * pressure_target_rate_pa_per_s + pressure_pa
        ) / g.supply_pressure_pa
    else:
        feedforward = pressure_target_pa / g.supply_pressure_pa
    if g.integral_time_s <= 0.0:
        state[INTEGRAL] = 0.0  # "no integral" also drops what a previous T_i accumulated
    feedback = g.proportional_gain_per_pa * (
        error + state[INTEGRAL] + g.derivative_time_s * derivative
    )
    raw = feedforward + feedback
    control = 0.0 if raw < 0.0 else (1.0 if raw > 1.0 else raw)
    saturated = control != raw
    if g.integral_time_s > 0.0 and not (saturated and (raw - control) * error > 0.0):
        limit = g.supply_pressure_pa
        state[INTEGRAL] = min(max(state[INTEGRAL] + error * dt / g.integral_time_s, -limit), limit)
    return SlidingModeOutput(control, feedforward, feedback, error, saturated)


class PidForceController(ForceLaw):
    """PID law: u from the force error.

    Holds integral e/T_i dt [Pa] (continuous when T_i changes live) and the filtered error [Pa].
    """

    kernel = staticmethod(pid_update)
