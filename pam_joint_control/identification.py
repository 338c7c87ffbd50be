"""Frequency response of the valve-muscle system from a stepped-sine run, and a first-order-plus-delay fit.

The paper (Sec. IV-A, Fig. 5) drives a muscle open loop with a sinusoidal
duty, measures pressure and force, and identifies

    G(s) = K exp(-theta s) / (tau s + 1)

over 0.1-5 Hz. Here each frequency's samples (the excitation says which
frequency a sample measures) give the complex amplitudes of input and output
by least squares on [sin, cos, 1]; their ratio is G(j omega). The fit needs
no optimiser: |G|^-2 = (1 + omega^2 tau^2)/K^2 is linear in (1/K^2, tau^2/K^2),
and once tau is known the phase left after the lag, arg G + atan(omega tau),
is -omega theta, linear in theta (least squares through the origin).

Pure numpy; the bag side is in inspect_bag.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrequencyResponse:
    """G(j 2 pi f) of one output at each measured frequency."""

    frequencies_hz: np.ndarray
    response: np.ndarray          # complex, output unit per input unit

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.unwrap(np.angle(self.response)))


@dataclass(frozen=True)
class FirstOrderPlusDelay:
    """K exp(-theta s)/(tau s + 1): gain [output/input], time constant [s], delay [s], and the fit's
    RMS relative error over the measured points (|G_fit - G| / |G|)."""

    gain: float
    time_constant_s: float
    delay_s: float
    rms_relative_error: float

    def response(self, frequencies_hz) -> np.ndarray:
        omega = 2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)
        return self.gain * np.exp(-1j * omega * self.delay_s) / (1j * omega * self.time_constant_s + 1.0)


def sine_component(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude a + jb of a sin(w t) + b cos(w t) in ``signal`` (with an offset), least squares.

    For a sinusoid A sin(w t + phi) this is A exp(j phi): ratios of two of them are gain and phase.
    """
    omega = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.sin(omega * time_s), np.cos(omega * time_s), np.ones_like(time_s)])
    coefficients = np.linalg.lstsq(basis, signal, rcond=None)[0]
    return complex(coefficients[0], coefficients[1])


def frequency_response(time_s, excitation, output, measured_frequency_hz,
                       min_samples: int = 50) -> FrequencyResponse:
    """G = output/excitation at each frequency named in ``measured_frequency_hz`` (0: not measured).

    Arguments are per-sample arrays on one time base [s]; frequencies with fewer than
    ``min_samples`` samples are skipped. Raises ValueError when no frequency is left.
    """
    time_s = np.asarray(time_s, dtype=float)
    excitation, output = np.asarray(excitation, dtype=float), np.asarray(output, dtype=float)
    measured = np.asarray(measured_frequency_hz, dtype=float)
    frequencies, responses = [], []
    for frequency in np.unique(measured[measured > 0.0]):
        window = measured == frequency
        if window.sum() < min_samples:
            continue
        t = time_s[window]
        gain_in = sine_component(t, excitation[window], frequency)
        if abs(gain_in) == 0.0:
            continue
        frequencies.append(frequency)
        responses.append(sine_component(t, output[window], frequency) / gain_in)
    if not frequencies:
        raise ValueError("no frequency with enough measured samples (is this a stepped-sine run?)")
    return FrequencyResponse(np.array(frequencies), np.array(responses))


def fit_first_order_plus_delay(measured: FrequencyResponse) -> FirstOrderPlusDelay:
    """K, tau, theta of K exp(-theta s)/(tau s + 1) from a frequency response (module docstring).

    Needs at least two frequencies; raises ValueError if the magnitudes do not fall with frequency
    as a first-order lag's do.
    """
    if measured.frequencies_hz.size < 2:
        raise ValueError("a first-order fit needs at least two frequencies")
    omega = 2.0 * np.pi * measured.frequencies_hz
    magnitude = measured.magnitude
    # Weight by |G|^2 so that every point counts by its relative error, not by |G|^-2.
    weight = magnitude ** 2
    basis = np.column_stack([np.ones_like(omega), omega ** 2]) * weight[:, None]
    inverse_gain_squared, lag_term = np.linalg.lstsq(basis, weight / magnitude ** 2, rcond=None)[0]
    if inverse_gain_squared <= 0.0 or lag_term < 0.0:
        raise ValueError("the magnitudes are not those of a first-order lag")
    gain = 1.0 / math.sqrt(inverse_gain_squared)
    time_constant = math.sqrt(lag_term) * gain
    excess_phase = np.unwrap(np.angle(measured.response)) + np.arctan(omega * time_constant)
    delay = float(-np.sum(excess_phase * omega) / np.sum(omega * omega))
    model = FirstOrderPlusDelay(gain, time_constant, delay, 0.0)
    error = np.abs(model.response(measured.frequencies_hz) - measured.response) / magnitude
    return FirstOrderPlusDelay(gain, time_constant, delay, float(np.sqrt(np.mean(error ** 2))))
