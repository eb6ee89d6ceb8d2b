"""planner_node's picks one after another, without ROS.

Which pick may start now, the pick that runs and its closed loop, pick_all's count of picks left,
and the cut after each pick: the next pick plans only on detections stamped after the last one
ended, and not on the first pair after it either (that pair may have been on its way when the pick
ended, the fruit still in it). The node sends the goals and hands every detection pair and every
end of a goal to a :class:`PickSequence`.

Times are seconds on the node's clock; points are (3,) in the arm base frame, metres. The node
accepts only detections stamped close to its clock, so the cut compares like with like as long as
the clock stays the one it was taken on; a cut in the future of the clock was taken on another one
(``use_sim_time`` flipped, a simulation restarted at zero, a wall clock stepped back) and is taken
again on this one (:meth:`PickSequence.detected`).
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from iprompt_ros.behaviour.closed_loop import ClosedLoop, Replan
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.scene import Scene


@dataclass
class PickSequence:
    """The picking state of one arm's planner.

    Attributes
    ----------
    start : array, shape (3,)
        Where the next pick starts without joint_states: the last successful pick's target (the
        paper's cyclic picking), home at first.
    picks_left : int
        pick_all: how many more picks to try (0: no pick_all runs).
    preparing : bool
        A pick request waits for the action server or for fresh detections.
    plan : Plan or None
        The plan being executed, None when idle.
    loop : ClosedLoop or None
        The running pick's closed loop (``closed_loop.enabled``).
    goal_start : float or None
        When the controller accepted the running goal (None until then).
    """

    start: np.ndarray
    picks_left: int = 0
    preparing: bool = False
    plan: Plan | None = None
    loop: ClosedLoop | None = None
    goal_start: float | None = None
    scenes: int = 0                         # detection pairs accepted so far
    scene_stamp: float | None = None        # the stamp of the last one
    cut_stamp: float | None = None          # when the last pick ended (see detected)
    next_pick_scene: int = 0                # a pick waits for this many pairs (one after a cut)
    # what ran when the last goal was sent: a re-plan the controller refuses goes back to it
    _running: tuple | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.start = np.array(self.start, dtype=float)

    def detected(self, stamp: float, now: float) -> None:
        """Count an accepted detection pair stamped ``stamp``, received at ``now``.

        The last pick ended before ``now``, on whatever clock the node reads now. A cut later than
        that was taken on another clock, not the one the detections are stamped on: kept, it would
        refuse every pick from then on. It becomes ``now``, the latest the pick can have ended on
        this clock (and the count still waits for the second pair after the pick).
        """
        if self.cut_stamp is not None and self.cut_stamp > now:
            self.cut_stamp = now
        self.scene_stamp = stamp
        self.scenes += 1

    def fresh(self) -> bool:
        """Whether the detections are newer than the last pick.

        Stamped after it ended, and the second pair since (the first may have been on its way when
        it ended).
        """
        if self.cut_stamp is None:
            return True
        return (self.scene_stamp is not None and self.scene_stamp > self.cut_stamp
                and self.scenes >= self.next_pick_scene)

    def busy(self) -> str | None:
        """Why no pick can start now, or None.

        (The words 'in progress' tell a caller to try again.)
        """
        if self.picks_left > 0:
            return f'pick_all is in progress: {self.picks_left} pick(s) left'
        if self.plan is not None:
            return f'a pick is in progress ({self.plan.target_id})'
        if self.preparing:
            return 'a pick is in progress (waiting for the action server or fresh detections)'
        return None

    def continues(self) -> bool:
        """Whether pick_all goes on with its next pick now (a detection pair came)."""
        return self.picks_left > 0 and not self.preparing and self.fresh()

    def refusal(self, scene: Scene | None, server_ready: Callable[[], bool],
                server: str, max_sigma: float = math.inf) -> str | None:
        """Why the next pick cannot be sent now, or None.

        On the detections ``scene``, to the action server ``server`` (asked ``server_ready()``
        last: never a blocking wait). pick_all stops (no picks left) where waiting would not help:
        no ripe fruit, no server. Fruits less sure than ``max_sigma`` (``Scene.sigmas``, m) are
        named: a ripe one among them is no target until more frames make it sure.
        """
        if self.plan is not None:
            return 'a pick is in progress'
        if scene is None:
            return 'no detections yet'
        if not scene.ripe_ids:
            self.picks_left = 0
            unsure = [f'{i} ({s * 1e3:.1f} mm)' for i, s in zip(scene.ids, scene.sigmas.tolist())
                      if s > max_sigma]
            if unsure:
                return (f'no ripe fruit detected sure enough to pick: {len(unsure)} fruit(s) '
                        f'less sure than {max_sigma * 1e3:.1f} mm, not attempted blind: '
                        f'{", ".join(unsure[:5])}')
            return 'no ripe fruit detected'
        if not self.fresh():
            return 'no detections newer than the last pick yet'
        if not server_ready():
            self.picks_left = 0
            return f'action server {server} is not available'
        return None

    def stop(self) -> None:
        """End pick_all: no more picks."""
        self.picks_left = 0

    def preempt(self) -> None:
        """Give up the pick that runs for a newer request's (its goal is replaced or canceled).

        Nothing was cut: the detections stay fresh, and the newer pick plans on them at once.
        """
        self.plan, self.loop, self.goal_start, self._running = None, None, None, None
        self.picks_left = 0

    def began(self, loop: ClosedLoop | None) -> None:
        """Count a pick about to be sent, with its closed loop (None: open loop)."""
        self.picks_left = max(0, self.picks_left - 1)
        self.loop = loop

    def sent(self, plan: Plan) -> None:
        """``plan`` is sent as the pick's goal (the first, or a re-plan preempting the last)."""
        self._running = (self.plan, self.goal_start) if self.plan is not None else None
        self.plan, self.goal_start = plan, None

    def refused(self, reason: str) -> None:
        """Follow the goal that runs again: the controller refused the re-plan's goal."""
        if self._running is None:
            return
        (self.plan, self.goal_start), self._running = self._running, None
        if self.loop is not None:
            self.loop.refused(reason)

    def accepted(self, now: float) -> None:
        """Take note that the controller accepted the goal at ``now``."""
        self.goal_start = now

    def finished(self, ok: bool, now: float) -> None:
        """End the pick: its goal ended at ``now``, successfully if ``ok`` (else pick_all ends)."""
        plan, self.plan, self.loop, self.goal_start = self.plan, None, None, None
        if ok and plan is not None:
            # cyclic: without joint_states the next pick starts here
            self.start = plan.target.copy()
        # The next pick plans on detections made after this one ended (the fruit is gone).
        self.cut_stamp = now
        self.next_pick_scene = self.scenes + 2
        if not ok:
            self.picks_left = 0

    def follow(self, now: float, scene: Scene, position: Callable[[], np.ndarray | None],
               state: Callable[[], tuple[np.ndarray, np.ndarray] | None] | None = None
               ) -> Replan | None:
        """Check the running pick against the detections ``scene`` (the closed loop).

        ``position()`` is where the arm is (None: not known); ``state()`` its joint positions and
        velocities, where a re-plan starts (None: at rest). Returns the re-plan attempt made
        (its ``plan`` None when planning failed; the loop follows a new plan), or None: no closed
        loop, no goal accepted yet, no check due, or the plan still holds. The detections name the
        fruits by their order (``ripe_<i>``, ``unripe_<j>``), which changes as fruits hide and
        show: the loop matches them by position (:meth:`ClosedLoop.track`) before it compares them
        with the plan.
        """
        loop = self.loop
        if loop is None or self.goal_start is None:
            return None
        elapsed = now - self.goal_start
        if not loop.due(elapsed):
            return None
        here = position()
        if here is None:
            return None
        tried = len(loop.replans)
        loop.update(elapsed, here, loop.track(scene), state() if state is not None else None)
        return loop.replans[-1] if len(loop.replans) > tried else None
