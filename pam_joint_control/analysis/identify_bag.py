"""Identify a muscle's valve-pressure-force dynamics from an open-loop run's bag alone (Fig. 5).

Input: ``muscle_<i>/excitation`` (u and the frequency each sample measures);
outputs: the measured pressure and force of ``muscle_<i>/sensors``, all on
the excitation's stamps. What works on the simulator works on hardware: the
bag is all it reads. The fit itself is identification.identify_signals.

The fitted delay is what the control loop sees: the valves' and tubing's plus
the loop's own share (a command computed at t_k waits for the next PWM period
start and acts through the pulse's trailing edge). ``make reproduce`` measures
that share on the simulator with delay-free valves and subtracts it.
"""

from __future__ import annotations

import numpy as np

from pam_joint_control.analysis.bag_reader import BagContents, BagError
from pam_joint_control.analysis.identification import Identification, identify_signals


def _on_stamps(series, column: str, stamps_ns: np.ndarray) -> np.ndarray:
    index = {stamp: k for k, stamp in enumerate(series.stamp_ns.tolist())}
    rows = [index.get(stamp, -1) for stamp in stamps_ns.tolist()]
    values = series.column(column)
    return np.array([values[k] if k >= 0 else np.nan for k in rows])


def identify_run(bag: BagContents, muscle: int = 1) -> Identification:
    """Frequency responses and first-order-plus-delay fits of one muscle's pressure and force."""
    excitation = bag.series(f"muscle_{muscle}/excitation")
    order = np.argsort(excitation.stamp_ns, kind="stable")
    stamps = excitation.stamp_ns[order]
    if stamps.size < 3:
        raise BagError(f"{bag.path}: muscle_{muscle}/excitation has {stamps.size} messages")
    control_input = excitation.column("control_input")[order]
    measured_frequency = excitation.column("frequency_hz")[order]
    sensors = bag.series(f"muscle_{muscle}/sensors")
    pressure = _on_stamps(sensors, "pressure_pa", stamps)
    force = _on_stamps(sensors, "force_n", stamps)
    usable = np.isfinite(pressure) & np.isfinite(force) & np.isfinite(control_input)
    if not usable.any():
        raise BagError(
            f"{bag.path}: no stamp of muscle_{muscle}/excitation has its pressure and force"
        )
    time_s = (stamps - stamps[0]) * 1e-9
    try:
        return identify_signals(
            time_s[usable],
            control_input[usable],
            measured_frequency[usable],
            pressure[usable],
            force[usable],
            muscle,
        )
    except ValueError as error:
        raise BagError(f"{bag.path}: {error}") from error
