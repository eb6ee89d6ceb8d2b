"""Picks in the simulation without ROS: a plan (or baseline path) run by the simulated harvester.

Three ways to approach the target, compared in the paper's spirit:

``iprompt``
    I-ProMP with SIP's pushes (the package's planner).
``no_push``
    The same two ProMPs conditioned only at the start, p_bs and the target (``sip.pushing`` off).
``vertical``
    Straight to p_bs, then straight up into the target: what a planner that ignores the cluster
    does.
``iprompt_closed``
    ``iprompt`` with the closed loop (:mod:`iprompt_ros.behaviour.closed_loop`): every
    ``closed_loop.period`` the fruits' centres are read from the world, as a detector sees them,
    and the rest of the pick is re-planned from the arm's state when a fruit is back in the
    funnel's way or the target moved, at most ``closed_loop.max_replans`` times. Not among the
    default :data:`MODES`; :data:`ALL_MODES` has it.

A pick is *clean* when the target is swallowed and cut, no other fruit entered the funnel (an
unripe fruit in the funnel is cut or bruised with it) and the target was not knocked further than
``knock_tolerance`` before it was swallowed.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable, ClassVar

import numpy as np

from iprompt_ros.behaviour.closed_loop import ClosedLoop, detected_scene, preempting_samples
from iprompt_ros.evaluation.perception import Perception, perceived_scene
from iprompt_ros.evaluation.picks import ALL_MODES, CLOSED_LOOP
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.controller import JointTrajectory
from iprompt_ros.sim.execution import check_reference
from iprompt_ros.sim.harvester import APPROACH, Harvester, PickResult
from iprompt_ros.sim.metrics import KNOCK_TOLERANCE, AltitudeMetric, clean_pick  # noqa: F401
from iprompt_ros.sim.paths import waypoint_trajectory


@dataclass(frozen=True)
class PickEvaluation:
    """One pick of one target, in one mode.

    Attributes
    ----------
    scene, target_id, mode : str
    result : PickResult
        The simulation's account of the pick.
    table : dict of str to AltitudeMetric
        Table I for the target and every neighbour in its cluster.
    pushed : tuple of str
        The neighbours the plan pushed (empty but for ``iprompt``).
    push_labels : tuple of str
        ``n1:v2`` per push, as the ROS evaluation reads them from the plan report.
    plan_time_s : float
        Wall time of planning (NaN for ``vertical``).
    execution_s : float
        Simulated time from the start of the trajectory to the end of the pick.
    replans : int
        Re-plans the closed loop made and sent (``iprompt_closed``; 0 otherwise).
    replan_reasons : tuple of str
        Why each re-plan was attempted and, for a failed attempt, why it failed.
    """

    scene: str
    target_id: str
    mode: str
    result: PickResult
    table: dict[str, AltitudeMetric]
    pushed: tuple[str, ...]
    plan_time_s: float
    execution_s: float
    knock_tolerance: float = KNOCK_TOLERANCE
    neighbours: tuple[str, ...] = field(default=())
    replans: int = 0
    replan_reasons: tuple[str, ...] = ()
    push_labels: tuple[str, ...] = ()

    #: The pick ran (a :class:`PickNotRun` did not).
    ran: ClassVar[bool] = True

    @property
    def clean(self) -> bool:
        result = self.result
        return clean_pick(
            result.success, result.others_inside, result.target_displacement, self.knock_tolerance
        )

    @property
    def touched(self) -> bool:
        """Every pushed neighbour met the gripper by Table I's criterion (0 < d_min <= 4.5 cm)."""
        return all(self.table[f].contact for f in self.pushed)

    @property
    def contact(self) -> bool:
        """Whether some neighbour met the gripper by Table I's criterion."""
        return any(self.table[f].contact for f in self.neighbours if f in self.table)


@dataclass(frozen=True)
class PickNotRun:
    """A pick that could not be planned or run (an unreachable target, a refused goal), and why."""

    scene: str
    target_id: str
    mode: str
    reason: str
    ran: ClassVar[bool] = False
    clean: ClassVar[bool] = False


def _vertical_trajectory(
    planner: IProMPPlanner, start: np.ndarray, target: np.ndarray
) -> JointTrajectory:
    pp = planner.params.promp
    below = target - np.array([0.0, 0.0, pp.approach_offset])
    speed = 0.5 * float(planner.params.arm.velocity_max[0])
    return waypoint_trajectory(planner.kinematics, np.array([start, below, target]), speed=speed)


def evaluate_pick(
    harvester: Harvester,
    planner: IProMPPlanner,
    scene: Scene,
    target_id: str,
    mode: str,
    start: np.ndarray | None = None,
    knock_tolerance: float = KNOCK_TOLERANCE,
    detected: Scene | None = None,
    detector: Callable[[Scene, np.ndarray], Scene] | None = None,
    perception: Perception | None = None,
    seed: int = 0,
) -> PickEvaluation:
    """Load ``scene``, put the arm at ``start``, pick ``target_id`` the ``mode`` way.

    ``start`` defaults to home. ``detected`` (default ``scene``) is what the planner is told before
    the pick: the same fruits where a detector placed them, with its errors; the world holds
    ``scene``. The closed loop's later detections are the world's, named by ``detector`` if given
    (:func:`run_closed_loop`).

    With a ``perception`` the planner is told what it perceives instead, before the pick and at
    each of the closed loop's checks (:mod:`iprompt_ros.evaluation.perception`), its detector
    seeded with ``seed``; NotDetectedError when the target is not among it.
    """
    detected = scene if detected is None else detected
    if mode not in ALL_MODES:
        raise ValueError(f'unknown mode {mode!r}: one of {ALL_MODES}')
    start = np.asarray(planner.params.arm.home_position if start is None else start, dtype=float)
    harvester.load_scene(scene)
    harvester.reset(planner.kinematics.inverse(start)[0])
    plan: Plan | None = None
    planned_target = target_id
    perceive: Callable[[float], Scene] | None = None
    if perception is not None:
        detected, planned_target = perceived_scene(perception, harvester.world, scene, target_id,
                                                   seed)

        def look(now: float) -> Scene:
            return perception.look(harvester.world, perception.looked * perception.period + now,
                                   scene.frame_id).to_scene(scene.table_top_z, scene.name)
        perceive = look
    if mode == 'vertical':
        trajectory, plan_time = (
            _vertical_trajectory(planner, start, detected.fruit(planned_target).position),
            math.nan,
        )
    else:
        if mode == 'no_push' and planner.params.sip.pushing:
            planner = IProMPPlanner(planner.params.replace(**{'sip.pushing': False}))
        began = time.perf_counter()
        plan = planner.plan(start, planned_target, detected)
        plan_time = time.perf_counter() - began
        trajectory = JointTrajectory.from_path(plan)
    # The goal checks of harvester_sim_node, with the simulated arm's limits (not the planner's
    # idea of them): over ROS such a goal is refused (outcome ``refused``).
    check_reference(harvester, harvester.world.planner.arm, trajectory)
    began_sim = harvester.world.time
    loop = None
    if mode == CLOSED_LOOP:
        assert plan is not None
        result, loop = run_closed_loop(harvester, planner, plan, detected, target_id, detector,
                                       perceive)
    else:
        result = harvester.run_pick(trajectory, target_id)
    # Every other fruit of the scene, as harvester_sim_node's pick report has them: a fruit beyond
    # SIP's cluster radius that meets the funnel counts too.
    cluster = tuple(i for i in scene.ids if i != target_id)
    table = harvester.metrics([target_id, *cluster])
    pushes = list(plan.pushes) if plan is not None else []
    replans, reasons = 0, ()
    if loop is not None:
        pushes += [
            p
            for r in loop.replans
            if r.plan is not None
            for p in r.plan.pushes
            if p.fruit_id in table
        ]
    pushed = tuple(dict.fromkeys(p.fruit_id for p in pushes))
    labels = tuple(dict.fromkeys(f'{p.fruit_id}:{p.direction_name}' for p in pushes))
    if loop is not None:
        replans = loop.replanned
        reasons = tuple(f'{r.elapsed:.3f}s {r.trigger}' + (f': {r.error}' if r.error else '')
                        for r in loop.replans)
    return PickEvaluation(
        scene=scene.name,
        target_id=target_id,
        mode=mode,
        result=result,
        table=table,
        pushed=pushed,
        plan_time_s=plan_time,
        execution_s=harvester.world.time - began_sim,
        knock_tolerance=knock_tolerance,
        neighbours=tuple(cluster),
        replans=replans,
        replan_reasons=reasons,
        push_labels=labels,
    )


def named_by_order(scene: Scene, centres: np.ndarray, order: np.ndarray) -> Scene:
    """Return ``scene``'s fruits ``order`` (indices) at ``centres (n, 3)``, named as detected.

    As planner_node names a detection pair: ``ripe_<i>`` and ``unripe_<j>`` in the order given,
    stems straight up to the table (a fruit pressed up against it by a push: just below it).
    """
    order = np.asarray(order, dtype=int)
    ripe = scene.ripe[order]
    positions = np.array(centres, dtype=float)[order]
    positions[:, 2] = np.minimum(positions[:, 2], scene.table_top_z - 1e-4)
    counts = np.cumsum(ripe) - 1, np.cumsum(~ripe) - 1
    ids = tuple(f'ripe_{counts[0][k]}' if is_ripe else f'unripe_{counts[1][k]}'
                for k, is_ripe in enumerate(ripe.tolist()))
    roots = positions.copy()
    roots[:, 2] = scene.table_top_z
    return Scene(ids=ids, ripe=ripe, positions=positions, stem_roots=roots,
                 table_top_z=scene.table_top_z, frame_id=scene.frame_id, name=scene.name)


@dataclass
class ShuffledDetections:
    """A detector with no order: the fruits not cut, in a new random order at every call.

    ``detector(scene, centres)`` for :func:`run_closed_loop`; named by :func:`named_by_order`,
    seeded by ``seed``.
    """

    seed: int = 0
    orders: list = field(default_factory=list)      # the order of each call

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, scene: Scene, centres: np.ndarray) -> Scene:
        """Return the detections of ``centres (n, 3)`` (NaN rows: cut) in a random order."""
        order = self._rng.permutation(np.flatnonzero(np.isfinite(centres).all(axis=1)))
        self.orders.append(order)
        return named_by_order(scene, centres, order)


def run_closed_loop(harvester: Harvester, planner: IProMPPlanner, plan: Plan, scene: Scene,
                    target_id: str, detector: Callable[[Scene, np.ndarray], Scene] | None = None,
                    perceive: Callable[[float], Scene] | None = None,
                    ) -> tuple[PickResult, ClosedLoop]:
    """Pick ``target_id`` along ``plan`` with the closed loop on.

    The loop is on whatever ``closed_loop.enabled`` says.

    The harvester steps; every ``closed_loop.period`` of the running trajectory, until the target
    is inside, the loop reads the fruits' centres from the world (a detector's view; stems from the
    scene's roots) and the arm's position (forward kinematics of its joints). A new plan preempts
    the running trajectory from its second sample on, so the controller starts it from the arm's
    position and velocity, and the pick goes on
    (:meth:`~iprompt_ros.sim.harvester.Harvester.preempt`).

    The loop knows which detection is which fruit (the scene's names), unless a ``detector`` names
    them: ``detector(scene, centres)`` turns the centres (NaN rows: cut) into detections as a
    detector would name them, and the loop tracks them by position
    (:meth:`~iprompt_ros.behaviour.closed_loop.ClosedLoop.track`), as planner_node does.
    ``perceive(elapsed)`` instead gives the fused estimates of a perception at each check, named
    as the plan names them (the tracker keeps its names).
    """
    loop = ClosedLoop(
        planner, plan, scene, dataclasses.replace(planner.params.closed_loop, enabled=True)
    )
    harvester.start_pick(JointTrajectory.from_path(plan), target_id)
    world, kinematics = harvester.world, planner.kinematics
    while harvester.busy:
        harvester.step()
        if harvester.phase != APPROACH or not loop.due(harvester.controller.elapsed):
            continue
        q, qd = world.joint_state()
        centres = world.fruits.positions()
        if perceive is not None:
            now = perceive(harvester.controller.elapsed)
        else:
            now = (detected_scene(scene, centres) if detector is None
                   else loop.track(detector(scene, centres)))
        new = loop.update(harvester.controller.elapsed, kinematics.forward(q)[0], now, (q, qd))
        if new is not None:
            harvester.preempt(JointTrajectory(*preempting_samples(new)))
    assert harvester.result is not None
    return harvester.result, loop
