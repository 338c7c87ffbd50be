"""Gain and phase of a response against its reference at one frequency, and the -3 dB bandwidth.

``gain_phase_at`` fits offset + sine + cosine (metrics.sine_fit, the fit tracking_phase_lag uses)
to reference and response over a whole number of periods of the frequency after ``start_s``; the
ratio of their complex amplitudes is the gain and phase. ``minus_3db_frequency`` reads the first
frequency where a measured gain curve falls below 1/sqrt(2) of a reference gain.

Pure numpy.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

import numpy as np

from pam_joint_control.analysis.metrics import complex_gain, evaluation_window

MINUS_3DB = 1.0 / math.sqrt(2.0)


class GainPhase(NamedTuple):
    """Response over reference at one frequency.

    ``gain`` is response unit per reference unit; ``phase_deg`` is in (-180, 180], negative when
    the response lags (metrics.tracking_phase_lag reports -phase_deg as its lag).
    """

    frequency_hz: float
    gain: float
    phase_deg: float
    periods: int  # whole periods of frequency_hz in the fit window

    @property
    def response(self) -> complex:
        """Return gain exp(j phase), the complex frequency response."""
        return cmath.rect(self.gain, math.radians(self.phase_deg))


def whole_periods_mask(time_s, frequency_hz: float, start_s: float = 0.0) -> np.ndarray:
    """Boolean mask of the samples in [start_s, start_s + N / frequency_hz), N as large as fits.

    metrics.evaluation_window with the signal's period in place of the PWM period. Raises
    ValueError if ``frequency_hz`` is not positive or not one whole period fits.
    """
    if not frequency_hz > 0.0:
        raise ValueError(f"the frequency must be positive, not {frequency_hz} Hz")
    time_s = np.asarray(time_s, dtype=float)
    mask = evaluation_window(time_s, start_s, 1.0 / frequency_hz)
    if time_s.size == 0 or whole_periods(time_s, frequency_hz, start_s) < 1 or mask.sum() < 4:
        raise ValueError(
            f"less than one whole period of {frequency_hz:.4g} Hz after {start_s:.4g} s"
        )
    return mask


def whole_periods(time_s, frequency_hz: float, start_s: float = 0.0) -> int:
    """Whole periods of ``frequency_hz`` between ``start_s`` and the last sample (the mask's N)."""
    return max(int(np.floor((float(np.asarray(time_s)[-1]) - start_s) * frequency_hz + 1e-9)), 0)


def gain_phase_at(
    time_s, reference, response, frequency_hz: float, start_s: float = 0.0
) -> GainPhase:
    """Return the gain and phase [deg] of ``response`` against ``reference`` at ``frequency_hz``.

    Per-sample arrays on one time base [s]; the fit uses whole periods after ``start_s`` [s] (let
    the transient die before it). Raises ValueError if less than one period is left.
    """
    mask = whole_periods_mask(time_s, frequency_hz, start_s)
    ratio = complex_gain(time_s, reference, response, frequency_hz, mask)
    return GainPhase(
        float(frequency_hz),
        float(abs(ratio)),
        float(np.degrees(np.angle(ratio))),
        whole_periods(time_s, frequency_hz, start_s),
    )


def minus_3db_frequency(frequencies_hz, gains, reference_gain: float = 1.0) -> float:
    """Return the first frequency [Hz] where the gain falls below reference_gain / sqrt(2).

    ``gains`` are magnitudes (not dB) at ``frequencies_hz`` (any order; sorted here). Between the
    last point at or above the threshold and the first below it, the gain in dB is interpolated
    linearly in log frequency, as a Bode plot draws it. Returns NaN when the crossing is not in the
    measured range: the gain never falls below the threshold, or is already below it at the lowest
    frequency.
    """
    frequencies = np.asarray(frequencies_hz, dtype=float)
    gains = np.asarray(gains, dtype=float)
    if frequencies.shape != gains.shape or frequencies.ndim != 1:
        raise ValueError("frequencies and gains must be 1-D arrays of one length")
    if not (np.all(np.isfinite(frequencies)) and np.all(np.isfinite(gains))):
        # a NaN gain compares as "not below" and would move the corner silently
        raise ValueError("frequencies and gains must be finite (a run that diverged has no gain)")
    if np.any(frequencies <= 0.0) or np.any(gains <= 0.0):
        raise ValueError("frequencies and gains must be positive (log interpolation)")
    order = np.argsort(frequencies, kind="stable")
    frequencies, gains = frequencies[order], gains[order]
    threshold = reference_gain * MINUS_3DB
    below = np.flatnonzero(gains < threshold)
    if below.size == 0 or below[0] == 0:
        return float("nan")
    i = below[0]
    log_f = np.log(frequencies[i - 1 : i + 1])
    db = 20.0 * np.log10(gains[i - 1 : i + 1])
    target_db = 20.0 * math.log10(threshold)
    fraction = (db[0] - target_db) / (db[0] - db[1])
    return float(np.exp(log_f[0] + fraction * (log_f[1] - log_f[0])))
