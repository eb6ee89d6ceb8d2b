"""The typed reports (iprompt_msgs): built here for the nodes, read here by every tool.

planner_node publishes a :class:`~iprompt_msgs.msg.PlanReport` per plan on ``~/plan_report``,
harvester_sim_node a :class:`~iprompt_msgs.msg.PickReport` per pick on ``~/pick_report``. Their
fields are documented in ``interfaces/iprompt_msgs/msg/``. Readers (replay, report, evaluate, demo,
the benches, the tests) take the fields as they are; what they derive from two reports together
(which simulated fruit a push moved, the push's signed direction) is derived once, here.
"""

from __future__ import annotations

import array
import math
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from iprompt_msgs.msg import (FruitDistances, GripperReport, Neighbour, PickReport, PlanReport,
                              Push, ViaPoint)
from std_msgs.msg import Header

from iprompt_ros.sim.metrics import KNOCK_TOLERANCE, clean_pick

if TYPE_CHECKING:  # readers of bags load neither the planner (scipy) nor the simulation (pybullet)
    from iprompt_ros.planning.picking import Plan
    from iprompt_ros.planning.scene import Scene
    from iprompt_ros.sim.harvester import Harvester, PickResult
    from iprompt_ros.sim.metrics import AltitudeMetric

#: Names of the Neighbour.role and FruitDistances.role constants, for printing.
NEIGHBOUR_ROLES = {
    Neighbour.ROLE_BOTTOM: 'bottom',
    Neighbour.ROLE_PLANE: 'plane',
    Neighbour.ROLE_TOP: 'top',
    Neighbour.ROLE_ASIDE: 'aside',
}
FRUIT_ROLES = {FruitDistances.ROLE_TARGET: 'target', FruitDistances.ROLE_NEIGHBOUR: 'neighbour'}


def _point(values: Sequence[float]) -> Point:
    x, y, z = (float(v) for v in values)
    return Point(x=x, y=y, z=z)


def _vector(values: Sequence[float]) -> Vector3:
    x, y, z = (float(v) for v in values)
    return Vector3(x=x, y=y, z=z)


# ------------------------------------------------------------------------------------------
# building


def uncertainty(scene: Scene, target_id: str, max_sigma: float) -> tuple[float, list[str]]:
    """Return the target's sigma in ``scene`` (m) and the fruits less sure than ``max_sigma``."""
    sigma = float(scene.sigmas[scene.index(target_id)]) if target_id in scene else 0.0
    return sigma, [i for i, s in zip(scene.ids, scene.sigmas.tolist()) if s > max_sigma]


def plan_report(
    plan: Plan,
    frame_id: str,
    stamp: Time,
    detections_stamp: Time | None = None,
    scene: str = '',
    executed_errors: Sequence[float] | None = None,
    counters: Mapping[str, int] | None = None,
    replan: int = 0,
    replan_reason: str = '',
    answer_time: float | None = None,
    target_sigma: float = 0.0,
    unsure_fruits: Sequence[str] = (),
) -> PlanReport:
    """Return the PlanReport of ``plan``.

    It holds SIP's role and decision for every cluster neighbour, the pushes, the via-points and
    the figures. ``stamp`` is the plan's (that of its planned_trajectory); ``detections_stamp`` the
    ripe detections' it was planned on, so a recorded run can be planned again
    (``iprompt-replay --replan``). ``executed_errors`` (one per via-point, m: the executed path's
    distance, :func:`iprompt_ros.behaviour.plan_checks.plan_quality`) fill
    ``ViaPoint.executed_error`` (NaN when not given); ``counters`` the node's counter fields by
    name (``callback_errors``, ...); ``replan`` and ``replan_reason`` say which re-plan of a pick
    by the closed loop it is (0: none); ``answer_time`` how long the arm waited for it on the
    simulation's clock (default the plan's own time); ``target_sigma`` and ``unsure_fruits`` how
    unsure the detections were (:func:`uncertainty`).
    """
    from iprompt_ros.ros.conversions import (duration,  # with the planner: the node has it loaded
                                             pose)

    sip = plan.sip
    decisions = {d.fruit_id: d for d in sip.decisions}
    roles = {
        **{f: Neighbour.ROLE_TOP for f in sip.top},
        **{f: Neighbour.ROLE_PLANE for f in sip.plane},
        **{f: Neighbour.ROLE_BOTTOM for f in sip.bottom},
    }
    neighbours = []
    for fruit_id in sip.cluster:
        decision = decisions.get(fruit_id)
        neighbours.append(
            Neighbour(
                fruit_id=fruit_id,
                role=roles.get(fruit_id, Neighbour.ROLE_ASIDE),
                selected=fruit_id in sip.selected,
                action=decision.action if decision else '',
                reason=decision.reason if decision else '',
                theta_0=float(decision.theta_0) if decision else math.nan,
                stem_occludes=bool(decision.stem_occludes) if decision else False,
            )
        )
    pushes = [
        Push(
            fruit_id=p.fruit_id,
            direction_name=p.direction_name,
            direction=_vector(p.direction),
            displacement=float(p.displacement),
            position=_point(p.position),
            root=_point(p.root),
            stem_length=float(p.stem_length),
            theta_0=float(p.theta_0),
            d_theta=float(p.d_theta),
            pushed_pose=pose(p.pushed_position, p.root - p.pushed_position),
            contact_point=_point(p.contact_point),
            release_point=_point(p.release_point),
        )
        for p in plan.pushes
    ]
    if executed_errors is None:
        executed_errors = [math.nan] * len(plan.via_kinds)
    elif len(executed_errors) != len(plan.via_kinds):
        raise ValueError(
            f'{len(executed_errors)} executed errors for {len(plan.via_kinds)} via-points'
        )
    via_points = []
    for kind, position, at, error, executed in zip(
        plan.via_kinds, plan.via_points, plan.via_times, plan.via_errors, executed_errors
    ):
        name, _, fruit_id = kind.partition(':')  # contact:<id>, release:<id>, pass_low:<ids>
        via_points.append(
            ViaPoint(
                kind=name,
                fruit_id=fruit_id,
                position=_point(position),
                time_from_start=duration(float(at)),
                error=float(error),
                executed_error=float(executed),
            )
        )
    return PlanReport(
        header=Header(stamp=stamp, frame_id=frame_id),
        scene=scene,
        target_id=plan.target_id,
        strategy=sip.strategy,
        detections_stamp=detections_stamp or Time(),
        start=_point(plan.start),
        target=_point(plan.target),
        approach_point=_point(plan.approach_point),
        plan_time=float(plan.plan_time_s),
        answer_time=float(plan.plan_time_s if answer_time is None else answer_time),
        duration=float(plan.duration),
        time_scales=[float(s) for s in plan.time_scales],
        clipped_samples=int(plan.clipped_samples),
        replan=int(replan),
        replan_reason=replan_reason,
        target_sigma=float(target_sigma),
        unsure_fruits=list(unsure_fruits),
        neighbours=neighbours,
        pushes=pushes,
        via_points=via_points,
        **dict(counters or {}),
    )


def pick_report(
    result: PickResult,
    metrics: Mapping[str, AltitudeMetric],
    fruits: Sequence[tuple[str, bool]],
    *,
    stamp: Time,
    start_time: Time,
    scene: str,
    clean: bool,
    knock_tolerance: float,
    punnet_count: int,
    contact_radius: float,
    cycle_time: float = math.nan,
) -> PickReport:
    """Return the PickReport of a pick.

    It holds the pick's outcome, and Table I (``metrics``) for each of ``fruits``, the (id, ripe)
    of every fruit hanging at the pick's start in the scene's order. ``start_time`` is the pick's
    start on the node's clock; the other times are taken relative to it.
    """
    rows = []
    for fruit_id, ripe in fruits:
        row = metrics[fruit_id]
        target = fruit_id == result.target_id
        moved = (
            result.target_max_displacement
            if target
            else result.neighbour_max_displacement.get(fruit_id, math.nan)
        )
        rows.append(
            FruitDistances(
                fruit_id=fruit_id,
                role=FruitDistances.ROLE_TARGET if target else FruitDistances.ROLE_NEIGHBOUR,
                ripe=bool(ripe),
                reached=bool(row.reached),
                d_min=float(row.d_min),
                d_max=float(row.d_max),
                contact=bool(row.contact),
                samples=int(row.samples),
                max_displacement=float(moved),
            )
        )
    return PickReport(
        header=Header(stamp=stamp),
        scene=scene,
        target_id=result.target_id or '',
        outcome=result.outcome,
        success=bool(result.success),
        clean=bool(clean),
        knock_tolerance=float(knock_tolerance),
        target_displacement=float(result.target_displacement),
        target_max_displacement=float(result.target_max_displacement),
        others_inside=list(result.others_inside),
        start_time=start_time,
        detect_after=float(result.detect_time - result.start_time),
        cut_after=float(result.cut_time - result.start_time),
        execution_time=float(result.duration),
        cycle_time=float(cycle_time),
        punnet_count=int(punnet_count),
        contact_radius=float(contact_radius),
        fruits=rows,
    )


def harvester_pick_report(harvester: Harvester, result: PickResult, *, stamp: Time,
                          start_time: Time, scene: str) -> PickReport:
    """Return the PickReport of the pick ``result`` that just ended on ``harvester``.

    It holds the pick's outcome, whether it was clean (:func:`iprompt_ros.sim.metrics.clean_pick`),
    and Table I over the harvester's log for the target and every other fruit hanging at the pick's
    start (a fruit cut before it has a NaN displacement), in the scene's order (that of the
    detections).
    """
    fruits = harvester.world.fruits
    hanging = [] if fruits is None else [
        (f, bool(fruits.scene.ripe[k])) for k, f in enumerate(fruits.ids)
        if f == result.target_id or not math.isnan(result.neighbour_max_displacement.get(f, 0.0))]
    metrics = harvester.metrics([f for f, _ in hanging]) if hanging else {}
    gripper = harvester.world.planner.gripper
    clean = clean_pick(result.success, result.others_inside, result.target_displacement,
                       KNOCK_TOLERANCE)
    return pick_report(result, metrics, hanging, stamp=stamp, start_time=start_time, scene=scene,
                       clean=clean, knock_tolerance=KNOCK_TOLERANCE,
                       punnet_count=harvester.world.punnet_count,
                       contact_radius=gripper.opening_radius + gripper.fruit_radius_max)


#: PickReport.outcome -> what a gripper can tell of the pick: GripperReport's outcome, in words
GRIPPER_OUTCOMES = {
    PickReport.OUTCOME_CUT: (GripperReport.OUTCOME_CUT,
                             'a fruit was swallowed and cut into the punnet'),
    PickReport.OUTCOME_NOT_DETECTED: (GripperReport.OUTCOME_MISSED, 'no fruit entered the funnel'),
    PickReport.OUTCOME_ESCAPED: (GripperReport.OUTCOME_MISSED,
                                 'the fruit left the funnel before the cut'),
    PickReport.OUTCOME_ABORTED: (GripperReport.OUTCOME_ABORTED, 'the arm stopped before the cut'),
}


def gripper_report(result: PickResult, *, stamp: Time, punnet_count: int) -> GripperReport:
    """Return the GripperReport a real gripper would send of the pick ``result``.

    Only what its sensors and cutter know: cut, missed or aborted, the fruit when one was cut, and
    the punnet's count; the displacements and Table I stay in the simulation's PickReport.
    """
    outcome, words = GRIPPER_OUTCOMES.get(result.outcome,
                                          (GripperReport.OUTCOME_MISSED, result.outcome))
    return GripperReport(header=Header(stamp=stamp), outcome=outcome, message=words,
                         fruit_id=(result.target_id or '') if result.success else '',
                         punnet_count=int(punnet_count))


# -------------------------------------------------------------------------------------------
# reading


def stamp_ns(stamp: Any) -> int:
    """builtin_interfaces Time (or Duration) as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def seconds(stamp: Any) -> float:
    """builtin_interfaces Time (or Duration) as float seconds."""
    return stamp_ns(stamp) * 1e-9


def point(value: Any) -> np.ndarray:
    """Return a geometry_msgs Point or Vector3 as an array, shape (3,)."""
    return np.array([value.x, value.y, value.z], dtype=float)


def direction_label(push: Push) -> str:
    """``v1+``: the push's direction name and the sign of u_p (towards +x or +y, or away)."""
    return f'{push.direction_name}{"+" if sum(point(push.direction)) > 0 else "-"}'


def target_distances(pick: PickReport) -> FruitDistances | None:
    """Table I's row of the pick's target, None if no target was named."""
    return next((f for f in pick.fruits if f.role == FruitDistances.ROLE_TARGET), None)


def neighbour_contact(pick: PickReport) -> bool:
    """Tell whether some neighbour met the gripper by Table I's criterion."""
    return any(f.contact for f in pick.fruits if f.role == FruitDistances.ROLE_NEIGHBOUR)


def detection_fruit_ids(
    pick: PickReport, ripe_count: int | None = None, unripe_count: int | None = None
) -> dict[str, str] | None:
    """Return detection ids (``ripe_<i>``, ``unripe_<j>``) -> the simulation's fruit ids.

    harvester_sim_node publishes the hanging fruits in its scene's order, ripe ones in
    ``fruits/ripe`` and the others in ``fruits/unripe``, and its pick report lists the fruits
    hanging at the pick's start in the same order with their ripeness; so ``ripe_<i>`` is the i-th
    ripe fruit of the report. With the detections' counts given, None when they disagree (then the
    report cannot tell which fruit a detection was).
    """
    ripe = [f.fruit_id for f in pick.fruits if f.ripe]
    unripe = [f.fruit_id for f in pick.fruits if not f.ripe]
    if (ripe_count is not None and ripe_count != len(ripe)) or (
        unripe_count is not None and unripe_count != len(unripe)
    ):
        return None
    mapping = {f'ripe_{i}': fruit for i, fruit in enumerate(ripe)}
    mapping.update({f'unripe_{i}': fruit for i, fruit in enumerate(unripe)})
    return mapping


def pushed_fruits(
    plan: PlanReport, fruit_ids: Mapping[str, str] | None
) -> list[tuple[str, str | None, str]]:
    """Return (detection id, simulation fruit id or None, ``v1+``) of every push of ``plan``.

    The fruit id is None when unknown; ``fruit_ids`` come from :func:`detection_fruit_ids`.
    """
    fruit_ids = fruit_ids or {}
    return [(p.fruit_id, fruit_ids.get(p.fruit_id), direction_label(p)) for p in plan.pushes]


def message_dict(message: Any) -> Any:
    """Return a message as plain dicts, lists and numbers, field by field.

    The result is JSON-ready; NaN stays a float.
    """
    if hasattr(message, 'get_fields_and_field_types'):
        return {
            name: message_dict(getattr(message, name))
            for name in message.get_fields_and_field_types()
        }
    if isinstance(message, (list, tuple, array.array, np.ndarray)):
        return [message_dict(v) for v in message]
    if isinstance(message, bytes):
        return list(message)
    return message
