"""planner_node's parameters beyond their declaration.

A set is accepted only if the planner it makes is within the plan budget and plans the reference
scenes within ``plan_tolerance``, and the ``detection_frame`` transform it gives is one
(:func:`check_change`); the plan budget and that transform of the node's values
(:func:`plan_budget`, :func:`static_transform`).

``value(name)`` stands for the node's current value of a parameter
(``node.get_parameter(name).value``), so that all of it is tested without a node.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from iprompt_ros.errors import ParameterError
from iprompt_ros.frames import FrameTransform
from iprompt_ros.params import PlannerParams
from iprompt_ros.plan_checks import PlanBudget, build_planner
from iprompt_ros.ros.detections import TRANSFORM_PARAMETERS
from iprompt_ros.ros.declare import apply_changes
from iprompt_ros.scene import Scene

#: Scenes every parameter set is tried on before it is accepted (bundled, each with a ripe
#: ``target``): two pushes (five MP2 interior via-points), and none.
REFERENCE_SCENES = ('fig7b', 'c_i_below')
#: Node parameters that shape the planner check: a change rebuilds and re-tries the planner.
CHECK_PARAMETERS = ('plan_memory_limit', 'plan_work_limit', 'plan_tolerance')

Value = Callable[[str], Any]


def _with(changes: Mapping[str, Any], value: Value) -> Value:
    return lambda name: changes[name] if name in changes else value(name)


def plan_budget(value: Value) -> PlanBudget:
    """Return the plan budget of the parameters ``value`` gives."""
    return PlanBudget(
        bytes=value('plan_memory_limit') * 2**20, flops=value('plan_work_limit') * 1e9
    )


def static_transform(value: Value, frame_id: str) -> FrameTransform | None:
    """Return the detection_frame -> ``frame_id`` transform of the parameters.

    None without a detection_frame. ParameterError if the values are not a transform.
    """
    child = value('detection_frame')
    if not child:
        return None
    return FrameTransform.from_values(frame_id, child, value('detection_translation'),
                                      value('detection_rotation'))


def check_change(
    params: PlannerParams,
    transform: FrameTransform | None,
    changes: Sequence[Parameter],
    value: Value,
    references: Sequence[tuple[str, Scene]],
) -> tuple[SetParametersResult, PlannerParams | None, Any, FrameTransform | None]:
    """Return ``changes`` to the current ``params`` and detection ``transform``.

    The answer, the updated planner parameters and the planner they make (None, None: unchanged),
    and the transform then (``transform`` itself when unchanged).
    """
    values = {p.name: p.value for p in changes}
    value = _with(values, value)
    budget, tolerance = plan_budget(value), value('plan_tolerance')

    def build(candidate: PlannerParams):
        return build_planner(candidate, budget, tolerance, references)
    updated, planner, result = apply_changes(params, list(changes), build)
    if result.successful and updated is None and set(values) & set(CHECK_PARAMETERS):
        try:
            updated, planner = params, build(params)
        except ParameterError as exc:
            result = SetParametersResult(successful=False, reason=str(exc))
    if result.successful and set(values) & set(TRANSFORM_PARAMETERS + ('frame_id',)):
        try:
            transform = static_transform(value, (updated or params).frame_id)
        except ParameterError as exc:
            result = SetParametersResult(successful=False, reason=str(exc))
    return result, updated, planner, transform


def check_failed(exc: Exception, changes) -> SetParametersResult:
    """Return the answer to a change whose check itself failed: refused, nothing changed."""
    return SetParametersResult(
        successful=False,
        reason=f'internal error checking the change, nothing '
        f'changed: {type(exc).__name__}: {exc}',
    )
