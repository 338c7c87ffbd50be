"""Reference signals with analytic time derivatives.

Every reference has ``value(t)`` and ``rate(t)`` (t in seconds); the rate
feeds the dPd/dt term of the sliding-mode law, so it is exact, not a finite
difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def quintic_blend(x: float):
    """(w, dw/dx) of the C2 blend w = 10x^3 - 15x^4 + 6x^5, x clamped to [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x * x * (1.0 - x) * (1.0 - x)


@dataclass(frozen=True)
class Constant:
    level: float

    def value(self, t_s: float) -> float:
        return self.level

    def rate(self, t_s: float) -> float:
        return 0.0


@dataclass(frozen=True)
class Sine:
    """offset + amplitude sin(2 pi f t + phase)."""

    offset: float
    amplitude: float
    frequency_hz: float
    phase_rad: float = 0.0

    def value(self, t_s: float) -> float:
        return self.offset + self.amplitude * math.sin(
            2.0 * math.pi * self.frequency_hz * t_s + self.phase_rad
        )

    def rate(self, t_s: float) -> float:
        omega = 2.0 * math.pi * self.frequency_hz
        return self.amplitude * omega * math.cos(omega * t_s + self.phase_rad)


@dataclass(frozen=True)
class SmoothStep:
    """From ``initial`` to ``final`` over [start_s, start_s + duration_s], quintic (C2) blend."""

    initial: float
    final: float
    start_s: float
    duration_s: float

    def _phase(self, t_s: float) -> float:
        if self.duration_s <= 0.0:
            return 0.0 if t_s < self.start_s else 1.0
        return min(max((t_s - self.start_s) / self.duration_s, 0.0), 1.0)

    def value(self, t_s: float) -> float:
        return self.initial + (self.final - self.initial) * quintic_blend(self._phase(t_s))[0]

    def rate(self, t_s: float) -> float:
        if self.duration_s <= 0.0:
            return 0.0
        return (self.final - self.initial) * quintic_blend(self._phase(t_s))[1] / self.duration_s


@dataclass(frozen=True)
class Chirp:
    """offset + amplitude sin(phase(t)), frequency linear from f0 to f1 over duration_s.

    After duration_s the frequency stays f1.
    """

    offset: float
    amplitude: float
    start_frequency_hz: float
    end_frequency_hz: float
    duration_s: float

    def _frequency_and_phase(self, t_s: float):
        f0, f1, duration = self.start_frequency_hz, self.end_frequency_hz, self.duration_s
        sweep = (f1 - f0) / duration if duration > 0.0 else 0.0
        if t_s <= duration:
            return f0 + sweep * t_s, 2.0 * math.pi * (f0 * t_s + 0.5 * sweep * t_s * t_s)
        phase_end = 2.0 * math.pi * (f0 * duration + 0.5 * sweep * duration * duration)
        return f1, phase_end + 2.0 * math.pi * f1 * (t_s - duration)

    def value(self, t_s: float) -> float:
        return self.offset + self.amplitude * math.sin(self._frequency_and_phase(t_s)[1])

    def rate(self, t_s: float) -> float:
        frequency, phase = self._frequency_and_phase(t_s)
        return self.amplitude * 2.0 * math.pi * frequency * math.cos(phase)


@dataclass(frozen=True)
class SweepStep:
    """One frequency of a stepped sweep.

    Settle over [start_s, measure_start_s), measure until end_s.
    """

    frequency_hz: float
    start_s: float
    measure_start_s: float
    end_s: float


MIN_SWEEP_FREQUENCY_HZ = 1e-3


class SteppedSine:
    """offset + amplitude sin(2 pi f_k (t - t_k)) for log-spaced f_k, one after the other (Fig. 5).

    Each frequency starts at phase zero, so u jumps back to the offset at a switch (by up to the
    amplitude); it is left ``settle_s`` for that transient to die out, then measured over a whole
    number of periods, at least ``min_measure_s`` long. Before ``start_s`` and after the last step:
    offset. ``measurement_frequency_hz`` says which frequency a sample measures (0: settling), so
    an identification tool needs only the recorded signal. Frequencies below
    MIN_SWEEP_FREQUENCY_HZ are raised to it (a zero from the parameters must not stall the
    generator).
    """

    def __init__(
        self,
        offset: float,
        amplitude: float,
        start_frequency_hz: float,
        end_frequency_hz: float,
        steps: int,
        start_s: float = 0.5,
        settle_s: float = 0.5,
        min_measure_s: float = 2.0,
    ):
        start_frequency_hz = max(start_frequency_hz, MIN_SWEEP_FREQUENCY_HZ)
        end_frequency_hz = max(end_frequency_hz, MIN_SWEEP_FREQUENCY_HZ)
        steps = max(int(steps), 1)
        self.offset, self.amplitude = offset, amplitude
        ratio = (
            (end_frequency_hz / start_frequency_hz) ** (1.0 / (steps - 1)) if steps > 1 else 1.0
        )
        self.steps = []
        t = start_s
        for k in range(steps):
            frequency = start_frequency_hz * ratio**k
            periods = max(1, math.ceil(min_measure_s * frequency - 1e-9))
            self.steps.append(
                SweepStep(frequency, t, t + settle_s, t + settle_s + periods / frequency)
            )
            t = self.steps[-1].end_s

    @property
    def end_s(self) -> float:
        return self.steps[-1].end_s

    def _step_at(self, t_s: float):
        for step in self.steps:
            if step.start_s <= t_s < step.end_s:
                return step
        return None

    def value(self, t_s: float) -> float:
        step = self._step_at(t_s)
        if step is None:
            return self.offset
        return self.offset + self.amplitude * math.sin(
            2.0 * math.pi * step.frequency_hz * (t_s - step.start_s)
        )

    def rate(self, t_s: float) -> float:
        step = self._step_at(t_s)
        if step is None:
            return 0.0
        omega = 2.0 * math.pi * step.frequency_hz
        return self.amplitude * omega * math.cos(omega * (t_s - step.start_s))

    def measurement_frequency_hz(self, t_s: float) -> float:
        step = self._step_at(t_s)
        return step.frequency_hz if step is not None and t_s >= step.measure_start_s else 0.0


def measurement_frequency_hz(reference, t_s: float) -> float:
    """Return the frequency a sample at ``t_s`` measures [Hz].

    A sine's own, a stepped sine's current step's outside its settling, else 0 (no steady sinusoid
    to measure).
    """
    if isinstance(reference, Sine):
        return reference.frequency_hz
    if isinstance(reference, SteppedSine):
        return reference.measurement_frequency_hz(t_s)
    return 0.0


REFERENCE_KINDS = ("constant", "sine", "smooth_step", "chirp", "stepped_sine")


def make_reference(
    kind: str,
    offset: float,
    amplitude: float,
    frequency_hz: float,
    end_frequency_hz: float = 0.0,
    start_s: float = 0.0,
    duration_s: float = 1.0,
    sweep_steps: int = 9,
    sweep_settle_s: float = 0.5,
    sweep_min_measure_s: float = 2.0,
):
    """Build a reference from the generator's flat parameters.

    constant: offset. sine: offset + amplitude sin(2 pi f t).
    smooth_step: offset to offset + amplitude over [start_s, start_s + duration_s].
    chirp: offset + amplitude sin, f from frequency_hz to end_frequency_hz over duration_s.
    stepped_sine: sweep_steps log-spaced sines from frequency_hz to end_frequency_hz from start_s
    (SteppedSine).
    """
    if kind == "stepped_sine":
        return SteppedSine(
            offset,
            amplitude,
            frequency_hz,
            end_frequency_hz,
            sweep_steps,
            start_s,
            sweep_settle_s,
            sweep_min_measure_s,
        )
    if kind == "constant":
        return Constant(offset)
    if kind == "sine":
        return Sine(offset, amplitude, frequency_hz)
    if kind == "smooth_step":
        return SmoothStep(offset, offset + amplitude, start_s, duration_s)
    if kind == "chirp":
        return Chirp(offset, amplitude, frequency_hz, end_frequency_hz, duration_s)
    raise ValueError(f"unknown reference kind {kind!r}; expected one of {REFERENCE_KINDS}")
