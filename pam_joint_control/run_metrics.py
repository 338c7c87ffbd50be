"""metrics.json from a recorded bag alone.

Tracking errors come from the simulator's true state (``plant/true_state``)
and, with suffix ``_measured``, from the sensor signals (load cells for
torque; pressure sensors and encoder-derived lengths for stiffness), each
against the setpoint at the same stamp. They are taken after ``settle_s``
over a whole number of PWM periods (metrics.evaluation_window).
"""
from __future__ import annotations

import numpy as np

from pam_joint_control.bag_reader import BagContents, BagError
from pam_joint_control.metrics import tracking_metrics
from pam_joint_control.muscle import joint_stiffness, muscle_stiffness
from pam_joint_control.node_parameters import MODEL, geometry_from

SETTLE_S = 1.0
PWM_PERIOD_S = 1.0 / 400.0


def _on_stamps(series, column: str, stamps_ns: np.ndarray) -> np.ndarray:
    """``column`` of ``series`` at ``stamps_ns`` (exact where stamps coincide, else linear)."""
    order = np.argsort(series.stamp_ns, kind="stable")
    return np.interp(stamps_ns, series.stamp_ns[order], series.column(column)[order])


def run_metrics(bag: BagContents, settle_s: float = SETTLE_S, pwm_period_s: float = PWM_PERIOD_S) -> dict:
    description = bag.description
    model = {spec.name: spec.default for spec in MODEL}
    model.update(description.get("model", {}))
    geometry = geometry_from(model)
    truth = bag.series("plant/true_state")
    status = bag.series("plant/status")
    if truth.stamp_ns.size < 2:
        raise BagError(f"{bag.path}: plant/true_state has {truth.stamp_ns.size} messages; nothing to evaluate")
    order = np.argsort(truth.stamp_ns, kind="stable")
    stamps = truth.stamp_ns[order]
    time_s = (stamps - stamps[0]) * 1e-9
    final = status.values[np.argmax(status.stamp_ns)]
    counters = dict(zip(status.fields, final))
    metrics = {
        "scenario": description.get("scenario", "unknown"),
        "duty_map": description.get("duty_map", "unknown"),
        "clock_mode": description.get("clock_mode", "unknown"),
        "duration_s": float(time_s[-1]),
        "control_steps": int(counters["steps"]),
        "wall_s": float((truth.receive_ns.max() - truth.receive_ns.min()) * 1e-9),
        "settle_s": settle_s,
    }
    metrics["real_time_factor"] = metrics["duration_s"] / metrics["wall_s"] if metrics["wall_s"] > 0 else float("nan")

    setpoint_topic = "joint_setpoint" if metrics["scenario"] != "fig6_force" else None
    if setpoint_topic is not None:
        setpoint = bag.series(setpoint_topic)
        torque_ref = _on_stamps(setpoint, "torque_nm", stamps)
        stiffness_ref = _on_stamps(setpoint, "stiffness_nm_per_rad", stamps)
        torque_true = truth.column("torque_nm")[order]
        stiffness_true = truth.column("stiffness_nm_per_rad")[order]
        torque_measured = _on_stamps(bag.series("joint_states"), "effort", stamps)
        pressures = [_on_stamps(bag.series(f"muscle_{i}/pressure"), "fluid_pressure", stamps) for i in (1, 2)]
        lengths = [_on_stamps(bag.series(f"muscle_{i}/target"), "length_m", stamps) for i in (1, 2)]
        stiffness_measured = joint_stiffness(muscle_stiffness(pressures[0], lengths[0], geometry),
                                             muscle_stiffness(pressures[1], lengths[1], geometry), geometry)
        for name, unit, reference, actual, measured in (
                ("torque", "nm", torque_ref, torque_true, torque_measured),
                ("stiffness", "nm_per_rad", stiffness_ref, stiffness_true, stiffness_measured)):
            metrics.update(tracking_metrics(name, unit, time_s, reference, actual, settle_s, pwm_period_s))
            metrics.update(tracking_metrics(name, unit, time_s, reference, measured, settle_s, pwm_period_s,
                                            "_measured"))
    else:
        reference = _on_stamps(bag.series("muscle_force_setpoint"), "force_1_n", stamps)
        metrics.update(tracking_metrics("force_1", "n", time_s, reference, truth.column("force_1_n")[order],
                                        settle_s, pwm_period_s))
        measured = _on_stamps(bag.series("muscle_1/force"), "force_n", stamps)
        metrics.update(tracking_metrics("force_1", "n", time_s, reference, measured, settle_s, pwm_period_s,
                                        "_measured"))
    metrics["max_pressure_kpa"] = float(counters["max_pressure_pa"]) / 1e3
    metrics["supply_pressure_kpa"] = float(model["supply_pressure_pa"]) / 1e3
    metrics["valves_both_open_steps"] = int(counters["both_open_commands"] + counters["both_open_physical_steps"])
    metrics["rejected_duty_commands"] = int(counters["rejected_duty_commands"])
    metrics["lockstep_timeouts"] = int(counters["lockstep_timeouts"])
    return metrics
