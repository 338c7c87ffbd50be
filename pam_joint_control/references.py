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
        return self.offset + self.amplitude * math.sin(2.0 * math.pi * self.frequency_hz * t_s + self.phase_rad)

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
    """offset + amplitude sin(phase(t)), frequency linear from f0 to f1 over duration_s, then f1."""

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


REFERENCE_KINDS = ("constant", "sine", "smooth_step", "chirp")


def make_reference(kind: str, offset: float, amplitude: float, frequency_hz: float,
                   end_frequency_hz: float = 0.0, start_s: float = 0.0, duration_s: float = 1.0):
    """Build a reference from the generator's flat parameters.

    constant: offset. sine: offset + amplitude sin(2 pi f t).
    smooth_step: offset to offset + amplitude over [start_s, start_s + duration_s].
    chirp: offset + amplitude sin, f from frequency_hz to end_frequency_hz over duration_s.
    """
    if kind == "constant":
        return Constant(offset)
    if kind == "sine":
        return Sine(offset, amplitude, frequency_hz)
    if kind == "smooth_step":
        return SmoothStep(offset, offset + amplitude, start_s, duration_s)
    if kind == "chirp":
        return Chirp(offset, amplitude, frequency_hz, end_frequency_hz, duration_s)
    raise ValueError(f"unknown reference kind {kind!r}; expected one of {REFERENCE_KINDS}")
