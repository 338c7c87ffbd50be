"""On/off valves under PWM and the muscle pressure they drive (paper eq 4), integrated exactly.

Within a PWM period each valve is open, then closed; eq 4 is linear with a
constant input on each such segment, so the pressure has a closed form
(an exponential) per segment and the plant has no step-size error. Valve
opening and closing delays shift each commanded edge; a pulse shorter than
the net delay never opens the valve, as on the bench.

The state of any number of muscles is one structured record (pneumatics_state)
and the functions that advance it are kernels (pam_joint_control.core.kernels), so
that the plant node and the compiled batch loop run the same code; they read
their constants from a record too (pneumatics_constants). A record of any
layout that has these fields will do: the plant's holds its joint beside them.
MusclePneumatics is one muscle's object view.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pam_joint_control.core.kernels import kernel, record, records

INLET, EXHAUST = 0, 1
# valve_flags[muscle, valve, ...]: what was last commanded, what the valve physically is, pending
# transitions.
COMMANDED_OPEN, PHYSICALLY_OPEN, PENDING = 0, 1, 2
# The state's buffers are sized for the intervals it will be advanced over (buffer_sizes): a
# valve's pending transitions and an interval's segments; overflowing one is a bug and raises.


def buffer_sizes(
    interval_s: float, pwm_period_s: float, longest_delay_s: float
) -> tuple[int, int]:
    """Return (pending transitions per valve, segments per interval) for a state's buffers.

    For advancing over intervals up to ``interval_s`` [s] with PWM periods of ``pwm_period_s`` and
    valve delays up to ``longest_delay_s``.

    Each PWM period commands at most two edges per valve; before an interval is advanced its valves
    hold the edges of every period latched in it and of those whose delay reaches past its start.
    """
    periods = math.ceil((interval_s + longest_delay_s) / pwm_period_s) + 2
    queue = 2 * periods
    return queue, 2 * queue + 1


# segments[muscle, j, ...]: the fields of one PressureSegment, in its order.
START_S, END_S, START_PA, FINAL_PA, RATE_PER_S, INLET_OPEN, EXHAUST_OPEN = range(7)


# How the delay spread is shared out over the valves (inlet 1, exhaust 1, inlet 2, exhaust 2):
# evenly over +-spread, so that no two valves switch alike.
VALVE_SPREAD_PATTERN = (1.0, -1.0 / 3.0, 1.0 / 3.0, -1.0)


def pneumatics_constant_fields(
    supply_pa: float,
    fill_time_constant_s: float,
    vent_time_constant_s: float,
    open_delay_s: float,
    close_delay_s: float,
    delay_spread_s: float = 0.0,
) -> dict:
    """Return the constants the pneumatics kernels read.

    Supply [Pa], eq 4's time constants [s], valve delays [s]; each valve's delays differ from
    them by ``delay_spread_s`` [s] times its VALVE_SPREAD_PATTERN entry.
    """
    return {
        "supply_pa": float(supply_pa),
        "fill_time_constant_s": float(fill_time_constant_s),
        "vent_time_constant_s": float(vent_time_constant_s),
        "open_delay_s": float(open_delay_s),
        "close_delay_s": float(close_delay_s),
        "delay_spread_s": float(delay_spread_s),
    }


def pneumatics_state_fields(muscles: int, sizes: tuple[int, int]) -> list:
    """Return the state of ``muscles`` muscles as structured-dtype fields.

    The muscle index is first in each field; ``sizes``: buffer_sizes.

    pressure_pa: [muscles], gauge pressure [Pa].
    valve_flags: int64[muscles, 2, 3], per valve (INLET, EXHAUST): COMMANDED_OPEN,
        PHYSICALLY_OPEN, PENDING.
    pending: [muscles, 2, queue, 2]: future physical transitions as (time_s, opens 1/0),
        in time order, always alternating.
    segments: [muscles, segments, 7]: the last advanced interval's segments (START_S...).
    segment_count: int64[muscles].
    valve_switchings: int64[2 * muscles], per valve (muscle 1 inlet, muscle 1 exhaust, muscle 2
        inlet, ...; index 2 muscle + valve): every physical transition so far, opening or
        closing, counted where it happens (pop_transition). A duty of 1 held over PWM periods
        keeps the valve open throughout (latch_pwm_period commands no edge between them), so
        it counts one opening, not an edge pair per period; a pulse that the delays swallow
        (command_valve) never happens and is not counted.
    """
    queue, segments = sizes
    return [
        ("pressure_pa", np.float64, (muscles,)),
        ("valve_flags", np.int64, (muscles, 2, 3)),
        ("pending", np.float64, (muscles, 2, queue, 2)),
        ("segments", np.float64, (muscles, segments, 7)),
        ("segment_count", np.int64, (muscles,)),
        ("valve_switchings", np.int64, (2 * muscles,)),
    ]


class PressureSegment(NamedTuple):
    """Pressure over [start_s, end_s]: p(t) = final + (start - final) exp(-rate (t - start_s))."""

    start_s: float
    end_s: float
    start_pa: float
    final_pa: float
    rate_per_s: float
    inlet_open: bool
    exhaust_open: bool

    @classmethod
    def from_row(cls, row) -> "PressureSegment":
        """Return the segment a row of a state's ``segments`` holds (START_S ... EXHAUST_OPEN)."""
        return cls(
            *(float(v) for v in row[:INLET_OPEN]), bool(row[INLET_OPEN]), bool(row[EXHAUST_OPEN])
        )


@kernel
def segment_dynamics(
    inlet_open: bool,
    exhaust_open: bool,
    supply_pa: float,
    fill_time_constant_s: float,
    vent_time_constant_s: float,
):
    """Return (final pressure [Pa], rate [1/s]) of eq 4 for one valve state.

    Fill: dP/dt = (Ps - P)/tau_fill; vent: dP/dt = -P/tau_vent; hold: 0;
    both open (only reachable through delays): the two flows add.
    """
    fill_rate = 1.0 / fill_time_constant_s if inlet_open else 0.0
    vent_rate = 1.0 / vent_time_constant_s if exhaust_open else 0.0
    rate = fill_rate + vent_rate
    if rate == 0.0:
        return 0.0, 0.0
    return supply_pa * fill_rate / rate, rate


@kernel
def exponential_pressure(
    start_pa: float, final_pa: float, rate_per_s: float, elapsed_s: float
) -> float:
    """Eq 4's solution ``elapsed_s`` into a segment that started at ``start_pa`` [Pa]."""
    if rate_per_s == 0.0:
        return start_pa
    return final_pa + (start_pa - final_pa) * math.exp(-rate_per_s * elapsed_s)


@kernel
def command_valve(
    state, muscle: int, valve: int, time_s: float, want_open: bool, constants
) -> None:
    """Command an edge of a valve at ``time_s`` [s], delayed into a physical transition.

    A no-op if the command does not change. ``state``, ``constants``: one-element records
    (pneumatics_state_fields, pneumatics_constant_fields).
    """
    s, c = state[0], constants[0]
    flags = s.valve_flags[muscle, valve]
    if want_open == (flags[COMMANDED_OPEN] == 1):
        return
    flags[COMMANDED_OPEN] = 1 if want_open else 0
    delay = c.open_delay_s if want_open else c.close_delay_s
    physical_time = time_s + (delay + c.delay_spread_s * VALVE_SPREAD_PATTERN[2 * muscle + valve])
    queue = s.pending[muscle, valve]
    count = flags[PENDING]
    if count > 0 and queue[count - 1, 0] >= physical_time:
        # The edge overtakes the pending opposite one: a pulse (or gap)
        # shorter than the delay difference, which the valve never shows.
        flags[PENDING] = count - 1
        return
    if count == 0 and want_open == (flags[PHYSICALLY_OPEN] == 1):
        return
    if count == queue.shape[0]:
        raise RuntimeError(
            "pneumatics: valve transition queue full (state sized for shorter intervals)"
        )
    queue[count, 0] = physical_time
    queue[count, 1] = 1.0 if want_open else 0.0
    flags[PENDING] = count + 1


@kernel
def command_valve_now(
    state, muscle: int, valve: int, time_s: float, want_open: bool, constants
) -> None:
    """Command a valve open or closed at ``time_s`` for good, over the PWM period under way.

    The edges still pending that would take effect after this command's (the rest of the period
    latched) are dropped, so the valve reaches the commanded state after its own delay, not at
    the next period start. For a safe state at once (JointPlant.set_valves_now).
    """
    s, c = state[0], constants[0]
    flags = s.valve_flags[muscle, valve]
    delay = c.open_delay_s if want_open else c.close_delay_s
    physical_time = time_s + (delay + c.delay_spread_s * VALVE_SPREAD_PATTERN[2 * muscle + valve])
    queue = s.pending[muscle, valve]
    count = flags[PENDING]
    while count > 0 and queue[count - 1, 0] >= physical_time:
        count -= 1
    flags[PENDING] = count
    # What the valve ends in after the edges kept: command_valve adds the edge only if it differs.
    ends_open = queue[count - 1, 1] == 1.0 if count > 0 else flags[PHYSICALLY_OPEN] == 1
    flags[COMMANDED_OPEN] = 1 if ends_open else 0
    command_valve(state, muscle, valve, time_s, want_open, constants)


@kernel
def latch_pwm_period(
    state,
    muscle: int,
    constants,
    start_s: float,
    period_s: float,
    inlet_duty: float,
    exhaust_duty: float,
) -> None:
    """Command both valves of a muscle for one PWM period starting at ``start_s``.

    Duties are in [0, 1]. A duty of 1 opens at the period's start and commands no closing: held
    over several periods, the valve stays open through them (one opening, no edge pair per
    period); a duty of 0 commands it closed.
    """
    for valve in range(2):
        duty = inlet_duty if valve == INLET else exhaust_duty
        if duty <= 0.0:
            command_valve(state, muscle, valve, start_s, False, constants)
        else:
            command_valve(state, muscle, valve, start_s, True, constants)
            if duty < 1.0:
                command_valve(state, muscle, valve, start_s + duty * period_s, False, constants)


@kernel
def _append_segment(
    state, muscle: int, constants, start_s: float, end_s: float, start_pa: float
) -> float:
    """Add the segment [start_s, end_s] at the valves' present physical state.

    Return its end pressure.
    """
    s, c = state[0], constants[0]
    count = s.segment_count[muscle]
    if count == s.segments.shape[1]:
        raise RuntimeError(
            "pneumatics: too many valve transitions in one interval (state sized for shorter ones)"
        )
    inlet_open = s.valve_flags[muscle, INLET, PHYSICALLY_OPEN] == 1
    exhaust_open = s.valve_flags[muscle, EXHAUST, PHYSICALLY_OPEN] == 1
    final, rate = segment_dynamics(
        inlet_open, exhaust_open, c.supply_pa, c.fill_time_constant_s, c.vent_time_constant_s
    )
    segment = s.segments[muscle, count]
    segment[START_S], segment[END_S], segment[START_PA] = start_s, end_s, start_pa
    segment[FINAL_PA], segment[RATE_PER_S] = final, rate
    segment[INLET_OPEN] = 1.0 if inlet_open else 0.0
    segment[EXHAUST_OPEN] = 1.0 if exhaust_open else 0.0
    s.segment_count[muscle] = count + 1
    return exponential_pressure(start_pa, final, rate, end_s - start_s)


@kernel
def pop_transition(state, muscle: int, valve: int) -> None:
    """Make a valve's first pending transition physical, and count it (valve_switchings).

    The queue alternates from the physical state (command_valve), so every transition flips the
    valve; one that would not is not counted.
    """
    s = state[0]
    flags, queue = s.valve_flags[muscle, valve], s.pending[muscle, valve]
    opens = 1 if queue[0, 1] == 1.0 else 0
    if opens != flags[PHYSICALLY_OPEN]:
        s.valve_switchings[2 * muscle + valve] += 1
    flags[PHYSICALLY_OPEN] = opens
    count = flags[PENDING]
    for k in range(1, count):
        queue[k - 1, 0], queue[k - 1, 1] = queue[k, 0], queue[k, 1]
    flags[PENDING] = count - 1


@kernel
def advance_pressure(state, muscle: int, constants, start_s: float, end_s: float) -> None:
    """Integrate a muscle's pressure exactly from ``start_s`` to ``end_s`` [s].

    Split at every physical valve transition up to ``end_s`` (an inlet transition before an
    exhaust one at the same instant); the segments are left in the state's ``segments``.
    """
    s = state[0]
    flags, pending = s.valve_flags[muscle], s.pending[muscle]
    s.segment_count[muscle] = 0
    time_s, pressure = start_s, s.pressure_pa[muscle]
    while True:
        inlet_due = flags[INLET, PENDING] > 0 and pending[INLET, 0, 0] <= end_s
        exhaust_due = flags[EXHAUST, PENDING] > 0 and pending[EXHAUST, 0, 0] <= end_s
        if not (inlet_due or exhaust_due):
            break
        valve = (
            INLET
            if inlet_due and (not exhaust_due or pending[INLET, 0, 0] <= pending[EXHAUST, 0, 0])
            else EXHAUST
        )
        event_time = pending[valve, 0, 0]
        if event_time > time_s:
            pressure = _append_segment(state, muscle, constants, time_s, event_time, pressure)
            time_s = event_time
        pop_transition(state, muscle, valve)
    if end_s > time_s:
        pressure = _append_segment(state, muscle, constants, time_s, end_s, pressure)
    elif s.segment_count[muscle] == 0:
        _append_segment(
            state, muscle, constants, start_s, end_s, pressure
        )  # an empty interval: pressure kept
    s.pressure_pa[muscle] = pressure


@kernel
def pressure_at(state, muscle: int, time_s: float) -> float:
    """Return a muscle's pressure at a time inside its last advanced interval [Pa]."""
    s = state[0]
    for j in range(s.segment_count[muscle]):
        segment = s.segments[muscle, j]
        if time_s <= segment[END_S]:
            return exponential_pressure(
                segment[START_PA],
                segment[FINAL_PA],
                segment[RATE_PER_S],
                time_s - segment[START_S],
            )
    return s.pressure_pa[muscle]


@kernel
def open_fractions(state, muscle: int):
    """Return the fraction of the last interval each valve of a muscle was physically open.

    Also the fraction both were open at once.
    """
    count = state[0].segment_count[muscle]
    segments = state[0].segments[muscle]
    total = segments[count - 1, END_S] - segments[0, START_S] if count > 0 else 0.0
    if total <= 0.0:
        return 0.0, 0.0, 0.0
    inlet = exhaust = both = 0.0
    for j in range(count):
        duration = segments[j, END_S] - segments[j, START_S]
        if segments[j, INLET_OPEN] == 1.0:
            inlet += duration
        if segments[j, EXHAUST_OPEN] == 1.0:
            exhaust += duration
        if segments[j, INLET_OPEN] == 1.0 and segments[j, EXHAUST_OPEN] == 1.0:
            both += duration
    return inlet / total, exhaust / total, both / total


class MusclePneumatics:
    """A muscle's inlet and exhaust valves and its gauge pressure [Pa].

    One muscle of a pneumatics record, its own or (``view``) a plant's.
    """

    def __init__(
        self,
        supply_pa: float,
        fill_time_constant_s: float,
        vent_time_constant_s: float,
        open_delay_s: float,
        close_delay_s: float,
        initial_pressure_pa: float = 0.0,
        longest_interval_s: float = 0.01,
        pwm_period_s: float = 1e-3,
    ):
        """Create one muscle's own pneumatics record.

        ``longest_interval_s``, ``pwm_period_s``: the longest interval it will be advanced over and
        the shortest PWM period it will be driven with (they size its buffers).
        """
        self.constants = record(
            pneumatics_constant_fields(
                supply_pa, fill_time_constant_s, vent_time_constant_s, open_delay_s, close_delay_s
            )
        )
        sizes = buffer_sizes(longest_interval_s, pwm_period_s, max(open_delay_s, close_delay_s))
        self.state = records(np.zeros(1, np.dtype(pneumatics_state_fields(1, sizes))))
        self.state["pressure_pa"][0, 0] = initial_pressure_pa
        self.index = 0

    @classmethod
    def view(cls, state: np.ndarray, constants: np.ndarray, index: int) -> "MusclePneumatics":
        muscle = cls.__new__(cls)
        muscle.state, muscle.constants, muscle.index = state, constants, index
        return muscle

    @property
    def pressure_pa(self) -> float:
        return float(self.state["pressure_pa"][0, self.index])

    def command_valve(self, valve: int, time_s: float, want_open: bool) -> None:
        """One commanded edge of a valve (INLET or EXHAUST) at ``time_s`` [s]."""
        command_valve(
            self.state, self.index, valve, float(time_s), bool(want_open), self.constants
        )

    @property
    def valve_switchings(self) -> tuple:
        """Return (inlet, exhaust): each valve's physical transitions so far, either way."""
        counts = self.state["valve_switchings"][0]
        return int(counts[2 * self.index + INLET]), int(counts[2 * self.index + EXHAUST])

    def pending_transitions(self, valve: int) -> list:
        """Return the valve's future physical transitions as (time_s, opens)."""
        count = self.state["valve_flags"][0, self.index, valve, PENDING]
        return [
            (float(t), bool(opens))
            for t, opens in self.state["pending"][0, self.index, valve, :count]
        ]

    def latch_pwm_period(
        self, start_s: float, period_s: float, inlet_duty: float, exhaust_duty: float
    ) -> None:
        """Command both valves for one PWM period starting at ``start_s`` (duties in [0, 1])."""
        latch_pwm_period(
            self.state,
            self.index,
            self.constants,
            float(start_s),
            float(period_s),
            float(inlet_duty),
            float(exhaust_duty),
        )

    def advance(self, start_s: float, end_s: float) -> None:
        """Integrate the pressure exactly from ``start_s`` to ``end_s``.

        Its segments are left in ``segments``.
        """
        advance_pressure(self.state, self.index, self.constants, float(start_s), float(end_s))

    @property
    def segments(self) -> list:
        """The last advanced interval's PressureSegments."""
        rows = self.state["segments"][0, self.index, : self.state["segment_count"][0, self.index]]
        return [PressureSegment.from_row(row) for row in rows]

    def pressure_at(self, time_s: float) -> float:
        """Pressure at a time inside the last advanced interval [Pa]."""
        return pressure_at(self.state, self.index, float(time_s))

    def open_fractions(self):
        """Fraction of the last interval each valve was physically open, and both at once."""
        return open_fractions(self.state, self.index)
