"""Parameters declared once: type, default, range, unit, description; validation derived from it.

The rclpy glue (declared_parameters.py) declares ROS parameters from these specs,
refuses to start a node on any value :meth:`ParameterSpec.check` rejects and
rejects invalid sets at run time with the same reason; docs/parameters.md is
printed from the same specs. An integer is a valid value of a float parameter
(``duration_s:=10``), stored as a float (:meth:`ParameterSpec.coerce`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class InvalidParameters(ValueError):
    """Values their specs refuse; ``problems`` holds one reason per value, each naming it all."""

    def __init__(self, problems, summary: str = ""):
        self.problems = tuple(problems)
        super().__init__(summary + "; ".join(self.problems))


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter. The type is the default's type (bool, int, float or str).

    Attributes:
        minimum, maximum: inclusive bounds for numbers (None: unbounded).
        choices: allowed values for strings (empty: any).
        read_only: fixed once the node runs (topology, geometry).
    """

    name: str
    default: object
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple = ()
    read_only: bool = False

    @property
    def value_type(self) -> type:
        return type(self.default)

    def allowed(self) -> str:
        """Return the allowed range or set, in words."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.value_type is bool:
            return "true or false"
        if self.value_type is str:
            return "any string"
        low = "-inf" if self.minimum is None else f"{self.minimum:g}"
        high = "inf" if self.maximum is None else f"{self.maximum:g}"
        return f"[{low}, {high}]"

    def check(self, value) -> str:
        """'' if ``value`` is acceptable, else the reason, naming parameter, value and range."""
        expected = self.value_type
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        # "-" marks a dimensionless number in the tables; in a sentence it reads as a stray dash.
        allowed = f"{self.allowed()} {self.unit if self.unit != '-' else ''}".rstrip()
        if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
            return (
                f"{self.name}={value!r} has type {type(value).__name__}, "
                f"expected {expected.__name__}; allowed {allowed}"
            )
        if expected in (int, float):
            if not math.isfinite(value):
                return f"{self.name}={value!r} is not finite; allowed {allowed}"
            if (self.minimum is not None and value < self.minimum) or (
                self.maximum is not None and value > self.maximum
            ):
                return f"{self.name}={value!r} outside {allowed}"
        if self.choices and value not in self.choices:
            return f"{self.name}={value!r} is not {self.allowed()}"
        return ""

    def coerce(self, value):
        """Return a value :meth:`check` accepted in the spec's type (an int given for a float)."""
        return float(value) if self.value_type is float else value


class ParameterSchema:
    """An ordered set of specs for one node."""

    def __init__(self, *groups):
        self.specs = {}
        for group in groups:
            for spec in group:
                self.specs[spec.name] = spec

    def __iter__(self):
        return iter(self.specs.values())

    def __contains__(self, name) -> bool:
        return name in self.specs

    def defaults(self) -> dict:
        return {spec.name: spec.default for spec in self}

    def check(self, name: str, value) -> str:
        spec = self.specs.get(name)
        return f"unknown parameter {name!r}" if spec is None else spec.check(value)

    def resolve(self, overrides: dict) -> dict:
        """Defaults updated by ``overrides``; raises InvalidParameters naming every invalid one."""
        values = self.defaults()
        problems = [self.check(name, value) for name, value in overrides.items()]
        problems = [p for p in problems if p]
        if problems:
            raise InvalidParameters(problems)
        for name, value in overrides.items():
            values[name] = self.specs[name].coerce(value)
        return values

    def markdown_table(self) -> str:
        lines = [
            "| parameter | default | unit | range | live | description |",
            "|---|---|---|---|---|---|",
        ]
        for spec in self:
            lines.append(
                f"| `{spec.name}` | `{spec.default!r}` | {spec.unit or '-'} | {spec.allowed()} | "
                f"{'no' if spec.read_only else 'yes'} | {spec.description} |"
            )
        return "\n".join(lines)
