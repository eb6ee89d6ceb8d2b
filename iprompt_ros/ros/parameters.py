"""Declare :class:`~iprompt_ros.params.PlannerParams` as ROS parameters, with descriptors and ranges."""

from __future__ import annotations

from typing import Any, Callable, Collection

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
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
        node.declare_parameter(name, value, desc)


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
