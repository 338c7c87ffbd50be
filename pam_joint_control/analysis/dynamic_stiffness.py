"""Dynamic stiffness of the joint from a test-rig run in which the joint angle is imposed.

The rig drives the angle (a sine theta0 + A sin(2 pi f t), or steps) and the load cells measure the
muscles' forces, so the joint torque T = r (F1 - F2) (muscle.py, eq 5). At fixed pressures T falls
as theta rises (L1 = L0 - r theta shortens the flexor), so the restoring stiffness is counted
positive: S = -dT/dtheta, the sign of eq 6's S = r^2 (k1 + k2).

Sine: lock-in. Offset + cosine + sine at the imposed frequency are fitted by least squares
(metrics.sine_fit) to angle and torque over whole periods after ``start_s``; the complex stiffness
is K = -T_hat / theta_hat. Its real part is the storage (spring) stiffness, its imaginary part the
loss (damping) stiffness: a Kelvin-Voigt joint T = -(k theta + c dtheta/dt) gives K = k + j c w,
|K| = sqrt(k^2 + (c w)^2), phase atan(c w / k). Steps: -delta T / delta theta at a few delays after
each step, so that the fast (intrinsic) stiffness and the slow one (after the pressures have
moved) are both seen.

Pure numpy; ``stiffness_from_bag`` reads a bag through bag_reader.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

import numpy as np

from pam_joint_control.analysis.frequency_response import whole_periods, whole_periods_mask
from pam_joint_control.analysis.metrics import sine_fit
from pam_joint_control.core.muscle import joint_torque
from pam_joint_control.schema.node_parameters import MODEL, geometry_from

# Topics stiffness_from_bag reads: the encoder angle and the two load cells.
STIFFNESS_TOPICS = ("joint_states", "muscle_1/sensors", "muscle_2/sensors")
STEP_DELAYS_S = (0.005, 0.05, 0.5)


class DynamicStiffness(NamedTuple):
    """Complex stiffness K = -T_hat / theta_hat at one frequency, restoring positive.

    Magnitude, storage (Re K) and loss (Im K) parts in N m/rad; phase in degrees (positive: the
    restoring torque leads the angle, as damping makes it). Amplitudes are those of the fitted
    sinusoids; the residuals are the RMS the fits leave (noise, harmonics, drift).
    """

    frequency_hz: float
    magnitude_nm_per_rad: float
    phase_deg: float
    storage_nm_per_rad: float
    loss_nm_per_rad: float
    angle_amplitude_rad: float
    torque_amplitude_nm: float
    angle_residual_rms_rad: float
    torque_residual_rms_nm: float
    periods: int

    @property
    def complex_nm_per_rad(self) -> complex:
        """K = storage + j loss [N m/rad]."""
        return complex(self.storage_nm_per_rad, self.loss_nm_per_rad)


def stiffness_at_frequency(
    time_s, angle_rad, torque_nm, frequency_hz: float, start_s: float = 0.0
) -> DynamicStiffness:
    """Return the dynamic stiffness at ``frequency_hz`` from an imposed sinusoidal angle.

    Per-sample arrays on one time base: time [s], joint angle [rad], joint torque [N m]. The fit
    (offset + cosine + sine, least squares) uses every whole period after ``start_s`` [s]. Raises
    ValueError if less than one period is left or the angle has no component at the frequency.
    """
    time_s = np.asarray(time_s, dtype=float)
    mask = whole_periods_mask(time_s, frequency_hz, start_s)
    t = time_s[mask]
    angle = sine_fit(t, np.asarray(angle_rad, dtype=float)[mask], frequency_hz)
    torque = sine_fit(t, np.asarray(torque_nm, dtype=float)[mask], frequency_hz)
    if abs(angle.amplitude) == 0.0:
        raise ValueError(f"the angle has no component at {frequency_hz:.4g} Hz")
    stiffness = -torque.amplitude / angle.amplitude
    return DynamicStiffness(
        float(frequency_hz),
        float(abs(stiffness)),
        math.degrees(cmath.phase(stiffness)),
        float(stiffness.real),
        float(stiffness.imag),
        float(abs(angle.amplitude)),
        float(abs(torque.amplitude)),
        angle.residual_rms,
        torque.residual_rms,
        whole_periods(time_s, frequency_hz, start_s),
    )


def _on_uniform_grid(time_s: np.ndarray, signal: np.ndarray):
    """(step [s], signal) on a uniform grid: as is if the steps agree to 1 %, else interpolated."""
    steps = np.diff(time_s)
    step = float(np.median(steps))
    if not step > 0.0:
        raise ValueError("the time stamps do not increase")
    if np.all(np.abs(steps - step) <= 0.01 * step):
        return step, signal
    grid = np.arange(time_s[0], time_s[-1], step)
    return step, np.interp(grid, time_s, signal)


def dominant_frequency_hz(time_s, signal) -> float:
    """Return the frequency [Hz] of the strongest sinusoid in ``signal`` (DC and trend excluded).

    The peak of the Hann-windowed spectrum of the linearly detrended signal (resampled on a uniform
    grid if the stamps are not), refined by a parabola through the log magnitudes around it and
    then, within half a bin, by minimising the residual of a least-squares fit of a straight line
    plus a sinusoid at the frequency (exact for a sine on a drifting offset). For bags whose
    imposed frequency is not known. Raises ValueError for a straight-line signal or fewer than 8
    samples.
    """
    time_s = np.asarray(time_s, dtype=float)
    signal = np.asarray(signal, dtype=float)
    if time_s.size < 8 or time_s.shape != signal.shape:
        raise ValueError("need at least 8 samples of time and signal, of one length")
    step, uniform = _on_uniform_grid(time_s, signal)
    index = np.arange(uniform.size)
    detrended = uniform - np.polyval(np.polyfit(index, uniform, 1), index)
    spectrum = np.abs(np.fft.rfft(detrended * np.hanning(uniform.size)))
    spectrum[0] = 0.0
    peak = int(np.argmax(spectrum))
    if np.ptp(detrended) <= 1e-12 * max(np.abs(uniform).max(), 1e-300):
        raise ValueError("the signal does not oscillate (it is a straight line)")
    offset = 0.0
    if 0 < peak < spectrum.size - 1 and np.all(spectrum[peak - 1 : peak + 2] > 0.0):
        low, centre, high = np.log(spectrum[peak - 1 : peak + 2])
        curvature = low - 2.0 * centre + high
        if curvature < 0.0:
            offset = float(np.clip(0.5 * (low - high) / curvature, -0.5, 0.5))
    bin_hz = 1.0 / (uniform.size * step)
    centre_hz = (peak + offset) * bin_hz

    centred = (time_s - time_s.mean()) / max(np.ptp(time_s), 1e-300)
    line = np.column_stack([np.ones_like(time_s), centred])

    def strength(frequency: float) -> float:
        # Least squares of line + sine at this frequency: a drift of the offset, which the
        # spectrum's detrend excluded, must not pull the sine's frequency either.
        phase = 2.0 * math.pi * frequency * time_s
        basis = np.column_stack([line, np.sin(phase), np.cos(phase)])
        residual = signal - basis @ np.linalg.lstsq(basis, signal, rcond=None)[0]
        return -float(residual @ residual)

    # Golden-section search for the fit that leaves the least, within half a bin.
    low_hz, high_hz = max(centre_hz - 0.5 * bin_hz, 0.25 * bin_hz), centre_hz + 0.5 * bin_hz
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = high_hz - ratio * (high_hz - low_hz), low_hz + ratio * (high_hz - low_hz)
    strength_a, strength_b = strength(a), strength(b)
    while high_hz - low_hz > 1e-7 * bin_hz:
        if strength_a > strength_b:
            high_hz, b, strength_b = b, a, strength_a
            a = high_hz - ratio * (high_hz - low_hz)
            strength_a = strength(a)
        else:
            low_hz, a, strength_a = a, b, strength_b
            b = low_hz + ratio * (high_hz - low_hz)
            strength_b = strength(b)
    return float(0.5 * (low_hz + high_hz))


class StepStiffness(NamedTuple):
    """-delta T / delta theta after each detected angle step, at each delay.

    ``step_time_s`` [s] (n): where the angle crosses halfway between its level before the step and
    its change over the rise window; ``delays_s`` [s] (m) after it. ``angle_change_rad`` and
    ``torque_change_nm`` (n, m) are the changes from the means over the baseline window before the
    step; ``stiffness_nm_per_rad`` (n, m) = -torque change / angle change, restoring positive. NaN
    where a delay's window runs past the next step or the end of the data.
    """

    step_time_s: np.ndarray
    delays_s: np.ndarray
    angle_change_rad: np.ndarray
    torque_change_nm: np.ndarray
    stiffness_nm_per_rad: np.ndarray

    def median_nm_per_rad(self) -> np.ndarray:
        """Median stiffness over the steps at each delay [N m/rad] (NaN entries left out)."""
        if self.step_time_s.size == 0:
            return np.full(self.delays_s.size, np.nan)
        values = self.stiffness_nm_per_rad
        return np.array(
            [
                np.median(column[np.isfinite(column)]) if np.isfinite(column).any() else np.nan
                for column in values.T
            ]
        )


def _step_runs(lead: np.ndarray, threshold: float):
    """(first, last) index of each run of samples whose lead exceeds ``threshold``, of one sign.

    A run that changes sign starts a new run.
    """
    label = np.where(np.abs(lead) > threshold, np.sign(lead), 0.0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0.0], label, [0.0]])) != 0.0)
    runs = []
    for first, end in zip(edges[:-1], edges[1:]):
        if label[first] != 0.0:
            runs.append((int(first), int(end - 1)))
    return runs


def _window_mean(time_s, values, start_s: float, end_s: float) -> float:
    """Mean of ``values`` at samples in [start_s, end_s]; the nearest sample if none is."""
    first = int(np.searchsorted(time_s, start_s, side="left"))
    end = int(np.searchsorted(time_s, end_s, side="right"))
    if end > first:
        return float(np.mean(values[first:end]))
    centre = 0.5 * (start_s + end_s)
    return float(values[int(np.argmin(np.abs(time_s - centre)))])


def stiffness_from_steps(
    time_s,
    angle_rad,
    torque_nm,
    delays_s=STEP_DELAYS_S,
    min_step_rad: float | None = None,
    rise_s: float = 0.01,
    baseline_s: float = 0.05,
    average_s: float = 0.002,
) -> StepStiffness:
    """Return -delta T / delta theta [N m/rad] at ``delays_s`` [s] after each imposed angle step.

    Per-sample arrays, sorted in time: time [s], joint angle [rad], joint torque [N m].

    Steps are found from the angle alone: where it changes by more than ``min_step_rad`` [rad]
    within ``rise_s`` [s] (the longest the rig takes to move; default threshold: a fifth of the
    largest such change, or six robust standard deviations of it, whichever is larger; give it
    for staircases of very unequal steps). Each step is timed where the angle crosses halfway.
    Before it, angle and torque are averaged over ``baseline_s`` [s]; at each delay over
    ``average_s`` [s] around it (the nearest sample if 0).
    """
    time_s = np.asarray(time_s, dtype=float)
    angle = np.asarray(angle_rad, dtype=float)
    torque = np.asarray(torque_nm, dtype=float)
    delays = np.asarray(delays_s, dtype=float).reshape(-1)
    if not (time_s.shape == angle.shape == torque.shape) or time_s.ndim != 1:
        raise ValueError("time, angle and torque must be 1-D arrays of one length")
    empty = np.zeros((0, delays.size))
    nothing = StepStiffness(np.zeros(0), delays, empty, empty.copy(), empty.copy())
    if time_s.size < 3:
        return nothing
    ahead = time_s + rise_s
    inside = ahead <= time_s[-1]
    lead = np.where(inside, np.interp(ahead, time_s, angle) - angle, 0.0)
    largest = float(np.abs(lead).max())
    if largest == 0.0:
        return nothing
    if min_step_rad is None:
        spread = 1.4826 * float(np.median(np.abs(lead[inside] - np.median(lead[inside]))))
        min_step_rad = max(0.2 * largest, 6.0 * spread)
    runs = _step_runs(lead, min_step_rad)
    step_times, angle_changes, torque_changes = [], [], []
    for number, (first, last) in enumerate(runs):
        onset_s = time_s[first]
        previous_end_s = time_s[runs[number - 1][1]] + rise_s if number else -math.inf
        baseline_start = max(onset_s - baseline_s, previous_end_s)
        angle_before = _window_mean(time_s, angle, baseline_start, onset_s)
        torque_before = _window_mean(time_s, torque, baseline_start, onset_s)
        change = lead[first + int(np.argmax(np.abs(lead[first : last + 1])))]
        halfway = angle_before + 0.5 * change
        search_end = int(np.searchsorted(time_s, time_s[last] + rise_s, side="right"))
        crossed = np.flatnonzero(np.sign(change) * (angle[first:search_end] - halfway) >= 0.0)
        if crossed.size == 0:
            continue
        step_s = float(time_s[first + crossed[0]])
        next_onset_s = time_s[runs[number + 1][0]] if number + 1 < len(runs) else time_s[-1]
        row_angle, row_torque = [], []
        for delay in delays:
            centre = step_s + delay
            if centre + 0.5 * average_s > next_onset_s:
                row_angle.append(np.nan)
                row_torque.append(np.nan)
                continue
            start, end = centre - 0.5 * average_s, centre + 0.5 * average_s
            row_angle.append(_window_mean(time_s, angle, start, end) - angle_before)
            row_torque.append(_window_mean(time_s, torque, start, end) - torque_before)
        step_times.append(step_s)
        angle_changes.append(row_angle)
        torque_changes.append(row_torque)
    if not step_times:
        return nothing
    angle_changes = np.array(angle_changes, dtype=float)
    torque_changes = np.array(torque_changes, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        stiffness = -torque_changes / angle_changes
    return StepStiffness(np.array(step_times), delays, angle_changes, torque_changes, stiffness)


class RigSignals(NamedTuple):
    """Imposed angle and measured torque of a rig run, on the encoder's stamps."""

    time_s: np.ndarray  # from the first joint_states stamp [s]
    angle_rad: np.ndarray  # encoder angle (joint_states position)
    torque_nm: np.ndarray  # r (F1 - F2) from the two load cells (muscle_i/sensors force_n)


def rig_signals(bag) -> RigSignals:
    """Return the encoder angle and the load cells' joint torque of a bag (bag_reader.BagContents).

    The torque is eq 5, T = r (F1 - F2), with the pulley radius of the bag's model (the package
    defaults where the run description has none), from the load cells put on the joint_states
    stamps as run_metrics.run_signals puts them (exact where stamps coincide, else linear).
    """
    from pam_joint_control.analysis.bag_reader import BagError
    from pam_joint_control.analysis.run_metrics import values_on_stamps

    model = {spec.name: spec.default for spec in MODEL}
    model.update(bag.description.get("model", {}))
    geometry = geometry_from(model)
    joint_states = bag.series("joint_states")
    position = joint_states.column("position")
    keep = np.isfinite(position)
    if keep.sum() < 8:
        raise BagError(f"{bag.path}: fewer than 8 usable joint_states angles")
    order = np.argsort(joint_states.stamp_ns[keep], kind="stable")
    stamps = joint_states.stamp_ns[keep][order]
    forces = [
        values_on_stamps(bag.series(f"muscle_{i}/sensors"), "force_n", stamps) for i in (1, 2)
    ]
    return RigSignals(
        (stamps - stamps[0]) * 1e-9,
        position[keep][order],
        np.asarray(joint_torque(forces[0], forces[1], geometry), dtype=float),
    )


def stiffness_from_bag(
    bag, start_s: float = 1.0, frequency_hz: float | None = None
) -> DynamicStiffness:
    """Return the dynamic stiffness of a sine run recorded in ``bag`` (bag_reader.BagContents).

    Angle and torque as rig_signals gives them; the fit over the whole periods after ``start_s``
    [s] from the first stamp. ``frequency_hz`` [Hz]: the imposed frequency, found from the angle
    after ``start_s`` (dominant_frequency_hz) when not given.
    """
    run = rig_signals(bag)
    if frequency_hz is None:
        after = run.time_s >= start_s
        frequency_hz = dominant_frequency_hz(run.time_s[after], run.angle_rad[after])
    return stiffness_at_frequency(run.time_s, run.angle_rad, run.torque_nm, frequency_hz, start_s)
