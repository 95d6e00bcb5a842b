"""
ROS parameters from the core schema: declared, validated whole, listed by ``--help``.

Each :class:`~vspeed_ros.core.pipeline.params.ParamSpec` becomes a ROS parameter of
the same dotted name with a ``ParameterDescriptor`` (description, range,
read-only). A node's own plumbing parameters (QoS, topics, files) are specs
too, all read-only. Updates are validated whole by the core's pure
:func:`~vspeed_ros.core.pipeline.params.validate_params` in an ``on_set_parameters``
callback: an invalid set is rejected with the reason and nothing of it is
applied.
"""

import math
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, \
    ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from vspeed_ros.core.pipeline.params import ParamSpec, validate_params


# Largest magnitude a ROS range end may take (int64 / finite double).
_INT_LIMIT = 2 ** 62
_FLOAT_LIMIT = 1e300


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """
    Build the ROS ``ParameterDescriptor`` of a spec.

    Parameters
    ----------
    spec : ParamSpec
        The parameter.

    Returns
    -------
    rcl_interfaces.msg.ParameterDescriptor
        Description, read-only flag, and an ``IntegerRange`` or
        ``FloatingPointRange`` for numbers with a range; the allowed choices
        or element range of strings and arrays in ``additional_constraints``.

    """
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    low = -math.inf if spec.min is None else spec.min
    high = math.inf if spec.max is None else spec.max
    if spec.kind == 'int' and (spec.min is not None or spec.max is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=int(max(low, -_INT_LIMIT)), to_value=int(min(high, _INT_LIMIT)), step=0)]
    elif spec.kind == 'float' and (spec.min is not None or spec.max is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(max(low, -_FLOAT_LIMIT)), to_value=float(min(high, _FLOAT_LIMIT)),
            step=0.0)]
    elif spec.kind == 'str' and spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif spec.kind == 'float_array' and (spec.min is not None or spec.max is not None):
        descriptor.additional_constraints = f'each element in [{low}, {high}]'
    return descriptor


def _declare_value(spec: ParamSpec) -> Any:
    """Return what declare_parameter takes for a spec's default (arrays: a static type)."""
    if spec.kind == 'float_array':
        # An empty list has no ROS type: declare the type, the default stays ours.
        return Parameter.Type.DOUBLE_ARRAY if not spec.default else [
            float(x) for x in spec.default]
    return spec.default


def declare_specs(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """
    Declare parameters from specs and return their values (overrides applied).

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    specs : sequence of ParamSpec
        What to declare.

    Returns
    -------
    dict
        ``{name: value}``; a double array left unset is its default, as a
        tuple; other arrays are tuples too.

    Raises
    ------
    ValueError
        When an override has the wrong type or is out of range (the message
        names the parameter), or a string is not among its choices.

    """
    values: dict[str, Any] = {}
    for spec in specs:
        try:
            node.declare_parameter(spec.name, _declare_value(spec), parameter_descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
            raise ValueError(f'parameter {spec.name}: {err}') from err
        values[spec.name] = current_value(node, spec)
        if spec.choices and values[spec.name] not in spec.choices:
            raise ValueError(f'parameter {spec.name}: {values[spec.name]!r} is not one of '
                             f'{", ".join(spec.choices)}')
    return values


def current_value(node: Node, spec: ParamSpec) -> Any:
    """
    Return a declared parameter's value, arrays as tuples, unset as the default.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    spec : ParamSpec
        The parameter.

    Returns
    -------
    object
        Its value.

    """
    try:
        value = node.get_parameter(spec.name).value
    except ParameterUninitializedException:
        return spec.default
    if spec.kind == 'float_array':
        return tuple(float(x) for x in value)
    return value


class CoreParameters:
    """
    The core parameters of one node: declared, validated, updated atomically.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to declare them on.
    specs : sequence of ParamSpec
        The core specs the node uses (see :func:`core_specs`).
    apply : callable
        ``apply(values)`` with the complete validated set (every core
        parameter, :func:`~vspeed_ros.core.pipeline.params.validate_params` output),
        at start and on each accepted update; it rebuilds the node's core
        step. A ``ValueError`` it raises rejects the update.

    Raises
    ------
    ValueError
        When the start values (defaults and overrides) are invalid.

    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec],
                 apply: Callable[[dict[str, Any]], None]) -> None:
        self._node = node
        self._names = {spec.name for spec in specs}
        self._apply = apply
        given = declare_specs(node, specs)
        self.values = validate_params(given)
        apply(self.values)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """
        Validate a whole parameter update and apply it, or reject it with the reason.

        Parameters
        ----------
        parameters : list of rclpy.parameter.Parameter
            The update (ROS has already checked types, ranges, read-only).

        Returns
        -------
        rcl_interfaces.msg.SetParametersResult
            Successful, or not with the validation message as the reason.

        """
        update = {}
        for parameter in parameters:
            if parameter.name in self._names:
                value = parameter.value
                if parameter.type_ == Parameter.Type.DOUBLE_ARRAY:
                    value = tuple(float(x) for x in value)
                update[parameter.name] = value
        if not update:
            return SetParametersResult(successful=True)
        try:
            values = validate_params(update, base=self.values)
            self._apply(values)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values = values
        self._node.get_logger().info(
            'parameters updated: ' + ', '.join(f'{k}={v!r}' for k, v in sorted(update.items())))
        return SetParametersResult(successful=True)


def format_parameters(specs: Sequence[ParamSpec]) -> str:
    """
    Return the parameter table a node's ``--help`` prints.

    Parameters
    ----------
    specs : sequence of ParamSpec
        The node's parameters.

    Returns
    -------
    str
        One entry per parameter: name, type, default, range or choices,
        read-only, and the description.

    """
    lines = ['parameters (set with --ros-args -p name:=value or --params-file FILE):']
    for spec in specs:
        default = list(spec.default) if spec.kind == 'float_array' else spec.default
        limits = ''
        if spec.choices:
            limits = ', one of ' + '|'.join(spec.choices)
        elif spec.min is not None or spec.max is not None:
            low = '-inf' if spec.min is None else f'{spec.min:g}'
            high = 'inf' if spec.max is None else f'{spec.max:g}'
            limits = f', range [{low}, {high}]'
        flag = ', read-only' if spec.read_only else ''
        lines.append(f'  {spec.name} ({spec.kind}, default {default!r}{limits}{flag})')
        lines.append(f'      {spec.description}')
    return '\n'.join(lines)
