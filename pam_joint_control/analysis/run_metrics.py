"""A recorded run's signals on one time base, and its metrics.json, from the bag alone.

``run_signals`` puts reference, true and measured signals on the stamps of
``plant/true_state`` (one per control step); ``run_metrics`` scores them and
the plots draw them, so both read the bag the same way. Tracking errors come
from the simulator's true state and, with suffix ``_measured``, from the
sensors (load cells for torque; pressure sensors and encoder-derived lengths
for stiffness), each against the setpoint at the same stamp, after
``settle_s`` over a whole number of PWM periods (metrics.evaluation_window).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pam_joint_control.analysis.bag_reader import BagContents, BagError
from pam_joint_control.analysis.metrics import joint_tracking_metrics, tracking_metrics
from pam_joint_control.core.muscle import joint_stiffness, muscle_stiffness
from pam_joint_control.schema.node_parameters import MODEL, geometry_from

SETTLE_S = 1.0
PWM_PERIOD_S = 1.0 / 400.0


@dataclass
class RunSignals:
    """Signals of a run at each control step; ``time_s`` starts at the first step."""

    time_s: np.ndarray
    description: dict
    signals: dict = field(default_factory=dict)

    @property
    def joint_mode(self) -> bool:
        return "torque_ref" in self.signals


def values_on_stamps(series, column: str, stamps_ns: np.ndarray) -> np.ndarray:
    """``column`` of ``series`` at ``stamps_ns`` (exact where stamps coincide, else linear).

    Samples that are not finite or lie outside the run's stamps (what a broken or foreign
    publisher sent, which the nodes rejected) are left out.
    """
    values = series.column(column)
    keep = (
        np.isfinite(values)
        & (series.stamp_ns >= stamps_ns[0])
        & (series.stamp_ns <= stamps_ns[-1])
    )
    if not keep.any():
        raise BagError(f"no usable samples of {column} in the run's time span")
    stamps, values = series.stamp_ns[keep], values[keep]
    order = np.argsort(stamps, kind="stable")
    return np.interp(stamps_ns, stamps[order], values[order])


def run_signals(bag: BagContents) -> RunSignals:
    model = {spec.name: spec.default for spec in MODEL}
    model.update(bag.description.get("model", {}))
    geometry = geometry_from(model)
    truth = bag.series("plant/true_state")
    if truth.stamp_ns.size < 2:
        raise BagError(
            f"{bag.path}: plant/true_state has {truth.stamp_ns.size} messages; nothing to evaluate"
        )
    order = np.argsort(truth.stamp_ns, kind="stable")
    stamps = truth.stamp_ns[order]
    run = RunSignals((stamps - stamps[0]) * 1e-9, dict(bag.description, model=model))
    s = run.signals
    for name in truth.fields:
        s[f"true_{name}"] = truth.column(name)[order]
    joint_states = bag.series("joint_states")
    s["measured_angle_rad"] = values_on_stamps(joint_states, "position", stamps)
    s["measured_torque_nm"] = values_on_stamps(joint_states, "effort", stamps)
    for i in (1, 2):
        sensors = bag.series(f"muscle_{i}/sensors")
        s[f"measured_pressure_{i}_pa"] = values_on_stamps(sensors, "pressure_pa", stamps)
        s[f"measured_force_{i}_n"] = values_on_stamps(sensors, "force_n", stamps)
        target = bag.series(f"muscle_{i}/target")
        for column in ("force_n", "pressure_pa", "length_m"):
            s[f"target_{column.split('_')[0]}_{i}"] = values_on_stamps(target, column, stamps)
        duty = bag.series(f"muscle_{i}/valve_duty")
        s[f"inlet_duty_{i}"] = values_on_stamps(duty, "inlet_duty", stamps)
        s[f"exhaust_duty_{i}"] = values_on_stamps(duty, "exhaust_duty", stamps)
    s["measured_stiffness_nm_per_rad"] = joint_stiffness(
        muscle_stiffness(s["measured_pressure_1_pa"], s["target_length_1"], geometry),
        muscle_stiffness(s["measured_pressure_2_pa"], s["target_length_2"], geometry),
        geometry,
    )
    if bag.has("joint_setpoint"):
        setpoint = bag.series("joint_setpoint")
        s["torque_ref"] = values_on_stamps(setpoint, "torque_nm", stamps)
        s["stiffness_ref"] = values_on_stamps(setpoint, "stiffness_nm_per_rad", stamps)
    if bag.has("muscle_force_setpoint"):
        setpoint = bag.series("muscle_force_setpoint")
        s["force_1_ref"] = values_on_stamps(setpoint, "force_1_n", stamps)
        s["force_2_ref"] = values_on_stamps(setpoint, "force_2_n", stamps)
    run.receive_span_s = float((truth.receive_ns.max() - truth.receive_ns.min()) * 1e-9)
    status = bag.series("plant/status")
    run.counters = dict(zip(status.fields, status.values[np.argmax(status.stamp_ns)]))
    return run


def run_metrics(
    bag: BagContents, settle_s: float = SETTLE_S, pwm_period_s: float = PWM_PERIOD_S
) -> dict:
    run = run_signals(bag)
    description, s, t, counters = run.description, run.signals, run.time_s, run.counters
    metrics = {
        "scenario": description.get("scenario", "unknown"),
        "duty_map": description.get("duty_map", "unknown"),
        "clock_mode": description.get("clock_mode", "unknown"),
        "duration_s": float(t[-1]),
        "control_steps": int(counters["steps"]),
        "wall_s": run.receive_span_s,
        "settle_s": settle_s,
    }
    metrics["real_time_factor"] = (
        metrics["duration_s"] / metrics["wall_s"] if metrics["wall_s"] > 0 else float("nan")
    )
    if run.joint_mode:
        metrics.update(joint_tracking_metrics(t, s, settle_s, pwm_period_s))
    else:
        reference = s.get("force_1_ref", s["target_force_1"])
        metrics.update(
            tracking_metrics(
                "force_1", "n", t, reference, s["true_force_1_n"], settle_s, pwm_period_s
            )
        )
        metrics.update(
            tracking_metrics(
                "force_1",
                "n",
                t,
                reference,
                s["measured_force_1_n"],
                settle_s,
                pwm_period_s,
                "_measured",
            )
        )
    metrics["max_pressure_kpa"] = float(counters["max_pressure_pa"]) / 1e3
    metrics["supply_pressure_kpa"] = float(description["model"]["supply_pressure_pa"]) / 1e3
    metrics["valves_both_open_steps"] = int(
        counters["both_open_commands"] + counters["both_open_physical_steps"]
    )
    metrics["rejected_duty_commands"] = int(counters["rejected_duty_commands"])
    metrics["lockstep_timeouts"] = int(counters["lockstep_timeouts"])
    return metrics
