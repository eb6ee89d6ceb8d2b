"""What the simulated controller checks of a goal's reference before it moves the arm.

Beyond the joint and speed limits of :mod:`iprompt_ros.control.trajectory_goals`, it checks that
the reference keeps the arm out of the table tops, that the arm's efforts can follow it, and, on a
robot of two arms, that it keeps the arm clear of the other (:func:`first_clash`).

The first two were found by the action fuzz with goals that passed every joint and speed check:

* a goal can press the funnel into the underside of a table top (the z joint reaches 0.51, the
  table top lies at 0.40): pushed at the full effort and sliding off the table's edge, the joints
  then reached several times their speed limits;
* a goal can ask for more than the efforts give, e.g. a short first segment that stops a fast arm:
  with the efforts saturated, shoulder and elbow pull each other about and the elbow reached 1.58 x
  its speed limit.

The checks run in a headless pybullet world of their own: the robot and the current scene's table
tops, no fruits (those are meant to be pushed), posed at each physics step of the reference the
controller would command (:func:`iprompt_ros.sim.controller.reference_grid`).

The other arm is checked without pybullet, by the allocator's measure
(:mod:`iprompt_ros.behaviour.allocation`: ``links_span``, ``row_gap``): the interval along the
row that the arm's links (base, elbow, gripper, padded by half a link width) occupy at each step
of the reference, against the interval the other arm's links occupy where it stands and over the
rest of its running goal. The allocator keeps the picks it gives ``allocation.separation`` apart
by it; the controller refuses a goal that comes within ``controller.arm_clearance``. Without it, a
valid 3 s goal of the left arm to 3 cm beside the right gripper was accepted: the arms touched and
both goals were aborted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet as p

from iprompt_ros.behaviour.allocation import ArmModel, links_span, mounted_left
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.controller import JointTrajectory, reference_grid
from iprompt_ros.sim.params import SimParams
from iprompt_ros.sim.world import World


@dataclass(frozen=True)
class TableContact:
    """Where a reference first comes within the clearance of a table top.

    Attributes
    ----------
    time : float
        From the start of the trajectory (s).
    positions : array, shape (3,)
        The reference's joint positions then.
    distance : float
        Closest distance of the arm to the table (m); negative: inside it.
    """

    time: float
    positions: np.ndarray
    distance: float


@dataclass(frozen=True)
class Overload:
    """Where a reference first needs more effort than it may take.

    Attributes
    ----------
    time : float
        From the start of the trajectory (s).
    joint : int
        Arm joint index (z, shoulder, elbow).
    effort : float
        The effort the reference needs there (N or N m; signed).
    allowed : float
        ``controller.reference_effort x controller.effort_max`` of that joint.
    """

    time: float
    joint: int
    effort: float
    allowed: float


@dataclass(frozen=True)
class OtherArm:
    """Another arm of the robot, as a goal must keep clear of it.

    Attributes
    ----------
    model : ArmModel
        Its name, mount and kinematics (robot frame).
    position : array, shape (3,)
        Its joints now.
    path : array, shape (k, 3)
        The reference of its running goal from now to its end (k = 0: it holds where it is).
    """

    model: ArmModel
    position: np.ndarray
    path: np.ndarray


@dataclass(frozen=True)
class ArmClash:
    """Where a reference first comes within the clearance of another arm, along the row.

    Attributes
    ----------
    other : str
        The other arm's name.
    time : float
        From the start of the trajectory (s).
    positions : array, shape (3,)
        The reference's joint positions then.
    gap : float
        Least gap (m) along the row between this arm's links over the reference and the other's
        (:func:`~iprompt_ros.behaviour.allocation.row_gap`); negative: they overlap.
    on_path : bool
        Whether it is the other arm's remaining path that the reference comes near (False: where
        the other arm stands).
    """

    other: str
    time: float
    positions: np.ndarray
    gap: float
    on_path: bool


#: Below this (m) a gap counts as no closer: a reference that holds the arm where it stands.
_GAP_RESOLUTION = 1e-6


def first_clash(arm: ArmModel, times: np.ndarray, positions: np.ndarray,
                others: Sequence[OtherArm], clearance: float) -> ArmClash | None:
    """Where a reference of ``arm`` first comes within ``clearance`` of another arm.

    Parameters
    ----------
    arm : ArmModel
        The arm the reference drives (robot frame).
    times : array, shape (n,)
        From the start of the trajectory (s).
    positions : array, shape (n, 3)
        Its joint positions (the controller's reference, from where the arm is).
    others : sequence of OtherArm
        The robot's other arms.
    clearance : float
        Least gap (m) along the row between the arms' links, in their mounting order.

    Returns
    -------
    ArmClash or None
        The first sample whose gap to another arm is below ``clearance`` and below the gap the
        reference starts with (an arm too close already may still move away, or hold), with the
        least gap of the reference; None if there is none.
    """
    low, high = links_span(arm, positions)
    for other in others:
        left = mounted_left(arm, other.model)
        now_low, now_high = links_span(other.model, other.position)
        path_low, path_high = links_span(other.model, np.asarray(other.path).reshape(-1, 3))
        span_low = min(now_low.min(), path_low.min(initial=np.inf))
        span_high = max(now_high.max(), path_high.max(initial=-np.inf))
        gaps = span_low - high if left else low - span_high
        limit = min(clearance, gaps[0]) - _GAP_RESOLUTION
        closer = np.flatnonzero(gaps < limit)
        if len(closer) == 0:
            continue
        to_position = (now_low.min() - high) if left else (low - now_high.max())
        i = int(closer[0])
        return ArmClash(other=other.model.name, time=float(times[i]),
                        positions=np.asarray(positions[i], dtype=float), gap=float(gaps.min()),
                        on_path=bool(np.all(to_position >= limit)))
    return None


class GoalGuard:
    """The robot and the table tops in a headless pybullet client of their own.

    Parameters
    ----------
    sim, planner : SimParams, PlannerParams, optional
        The same parameter sets as the simulated world's.
    clearance : float, optional
        Distance (m) below which the arm counts as touching a table; default
        ``controller.table_clearance``.
    """

    def __init__(self, sim: SimParams | None = None, planner: PlannerParams | None = None,
                 clearance: float | None = None) -> None:
        self.world = World(sim, planner, gui=False)
        controller = self.world.sim.controller
        self.clearance = float(controller.table_clearance if clearance is None else clearance)
        self.allowed_effort = controller.reference_effort * np.asarray(controller.effort_max)
        self.table_top_z: float | None = None
        self._fixed_top, self._carried_top = self._heights()

    def _heights(self) -> tuple[float, float]:
        """Return the highest point of the links that stay put and of those the z joint carries.

        The latter is above the z joint's position. The other joints turn about vertical axes,
        which changes no link's height; so the arm's highest point is
        ``max(fixed, q_z + carried)``, and only samples reaching the table's underside need
        pybullet.
        """
        world, c = self.world, self.world.client
        links = range(-1, p.getNumJoints(world.robot, physicsClientId=c))
        tops = []
        for z in world.kinematics.lower[0], world.kinematics.lower[0] + 0.1:
            world.set_joint_positions([z, *world.home[1:]])
            tops.append([p.getAABB(world.robot, link, physicsClientId=c)[1][2] for link in links])
        fixed = [low for low, high in zip(*tops) if abs(high - low) < 1e-9]
        carried = [
            low - world.kinematics.lower[0] for low, high in zip(*tops) if abs(high - low) >= 1e-9
        ]
        return max(fixed, default=-np.inf), max(carried, default=-np.inf)

    def set_table_top(self, table_top_z: float | None) -> None:
        """Return the scene's table-top height; None: no tables (a scene-less simulation)."""
        if table_top_z is not None:
            self.world.set_table_top(table_top_z)
        self.table_top_z = table_top_z

    def distance(self, q: np.ndarray) -> float:
        """Closest distance, in m, of the arm at joints ``q (3,)`` to a table top.

        It is counted up to the clearance; inf when further (or without tables).
        """
        if self.table_top_z is None:
            return float('inf')
        world = self.world
        world.set_joint_positions(q)
        closest = [
            point[8]
            for table in world.tables
            for point in p.getClosestPoints(
                world.robot, table, self.clearance, physicsClientId=world.client
            )
        ]
        return min(closest, default=float('inf'))

    def reference(self, trajectory: JointTrajectory, q: np.ndarray,
                  qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return times (n,) and the positions, velocities and feed-forward accelerations (n, 3).

        They are what the controller commands for ``trajectory`` started from the state
        ``q, qd (3,)``.
        """
        world = self.world
        started = trajectory.with_start(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        q_ref, qd_ref, qdd_ref, _ = reference_grid(
            started, world.time_step, world.kinematics.lower, world.kinematics.upper
        )
        return np.arange(len(q_ref)) * world.time_step, q_ref, qd_ref, qdd_ref

    def check(
        self, trajectory: JointTrajectory, q: np.ndarray, qd: np.ndarray
    ) -> TableContact | Overload | None:
        """:meth:`first_contact`, then :meth:`first_overload`, from one sampling of the reference.

        Returns the first finding, or None when the goal may run.
        """
        return self.check_reference(*self.reference(trajectory, q, qd))

    def check_reference(self, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                        accelerations: np.ndarray) -> TableContact | Overload | None:
        """:meth:`check` of a reference sampled already (:meth:`reference`'s four arrays)."""
        return self._contact(times, positions) or self._overload(times, positions, velocities,
                                                                 accelerations)

    def first_contact(
        self, trajectory: JointTrajectory, q: np.ndarray, qd: np.ndarray
    ) -> TableContact | None:
        """Where the controller's reference for ``trajectory`` first comes near a table top.

        The reference starts from the state ``q, qd (3,)`` and is sampled at every physics step;
        near is within the clearance. Returns None if nowhere.
        """
        return self._contact(*self.reference(trajectory, q, qd)[:2])

    def first_overload(
        self, trajectory: JointTrajectory, q: np.ndarray, qd: np.ndarray
    ) -> Overload | None:
        """Where the reference for ``trajectory`` from ``q, qd (3,)`` first needs too much effort.

        Too much: more than the allowed effort (inverse dynamics of the arm along it: gravity,
        Coriolis and inertia); None if nowhere.
        """
        return self._overload(*self.reference(trajectory, q, qd))

    def _contact(self, times: np.ndarray, positions: np.ndarray) -> TableContact | None:
        if self.table_top_z is None:
            return None
        highest = np.maximum(self._fixed_top, positions[:, 0] + self._carried_top)
        near = highest >= self.table_top_z - self.clearance
        for t, row in zip(times[near], positions[near]):
            gap = self.distance(row)
            if gap < self.clearance:
                return TableContact(time=float(t), positions=row, distance=gap)
        return None

    def _overload(self, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                  accelerations: np.ndarray) -> Overload | None:
        world = self.world
        for t, a, b, c in zip(
            times, positions.tolist(), velocities.tolist(), accelerations.tolist()
        ):
            effort = p.calculateInverseDynamics(world.robot, a, b, c, physicsClientId=world.client)
            for j, (value, allowed) in enumerate(zip(effort, self.allowed_effort)):
                if abs(value) > allowed:
                    return Overload(
                        time=float(t), joint=j, effort=float(value), allowed=float(allowed)
                    )
        return None

    def check_scene(self, scene: Scene) -> None:
        """Build ``scene``'s fruits in this world and remove them again.

        Raises SceneError (or another IPrompError) where :meth:`World.load_scene` would fail,
        before a simulation takes the scene. The table tops are put back where
        :meth:`set_table_top` had them.
        """
        world = self.world
        try:
            world.load_scene(scene)
        finally:
            world.clear_scene()
            if self.table_top_z is not None:
                world.set_table_top(self.table_top_z)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> 'GoalGuard':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
