"""Identify a muscle's valve-pressure-force dynamics from a recorded open-loop run (Fig. 5), bag alone.

Input: ``muscle_<i>/excitation`` (u and the frequency each sample measures);
outputs: the measured ``muscle_<i>/pressure`` and ``muscle_<i>/force``, all on
the excitation's stamps. What works on the simulator works on hardware: the
bag is all it reads.

The fitted delay is what the control loop sees. Part of it is the loop's own:
a command computed from a sample at t_k acts from t_k until the next one, a
zero-order hold of one control period, whose delay is half a period (read
from the stamps). The rest, ``plant_delay_s``, is the valves' and tubing's
(with the controller's dead-time compensation on, a pulse is shifted by the
valve's opening delay).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pam_joint_control.bag_reader import BagContents, BagError
from pam_joint_control.identification import (FirstOrderPlusDelay, FrequencyResponse, fit_first_order_plus_delay,
                                              frequency_response)


@dataclass(frozen=True)
class Identification:
    muscle: int
    control_period_s: float
    pressure: FrequencyResponse      # Pa per unit u
    force: FrequencyResponse         # N per unit u
    pressure_fit: FirstOrderPlusDelay
    force_fit: FirstOrderPlusDelay

    @property
    def hold_delay_s(self) -> float:
        """Half a control period: the delay of the loop's own zero-order hold [s]."""
        return 0.5 * self.control_period_s

    def summary(self) -> dict:
        """Every number, SI units, for JSON and tables."""
        result = {"muscle": self.muscle, "control_period_s": self.control_period_s,
                  "hold_delay_s": self.hold_delay_s, "frequencies_hz": self.pressure.frequencies_hz.tolist()}
        for name, fit in (("pressure", self.pressure_fit), ("force", self.force_fit)):
            result[f"{name}_gain"] = fit.gain
            result[f"{name}_time_constant_s"] = fit.time_constant_s
            result[f"{name}_delay_s"] = fit.delay_s
            result[f"{name}_plant_delay_s"] = fit.delay_s - self.hold_delay_s
            result[f"{name}_fit_rms_relative_error"] = fit.rms_relative_error
        return result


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
    pressure = _on_stamps(bag.series(f"muscle_{muscle}/pressure"), "fluid_pressure", stamps)
    force = _on_stamps(bag.series(f"muscle_{muscle}/force"), "force_n", stamps)
    usable = np.isfinite(pressure) & np.isfinite(force) & np.isfinite(control_input)
    if not usable.any():
        raise BagError(f"{bag.path}: no stamp of muscle_{muscle}/excitation has its pressure and force")
    time_s = (stamps - stamps[0]) * 1e-9
    period_s = float(np.median(np.diff(stamps))) * 1e-9
    try:
        responses = [frequency_response(time_s[usable], control_input[usable], output[usable],
                                        measured_frequency[usable]) for output in (pressure, force)]
        fits = [fit_first_order_plus_delay(response) for response in responses]
    except ValueError as error:
        raise BagError(f"{bag.path}: {error}") from error
    return Identification(muscle, period_s, responses[0], responses[1], fits[0], fits[1])
