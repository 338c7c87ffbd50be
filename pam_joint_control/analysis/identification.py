"""Valve-muscle frequency response from a stepped-sine run, and a first-order-plus-delay fit.

The paper (Sec. IV-A, Fig. 5) drives a muscle open loop with a sinusoidal
duty, measures pressure and force, and identifies

    G(s) = K exp(-theta s) / (tau s + 1)

over 0.1-5 Hz. Here each frequency's samples (the excitation says which
frequency a sample measures) give the complex amplitudes of input and output
by least squares on [sin, cos, 1]; their ratio is G(j omega). The fit starts
from closed forms: |G|^-2 = (1 + omega^2 tau^2)/K^2 is linear in
(1/K^2, tau^2/K^2), and once tau is known the phase left after the lag,
arg G + atan(omega tau), is -omega theta, linear in theta. Gauss-Newton on the
complex relative error then refines K, tau and theta together, so an error in
tau from the magnitudes is not passed on to the delay.

Pure numpy; reading a bag is in identify_bag.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrequencyResponse:
    """G(j 2 pi f) of one output at each measured frequency."""

    frequencies_hz: np.ndarray
    response: np.ndarray  # complex, output unit per input unit

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.unwrap(np.angle(self.response)))


@dataclass(frozen=True)
class FirstOrderPlusDelay:
    """First-order-plus-delay model K exp(-theta s)/(tau s + 1), with its fit error.

    Gain [output/input], time constant [s], delay [s], and the fit's RMS relative error over the
    measured points (|G_fit - G| / |G|).
    """

    gain: float
    time_constant_s: float
    delay_s: float
    rms_relative_error: float

    def response(self, frequencies_hz) -> np.ndarray:
        omega = 2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)
        return (
            self.gain
            * np.exp(-1j * omega * self.delay_s)
            / (1j * omega * self.time_constant_s + 1.0)
        )


def sine_component(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float) -> complex:
    """Return the complex amplitude a + jb of a sin(w t) + b cos(w t) in ``signal``.

    Least squares, with an offset.

    For a sinusoid A sin(w t + phi) this is A exp(j phi): ratios of two of them are gain and phase.
    """
    omega = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.sin(omega * time_s), np.cos(omega * time_s), np.ones_like(time_s)])
    coefficients = np.linalg.lstsq(basis, signal, rcond=None)[0]
    return complex(coefficients[0], coefficients[1])


def frequency_response(
    time_s, excitation, output, measured_frequency_hz, min_samples: int = 50
) -> FrequencyResponse:
    """Return G = output/excitation at each frequency named in ``measured_frequency_hz``.

    A frequency of 0 in ``measured_frequency_hz`` means not measured. Arguments are per-sample
    arrays on one time base [s]; frequencies with fewer than ``min_samples`` samples are skipped.
    Raises ValueError when no frequency is left.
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
    weight = magnitude**2
    basis = np.column_stack([np.ones_like(omega), omega**2]) * weight[:, None]
    inverse_gain_squared, lag_term = np.linalg.lstsq(basis, weight / magnitude**2, rcond=None)[0]
    if inverse_gain_squared <= 0.0 or lag_term < 0.0:
        raise ValueError("the magnitudes are not those of a first-order lag")
    gain = 1.0 / math.sqrt(inverse_gain_squared)
    time_constant = math.sqrt(lag_term) * gain
    excess_phase = np.unwrap(np.angle(measured.response)) + np.arctan(omega * time_constant)
    delay = float(-np.sum(excess_phase * omega) / np.sum(omega * omega))
    gain, time_constant, delay = _refine(measured, gain, time_constant, delay)
    if delay < 0.0:
        raise ValueError(
            f"the fitted delay is negative ({delay * 1e3:.3f} ms): the response leads, which no "
            "first-order-plus-delay system does (was u realised by the averaging duty map?)"
        )
    model = FirstOrderPlusDelay(gain, time_constant, delay, 0.0)
    error = np.abs(model.response(measured.frequencies_hz) - measured.response) / magnitude
    return FirstOrderPlusDelay(gain, time_constant, delay, float(np.sqrt(np.mean(error**2))))


def _refine(
    measured: FrequencyResponse,
    gain: float,
    time_constant: float,
    delay: float,
    iterations: int = 20,
):
    """Gauss-Newton on the relative complex error (G_model - G)/|G| over (K, tau, theta)."""
    omega = 2.0 * np.pi * measured.frequencies_hz
    scale = np.abs(measured.response)
    for _ in range(iterations):
        model = gain * np.exp(-1j * omega * delay) / (1j * omega * time_constant + 1.0)
        residual = (model - measured.response) / scale
        jacobian = (
            np.column_stack(
                [
                    model / gain,
                    -1j * omega * model / (1j * omega * time_constant + 1.0),
                    -1j * omega * model,
                ]
            )
            / scale[:, None]
        )
        real_jacobian = np.vstack([jacobian.real, jacobian.imag])
        step = np.linalg.lstsq(
            real_jacobian, -np.concatenate([residual.real, residual.imag]), rcond=None
        )[0]
        gain, time_constant, delay = gain + step[0], time_constant + step[1], delay + step[2]
        if abs(step[1]) < 1e-12 * max(time_constant, 1e-9) and abs(step[2]) < 1e-12:
            break
    return float(gain), float(time_constant), float(delay)


@dataclass(frozen=True)
class Identification:
    """Pressure [Pa per unit u] and force [N per unit u] responses of one muscle and their fits."""

    muscle: int
    control_period_s: float
    pressure: FrequencyResponse
    force: FrequencyResponse
    pressure_fit: FirstOrderPlusDelay
    force_fit: FirstOrderPlusDelay

    def summary(self) -> dict:
        """Every number, SI units, for JSON and tables."""
        result = {
            "muscle": self.muscle,
            "control_period_s": self.control_period_s,
            "frequencies_hz": self.pressure.frequencies_hz.tolist(),
        }
        for name, fit in (("pressure", self.pressure_fit), ("force", self.force_fit)):
            result[f"{name}_gain"] = fit.gain
            result[f"{name}_time_constant_s"] = fit.time_constant_s
            result[f"{name}_delay_s"] = fit.delay_s
            result[f"{name}_fit_rms_relative_error"] = fit.rms_relative_error
        return result


def identify_signals(
    time_s, control_input, measured_frequency_hz, pressure_pa, force_n, muscle: int = 1
) -> Identification:
    """Return the responses of pressure and force to u and their first-order-plus-delay fits.

    u is eq 12's input, in [0, 1]. Per-sample arrays on one time base [s];
    ``measured_frequency_hz`` as the excitation publishes it (0 while settling). Raises ValueError
    if u leaves [0, 1] (the drive clipped it, so the recorded u is not the applied one) or no fit
    is possible.
    """
    control_input = np.asarray(control_input, dtype=float)
    if control_input.min() < 0.0 or control_input.max() > 1.0:
        raise ValueError(
            f"the excitation u spans [{control_input.min():.3f}, "
            f"{control_input.max():.3f}], outside "
            "[0, 1]: the drive clipped it; lower its offset or amplitude"
        )
    time_s = np.asarray(time_s, dtype=float)
    period_s = float(np.median(np.diff(time_s)))
    responses = [
        frequency_response(time_s, control_input, output, measured_frequency_hz)
        for output in (pressure_pa, force_n)
    ]
    fits = [fit_first_order_plus_delay(response) for response in responses]
    return Identification(muscle, period_s, responses[0], responses[1], fits[0], fits[1])
