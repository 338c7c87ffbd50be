"""The exact pneumatics against a general ODE solver on the same PWM-switched system.

Benchmark-only (needs scipy): a muscle's valves follow a seeded random duty
sequence, one duty pair per PWM period with the valve delays; pneumatics.py
gives the pressure in closed form per segment, ``scipy.integrate.solve_ivp``
(DOP853, tight tolerances) integrates eq 4 across the same physical valve
transitions, restarting at each one so that it never steps over a switch.
Both are sampled at every control step; the figure is the speed ratio at the
largest relative difference between them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pam_joint_control.core.kernels import kernel
from pam_joint_sim.pneumatics import (
    MusclePneumatics,
    PressureSegment,
    advance_pressure,
    latch_pwm_period,
    segment_dynamics,
)


@dataclass(frozen=True)
class PneumaticsComparison:
    steps: int
    exact_wall_s: float
    solve_ivp_wall_s: float
    max_relative_difference: float

    @property
    def speedup(self) -> float:
        return self.solve_ivp_wall_s / self.exact_wall_s


def random_duties(periods: int, seed: int = 3):
    """Return alternating fill and vent pulses of random duty, never both valves.

    That is what a controller sends.
    """
    rng = np.random.default_rng(seed)
    duties = []
    for k in range(periods):
        duty = float(rng.uniform(0.0, 0.6))
        duties.append((duty, 0.0) if rng.uniform() < 0.55 else (0.0, duty))
    return duties


@kernel
def drive_pwm_schedule(
    state,
    constants,
    duties,
    step_ns: int,
    pwm_ns: int,
    pwm_period_s: float,
    pressures,
    segments,
    segment_counts,
) -> None:
    """Drive muscle 0 of a pneumatics record with a duty schedule, as the plant latches it.

    duties[j] = (inlet, exhaust) in PWM period j (the last one held), for len(segment_counts)
    control steps; record the pressure after each step (pressures[k + 1]) and its segments
    (segments[k, :segment_counts[k]]).
    """
    next_pwm_ns, period = 0, 0
    for k in range(segment_counts.shape[0]):
        end_ns = (k + 1) * step_ns
        while next_pwm_ns < end_ns:
            j = min(period, duties.shape[0] - 1)
            latch_pwm_period(
                state, 0, constants, next_pwm_ns * 1e-9, pwm_period_s, duties[j, 0], duties[j, 1]
            )
            next_pwm_ns += pwm_ns
            period += 1
        advance_pressure(state, 0, constants, k * step_ns * 1e-9, end_ns * 1e-9)
        count = state[0].segment_count[0]
        segments[k, :count] = state[0].segments[0, :count]
        segment_counts[k] = count
        pressures[k + 1] = state[0].pressure_pa[0]


def compare_with_solve_ivp(
    duration_s: float = 1.0,
    supply_pa: float = 400e3,
    fill_time_constant_s: float = 0.1,
    vent_time_constant_s: float = 0.1,
    open_delay_s: float = 0.45e-3,
    close_delay_s: float = 0.2e-3,
    pwm_period_s: float = 2.5e-3,
    control_period_s: float = 1e-3,
    rtol: float = 1e-10,
) -> PneumaticsComparison:
    from scipy.integrate import solve_ivp

    periods = int(round(duration_s / pwm_period_s))
    duties = random_duties(periods)
    steps = int(round(duration_s / control_period_s))
    step_ns, pwm_ns = int(round(control_period_s * 1e9)), int(round(pwm_period_s * 1e9))

    def exact_run(run_steps: int):
        muscle = MusclePneumatics(
            supply_pa,
            fill_time_constant_s,
            vent_time_constant_s,
            open_delay_s,
            close_delay_s,
            longest_interval_s=control_period_s,
            pwm_period_s=pwm_period_s,
        )
        segments = np.zeros((run_steps,) + muscle.state["segments"].shape[2:])
        pressures = np.zeros(run_steps + 1)
        segment_counts = np.zeros(run_steps, np.int64)
        started = time.perf_counter()
        drive_pwm_schedule(
            muscle.state,
            muscle.constants,
            np.array(duties),
            step_ns,
            pwm_ns,
            pwm_period_s,
            pressures,
            segments,
            segment_counts,
        )
        return pressures, segments, segment_counts, time.perf_counter() - started

    exact_run(2)  # loads the compiled kernels, which the timed run should not pay for
    exact, segment_rows, segment_counts, exact_wall_s = exact_run(steps)
    # The valve states over time, to give the solver the same switches.
    segments = [
        PressureSegment.from_row(row)
        for k in range(steps)
        for row in segment_rows[k, : segment_counts[k]]
    ]

    def rate(_t, pressure, final, rate_per_s):
        return [rate_per_s * (final - pressure[0])]

    # pneumatics.advance splits segments at every control step, so each step ends a segment.
    reference = np.zeros(steps + 1)
    started = time.perf_counter()
    pressure = 0.0
    for segment in segments:
        final, rate_per_s = segment_dynamics(
            segment.inlet_open,
            segment.exhaust_open,
            supply_pa,
            fill_time_constant_s,
            vent_time_constant_s,
        )
        if rate_per_s != 0.0:
            solution = solve_ivp(
                rate,
                (segment.start_s, segment.end_s),
                [pressure],
                method="DOP853",
                rtol=rtol,
                atol=1e-9,
                args=(final, rate_per_s),
            )
            pressure = float(solution.y[0, -1])
        step = segment.end_s / control_period_s
        if abs(step - round(step)) < 1e-6:
            reference[int(round(step))] = pressure
    solve_ivp_wall_s = time.perf_counter() - started
    scale = np.maximum(np.abs(reference[1:]), 1.0)
    difference = float(np.max(np.abs(exact[1:] - reference[1:]) / scale))
    return PneumaticsComparison(steps, exact_wall_s, solve_ivp_wall_s, difference)
