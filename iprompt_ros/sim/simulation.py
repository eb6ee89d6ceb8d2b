"""The simulation harvester_sim_node runs: its arms, their scene and a clock that never goes back.

One arm is a :class:`~iprompt_ros.sim.harvester.Harvester`; several are a
:class:`~iprompt_ros.sim.harvester.Robot`, one world loaded, reset and stepped for all. A scene is
reloaded whole (arms home, punnets empty); one that no longer reads or loads leaves the scene
loaded before in place, and the answer says so. The world's clock restarts at each reload; the
simulation's (:attr:`Simulation.time`, ``/clock``) runs on. No ROS: the node wires its ``scene``
parameter and ``~/reset`` service to :meth:`Simulation.check_scene` and :meth:`Simulation.reload`.
"""

from __future__ import annotations

from collections.abc import Sequence

from iprompt_ros.config.arms import RobotArm
from iprompt_ros.config.params import PlannerParams
from iprompt_ros.errors import IPrompError, SceneError
from iprompt_ros.planning.scene import Scene, load_scene
from iprompt_ros.sim.harvester import Harvester, Robot
from iprompt_ros.sim.params import SimParams


class Simulation:
    """The simulated arms and the scene loaded in their world.

    Parameters
    ----------
    arms : sequence of RobotArm
        :func:`iprompt_ros.config.arms.robot_arms`; one arm: a single :class:`Harvester` at the
        origin.
    sim, planner : SimParams, PlannerParams
    gui : bool
        Open the pybullet GUI.
    scene : Scene, optional
        Loaded at the start; None: no fruits. ``scene_name`` names it in the pick reports (the
        ``scene`` parameter it was read from).

    Attributes
    ----------
    harvesters : list of Harvester
        One per arm, in the order of ``arms``; ``harvester`` is the first.
    robot : Robot or None
        With several arms; ``world`` is the world of all of them.
    scene : Scene or None
        Loaded now; ``scene_name`` its name ('' without a scene).
    clock_offset : float
        Simulated time (s) before the last reload.
    """

    def __init__(self, arms: Sequence[RobotArm], sim: SimParams, planner: PlannerParams,
                 gui: bool = False, scene: Scene | None = None, scene_name: str = '') -> None:
        if len(arms) == 1:
            self.robot = None
            self.harvesters = [Harvester(sim, planner, gui=gui)]
        else:
            self.robot = Robot(arms, sim, planner, gui=gui)
            self.harvesters = self.robot.harvesters
        self.harvester = self.harvesters[0]
        self.world = self.robot.world if self.robot is not None else self.harvester.world
        self._owner = self.robot if self.robot is not None else self.harvester
        self.scene = scene
        self.scene_name = scene_name if scene is not None else ''
        self.clock_offset = 0.0
        try:
            if scene is not None:
                self._load(scene)
            self._owner.reset()
        except Exception:
            self.close()    # a scene that does not load leaves no pybullet client behind
            raise

    @property
    def time(self) -> float:
        """Clock of the simulation (s), monotonic across reloads."""
        return self.clock_offset + self.world.time

    def check_scene(self, value: str, max_fruits: int) -> Scene | None:
        """Return the scene ``value`` names (None for '').

        Read within bounds and built once in the goal guard's own world (its stems checked as
        loading checks them), so that a scene accepted loads; SceneError otherwise.
        """
        scene = load_scene(value, max_fruits)
        if scene is not None:
            try:
                self._owner.check_scene(scene)
            except IPrompError as exc:
                raise SceneError(f'scene {value!r} cannot be loaded: {exc}') from None
        return scene

    def reload(self, name: str, max_fruits: int, scene: Scene | None = None,
               checked: bool = False) -> tuple[bool, str]:
        """Load the scene ``name`` names again (``scene`` when ``checked``), arms home at rest.

        Punnets empty; the clock runs on. Returns whether it loaded and a message saying what is
        loaded now: a scene that does not read or load leaves the one loaded before (reloaded, at
        rest), or an empty world should that fail too.
        """
        self.clock_offset += self.world.time
        try:
            if not checked:
                scene = load_scene(name, max_fruits)
            self._load(scene)
        except IPrompError as exc:
            kept = self.scene
            try:
                self._load(kept)
            except IPrompError:
                # loaded before, it loads again; should it not, the world is empty
                kept = None
                self._load(None)
            self.scene = kept
            self._owner.reset()
            if kept is None:
                self.scene_name = ''
            return False, f'scene {name!r} could not be loaded ({exc}); ' + (
                f'the scene loaded before ({kept.name or "unnamed"}, {len(kept)} fruits) is kept'
                if kept is not None
                else 'the world is empty'
            )
        self.scene = scene
        self.scene_name = name if scene is not None else ''
        self._owner.reset()
        return True, (
            f'scene {name} ({len(scene)} fruits)' if scene is not None else 'empty scene'
        ) + ', arm home'

    def _load(self, scene: Scene | None) -> None:
        if scene is None:
            self.world.clear_scene()
        else:
            self._owner.load_scene(scene)

    def close(self) -> None:
        """Close the arms' worlds and goal guards."""
        self._owner.close()
