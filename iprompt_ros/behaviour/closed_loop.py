"""Closed-loop re-planning while a pick executes.

The paper leaves it as future work: "online closed loop feedback and primitive update".

While the arm follows a plan, detections keep arriving: a
:class:`~iprompt_ros.planning.scene.Scene` of where the fruits are now (stems from their roots on
the table, which do not move), matched to the fruits the pick knows by position (:func:`tracked`),
since a detection array's order names none.
:func:`check` decides whether the rest of the plan still holds; :class:`ClosedLoop` re-plans when
it does not, from the arm's current position, at most ``closed_loop.max_replans`` times, and hands
back the new plan for the controller to preempt the old one with (its semantics: the new
trajectory starts from the arm's position and velocity).

A re-plan is due (``closed_loop.*`` parameters) when

* the **target moved** more than ``target_tolerance`` from where the plan aims;
* a fruit the plan **is still to push** moved more than ``fruit_tolerance`` from where the plan
  meets it;
* a fruit is **in the way** of the rest of the path: from the arm's position on, the funnel's
  opening rises past the fruit's lower half within r_g_max + ``intrusion_margin`` (the test SIP
  plans with, :func:`~iprompt_ros.planning.occlusion.swallowed`), and either the plan has already
  pushed it (it swung back, or the rest of the path runs under where the push left it) or it moved
  more than ``fruit_tolerance`` from where the plan left it (knocked into the way). A fruit the
  plan never touched and that hangs where the plan saw it does not count: re-planning from the same
  detections gives the same plan.

No check is made once the opening is within ``freeze_distance`` below the target's centre: the
target is then entering the funnel and moves with it.

Arrays: points are (3,) or (n, 3) in the arm base frame, metres; times are seconds since the start
of the trajectory the controller follows.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from iprompt_ros.config.params import ClosedLoopParams, GripperParams
from iprompt_ros.errors import IPrompError
from iprompt_ros.planning.blending import start_from_state
from iprompt_ros.planning.occlusion import swallowed
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.tracking import match_by_position

TARGET_MOVED, PUSH_MOVED, IN_THE_WAY = 'target_moved', 'push_moved', 'in_the_way'


@dataclass(frozen=True)
class Trigger:
    """Why the rest of a plan no longer holds.

    Attributes
    ----------
    reason : str
        ``'target_moved'``, ``'push_moved'`` or ``'in_the_way'``.
    fruit_id : str
    distance : float
        How far the fruit is from where the plan expected it (m).
    """

    reason: str
    fruit_id: str
    distance: float

    def __str__(self) -> str:
        return f'{self.reason}:{self.fruit_id} ({self.distance * 1000:.1f} mm)'


def remaining_path(plan: Plan, elapsed: float, position: np.ndarray) -> np.ndarray:
    """Return the rest of ``plan``'s Cartesian path after ``elapsed`` s.

    The rest starts from the arm's ``position (3,)``: shape (k, 3), ``position`` first.
    """
    ahead = plan.positions[plan.times > elapsed]
    return np.concatenate([np.asarray(position, dtype=float).reshape(1, 3), ahead])


def expected_positions(plan: Plan, elapsed: float, planned: Scene) -> dict[str, np.ndarray]:
    """Where the plan expects every fruit of ``planned`` to be ``elapsed`` s in.

    ``planned`` holds the detections the plan was made from. A fruit whose push is released is
    expected at its pushed position P*, every other one where it was seen.
    """
    releases = dict(zip(plan.via_kinds, plan.via_times))
    expected = {fruit_id: planned.positions[i] for i, fruit_id in enumerate(planned.ids)}
    for push in plan.pushes:
        if releases.get(f'release:{push.fruit_id}', math.inf) <= elapsed:
            expected[push.fruit_id] = push.pushed_position
    return expected


def check(plan: Plan, elapsed: float, position: np.ndarray, now: Scene, planned: Scene,
          params: ClosedLoopParams, gripper: GripperParams) -> Trigger | None:
    """Whether the rest of ``plan`` still holds ``elapsed`` s into it.

    The arm is at ``position (3,)`` and the fruits as detected in ``now``; ``planned`` is the scene
    the plan was made from.

    Returns the first reason found (the target first, then the fruits in ``now``'s order), or None.
    Fruits missing from either scene (cut, not detected) are not judged.
    """
    position = np.asarray(position, dtype=float)
    target_id = plan.target_id
    if target_id not in now or position[2] > plan.target[2] - params.freeze_distance:
        return None

    def unsure(fruit_id: str) -> float:
        # How far an estimate may move with nothing moving: both estimates' errors, in sigmas.
        then = planned.sigmas[planned.index(fruit_id)] if fruit_id in planned else 0.0
        return params.uncertainty_sigmas * math.hypot(then, now.sigmas[now.index(fruit_id)])

    moved = float(np.linalg.norm(now.fruit(target_id).position - plan.target))
    if moved > params.target_tolerance + unsure(target_id):
        return Trigger(TARGET_MOVED, target_id, moved)
    times = dict(zip(plan.via_kinds, plan.via_times))
    ahead = {p.fruit_id: p for p in plan.pushes
             if times.get(f'contact:{p.fruit_id}', math.inf) > elapsed}
    # Between its contact and its release a fruit moves with the rim, as planned: not judged.
    under_way = {p.fruit_id for p in plan.pushes
                 if p.fruit_id not in ahead
                 and times.get(f'release:{p.fruit_id}', math.inf) > elapsed}
    pushed = {p.fruit_id for p in plan.pushes}
    expected = expected_positions(plan, elapsed, planned)
    path = remaining_path(plan, elapsed, position)
    candidates, offsets = [], []
    for i, fruit_id in enumerate(now.ids):
        if fruit_id == target_id or fruit_id not in expected or fruit_id in under_way:
            continue
        here = now.positions[i]
        if fruit_id in ahead:
            moved = float(np.linalg.norm(here - ahead[fruit_id].position))
            if moved > params.fruit_tolerance + unsure(fruit_id):
                return Trigger(PUSH_MOVED, fruit_id, moved)
            continue
        distance = float(np.linalg.norm(here - expected[fruit_id]))
        candidates.append((fruit_id, distance, fruit_id in pushed, unsure(fruit_id)))
        offsets.append(here)
    if not candidates:
        return None
    # A fruit sits in the opening once the opening rises past its lower half (as SIP plans).
    lowered = np.array(offsets) - np.array([0.0, 0.0, 0.5 * gripper.fruit_radius_max])
    in_way = swallowed(path, lowered, gripper.opening_radius + params.intrusion_margin)
    for (fruit_id, moved, was_pushed, margin), hit in zip(candidates, in_way):
        if hit and (was_pushed or moved > params.fruit_tolerance + margin):
            return Trigger(IN_THE_WAY, fruit_id, moved)
    return None


def detected_scene(planned: Scene, positions: np.ndarray) -> Scene:
    """Return the detections a pick sees now.

    They are ``planned``'s fruits at ``positions (n, 3)`` (NaN rows: cut, left out), their stems
    from the same roots.
    """
    positions = np.asarray(positions, dtype=float)
    keep = np.flatnonzero(np.isfinite(positions).all(axis=1))
    # A fruit pressed up against the table top by a push is still a fruit below it.
    here = positions[keep].copy()
    here[:, 2] = np.minimum(here[:, 2], planned.table_top_z - 1e-4)
    return Scene(ids=tuple(planned.ids[i] for i in keep), ripe=planned.ripe[keep], positions=here,
                 stem_roots=planned.stem_roots[keep], stiffness=planned.stiffness[keep],
                 table_top_z=planned.table_top_z, frame_id=planned.frame_id, name=planned.name,
                 description=planned.description, kind=planned.kind)


def tracked(previous: Scene, now: Scene, match_distance: float) -> Scene:
    """Return the detections ``now`` under the names ``previous`` gave the same fruits.

    A detector names its fruits by their order (``ripe_<i>``, ``unripe_<j>``), and the order says
    nothing about which fruit is which from one detection to the next: a fruit the funnel hides
    drops out, and the rest renumber. Fruits are matched by position instead, whatever the
    detector calls their ripeness now (it errs), no pair more than ``match_distance`` apart
    (:func:`iprompt_ros.planning.tracking.match_by_position`).

    A matched fruit takes its name, ripeness, stem root and stiffness from ``previous`` (a stem's
    root does not move; a detector only puts it above the table under the fruit). A fruit left
    unmatched (new, or moved further than ``match_distance``) keeps its own name, made unlike any
    name of either scene (a suffix ``+``); a fruit of ``previous`` not detected now is missing from
    the result.
    """
    ids = list(now.ids)
    ripe = now.ripe.copy()
    roots, stiffness = now.stem_roots.copy(), now.stiffness.copy()
    matched: set[int] = set()
    found = match_by_position(previous.positions, now.positions, match_distance)
    for here, there in enumerate(found.tolist()):
        if there >= 0:
            ids[here] = previous.ids[there]
            ripe[here] = previous.ripe[there]
            roots[here] = previous.stem_roots[there]
            stiffness[here] = previous.stiffness[there]
            matched.add(here)
    # A new fruit must not take the name of one the plan knows: it would be judged as that fruit.
    taken = set(previous.ids) | {ids[i] for i in matched}
    for i in range(len(ids)):
        if i not in matched:
            name = ids[i]
            while name in taken:
                name += '+'
            ids[i] = name
            taken.add(name)
    return dataclasses.replace(now, ids=tuple(ids), ripe=ripe, stem_roots=roots,
                               stiffness=stiffness)


@dataclass(frozen=True)
class Replan:
    """One re-plan of a pick: when, why, and the plan.

    The plan is None when planning failed; ``error`` then says why.
    """

    elapsed: float
    trigger: Trigger
    plan: Plan | None
    error: str = ''


@dataclass
class ClosedLoop:
    """The closed loop of one pick: the running plan, the detections it came from, the re-plans.

    Call :meth:`update` with each detection; it returns a new plan to preempt the running one with,
    or None. Detections named by their order (a detector's, planner_node's) go through
    :meth:`track` first, so that each fruit is judged by where it is, not by another's position.
    The plan's trajectory should be sent from its second sample on
    (:func:`preempting_samples`): the controller then starts it from the arm's position and
    velocity.
    """

    planner: IProMPPlanner
    plan: Plan
    planned: Scene
    params: ClosedLoopParams | None = None
    replans: list[Replan] = field(default_factory=list)
    next_check: float = 0.0
    #: the last detections passed through :meth:`track`, under the plan's names
    seen: Scene | None = None
    #: what the last re-plan replaced (plan, planned, next check), until it is accepted
    _before: tuple | None = None

    def __post_init__(self) -> None:
        if self.params is None:
            self.params = self.planner.params.closed_loop

    @property
    def replanned(self) -> int:
        """Re-plans made (failed attempts not counted)."""
        return sum(r.plan is not None for r in self.replans)

    def track(self, detections: Scene) -> Scene:
        """Return ``detections`` named as the fruits this pick knows (:func:`tracked`).

        Each call matches against every fruit the pick has known (the planned scene's, then where
        each was last seen), whatever the detector calls its ripeness, so a fruit is followed as
        it moves from one check to the next, keeps its name through frames it is missing from,
        and keeps the class the pick knows it by. Matched against the last frame only, the target
        lost its name after one frame without it, and an unripe neighbour the detector then
        called ripe took the target's name (``ripe_0``): the pick was re-planned towards it.
        """
        known = self.seen if self.seen is not None else self.planned
        found = tracked(known, detections, self.params.match_distance)
        # what each fruit is known as: its last sighting, or the plan's idea of it
        seen = {name: k for k, name in enumerate(found.ids)}
        missing = [k for k, name in enumerate(known.ids) if name not in seen]
        keep = np.array(missing, dtype=int)
        self.seen = Scene(
            ids=tuple(found.ids) + tuple(known.ids[k] for k in missing),
            ripe=np.concatenate([found.ripe, known.ripe[keep]]),
            positions=np.concatenate([found.positions, known.positions[keep]]),
            stem_roots=np.concatenate([found.stem_roots, known.stem_roots[keep]]),
            stiffness=np.concatenate([found.stiffness, known.stiffness[keep]]),
            table_top_z=found.table_top_z, frame_id=found.frame_id, name=found.name)
        return found

    def due(self, elapsed: float) -> bool:
        """Whether a detection ``elapsed`` s into the running trajectory should be checked."""
        return len(self.replans) < self.params.max_replans and elapsed >= self.next_check - 1e-9

    def update(self, elapsed: float, position: np.ndarray, now: Scene,
               state: tuple[np.ndarray, np.ndarray] | None = None) -> Plan | None:
        """Check the detections ``now`` with the arm at ``position (3,)``; re-plan if due.

        ``elapsed`` is the time (s) into the running trajectory. Returns the new plan (the loop
        then follows it) or None. With the arm's joint ``state`` ``(position, velocity)``, each
        (3,), the new plan starts at it and blends into the plan over ``blend_time``
        (:func:`~iprompt_ros.planning.blending.start_from_state`), as the controller will start
        it; without, it starts at rest.

        Every attempt counts towards ``max_replans``, failed ones too (their error is kept): a pick
        never re-plans without bound.
        """
        if not self.due(elapsed):
            return None
        self.next_check = elapsed + self.params.period
        trigger = check(self.plan, elapsed, position, now, self.planned, self.params,
                        self.planner.params.gripper)
        if trigger is None:
            return None
        try:
            plan = replan(self.planner, self.plan.target_id, position, now, self.params)
            if state is not None and self.params.blend_time > 0.0:
                plan = start_from_state(plan, state[0], state[1], self.params.blend_time,
                                        self.planner.kinematics)
        except IPrompError as exc:
            self.replans.append(Replan(elapsed, trigger, None, f'{type(exc).__name__}: {exc}'))
            return None
        self.replans.append(Replan(elapsed, trigger, plan))
        self._before = (self.plan, self.planned, self.next_check)
        self.plan, self.planned, self.next_check = plan, now, self.params.period
        return plan

    def refused(self, reason: str) -> None:
        """Go back to the plan before the last re-plan, whose goal the controller refused.

        The attempt is kept as a failed one (``reason``), and the loop follows the plan that
        runs, from where its checks were.
        """
        if self._before is None or not self.replans:
            return
        last = self.replans[-1]
        self.replans[-1] = Replan(last.elapsed, last.trigger, None, reason)
        self.plan, self.planned, self.next_check = self._before
        self._before = None


def replan(planner: IProMPPlanner, target_id: str, position: np.ndarray, now: Scene,
           params: ClosedLoopParams | None = None) -> Plan:
    """Return the rest of the pick of ``target_id`` from ``position (3,)``.

    The arm is at ``position (3,)``; the detections are ``now``.

    ``closed_loop.replan: rest`` re-conditions MP2 from ``position``
    (:meth:`~iprompt_ros.planning.planner.IProMPPlanner.plan_rest`) while the arm is above p_bs;
    below it (still on MP1), and with ``fresh``, a whole new plan from ``position``.
    """
    params = params if params is not None else planner.params.closed_loop
    position = np.asarray(position, dtype=float)
    target = now.fruit(target_id).position
    if params.replan == 'rest' and position[2] > target[2] - planner.params.promp.approach_offset:
        return planner.plan_rest(position, target_id, now)
    return planner.plan(position, target_id, now)


def preempting_samples(plan: Plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``plan``'s joint trajectory without its first sample.

    The first sample is the arm's position when it was planned. Returns times (n - 1,) from above
    zero, positions and velocities (n - 1, 3). A controller with joint_trajectory_controller's
    semantics starts it from the arm's actual position and velocity.
    """
    return plan.times[1:], plan.joint_positions[1:], plan.joint_velocities[1:]
