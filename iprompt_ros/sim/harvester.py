"""The simulated harvester: world, effort controller and funnel gripper stepping through a pick.

A pick (Sect. IV of the paper): the arm follows a joint trajectory while the infra-red sensors
watch the funnel. When the *target* is inside, the arm leaves the trajectory and rises
``funnel.cut_lift`` (2 cm), the scissor cuts the stem after ``funnel.cut_delay`` and the fruit
drops into the punnet: success, if the target is still in the funnel at the cut. If the trajectory
ends without the target inside, the pick fails after ``funnel.detect_timeout``. Other fruits seen
inside are reported, not cut.

The log records, after every physics step, the gripper frame, the joints (actual and desired) and
every fruit centre, for Table I (:mod:`iprompt_ros.sim.metrics`). It restarts with each pick (or
trajectory followed) and stops after ``metrics.log_max_duration``, so a long-running node does not
grow without end. ROS-free: a node wraps :class:`Harvester`, stepping it from a timer and turning
goals into trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from iprompt_ros.behaviour.allocation import ArmModel
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.controller import ControllerState, EffortController, JointTrajectory
from iprompt_ros.sim.goal_guard import GoalGuard, OtherArm
from iprompt_ros.sim.gripper import InfraRedSensors, IRReading, in_funnel
from iprompt_ros.sim.metrics import AltitudeMetric, table_one
from iprompt_ros.sim.params import SimParams
from iprompt_ros.sim.world import ArmWorld, World

IDLE, APPROACH, LIFT, CUT, DONE = 'idle', 'approach', 'lift', 'cut', 'done'


@dataclass(frozen=True)
class PickResult:
    """The outcome of one pick.

    Attributes
    ----------
    target_id : str or None
        The fruit to pick (None: none was named and no ripe fruit entered the funnel).
    success : bool
        The target was swallowed, still in the funnel at the cut, and cut into the punnet.
    outcome : str
        ``'cut'``, ``'not_detected'`` (never inside before the timeout), ``'escaped'`` (inside at
        the detection, out of the funnel at the cut) or ``'aborted'``.
    detect_time, cut_time : float
        Simulated times (s) of the detection and of the cut; NaN when they did not happen.
    target_rest : array, shape (3,)
        The target's rest position (the scene pose, where its stem's spring pulls it).
    target_displacement : float
        |target at the detection - target_rest| (m): how far it was pushed before it was swallowed.
        NaN when not detected.
    target_max_displacement : float
        Largest distance of the target from its rest position before the detection (or the end)
        (m).
    neighbour_max_displacement : dict of str to float
        The same for every other fruit, over the whole pick (m); NaN for fruits cut before it.
    others_inside : tuple of str
        Fruits other than the target that the sensors saw inside the funnel.
    start_time, end_time : float
        Simulated times (s) the pick started and ended.
    """

    target_id: str | None
    success: bool
    outcome: str
    detect_time: float
    cut_time: float
    target_rest: np.ndarray
    target_displacement: float
    target_max_displacement: float
    neighbour_max_displacement: dict[str, float]
    others_inside: tuple[str, ...]
    start_time: float
    end_time: float

    @property
    def duration(self) -> float:
        return self.end_time - self.start_time


@dataclass
class SimLog:
    """Per-step record of the simulation; :meth:`arrays` stacks it.

    After ``arrays()``: ``times (n,)``, ``gripper (n, 3)``, ``joint_positions (n, 3)``,
    ``joint_desired (n, 3)``, ``fruits (n, m, 3)`` (NaN once a fruit is cut), ``fruit_ids`` (m,).
    """

    fruit_ids: tuple[str, ...] = ()
    truncated: bool = False  # steps were dropped past metrics.log_max_duration
    times: list[float] = field(default_factory=list)
    gripper: list[np.ndarray] = field(default_factory=list)
    joint_positions: list[np.ndarray] = field(default_factory=list)
    joint_desired: list[np.ndarray] = field(default_factory=list)
    fruits: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.times)

    def arrays(self) -> dict[str, np.ndarray]:
        m = len(self.fruit_ids)
        return {'times': np.asarray(self.times, dtype=float),
                'gripper': np.asarray(self.gripper, dtype=float).reshape(-1, 3),
                'joint_positions': np.asarray(self.joint_positions, dtype=float).reshape(-1, 3),
                'joint_desired': np.asarray(self.joint_desired, dtype=float).reshape(-1, 3),
                'fruits': np.asarray(self.fruits, dtype=float).reshape(-1, m, 3),
                'fruit_ids': np.asarray(self.fruit_ids, dtype=object)}

    def clear(self) -> None:
        for name in ('times', 'gripper', 'joint_positions', 'joint_desired', 'fruits'):
            getattr(self, name).clear()


@dataclass
class _Pick:
    """Book-keeping of the pick under way (plain floats: it is updated every step)."""

    target: str | None
    rest: list[list[float]]         # fruit centres at the start, (n) rows of 3
    start_time: float
    give_up_time: float             # no target inside by then: not detected
    max_squared: list[float]        # per fruit, largest squared distance from rest so far
    others: list[str] = field(default_factory=list)
    detect_time: float = math.nan
    detect_position: list[float] | None = None
    target_max: float = math.nan    # the target's largest displacement before the detection
    cut_time: float = math.nan
    phase_start: float = 0.0

    def track(self, positions: list[list[float]]) -> None:
        """Update the largest displacements with this step's fruit centres.

        NaN rows (cut fruits) are skipped.
        """
        best = self.max_squared
        for i, ((x, y, z), (a, b, c)) in enumerate(zip(positions, self.rest)):
            d = (x - a) ** 2 + (y - b) ** 2 + (z - c) ** 2
            if d > best[i]:  # False for NaN
                best[i] = d


class Harvester:
    """World + effort controller + infra-red sensors, and the pick's sequence.

    Parameters
    ----------
    sim : SimParams, optional
    planner : PlannerParams, optional
        Arm and gripper facts (``config/planner.yaml``).
    gui : bool, optional
        Default ``sim.gui``.
    log : bool
        Record every step in :attr:`log` (default True).
    world : ArmWorld, optional
        One arm of a shared world (a robot of several arms): this harvester is that arm; the
        world is stepped, loaded and reset for all by its owner (:class:`Robot`).
    """

    def __init__(self, sim: SimParams | None = None, planner: PlannerParams | None = None,
                 gui: bool | None = None, log: bool = True, world: ArmWorld | None = None) -> None:
        self.world = world if world is not None else World(sim, planner, gui)
        self.sim = self.world.sim
        self.controller = EffortController(self.world)
        self.sensors = InfraRedSensors(self.world)
        self.logging = log
        self.log = SimLog()
        self.phase = IDLE
        self.result: PickResult | None = None
        self.reading: IRReading | None = None
        self._pick: _Pick | None = None
        self._guard: GoalGuard | None = None    # made when first asked: a second pybullet world
        # On a robot of several arms (set by Robot): this arm, by the allocator's measure, and the
        # others, which its goals keep clear of.
        self.model: ArmModel | None = None
        self.others: list[Harvester] = []

    # -- scene ------------------------------------------------------------------------------------
    def load_scene(self, scene: Scene) -> None:
        """Put a scene's fruits in the world (the arm stays where it is); clears the log."""
        self.world.load_scene(scene)
        self._reset_log()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start again: arm at ``q`` (default home) holding, fruits at rest, punnet empty.

        The clock and the log restart at zero; a pick under way is dropped.
        """
        self.world.reset(q)
        self.controller.hold()
        self.phase, self.result, self._pick = IDLE, None, None
        self._reset_log()

    def _reset_log(self) -> None:
        ids = self.world.fruits.ids if self.world.fruits is not None else ()
        self.log = SimLog(fruit_ids=ids)

    # -- picking ----------------------------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """Whether a pick is under way."""
        return self.phase in (APPROACH, LIFT, CUT)

    @property
    def guard(self) -> GoalGuard:
        """Guard of a goal's reference (tables, efforts), with this world's table tops."""
        if self._guard is None:
            self._guard = GoalGuard(self.world.sim, self.world.planner)
        self._guard.set_table_top(self.world.table_top_z)
        return self._guard

    def other_arms(self) -> list[OtherArm]:
        """Return the robot's other arms now: where each stands, the rest of its running goal."""
        return [OtherArm(h.model, h.world.joint_state()[0], h.controller.remaining())
                for h in self.others if h.model is not None]

    def check_scene(self, scene: Scene) -> None:
        """Raise what :meth:`load_scene` would raise for ``scene``, without touching this world.

        That is a SceneError (a stem too short, too stiff for the time step, ...). The goal guard's
        world builds the scene instead.
        """
        self.guard.check_scene(scene)

    def follow(self, trajectory: JointTrajectory) -> int:
        """Follow a trajectory without picking (no cut); restarts the log.

        Returns the samples clipped.
        """
        self.abort()
        self._reset_log()
        return self.controller.follow(trajectory)

    def start_pick(self, trajectory: JointTrajectory, target_id: str | None = None) -> int:
        """Start a pick along ``trajectory``.

        ``target_id`` None takes the first ripe fruit seen inside.

        Returns the number of reference samples clipped to the joint limits.
        """
        fruits = self.world.fruits
        if fruits is None:
            raise RuntimeError('no scene is loaded')
        if target_id is not None and not fruits.attached(target_id):
            raise KeyError(
                f'fruit {target_id} is not hanging in the scene (unknown or already cut)'
            )
        self.abort()
        self._reset_log()
        clipped = self.controller.follow(trajectory)
        now = self.world.time
        # Rest: the scene pose (the springs' rest), whatever a previous pick left swinging.
        rest = np.where(np.isnan(fruits.positions()), np.nan, fruits.rest_positions)
        give_up = now + self.controller.trajectory.end_time + self.sim.funnel.detect_timeout
        self._pick = _Pick(
            target=target_id,
            rest=rest.tolist(),
            start_time=now,
            give_up_time=give_up,
            max_squared=[0.0] * len(fruits),
            phase_start=now,
        )
        self.phase, self.result = APPROACH, None
        return clipped

    def preempt(self, trajectory: JointTrajectory) -> int:
        """Replace the trajectory of the pick under way, which goes on with its target and account.

        The account is what was seen inside and the displacements. The controller starts
        ``trajectory`` from the arm's position and velocity when its first point lies after time
        zero; the pick now gives up ``funnel.detect_timeout`` after its end. Returns the number of
        reference samples clipped.

        Raises RuntimeError when no pick is approaching its target (none runs, or it is lifting or
        cutting: the target is already inside).
        """
        if self.phase != APPROACH or self._pick is None:
            raise RuntimeError(f'no pick is approaching its target (phase {self.phase})')
        clipped = self.controller.follow(trajectory)
        self._pick.give_up_time = (self.world.time + self.controller.trajectory.end_time
                                   + self.sim.funnel.detect_timeout)
        return clipped

    def abort(self) -> PickResult | None:
        """Stop a pick under way (the arm holds where it is).

        Returns its result, outcome 'aborted'.
        """
        if not self.busy:
            return None
        self.controller.hold()
        return self._finish(False, 'aborted')

    def step(self) -> ControllerState:
        """One physics step: control, physics, sensors, the pick's sequence, the log."""
        state = self.controller.step()
        self.world.step()
        self.observe(state)
        return state

    def observe(self, state: ControllerState) -> ControllerState:
        """After the physics step: sensors, the pick's sequence, the log."""
        world = self.world
        if not (self.busy or self.logging):
            return state
        # Read once per step what the sensors, the sequence and the log all need.
        pose = world.gripper_pose()
        positions = world.fruits.positions() if world.fruits is not None else np.zeros((0, 3))
        if self.busy:
            self.reading = self.sensors.read(pose, positions)
            self._advance(pose, positions)
        if self.logging:
            self._record(state, pose[0], positions)
        return state

    def run(self, duration: float) -> None:
        """Step for ``duration`` simulated seconds."""
        for _ in range(int(round(duration / self.world.time_step))):
            self.step()

    def run_pick(self, trajectory: JointTrajectory, target_id: str | None = None) -> PickResult:
        """:meth:`start_pick`, then step until the pick ends."""
        self.start_pick(trajectory, target_id)
        while self.busy:
            self.step()
        assert self.result is not None
        return self.result

    def _advance(self, pose: tuple[np.ndarray, np.ndarray], positions: np.ndarray) -> None:
        pick, world, reading = self._pick, self.world, self.reading
        assert pick is not None and world.fruits is not None and reading is not None
        fruits = world.fruits
        rows = positions.tolist()
        pick.track(rows)
        if self.phase == APPROACH:
            for fruit_id in reading.inside:
                if pick.target is None and fruits.scene.ripe[fruits.index(fruit_id)]:
                    pick.target = fruit_id
                if fruit_id != pick.target and fruit_id not in pick.others:
                    pick.others.append(fruit_id)
            if pick.target is not None and reading.contains(pick.target):
                i = fruits.index(pick.target)
                pick.detect_time, pick.detect_position = world.time, rows[i]
                pick.target_max = math.sqrt(pick.max_squared[i])
                self._lift()
            elif world.time >= pick.give_up_time - 1e-12:
                self._finish(False, 'not_detected')
        elif self.phase == LIFT and self.controller.done:
            self.phase, pick.phase_start = CUT, world.time
        elif (
            self.phase == CUT
            and world.time - pick.phase_start >= self.sim.funnel.cut_delay - 1e-12
        ):
            i = fruits.index(pick.target)
            # The scissor cuts what is in the funnel: the target must still be in it (up to half
            # its radius above the opening, the stem side).
            if in_funnel(world, positions[i], above=0.5 * self.sim.fruit.radius, pose=pose):
                world.cut(pick.target)
                pick.cut_time = world.time
                self._finish(True, 'cut')
            else:
                self._finish(False, 'escaped')

    def _lift(self) -> None:
        """Leave the trajectory and rise ``cut_lift`` from where the arm is.

        The rise goes from the arm's velocity to rest.
        """
        q, qd = self.world.joint_state()
        goal = q.copy()
        goal[0] += self.sim.funnel.cut_lift
        lift = JointTrajectory(
            [0.0, self.sim.funnel.lift_duration], [q, goal], velocities=[qd, np.zeros(3)]
        )
        self.controller.follow(lift)
        self.phase = LIFT

    def _finish(self, success: bool, outcome: str) -> PickResult:
        pick, fruits = self._pick, self.world.fruits
        assert pick is not None and fruits is not None
        target = pick.target
        i = fruits.index(target) if target is not None else None
        rest = np.array(pick.rest[i]) if i is not None else np.full(3, np.nan)
        displacement = (float(np.linalg.norm(np.array(pick.detect_position) - rest))
                        if pick.detect_position is not None else math.nan)
        target_max = pick.target_max
        if i is not None and math.isnan(target_max):  # never detected: over the whole pick
            target_max = math.sqrt(pick.max_squared[i])
        neighbours = {
            fruit_id: math.nan if math.isnan(pick.rest[k][0]) else math.sqrt(pick.max_squared[k])
            for k, fruit_id in enumerate(fruits.ids)
            if fruit_id != target
        }
        self.result = PickResult(
            target_id=target,
            success=success,
            outcome=outcome,
            detect_time=pick.detect_time,
            cut_time=pick.cut_time,
            target_rest=rest,
            target_displacement=displacement,
            target_max_displacement=target_max,
            neighbour_max_displacement=neighbours,
            others_inside=tuple(pick.others),
            start_time=pick.start_time,
            end_time=self.world.time,
        )
        self.phase = DONE
        return self.result

    # -- log --------------------------------------------------------------------------------------
    def _record(self, state: ControllerState, gripper: np.ndarray, positions: np.ndarray) -> None:
        world, log = self.world, self.log
        if log.times and world.time - log.times[0] > self.sim.metrics.log_max_duration:
            log.truncated = True
            return
        log.times.append(world.time)
        log.gripper.append(gripper)
        log.joint_positions.append(world.joint_state()[0])
        log.joint_desired.append(state.desired_positions)
        log.fruits.append(positions)

    def metrics(self, fruit_ids: list[str] | None = None) -> dict[str, AltitudeMetric]:
        """Compute Table I over the log (the last pick) for ``fruit_ids`` (default: all)."""
        data = self.log.arrays()
        ids = list(self.log.fruit_ids) if fruit_ids is None else fruit_ids
        columns = {
            fruit_id: data['fruits'][:, list(self.log.fruit_ids).index(fruit_id)]
            for fruit_id in ids
        }
        gripper = self.world.planner.gripper
        return table_one(
            data['times'],
            data['gripper'],
            columns,
            self.sim.metrics.altitude_tolerance,
            gripper.opening_radius + gripper.fruit_radius_max,
        )

    # -- lifetime ---------------------------------------------------------------------------------
    def close(self) -> None:
        if self._guard is not None:
            self._guard.close()
        self.world.close()

    def __enter__(self) -> 'Harvester':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Robot:
    """Several arms in one world, each a :class:`Harvester` (issue 13).

    The world is built, loaded, reset and stepped once for all of them.

    Parameters
    ----------
    arms : sequence of RobotArm
        :func:`iprompt_ros.config.arms.robot_arms`: each arm's name, parameters and mount.
    sim, planner, gui, log
        As :class:`Harvester`'s.
    """

    def __init__(self, arms, sim: SimParams | None = None, planner: PlannerParams | None = None,
                 gui: bool | None = None, log: bool = True) -> None:
        self.world = World(sim, planner, gui, arms=[(a.name, a.arm, a.mount) for a in arms])
        self.sim = self.world.sim
        self.harvesters = [Harvester(world=ArmWorld(self.world, k), log=log)
                           for k in range(len(arms))]
        # the allocator's model of each arm (allocator_node builds the same from config/arms.yaml),
        # padded by the simulated links' half width
        half_width = 0.5 * self.sim.robot.link_width
        for arm, harvester in zip(arms, self.harvesters):
            harvester.model = ArmModel(arm.name, np.asarray(arm.mount, dtype=float),
                                       ScaraKinematics(arm.arm), link_half_width=half_width)
            harvester.others = [h for h in self.harvesters if h is not harvester]

    def load_scene(self, scene: Scene) -> None:
        """Put a scene's fruits in the world, for every arm (the arms stay where they are)."""
        self.world.load_scene(scene)
        for harvester in self.harvesters:
            harvester.world.refresh()
            harvester._reset_log()

    def clear_scene(self) -> None:
        self.world.clear_scene()

    def reset(self) -> None:
        """Every arm home holding, fruits at rest, punnets empty; the clock restarts at zero."""
        self.world.reset()
        for harvester in self.harvesters:
            harvester.reset()

    def check_scene(self, scene: Scene) -> None:
        """As :meth:`Harvester.check_scene` (the first arm's goal guard builds it)."""
        self.harvesters[0].check_scene(scene)

    def close(self) -> None:
        for harvester in self.harvesters:
            harvester.close()
        self.world.close()
