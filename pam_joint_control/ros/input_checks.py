"""Counting and rate-limited reporting of rejected inputs (shared by the nodes)."""

from __future__ import annotations

import math
import time
from collections import Counter

from pam_joint_msgs_py.topics import LayoutError

# A message stamped further ahead of the node's clock than this is refused: one bogus future stamp
# would otherwise out-rank every genuine message after it (newest stamp wins).
FUTURE_ALLOWANCE_NS = 500_000_000


def all_finite(values) -> bool:
    return all(map(math.isfinite, values))


class RejectionLog:
    """Counts rejections per reason; logs each reason at most once per ``period_s``."""

    def __init__(self, logger, period_s: float = 1.0):
        self.logger = logger
        self.period_s = period_s
        self.counts = Counter()
        self._last_logged = {}
        self.last_rejection = -math.inf  # time.monotonic() of the newest rejection
        self._future_horizon_ns = -math.inf  # clock reading + allowance, reused for a few checks
        self._horizon_uses_left = 0

    def reject(self, topic: str, reason: str) -> None:
        key = f"{topic}: {reason}"
        self.counts[key] += 1
        now = time.monotonic()
        self.last_rejection = now
        if now - self._last_logged.get(key, -math.inf) >= self.period_s:
            self._last_logged[key] = now
            self.logger.warning(f"rejected message on {key} (total {self.counts[key]})")

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def report(self, health, window_s: float = 1.0) -> None:
        """Report to ``health``: ERROR while a rejection happened within ``window_s``.

        The total goes in as a counter.
        """
        from pam_joint_control.core.health import ERROR

        health.counters["rejected_messages"] = self.total
        if time.monotonic() - self.last_rejection <= window_s:
            latest = max(self._last_logged, key=self._last_logged.get)
            health.set("rejected_input", ERROR, f"rejecting input ({latest})")
        else:
            health.clear("rejected_input")

    def from_the_future(self, topic_name: str, stamp_ns: int, now_ns: int) -> bool:
        """Return whether ``stamp_ns`` is more than FUTURE_ALLOWANCE_NS ahead of ``now_ns``.

        A True is counted as a rejection.
        """
        if stamp_ns > now_ns + FUTURE_ALLOWANCE_NS:
            self.reject(topic_name, "stamp too far in the future")
            return True
        return False

    def from_the_future_of(self, topic_name: str, stamp_ns: int, clock, reuse: int = 100) -> bool:
        """Check from_the_future against ``clock``, the node's rclpy Clock, read only when needed.

        The clock is read again only when ``stamp_ns`` passes the last reading's horizon or after
        ``reuse`` checks: a reading costs more than the control step's own arithmetic, and genuine
        stamps nearly always fall inside the horizon.
        """
        self._horizon_uses_left -= 1
        if stamp_ns <= self._future_horizon_ns and self._horizon_uses_left > 0:
            return False
        now_ns = clock.now().nanoseconds
        self._future_horizon_ns, self._horizon_uses_left = now_ns + FUTURE_ALLOWANCE_NS, reuse
        return self.from_the_future(topic_name, stamp_ns, now_ns)

    def decode(self, topic, data: bytes):
        """Return (stamp_ns, values) of a serialized array message of ``topic``, or None.

        None once rejected and counted: it rejects another layout and any non-finite value.
        """
        try:
            stamp_ns, values = topic.layout.deserialize(data)
        except LayoutError as error:
            self.reject(topic.name, str(error))
            return None
        if not all_finite(values):
            self.reject(topic.name, "non-finite value")
            return None
        return stamp_ns, values
