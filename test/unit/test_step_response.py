"""Step response metrics (step_response.py) against the analytic first and second order, 1 ms."""

import math

import numpy as np
import pytest

from pam_joint_control.analysis.step_response import step_response_metrics

DT = 1e-3


def _first_order(t, step_s, tau, initial, final):
    u = np.clip(t - step_s, 0.0, None)
    return initial + (final - initial) * (1.0 - np.exp(-u / tau))


@pytest.mark.parametrize("initial, final", [(0.0, 1.0), (2.0, -1.0)])  # up, and down
def test_first_order_rise_and_settling_times(initial, final):
    tau, step_s = 0.05, 0.2
    t = np.arange(0.0, 1.0, DT)
    result = step_response_metrics(
        t, _first_order(t, step_s, tau, initial, final), step_s, initial, final
    )
    # 10 % at tau ln(10/9), 90 % at tau ln 10: rise tau ln 9; 2 % at tau ln 50.
    assert math.log(9.0) == pytest.approx(2.197, abs=1e-3)
    assert math.log(50.0) == pytest.approx(3.912, abs=1e-3)
    # Linear interpolation between 1 ms samples of exp(-t/tau) misplaces a crossing by at most
    # dt^2 / (8 tau) = 2.5 us (the chord's sag over the slope).
    bound = DT * DT / (8.0 * tau)
    assert result.rise_time_s == pytest.approx(math.log(9.0) * tau, abs=bound)
    assert result.settling_time_s == pytest.approx(math.log(50.0) * tau, abs=bound)
    assert result.overshoot_pct == 0.0
    # 16 tau after the step the error is (final - initial) e^-16, 1e-7 of the step.
    assert result.steady_state_error == pytest.approx(0.0, abs=1e-6 * abs(final - initial))
    assert result.steady_state_value == pytest.approx(final, abs=1e-6)


def _second_order(u, zeta, omega_n):
    """Return the step response of omega_n^2 / (s^2 + 2 zeta omega_n s + omega_n^2), u >= 0."""
    root = math.sqrt(1.0 - zeta * zeta)
    return 1.0 - np.exp(-zeta * omega_n * u) / root * np.sin(omega_n * root * u + math.acos(zeta))


def _analytic_settling_s(zeta, omega_n, band):
    """Last entry into the band, from the envelope and the extrema at k pi / omega_d.

    |y - 1| at the k-th extremum is exp(-k zeta pi / sqrt(1 - zeta^2)), the envelope
    exp(-zeta omega_n t) / sqrt(1 - zeta^2) there times sqrt(1 - zeta^2). The last extremum
    outside the band is k = floor(ln(1/band) sqrt(1 - zeta^2) / (zeta pi)); the entry is the root
    of |y - 1| = band in the half period after it (bisection on the analytic response).
    """
    root = math.sqrt(1.0 - zeta * zeta)
    omega_d = omega_n * root
    last = math.floor(math.log(1.0 / band) * root / (zeta * math.pi))
    low, high = last * math.pi / omega_d, (last + 1) * math.pi / omega_d
    for _ in range(100):
        middle = 0.5 * (low + high)
        if abs(_second_order(np.array([middle]), zeta, omega_n)[0] - 1.0) > band:
            low = middle
        else:
            high = middle
    # Inside the envelope's bound, less than half a period before it.
    envelope_s = -math.log(band * root) / (zeta * omega_n)
    assert envelope_s - math.pi / omega_d < low <= envelope_s
    return low


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_under_damped_second_order_overshoot_and_settling(zeta):
    omega_n, step_s, initial, final = 2.0 * math.pi * 5.0, 0.1, -0.5, 1.5
    t = np.arange(0.0, 3.0, DT)
    u = np.clip(t - step_s, 0.0, None)
    response = initial + (final - initial) * _second_order(u, zeta, omega_n)
    result = step_response_metrics(t, response, step_s, initial, final)
    overshoot = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    # The sampled peak is within half a sample of pi / omega_d; the peak is flat there.
    assert result.overshoot_pct == pytest.approx(overshoot, abs=0.01)
    assert result.peak_time_s == pytest.approx(
        math.pi / (omega_n * math.sqrt(1.0 - zeta * zeta)), abs=DT
    )
    # The entry into the band is interpolated between samples: the curve's bend over 1 ms.
    assert result.settling_time_s == pytest.approx(
        _analytic_settling_s(zeta, omega_n, 0.02), abs=2e-5
    )
    assert result.steady_state_error == pytest.approx(0.0, abs=1e-6)


def test_a_wider_band_settles_sooner_and_an_unsettled_response_says_nan():
    t = np.arange(0.0, 1.0, DT)
    response = _first_order(t, 0.0, 0.05, 0.0, 1.0)
    wide = step_response_metrics(t, response, 0.0, 0.0, 1.0, settle_band=0.05)
    assert wide.settling_time_s == pytest.approx(math.log(20.0) * 0.05, abs=2.5e-6)
    # Ends 10 % short of the final value: never settles, a steady-state error of 0.1.
    short = step_response_metrics(t, 0.9 * response, 0.0, 0.0, 1.0)
    assert math.isnan(short.settling_time_s) and math.isnan(short.rise_time_s)
    assert short.steady_state_error == pytest.approx(0.1, abs=1e-6)
    with pytest.raises(ValueError, match="no step"):
        step_response_metrics(t, response, 0.0, 1.0, 1.0)
