"""Declare :class:`~iprompt_ros.params.PlannerParams` as ROS parameters, with descriptors and ranges."""

from __future__ import annotations

from typing import Any, Callable, Collection

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                               SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from iprompt_ros.errors import ParameterError
from iprompt_ros.params import PlannerParams, describe


def descriptor(name: str, value: Any, description: str, low: float | None = None, high: float | None = None,
               choices: tuple | None = None) -> ParameterDescriptor:
    """A ParameterDescriptor whose range ROS itself enforces (scalars), described for ``ros2 param``."""
    text = description + (f' (one of {list(choices)})' if choices else '')
    if low is not None and high is not None and not isinstance(value, (bool, list, tuple)):
        text += f' [{low}, {high}]'
        if isinstance(value, int):
            return ParameterDescriptor(name=name, description=text,
                                       integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
        return ParameterDescriptor(name=name, description=text,
                                   floating_point_range=[FloatingPointRange(from_value=float(low),
                                                                            to_value=float(high), step=0.0)])
    if low is not None and high is not None:
        text += f' [{low}, {high}] each'
    return ParameterDescriptor(name=name, description=text)


def _as_double(parameter: Parameter) -> Parameter:
    """``parameter`` with integer values as doubles (INTEGER -> DOUBLE, INTEGER_ARRAY -> DOUBLE_ARRAY)."""
    if parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if parameter.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in parameter.value])
    return parameter


_DOUBLES = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY)


def _is_double(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return bool(value) and all(isinstance(v, float) for v in value)
    return isinstance(value, float)


def declare(node: Node, name: str, value: Any, meta: ParameterDescriptor) -> None:
    """``node.declare_parameter``, where an integer given at start sets a double parameter.

    ROS types ``-p real_time_factor:=0`` (and ``x: 1`` in a params file) as an integer, which a
    parameter declared with a double default refuses ("Wrong parameter type"): the start value is
    turned into a double first. :func:`accept_integers_for_doubles` does the same for later changes.
    """
    overrides = getattr(node, '_parameter_overrides', {})      # rclpy keeps the start values there
    if name in overrides and _is_double(value):
        overrides[name] = _as_double(overrides[name])
    node.declare_parameter(name, value, meta)


def accept_integers_for_doubles(node: Node) -> None:
    """Integer values set at run time (``ros2 param set /node x 1``) become doubles for double parameters."""
    def coerce(parameters: list[Parameter]) -> list[Parameter]:
        return [_as_double(p) if node.has_parameter(p.name)
                and node.describe_parameter(p.name).type in _DOUBLES else p for p in parameters]

    node.add_pre_set_parameters_callback(coerce)


def declare_planner_parameters(node: Node, defaults: PlannerParams,
                               read_only: Collection[str] = ()) -> None:
    """Declare every planner parameter on ``node`` with its default, description and range.

    Values given on the command line or in a ``--params-file`` (config/planner.yaml) override the
    defaults, as for any ROS parameter. Names in ``read_only`` are set at start only: ROS refuses a
    change at run time with the reason.
    """
    for name, value in defaults.to_flat().items():
        meta = describe(name)
        desc = descriptor(name, value, meta['description'], meta['low'], meta['high'], meta['choices'])
        if name in read_only:
            desc.read_only = True
            desc.description += ' (read-only: set at start)'
        declare(node, name, value, desc)


def planner_parameters(node: Node, defaults: PlannerParams) -> PlannerParams:
    """The node's current planner parameters; ParameterError if they do not form valid parameters."""
    flat = {name: node.get_parameter(name).value for name in defaults.to_flat()}
    return PlannerParams.from_flat(flat, base=defaults)


def apply_changes(current: PlannerParams, changes: list[Parameter],
                  build: Callable[[PlannerParams], Any] | None = None
                  ) -> tuple[PlannerParams | None, Any, SetParametersResult]:
    """Validate a batch of parameter changes against the planner's own rules, as a whole.

    ``build`` makes what the new parameters are for (the planner node: its planner, tried on reference
    scenes, see :func:`iprompt_ros.plan_checks.build_planner`) and raises ParameterError if it cannot.
    Returns the new parameters and what ``build`` built (both None when nothing of the planner changed,
    or when refused) and the result to hand back to ROS: refused with the reason when any change is
    invalid or the set cannot be built, and then nothing changes.
    """
    known = current.to_flat()
    flat = {p.name: p.value for p in changes if p.name in known}
    if not flat:
        return None, None, SetParametersResult(successful=True)
    try:
        updated = PlannerParams.from_flat(flat, base=current)
        built = build(updated) if build is not None else None
    except (ParameterError, TypeError, ValueError) as exc:
        return None, None, SetParametersResult(successful=False, reason=str(exc))
    return updated, built, SetParametersResult(successful=True)
