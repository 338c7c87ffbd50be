"""Rise time, overshoot, settling time and steady-state error of a step response.

The response is normalised as y = (response - initial) / (final - initial), so a step down is
read like a step up. Crossing instants are interpolated linearly between samples. Pure numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class StepResponseMetrics(NamedTuple):
    """Step response metrics; times from the step [s], values in the response's unit.

    ``rise_time_s``: from 10 % to 90 % of the step (NaN if 90 % is never reached).
    ``overshoot_pct``: largest excursion beyond ``final``, in % of the step (0 if none).
    ``peak_time_s``: when the response is furthest in the step's direction.
    ``settling_time_s``: when it enters the band ``final`` +- settle_band |step| for good (NaN if
    its last sample is outside it, 0 if it never leaves it).
    ``steady_state_value``: mean over the last 5 % of the record after the step;
    ``steady_state_error`` = final - steady_state_value.
    """

    rise_time_s: float
    overshoot_pct: float
    peak_time_s: float
    settling_time_s: float
    steady_state_value: float
    steady_state_error: float


def _first_crossing_s(time_s: np.ndarray, normalised: np.ndarray, level: float) -> float:
    """First time [s] ``normalised`` reaches ``level`` from below, interpolated; NaN if never."""
    reached = np.flatnonzero(normalised >= level)
    if reached.size == 0:
        return math.nan
    i = int(reached[0])
    if i == 0:
        return float(time_s[0])
    fraction = (level - normalised[i - 1]) / (normalised[i] - normalised[i - 1])
    return float(time_s[i - 1] + fraction * (time_s[i] - time_s[i - 1]))


def step_response_metrics(
    time_s, response, step_time_s: float, initial: float, final: float, settle_band: float = 0.02
) -> StepResponseMetrics:
    """Return the metrics of ``response`` to a step ``initial`` -> ``final`` at ``step_time_s``.

    Per-sample arrays: time [s] (increasing) and the response; ``initial`` and ``final`` in the
    response's unit (``final`` < ``initial`` for a step down); ``settle_band``: half-width of the
    settling band as a fraction of |final - initial| (0.02: 2 %). Only samples at or after
    ``step_time_s`` count. Raises ValueError for a zero step or no samples after it.
    """
    time_s = np.asarray(time_s, dtype=float)
    response = np.asarray(response, dtype=float)
    step = float(final) - float(initial)
    if step == 0.0:
        raise ValueError("initial and final are equal: no step")
    after = time_s >= step_time_s
    if after.sum() < 2:
        raise ValueError(f"fewer than two samples after the step at {step_time_s} s")
    t = time_s[after] - step_time_s
    y = (response[after] - initial) / step
    rise_s = _first_crossing_s(t, y, 0.9) - _first_crossing_s(t, y, 0.1)
    peak = int(np.argmax(y))
    overshoot_pct = 100.0 * max(float(y[peak]) - 1.0, 0.0)
    outside = np.flatnonzero(np.abs(y - 1.0) > settle_band)
    if outside.size == 0:
        settling_s = 0.0
    elif outside[-1] == y.size - 1:
        settling_s = math.nan
    else:
        i = int(outside[-1])
        # Where y crosses the band's edge on its side, between the last sample outside the band
        # and the first inside it.
        edge = 1.0 + math.copysign(settle_band, y[i] - 1.0)
        fraction = (y[i] - edge) / (y[i] - y[i + 1])
        settling_s = float(t[i] + fraction * (t[i + 1] - t[i]))
    tail = t >= t[-1] - 0.05 * (t[-1] - t[0])
    steady = float(np.mean(response[after][tail]))
    return StepResponseMetrics(
        float(rise_s),
        overshoot_pct,
        float(t[peak]),
        settling_s,
        steady,
        float(final) - steady,
    )
