"""On/off valves under PWM and the muscle pressure they drive (paper eq 4), integrated exactly.

Within a PWM period each valve is open, then closed; eq 4 is linear with a
constant input on each such segment, so the pressure has a closed form
(an exponential) per segment and the plant has no step-size error. Valve
opening and closing delays shift each commanded edge; a pulse shorter than
the net delay never opens the valve, as on the bench.
"""
from __future__ import annotations

import math


class DelayedValve:
    """One solenoid valve: commanded edges, delayed into physical transitions.

    Times are in seconds. ``queue`` holds future physical transitions as
    (time_s, open) in time order, always alternating.
    """

    def __init__(self, open_delay_s: float, close_delay_s: float):
        self.open_delay_s = open_delay_s
        self.close_delay_s = close_delay_s
        self.commanded_open = False
        self.physically_open = False
        self.queue: list = []

    def command(self, time_s: float, want_open: bool) -> None:
        """Commanded edge at ``time_s``; no-op if the command does not change."""
        if want_open == self.commanded_open:
            return
        self.commanded_open = want_open
        physical_time = time_s + (self.open_delay_s if want_open else self.close_delay_s)
        if self.queue and self.queue[-1][0] >= physical_time:
            # The edge overtakes the pending opposite one: a pulse (or gap)
            # shorter than the delay difference, which the valve never shows.
            self.queue.pop()
            return
        if not self.queue and want_open == self.physically_open:
            return
        self.queue.append((physical_time, want_open))

    def pop_transitions_until(self, time_s: float) -> list:
        """Remove and return the physical transitions at or before ``time_s``."""
        count = 0
        while count < len(self.queue) and self.queue[count][0] <= time_s:
            count += 1
        due, self.queue = self.queue[:count], self.queue[count:]
        return due


class PressureSegment:
    """Pressure over [start_s, end_s]: p(t) = final + (start - final) exp(-rate (t - start_s)).

    A plain slotted class: a few are made every control step, and a frozen dataclass costs several
    times more to build.
    """

    __slots__ = ("start_s", "end_s", "start_pa", "final_pa", "rate_per_s", "inlet_open", "exhaust_open")

    def __init__(self, start_s: float, end_s: float, start_pa: float, final_pa: float, rate_per_s: float,
                 inlet_open: bool, exhaust_open: bool):
        self.start_s, self.end_s, self.start_pa, self.final_pa = start_s, end_s, start_pa, final_pa
        self.rate_per_s, self.inlet_open, self.exhaust_open = rate_per_s, inlet_open, exhaust_open

    def pressure_at(self, time_s: float) -> float:
        if self.rate_per_s == 0.0:
            return self.start_pa
        return self.final_pa + (self.start_pa - self.final_pa) * math.exp(-self.rate_per_s * (time_s - self.start_s))


def segment_dynamics(inlet_open: bool, exhaust_open: bool, supply_pa: float,
                     fill_time_constant_s: float, vent_time_constant_s: float):
    """(final pressure [Pa], rate [1/s]) of eq 4 for one valve state.

    Fill: dP/dt = (Ps - P)/tau_fill; vent: dP/dt = -P/tau_vent; hold: 0;
    both open (only reachable through delays): the two flows add.
    """
    fill_rate = 1.0 / fill_time_constant_s if inlet_open else 0.0
    vent_rate = 1.0 / vent_time_constant_s if exhaust_open else 0.0
    rate = fill_rate + vent_rate
    if rate == 0.0:
        return 0.0, 0.0
    return supply_pa * fill_rate / rate, rate


class MusclePneumatics:
    """A muscle's inlet and exhaust valves and its gauge pressure [Pa]."""

    def __init__(self, supply_pa: float, fill_time_constant_s: float, vent_time_constant_s: float,
                 open_delay_s: float, close_delay_s: float, initial_pressure_pa: float = 0.0):
        self.supply_pa = supply_pa
        self.fill_time_constant_s = fill_time_constant_s
        self.vent_time_constant_s = vent_time_constant_s
        self.inlet = DelayedValve(open_delay_s, close_delay_s)
        self.exhaust = DelayedValve(open_delay_s, close_delay_s)
        self.pressure_pa = initial_pressure_pa
        self.segments: list = []
        # (final pressure, rate) of eq 4 for each (inlet open, exhaust open): the constants of a segment.
        self._dynamics = {(i, e): segment_dynamics(i, e, supply_pa, fill_time_constant_s, vent_time_constant_s)
                          for i in (False, True) for e in (False, True)}

    def latch_pwm_period(self, start_s: float, period_s: float, inlet_duty: float, exhaust_duty: float) -> None:
        """Command both valves for one PWM period starting at ``start_s`` (duties in [0, 1])."""
        for valve, duty in ((self.inlet, inlet_duty), (self.exhaust, exhaust_duty)):
            if duty <= 0.0:
                valve.command(start_s, False)
            else:
                valve.command(start_s, True)
                if duty < 1.0:
                    valve.command(start_s + duty * period_s, False)

    def advance(self, start_s: float, end_s: float) -> list:
        """Integrate the pressure exactly from ``start_s`` to ``end_s``; return the segments."""
        inlet, exhaust, dynamics = self.inlet, self.exhaust, self._dynamics
        events = [(t, 0, state) for t, state in inlet.pop_transitions_until(end_s)] if inlet.queue else []
        if exhaust.queue:
            events += [(t, 1, state) for t, state in exhaust.pop_transitions_until(end_s)]
            events.sort()
        events.append((end_s, -1, None))
        segments = []
        time_s, pressure = start_s, self.pressure_pa
        for event_time, which, state in events:
            if event_time > time_s:
                inlet_open, exhaust_open = inlet.physically_open, exhaust.physically_open
                final, rate = dynamics[inlet_open, exhaust_open]
                segment = PressureSegment(time_s, event_time, pressure, final, rate, inlet_open, exhaust_open)
                segments.append(segment)
                pressure = segment.pressure_at(event_time)
                time_s = event_time
            if which == 0:
                inlet.physically_open = state
            elif which == 1:
                exhaust.physically_open = state
        if not segments:
            final, rate = dynamics[inlet.physically_open, exhaust.physically_open]
            segments.append(PressureSegment(start_s, end_s, pressure, final, rate,
                                            inlet.physically_open, exhaust.physically_open))
        self.pressure_pa = pressure
        self.segments = segments
        return segments

    def pressure_at(self, time_s: float) -> float:
        """Pressure at a time inside the last advanced interval [Pa]."""
        for segment in self.segments:
            if time_s <= segment.end_s:
                return segment.pressure_at(time_s)
        return self.pressure_pa

    def open_fractions(self):
        """Fraction of the last interval each valve was physically open, and both at once."""
        total = self.segments[-1].end_s - self.segments[0].start_s if self.segments else 0.0
        if total <= 0.0:
            return 0.0, 0.0, 0.0
        inlet = sum(s.end_s - s.start_s for s in self.segments if s.inlet_open) / total
        exhaust = sum(s.end_s - s.start_s for s in self.segments if s.exhaust_open) / total
        both = sum(s.end_s - s.start_s for s in self.segments if s.inlet_open and s.exhaust_open) / total
        return inlet, exhaust, both
