"""rclpy glue: declare a node's ParameterSchema and keep a validated copy of the values.

Start-up values (``--params-file``, ``-p name:=value``, launch arguments) are
judged by the schema (ParameterSpec.check): if any is invalid, the node refuses
to start. DeclaredParameters raises InvalidStartupParameters, naming every
invalid parameter, its value and what is allowed, and node_runtime.run_node
turns that into one line and exit code 2. A valve driver next to people must
not run on defaults nobody chose.

An integer is accepted for a float parameter, at start and at run time, and
stored as a float: rclpy's static typing would refuse it (``duration_s:=10``
raised InvalidParameterTypeException before our check could accept it).

Values set at run time are validated the same way: an invalid one is rejected
with the schema's reason, counted in ``rejections``, and the old value stays.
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
from rclpy.parameter import Parameter

from pam_joint_control.schema.parameters import InvalidParameters, ParameterSchema


class InvalidStartupParameters(InvalidParameters):
    """Start-up values the node's schema refuses: the node must not start.

    ``node`` is the node, half built (run_node destroys it); ``problems`` one reason per value.
    """

    def __init__(self, node, problems):
        self.node = node
        super().__init__(problems, summary="invalid start-up parameters, not starting: ")


def _description(spec) -> str:
    unit = f" [{spec.unit}]" if spec.unit and spec.unit != "-" else ""
    return f"{spec.description}{unit}; allowed {spec.allowed()}"


def _descriptor(spec) -> ParameterDescriptor:
    """Return the descriptor the parameter keeps: statically typed, its range, read-only or not."""
    descriptor = ParameterDescriptor()
    descriptor.description = _description(spec)
    descriptor.type = Parameter.Type.from_parameter_value(spec.default).value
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


def _start_up_descriptor(spec) -> ParameterDescriptor:
    """Return the descriptor to declare a parameter with: dynamically typed, so that we decide.

    rclpy then hands over the start-up value whatever its type, and ParameterSpec.check judges
    it (and names what is allowed); the parameter gets its real descriptor right after.
    """
    descriptor = ParameterDescriptor(dynamic_typing=True)
    descriptor.description = _description(spec)
    return descriptor


class DeclaredParameters:
    """The values of a node's schema, kept valid; ``rejections`` counts refused run-time sets.

    Raises InvalidStartupParameters if any start-up value is invalid (every one named).
    """

    def __init__(self, node, schema: ParameterSchema, on_change=None):
        self.node = node
        self.schema = schema
        self.on_change = on_change
        self.rejections = 0
        self.values = {}
        problems = []
        for spec in schema:
            value = node.declare_parameter(
                spec.name, spec.default, _start_up_descriptor(spec)
            ).value
            reason = spec.check(value)
            if reason:
                problems.append(reason)
                continue
            value = spec.coerce(value)
            # The value checked, typed as the spec says (an int override becomes a float).
            node.set_descriptor(
                spec.name,
                _descriptor(spec),
                Parameter(spec.name, value=value).get_parameter_value(),
            )
            self.values[spec.name] = value
        if problems:
            raise InvalidStartupParameters(node, problems)
        node.add_pre_set_parameters_callback(self._integers_as_floats)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def __getitem__(self, name):
        return self.values[name]

    def _integers_as_floats(self, parameters) -> list:
        """Turn an integer set on a float parameter (``ros2 param set ... gain 1``) into a float.

        Before rclpy's type check, which would refuse it; rclpy concatenates what every pre-set
        callback returns, so this is the node's only one.
        """
        converted = []
        for parameter in parameters:
            spec = self.schema.specs.get(parameter.name)
            if (
                spec is not None
                and spec.value_type is float
                and parameter.type_ is Parameter.Type.INTEGER
            ):
                parameter = Parameter(
                    parameter.name, Parameter.Type.DOUBLE, float(parameter.value)
                )
            converted.append(parameter)
        return converted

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
            self.values[parameter.name] = spec.coerce(parameter.value)
            changed.append(parameter.name)
        if changed and self.on_change is not None:
            self.on_change(changed)
