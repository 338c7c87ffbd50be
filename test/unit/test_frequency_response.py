"""Gain and phase at a frequency and the -3 dB frequency (frequency_response.py).

A first-order low-pass, sampled at 1 kHz, must give its corner 1 / (2 pi tau).
"""

import cmath
import math

import numpy as np
import pytest

from pam_joint_control.analysis.frequency_response import (
    gain_phase_at,
    minus_3db_frequency,
)
from pam_joint_control.analysis.metrics import sine_fit, tracking_phase_lag

DT = 1e-3
TAU = 0.02  # corner 7.958 Hz
START_S = 0.3  # 15 tau: the transient is e^-15 = 3e-7 of the amplitude


def _low_pass_run(frequency_hz, periods=10):
    """Return a reference sine and the response of tau dy/dt = u - y, exact with a held input."""
    t = np.arange(0.0, START_S + periods / frequency_hz + DT, DT)
    reference = 0.7 + np.sin(2.0 * math.pi * frequency_hz * t)
    decay = math.exp(-DT / TAU)
    response = np.empty_like(reference)
    response[0] = 0.7
    for k in range(1, t.size):
        response[k] = decay * response[k - 1] + (1.0 - decay) * reference[k - 1]
    return t, reference, response


def _discrete_low_pass(frequency_hz):
    """H(z) = (1 - a) z^-1 / (1 - a z^-1) on the unit circle, a = exp(-dt / tau)."""
    decay = math.exp(-DT / TAU)
    z = cmath.exp(1j * 2.0 * math.pi * frequency_hz * DT)
    return (1.0 - decay) / (z - decay)


def test_gain_and_phase_of_the_sampled_low_pass_are_its_transfer_function():
    corner_hz = 1.0 / (2.0 * math.pi * TAU)
    t, reference, response = _low_pass_run(corner_hz)
    result = gain_phase_at(t, reference, response, corner_hz, START_S)
    truth = _discrete_low_pass(corner_hz)
    assert result.gain == pytest.approx(abs(truth), rel=1e-6)
    assert result.phase_deg == pytest.approx(math.degrees(cmath.phase(truth)), abs=1e-4)
    # Close to the continuous corner's 1/sqrt(2) and -45 deg; the hold adds about half a
    # sample's lag, 1.43 deg at 7.96 Hz.
    assert result.gain == pytest.approx(1.0 / math.sqrt(2.0), rel=1e-3)
    assert result.phase_deg == pytest.approx(
        -45.0 - math.degrees(math.pi * corner_hz * DT), abs=0.05
    )
    assert result.periods == 10
    assert result.response == pytest.approx(truth, rel=1e-6)
    # The same numbers as tracking_phase_lag over the same window (its lag is -phase).
    lag, gain = tracking_phase_lag(t, reference, response, corner_hz, START_S, 1.0 / corner_hz)
    assert (lag, gain) == pytest.approx((-result.phase_deg, result.gain), rel=1e-12)
    with pytest.raises(ValueError, match="less than one whole period"):
        gain_phase_at(t, reference, response, corner_hz, t[-1] - 0.05)


def test_minus_3db_frequency_of_a_first_order_low_pass_sampled_at_1khz():
    frequencies = np.logspace(0.0, 2.0, 25)  # 12 a decade, 1-100 Hz
    gains = [
        gain_phase_at(*_low_pass_run(frequency), frequency, START_S).gain
        for frequency in frequencies
    ]
    corner_hz = 1.0 / (2.0 * math.pi * TAU)
    found = minus_3db_frequency(frequencies, gains)
    assert found == pytest.approx(corner_hz, rel=0.02)
    # Any order of the points; shuffled, the same answer.
    order = np.random.default_rng(2).permutation(frequencies.size)
    assert minus_3db_frequency(frequencies[order], np.array(gains)[order]) == found


def test_minus_3db_frequency_interpolates_in_db_over_log_frequency():
    # -1 dB at 10 Hz, -5 dB at 20 Hz: -3.0103 dB (1/sqrt(2)) is (3.0103 - 1) / 4 of the way in
    # log frequency, at 10 * 2^0.5026 = 14.167 Hz.
    gains = [1.0, 10 ** (-1 / 20), 10 ** (-5 / 20)]
    fraction = (-20.0 * math.log10(math.sqrt(0.5)) - 1.0) / 4.0
    assert 10.0 * 2.0**fraction == pytest.approx(14.167, abs=1e-3)
    assert minus_3db_frequency([1.0, 10.0, 20.0], gains) == pytest.approx(
        10.0 * 2.0**fraction, rel=1e-12
    )
    # A reference gain: the threshold is reference / sqrt(2), 3.01 dB for a gain 2 (6.02 dB) at
    # 1 Hz falling to 1 (0 dB) at 2 Hz, so halfway: sqrt(2) Hz.
    assert minus_3db_frequency([1.0, 2.0], [2.0, 1.0], reference_gain=2.0) == pytest.approx(
        math.sqrt(2.0), rel=1e-9
    )
    # Never below, or already below at the lowest frequency: NaN.
    assert math.isnan(minus_3db_frequency([1.0, 10.0], [1.0, 0.9]))
    assert math.isnan(minus_3db_frequency([1.0, 10.0], [0.5, 0.1]))


def test_sine_fit_offset_and_residual():
    t = np.arange(0.0, 2.0, DT)
    noise = 0.01 * np.random.default_rng(1).standard_normal(t.size)
    fit = sine_fit(t, 0.4 + 2.0 * np.sin(2 * math.pi * 1.5 * t + 0.3) + noise, 1.5)
    assert abs(fit.amplitude) == pytest.approx(2.0, rel=1e-3)
    assert cmath.phase(fit.amplitude) == pytest.approx(0.3, abs=1e-3)
    assert fit.offset == pytest.approx(0.4, abs=1e-3)
    assert fit.residual_rms == pytest.approx(0.01, rel=0.05)


def test_minus_3db_refuses_a_gain_that_is_not_a_number():
    with pytest.raises(ValueError, match="finite"):
        minus_3db_frequency([1.0, 2.0, 4.0], [1.0, float("nan"), 0.5])
