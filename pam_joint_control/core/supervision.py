"""Watchdogs and the setpoint supervisor: what the loop does when an input goes quiet (no rclpy).

Times are seconds on whatever clock the caller uses (wall for watchdogs of
message arrival, stamps for the setpoint's age), so the same code serves
lockstep and real time.
"""

from __future__ import annotations

from pam_joint_control.core.references import quintic_blend

SAFE_VALVE_STATES = ("hold", "vent")


def safe_duties(state: str):
    """Return (inlet, exhaust) of a safe valve state.

    The states are hold (both closed: the muscle keeps its air) or vent.
    """
    if state not in SAFE_VALVE_STATES:
        raise ValueError(f"safe valve state {state!r} not in {SAFE_VALVE_STATES}")
    return (0.0, 0.0) if state == "hold" else (0.0, 1.0)


class Watchdog:
    """Trips when ``feed`` has not been called for ``timeout_s``; armed by the first feed."""

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self.last_fed_s = None
        self.tripped = False
        self.trips = 0

    def feed(self, now_s: float) -> bool:
        """Fresh input at ``now_s``; True if this ends a trip (the input came back)."""
        self.last_fed_s = now_s
        recovered = self.tripped
        self.tripped = False
        return recovered

    def check(self, now_s: float) -> bool:
        """Return True exactly when the watchdog trips at this check."""
        if self.tripped or self.last_fed_s is None or now_s - self.last_fed_s <= self.timeout_s:
            return False
        self.tripped = True
        self.trips += 1
        return True


FRESH, HOLDING, RAMPING_TO_SAFE, RECOVERING = "fresh", "holding", "ramping_to_safe", "recovering"


def blend(start, end, weight: float, weight_rate_per_s: float):
    """Blend two setpoints of one type (setpoints.py) field-wise: values and (consistently) rates.

    Fields come in (value, rate) pairs as in JointSetpoint; tuples of values and tuples of rates
    (MuscleForceSetpoint) blend element-wise.
    """
    names = start._fields
    result = {}
    for value_name, rate_name in zip(names[0::2], names[1::2]):
        a, b = getattr(start, value_name), getattr(end, value_name)
        ra, rb = getattr(start, rate_name), getattr(end, rate_name)
        if isinstance(a, tuple):
            result[value_name] = tuple((1 - weight) * x + weight * y for x, y in zip(a, b))
            result[rate_name] = tuple(
                (1 - weight) * rx + weight * ry + (y - x) * weight_rate_per_s
                for x, y, rx, ry in zip(a, b, ra, rb)
            )
        else:
            result[value_name] = (1 - weight) * a + weight * b
            result[rate_name] = (1 - weight) * ra + weight * rb + (b - a) * weight_rate_per_s
    return start._replace(**result)


def still(setpoint):
    """Return the same setpoint with every rate set to zero (a held value does not move)."""
    names = setpoint._fields
    return setpoint._replace(
        **{
            name: (
                tuple(0.0 for _ in getattr(setpoint, name))
                if isinstance(getattr(setpoint, name), tuple)
                else 0.0
            )
            for name in names[1::2]
        }
    )


def _unchanged(setpoint):
    return setpoint


class SetpointSupervisor:
    """The allocator's rule for a setpoint that stops coming.

    A setpoint up to ``timeout_s`` old is fresh. Older, the last output is held (rates zero) for
    ``hold_s``, then blends over ``ramp_s`` to ``safe`` (ramping_to_safe). When setpoints come
    back, the output blends from wherever it was to the fresh setpoint (recovering), so no target
    jumps, over as long as the setpoints were missing, at most ``ramp_s``: after a hiccup of 60 ms
    (a loaded machine) the output is back on the setpoint at about the setpoint's own pace, instead
    of tracking a two-second blend.

    A command that stands for a setpoint of another kind, and means something only at the step's
    own state (mode impedance: a spring about theta_d that is a torque only at the measured angle),
    is held as it came: ``effective``'s ``resolve`` turns it into the kind of ``safe`` at this
    step, for the blends (ramp to safe, recovery) and by the caller for a held or fresh one. So a
    held spring stays a spring, re-evaluated at each angle, not the torque of its last step.
    """

    def __init__(self, timeout_s: float, hold_s: float, ramp_s: float, safe):
        self.configure(timeout_s, hold_s, ramp_s, safe)
        self.state = FRESH
        self.last_output = None
        self.stale_from = None
        self.stale_stamp_s = 0.0  # stamp of the setpoint that went stale: the outage began there
        self.recover_from = None
        self.recover_start_s = 0.0
        self.recover_s = self.ramp_s

    def configure(self, timeout_s: float, hold_s: float, ramp_s: float, safe) -> None:
        """Set new limits and safe setpoint.

        The state (and a hold or blend under way) carries on.
        """
        self.timeout_s = timeout_s
        self.hold_s = hold_s
        self.ramp_s = max(ramp_s, 1e-9)
        self.safe = safe

    def effective(self, now_s: float, setpoint, setpoint_time_s: float, resolve=None):
        """Return the setpoint to allocate at ``now_s``.

        ``setpoint`` is the newest one, stamped ``setpoint_time_s``. ``resolve(setpoint)``
        (default: itself) gives a setpoint of ``safe``'s kind at this step; blends are made
        between resolved ones, while a fresh or held one is returned as it came (the caller
        resolves it).
        """
        if resolve is None:
            resolve = _unchanged
        age = now_s - setpoint_time_s
        if age <= self.timeout_s:
            if self.state in (HOLDING, RAMPING_TO_SAFE):
                self.recover_from, self.recover_start_s = self.last_output, now_s
                self.recover_s = min(self.ramp_s, max(now_s - self.stale_stamp_s, 1e-3))
            output, self.state = setpoint, FRESH
            if self.recover_from is not None:
                weight, weight_rate = quintic_blend(
                    (now_s - self.recover_start_s) / self.recover_s
                )
                if weight < 1.0:
                    output = blend(
                        resolve(self.recover_from),
                        resolve(setpoint),
                        weight,
                        weight_rate / self.recover_s,
                    )
                    self.state = RECOVERING
                else:
                    self.recover_from = None
        else:
            if self.state not in (HOLDING, RAMPING_TO_SAFE):
                self.stale_from = still(
                    self.last_output if self.last_output is not None else setpoint
                )
                self.recover_from = None
                self.stale_stamp_s = setpoint_time_s
            weight, weight_rate = quintic_blend((age - self.timeout_s - self.hold_s) / self.ramp_s)
            if weight == 0.0:
                output, self.state = self.stale_from, HOLDING
            else:
                output = blend(
                    resolve(self.stale_from), self.safe, weight, weight_rate / self.ramp_s
                )
                self.state = RAMPING_TO_SAFE
        self.last_output = output
        return output
