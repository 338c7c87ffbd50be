"""A node's health: named conditions with a level, and counters (no rclpy).

The diagnostics glue turns this into diagnostic_msgs/DiagnosticStatus; the
levels are the same numbers (OK 0, WARN 1, ERROR 2, STALE 3).
"""

from __future__ import annotations

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


class Health:
    def __init__(self):
        self.conditions = {}  # key -> (level, message)
        self.counters = {}  # name -> number

    def set(self, key: str, level: int, message: str) -> None:
        self.conditions[key] = (level, message)

    def clear(self, key: str) -> None:
        self.conditions.pop(key, None)

    def summary(self):
        """(worst level, the messages at that level joined) or (OK, 'ok')."""
        if not self.conditions:
            return OK, "ok"
        worst = max(level for level, _ in self.conditions.values())
        return worst, "; ".join(
            message for level, message in self.conditions.values() if level == worst
        )
