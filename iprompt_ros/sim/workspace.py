"""Keep the arm out of the table tops: the controller's reference checked against them before it runs.

Goals within the joint and speed limits can still press the funnel into the underside of a table top (the
z joint reaches 0.51, the table top lies at 0.40): pushed at the full effort and sliding off the table's
edge, the joints then reached several times their speed limits. The arm cannot tell this from its joint
limits, so the simulated controller asks its own pybullet world: the robot and the two table tops of the
current scene, no fruits (they are meant to be pushed), posed at the reference's samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from iprompt_ros.params import PlannerParams
from iprompt_ros.sim.controller import JointTrajectory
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


class TableGuard:
    """The robot and the table tops in a headless pybullet client of their own.

    Parameters
    ----------
    sim, planner : SimParams, PlannerParams, optional
        The same parameter sets as the simulated world's.
    clearance : float, optional
        Distance (m) below which the arm counts as touching a table; default ``controller.table_clearance``.
    """

    def __init__(self, sim: SimParams | None = None, planner: PlannerParams | None = None,
                 clearance: float | None = None) -> None:
        self.world = World(sim, planner, gui=False)
        self.clearance = float(self.world.sim.controller.table_clearance if clearance is None else clearance)
        self.table_top_z: float | None = None
        self._fixed_top, self._carried_top = self._heights()

    def _heights(self) -> tuple[float, float]:
        """The highest point of the links that stay put, and that of the links the z joint carries, above the
        z joint's position. The other joints turn about vertical axes, which changes no link's height; so
        the arm's highest point is ``max(fixed, q_z + carried)``, and only samples reaching the table's
        underside need pybullet."""
        world, c = self.world, self.world.client
        links = range(-1, p.getNumJoints(world.robot, physicsClientId=c))
        tops = []
        for z in world.kinematics.lower[0], world.kinematics.lower[0] + 0.1:
            world.set_joint_positions([z, *world.home[1:]])
            tops.append([p.getAABB(world.robot, link, physicsClientId=c)[1][2] for link in links])
        fixed = [low for low, high in zip(*tops) if abs(high - low) < 1e-9]
        carried = [low - world.kinematics.lower[0] for low, high in zip(*tops) if abs(high - low) >= 1e-9]
        return max(fixed, default=-np.inf), max(carried, default=-np.inf)

    def set_table_top(self, table_top_z: float | None) -> None:
        """The scene's table-top height; None: no tables (a scene-less simulation)."""
        if table_top_z is not None:
            self.world.set_table_top(table_top_z)
        self.table_top_z = table_top_z

    def distance(self, q: np.ndarray) -> float:
        """Closest distance (m) of the arm at joints ``q (3,)`` to a table top, up to the clearance; inf when
        further (or without tables)."""
        if self.table_top_z is None:
            return float('inf')
        world = self.world
        world.set_joint_positions(q)
        closest = [point[8] for table in world.tables
                   for point in p.getClosestPoints(world.robot, table, self.clearance, physicsClientId=world.client)]
        return min(closest, default=float('inf'))

    def first_contact(self, trajectory: JointTrajectory, q: np.ndarray, qd: np.ndarray) -> TableContact | None:
        """Where the controller's reference for ``trajectory``, started from the state ``q, qd (3,)``, first
        comes within the clearance of a table top, sampled at every physics step; None if nowhere."""
        if self.table_top_z is None:
            return None
        dt = self.world.time_step
        reference = trajectory.with_start(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        times = np.arange(int(np.ceil(reference.end_time / dt + 1e-9)) + 1) * dt
        positions = reference.sample(times)[0]
        highest = np.maximum(self._fixed_top, positions[:, 0] + self._carried_top)
        near = highest >= self.table_top_z - self.clearance
        for t, row in zip(times[near], positions[near]):
            gap = self.distance(row)
            if gap < self.clearance:
                return TableContact(time=float(t), positions=row, distance=gap)
        return None

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> 'TableGuard':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
