"""rclpy glue: declare a node's ParameterSchema and keep a validated copy of the values.

Invalid values, from YAML at start-up or set at run time, are rejected with
the schema's reason (naming parameter, value and range); at start-up the
default is kept and the rejection logged, at run time the old value stays.
Accepted changes land in ``values`` between callbacks, that is between
control steps, and ``on_change`` is called with the changed names.
"""

from __future__ import annotations

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from pam_joint_control.schema.parameters import ParameterSchema


def _descriptor(spec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor()
    unit = f" [{spec.unit}]" if spec.unit and spec.unit != "-" else ""
    descriptor.description = f"{spec.description}{unit}; allowed {spec.allowed()}"
    descriptor.read_only = spec.read_only
    if spec.minimum is not None and spec.maximum is not None:
        if spec.value_type is float:
            descriptor.floating_point_range = [
                FloatingPointRange(
                    from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0
                )
            ]
        elif spec.value_type is int:
            descriptor.integer_range = [
                IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)
            ]
    return descriptor


class DeclaredParameters:
    """The values of a node's schema, kept valid; ``rejections`` counts refused sets."""

    def __init__(self, node, schema: ParameterSchema, on_change=None):
        self.node = node
        self.schema = schema
        self.on_change = on_change
        self.rejections = 0
        self.values = {}
        for spec in schema:
            descriptor = _descriptor(spec)
            try:
                parameter = node.declare_parameter(spec.name, spec.default, descriptor)
                value = parameter.value
            except (
                InvalidParameterValueException,
                InvalidParameterTypeException,
                TypeError,
            ) as error:
                parameter = node.declare_parameter(
                    spec.name, spec.default, descriptor, ignore_override=True
                )
                value = parameter.value
                self._reject(f"start-up value rejected, default kept: {error}")
            reason = spec.check(value)
            if reason:
                self._reject(f"start-up value rejected, default {spec.default!r} kept: {reason}")
                value = spec.default
            self.values[spec.name] = float(value) if spec.value_type is float else value
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _reject(self, reason: str) -> None:
        self.rejections += 1
        self.node.get_logger().error(reason)

    def __getitem__(self, name):
        return self.values[name]

    def _validate(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name not in self.schema:
                continue  # use_sim_time and other rclpy-owned parameters
            reason = self.schema.check(parameter.name, parameter.value)
            if reason:
                self.rejections += 1
                self.node.get_logger().warning(f"parameter change rejected: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        changed = []
        for parameter in parameters:
            spec = self.schema.specs.get(parameter.name)
            if spec is None:
                continue
            self.values[parameter.name] = (
                float(parameter.value) if spec.value_type is float else parameter.value
            )
            changed.append(parameter.name)
        if changed and self.on_change is not None:
            self.on_change(changed)
