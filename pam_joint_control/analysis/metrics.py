"""Tracking metrics of a run, from time series alone (no ROS, no plant).

RMS of (actual - reference) after a settling time, over a whole number of PWM
periods, and as a percentage of the reference's amplitude ((max - min)/2 in
the window).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pam_joint_control.analysis.identification import sine_component


def evaluation_window(time_s, settle_s: float, pwm_period_s: float):
    """Return a boolean mask of samples in [settle_s, settle_s + N pwm periods).

    N is as large as the data allows.
    """
    time_s = np.asarray(time_s, dtype=float)
    if time_s.size == 0:
        return np.zeros(0, dtype=bool)
    whole_periods = np.floor((time_s[-1] - settle_s) / pwm_period_s + 1e-9)
    end_s = settle_s + max(whole_periods, 0.0) * pwm_period_s
    return (time_s >= settle_s - 1e-12) & (time_s < end_s - 1e-12)


def rms_error(reference, actual, mask) -> float:
    """sqrt(mean((actual - reference)^2)) over the masked samples."""
    error = np.asarray(actual, dtype=float)[mask] - np.asarray(reference, dtype=float)[mask]
    return float(np.sqrt(np.mean(error * error))) if error.size else float("nan")


def amplitude(reference, mask) -> float:
    """(max - min) / 2 of the reference in the window."""
    values = np.asarray(reference, dtype=float)[mask]
    return float(0.5 * (values.max() - values.min())) if values.size else float("nan")


def tracking_metrics(
    name: str,
    unit_suffix: str,
    time_s,
    reference,
    actual,
    settle_s: float,
    pwm_period_s: float,
    suffix: str = "",
) -> dict:
    """``<name>_rms_error_<unit_suffix><suffix>`` and ``<name>_rms_error_pct<suffix>``."""
    mask = evaluation_window(time_s, settle_s, pwm_period_s)
    error = rms_error(reference, actual, mask)
    reference_amplitude = amplitude(reference, mask)
    percent = 100.0 * error / reference_amplitude if reference_amplitude > 0.0 else float("nan")
    return {
        f"{name}_rms_error_{unit_suffix}{suffix}": error,
        f"{name}_rms_error_pct{suffix}": percent,
    }


# The plant's own -dT/dtheta at fixed gas masses, beside eq 6 of its true pressures.
CLOSED_VALVE_STIFFNESS = "true_closed_valve_stiffness_nm_per_rad"
# (quantity, unit, signal, metric suffix) of every tracking metric, in the order they are listed.
TRACKED_SIGNALS = (
    ("torque", "nm", "true_torque_nm", ""),
    ("torque", "nm", "measured_torque_nm", "_measured"),
    ("stiffness", "nm_per_rad", "true_stiffness_nm_per_rad", ""),
    ("stiffness", "nm_per_rad", "measured_stiffness_nm_per_rad", "_measured"),
    ("stiffness", "nm_per_rad", CLOSED_VALVE_STIFFNESS, "_closed_valves"),
)


def joint_tracking_metrics(time_s, signals: dict, settle_s: float, pwm_period_s: float) -> dict:
    """Return torque and stiffness tracking metrics: true, ``_measured`` and ``_closed_valves``.

    The signals are named as RunSignals names them (TRACKED_SIGNALS, and ``torque_ref``,
    ``stiffness_ref``); with the plant's closed-valve stiffness also the share of it that eq 6
    leaves out. The bag scorer and the batch loop both use this.
    """
    metrics = {}
    for name, unit, signal, suffix in TRACKED_SIGNALS:
        if signal == CLOSED_VALVE_STIFFNESS and signal not in signals:
            continue  # a bag recorded before the plant reported it
        metrics.update(
            tracking_metrics(
                name,
                unit,
                time_s,
                signals[f"{name}_ref"],
                signals[signal],
                settle_s,
                pwm_period_s,
                suffix,
            )
        )
    closed = signals.get(CLOSED_VALVE_STIFFNESS)
    if closed is not None:
        mask = evaluation_window(time_s, settle_s, pwm_period_s)
        eq6 = np.asarray(signals["true_stiffness_nm_per_rad"])[mask]
        closed = np.asarray(closed)[mask]
        # How much of the closed-valve stiffness is the air spring, which eq 6 leaves out.
        metrics["stiffness_air_spring_share"] = (
            float(np.mean(closed - eq6) / np.mean(closed)) if closed.size else float("nan")
        )
    return metrics


class SineFit(NamedTuple):
    """Least-squares fit of ``offset + a sin(w t) + b cos(w t)`` to a signal, in its unit.

    ``amplitude`` is a + jb: for A sin(w t + phi) it is A exp(j phi), so the ratio of two of them
    is gain and phase. ``residual_rms`` is the RMS of what the fit leaves.
    """

    amplitude: complex
    offset: float
    residual_rms: float


def sine_fit(time_s, signal, frequency_hz: float) -> SineFit:
    """Fit offset + sine + cosine at ``frequency_hz`` to ``signal`` (with sine_component).

    The offset and the residual follow from sine_component's coefficients: at the least-squares
    solution the residual is orthogonal to the constant column, so the offset is the mean of the
    signal less its fitted sinusoid.
    """
    time_s, signal = np.asarray(time_s, dtype=float), np.asarray(signal, dtype=float)
    amplitude = sine_component(time_s, signal, frequency_hz)
    phase = 2.0 * np.pi * frequency_hz * time_s
    remainder = signal - (amplitude.real * np.sin(phase) + amplitude.imag * np.cos(phase))
    offset = float(np.mean(remainder))
    residual = remainder - offset
    return SineFit(amplitude, offset, float(np.sqrt(np.mean(residual * residual))))


def complex_gain(time_s, reference, response, frequency_hz: float, mask) -> complex:
    """Return response / reference of their components at ``frequency_hz`` over ``mask``.

    Unitless when both are in one unit; its angle is negative when the response lags.
    """
    t = np.asarray(time_s, dtype=float)[mask]
    return (
        sine_fit(t, np.asarray(response, dtype=float)[mask], frequency_hz).amplitude
        / sine_fit(t, np.asarray(reference, dtype=float)[mask], frequency_hz).amplitude
    )


def tracking_phase_lag(
    time_s, reference, actual, frequency_hz: float, settle_s: float, pwm_period_s: float
):
    """Return (phase lag [deg], gain) of ``actual`` behind ``reference`` at ``frequency_hz``.

    Over the metrics window (positive lag: actual comes later).
    """
    mask = evaluation_window(time_s, settle_s, pwm_period_s)
    response = complex_gain(time_s, reference, actual, frequency_hz, mask)
    return -float(np.degrees(np.angle(response))), float(abs(response))


def joint_metrics(result, settle_s: float, pwm_period_s: float) -> dict:
    """Return the torque and stiffness metrics of a batch run, computed as for a recorded run.

    ``result`` is a pam_joint_sim.batch.BatchResult (``time_s`` and ``columns``).
    """
    return joint_tracking_metrics(result.time_s, result.columns, settle_s, pwm_period_s)
