"""Real time: how late each control period's duties came back, as the simulator sees it.

The simulator is the valve driver. No rclpy: the simulator calls it with stamps and monotonic
times; benchmarks read its summary.
"""

from __future__ import annotations


def periods_elapsed(now_ns: int, origin_ns: int, period_ns: int) -> int:
    """Return the whole control periods from the grid's origin to ``now_ns``.

    The origin is a sample due at ``origin_ns``; the result is the number of the latest period that
    has begun. A tick that wakes late still counts the period it belongs to; only a wake-up a whole
    period late reveals a period without a sample.
    """
    return (now_ns - origin_ns) // period_ns


class CommandTiming:
    """For each published sensor stamp, when each commanding muscle's duty for it arrived.

    A period is late when a duty came more than one control period after its measurement's
    instant on the grid (after the next tick, which applies it), or never, or when it had no
    measurement at all (the simulator itself fell behind and stepped it with the held duties,
    :meth:`skipped`). Periods are scored once they are older than
    ``horizon_s`` (a duty after that counts as never).
    """

    def __init__(self, control_period_s: float, horizon_s: float = 0.1):
        self.period_s = control_period_s
        self.horizon_s = horizon_s
        # stamp_ns -> [sent monotonic s, {muscle index: latency s}, awaited indices]
        self.pending = {}
        self.latencies_s = []
        self.periods = 0
        self.late_periods = 0
        self.skipped_periods = 0

    def sensors_sent(self, stamp_ns: int, now_s: float, awaited) -> None:
        """Note the sensors for ``stamp_ns``, of the grid instant ``now_s`` [s, monotonic].

        ``awaited``: the muscles (0, 1) that must answer.
        """
        self.pending[stamp_ns] = [now_s, {}, tuple(awaited)]
        self._score(now_s - self.horizon_s)

    def skipped(self, count: int) -> None:
        """Record ``count`` control periods that passed without a measurement.

        Each is late: nothing could answer it.
        """
        self.skipped_periods += count
        self.periods += count
        self.late_periods += count

    def duty_arrived(self, stamp_ns: int, index: int, now_s: float) -> None:
        entry = self.pending.get(stamp_ns)
        if entry is not None and index not in entry[1]:
            entry[1][index] = now_s - entry[0]
            self.latencies_s.append(now_s - entry[0])

    def _score(self, older_than_s: float) -> None:
        # Stamps go out in time order and dicts keep insertion order: the old ones are at the
        # front.
        while self.pending:
            stamp, (sent_s, latencies, awaited) = next(iter(self.pending.items()))
            if sent_s >= older_than_s:
                break
            del self.pending[stamp]
            if not awaited:
                continue
            self.periods += 1
            if any(latencies.get(i, float("inf")) > self.period_s for i in awaited):
                self.late_periods += 1

    def summary(self, now_s: float, wall_s: float) -> dict:
        """Return the scored timing of the run so far.

        Periods (skipped ones included), late periods and their fraction, latency p50/p99/max [ms],
        measured periods per wall second.
        """
        self._score(now_s - self.period_s)
        latencies = sorted(self.latencies_s)

        def percentile(q: float) -> float | None:
            return (
                latencies[min(int(q * len(latencies)), len(latencies) - 1)] * 1e3
                if latencies
                else None
            )

        return {
            "periods": self.periods,
            "late_periods": self.late_periods,
            "skipped_periods": self.skipped_periods,
            "late_fraction": self.late_periods / self.periods if self.periods else None,
            "latency_p50_ms": percentile(0.5),
            "latency_p99_ms": percentile(0.99),
            "latency_max_ms": latencies[-1] * 1e3 if latencies else None,
            "achieved_rate_hz": (self.periods - self.skipped_periods) / wall_s
            if wall_s > 0
            else None,
        }
