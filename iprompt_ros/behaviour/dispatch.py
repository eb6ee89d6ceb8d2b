"""The allocator's run (issue 13): idle arms sent home, the dispatcher.

Sending an idle arm home, and the :class:`Dispatcher` state machine of each arm (idle, starting,
picking, homing); the fruits are named across frames by
:class:`iprompt_ros.behaviour.fruit_names.FruitNames`.

ROS-free; the decisions themselves come from :func:`iprompt_ros.behaviour.allocation.allocate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from iprompt_ros.behaviour.allocation import (ASSIGNED, FAILED, OUT_OF_REACH, TOO_CLOSE, WAITING,
                                              AllocationSettings, ArmModel, ArmState, Decision,
                                              allocate)
from iprompt_ros.behaviour.fruit_names import FruitNames, Naming
from iprompt_ros.planning.kinematics import ScaraKinematics


# -- going home -----------------------------------------------------------------------------------
def home_trajectory(kinematics: ScaraKinematics, q: np.ndarray,
                    margin: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """Joint waypoints taking an arm from ``q (3,)`` to its home position, at rest at each.

    The arm first goes straight down to the home height (the fruits hang above the gripper, from
    stems above them), then turns the two revolute joints to home.

    Each segment lasts what a cubic rest-to-rest move needs to stay within ``velocity_max``
    (peak 1.5 dq / T) and ``acceleration_max`` (peak 6 dq / T^2), times ``margin``.

    Returns
    -------
    times : array, shape (2,)
        Time of each waypoint from the start (s).
    positions : array, shape (2, 3)
    """
    q = np.asarray(q, dtype=float).reshape(3)
    home = kinematics.inverse(np.asarray(kinematics.arm.home_position, dtype=float))[0]
    low = q.copy()
    low[0] = home[0]
    times, positions, t = [], [], 0.0
    for a, b in ((q, low), (low, home)):
        dq = np.abs(b - a)
        need = np.maximum(1.5 * dq / kinematics.velocity_max,
                          np.sqrt(6.0 * dq / kinematics.acceleration_max)).max()
        t += max(margin * float(need), 0.05)
        times.append(t)
        positions.append(b)
    return np.array(times), np.array(positions)


def sent_home(decisions: Sequence[Decision], arms: Sequence[ArmModel], idle: Sequence[bool],
              at_home: Sequence[bool], available: Sequence[bool]) -> list[int]:
    """Return the idle arms to send home after an allocation, by index.

    An idle arm stays where its last pick ended, and its footprint there counts: it can keep the
    other arm from a fruit (``too_close_to_other_arm``) as long as it stays. So an idle arm away
    from home goes home when it was given nothing and another arm is kept from a fruit, when no
    fruit waits for it, or when it may take none (its planner is gone or silent). The home
    footprints are far apart (each arm's home is on its own side of its base), and an arm at home
    holds the other back only by its links (``still_separation``): it has nowhere further to go.
    """
    names = [arm.name for arm in arms]
    blocked = {d.arm for d in decisions if d.reason == TOO_CLOSE}
    named = {d.arm for d in decisions if d.reason in (ASSIGNED, WAITING, TOO_CLOSE)}
    new = {d.arm for d in decisions if d.new}
    result = []
    for a, name in enumerate(names):
        if not idle[a] or at_home[a] or name in new:
            continue
        if not available[a] or name not in named or blocked - {name}:
            result.append(a)
    return result


# -- dispatching ----------------------------------------------------------------------------------
IDLE, STARTING, PICKING, HOMING = 'idle', 'starting', 'picking', 'homing'
#: What an arm can be doing, in the order of iprompt_msgs/ArmActivity's constants.
ACTIVITIES = (IDLE, STARTING, PICKING, HOMING)
#: Words of a planner's refusal that say "not now", not "this fruit failed": asked again. A
#: planner just started has no joint_states or action server yet; charged as failures, the first
#: fruit of an arm whose controller came up late was given up (a CI run, two-arm test, loaded).
NOT_NOW = ('in progress', 'no ripe fruit detected', 'no detections',
           'waiting for the first joint_states', 'is not available')


@dataclass
class ArmTask:
    """What one arm is doing, as the :class:`Dispatcher` drives it.

    ``starting``: given a fruit, its planner not yet asked (it first gets detections with only
    that fruit ripe) or not yet answered; ``picking``: its planner took the pick, the pick report
    is awaited; ``homing``: on its way home.
    """

    activity: str = IDLE
    fruit: str = ''
    target: np.ndarray | None = None    # the fruit's position when given (robot frame)
    start: np.ndarray | None = None     # where the arm was then
    finish: float = 0.0                 # estimated end (allocation clock)
    since: float = 0.0                  # wall time the activity or the request began
    frames: int = 0                     # detection frames sent to its planner since given
    asked: bool = False                 # pick_next asked, not answered
    retries: int = 0                    # "not now" answers for this fruit
    picked: int = 0
    failed: int = 0


@dataclass(frozen=True)
class Step:
    """One allocation: the decisions, and what the node is to do now.

    Attributes
    ----------
    decisions : list of Decision
    pick : list of int
        Arms whose planner is to be asked for the pick now (``pick_next``).
    home : list of int
        Arms to send home now.
    finished : bool
        Fruits were seen, every arm is idle, nothing more was started or sent home, and every
        ripe fruit left is settled with its reason (:meth:`Dispatcher.settled`): nothing will
        happen until something changes (a fruit appears, a planner comes back).
    """

    decisions: list[Decision]
    pick: list[int]
    home: list[int]
    finished: bool


class Dispatcher:
    """The allocation's state between detections, planners and pick reports.

    It knows which fruits hang, which are picked, who failed on what, what each arm does. ROS-free:
    allocator_node feeds it and carries out its :class:`Step`.

    Parameters
    ----------
    arms : sequence of ArmModel
    settings : AllocationSettings
    gate : float
        :class:`FruitNames`' gate (m).
    timeout : float
        Wall seconds a request or a pick may take before its planner counts as silent, and a
        move home before the arm counts as idle.
    frames_before_pick : int
        Detection frames an arm's planner gets with its new fruit ripe before it is asked: the
        planner plans on the latest frame it has, which must be one of these.
    max_retries : int
        "Not now" answers (:data:`NOT_NOW`) to one request after which it counts as failed.
    home_tolerance : float
        Distance from home within which an arm counts as home (m).

    A planner that leaves a request unanswered, or a pick unreported, past ``timeout`` is
    *silent* (:attr:`silent`): dead or stalled, though its service may still be in the graph
    (SIGSTOP; a SIGKILL until discovery times it out). Its arm is given nothing and its fruit goes
    back uncharged, since the fruit did not fail, the planner did, until the planner answers or
    cuts again, or its service leaves the graph (a planner that comes back is a new one).
    """

    def __init__(self, arms: Sequence[ArmModel], settings: AllocationSettings, gate: float,
                 timeout: float, frames_before_pick: int = 2, max_retries: int = 5,
                 home_tolerance: float = 0.01) -> None:
        self.arms, self.settings, self.gate, self.timeout = list(arms), settings, gate, timeout
        self.frames_before_pick, self.max_retries = frames_before_pick, max_retries
        self.home_tolerance = home_tolerance
        self.homes = [arm.mount + np.asarray(arm.kinematics.arm.home_position, dtype=float)
                      for arm in self.arms]
        self.positions = [h.copy() for h in self.homes]
        self.available = [False] * len(self.arms)
        # the task each silent planner left (None: it answers)
        self.silent: list[ArmTask | None] = [None] * len(self.arms)
        self.tasks = [ArmTask() for _ in self.arms]
        self.fruits: dict[str, np.ndarray] = {}        # ripe fruits hanging, robot frame
        self.picked: list[str] = []                    # in the order cut
        self.failures: dict[tuple[str, str], int] = {}
        self.assignments: list[tuple[str, str]] = []   # (fruit, arm), every fruit given
        self.seen = False
        self.names = FruitNames(gate)

    # inputs
    def observe(self, ripe: np.ndarray) -> Naming:
        """Take a frame's ripe fruit centres (n, 3), robot frame; say how they were named.

        :attr:`fruits` becomes this frame's, in its order. A fruit cut that has left the frame is
        forgotten by name: a neighbour pushed to where it hung is not taken for it (and for cut).
        """
        naming = self.names.name(ripe)
        self.fruits = {f: p.copy() for f, p in zip(naming.names, np.asarray(ripe, dtype=float))}
        for fruit in set(self.picked) - set(self.fruits):
            self.names.forget(fruit)
        self.seen = True
        return naming

    def set_position(self, a: int, position: np.ndarray) -> None:
        """Where arm ``a``'s gripper is (robot frame), from its joint states."""
        self.positions[a] = np.asarray(position, dtype=float).reshape(3)

    def set_available(self, a: int, available: bool) -> None:
        """Whether arm ``a``'s planner is there (its service is in the graph).

        A fruit given to an arm whose planner went before it was asked is given back. A planner
        gone from the graph is no longer silent: the one that comes back is a new one.
        """
        self.available[a] = bool(available)
        task = self.tasks[a]
        if not available:
            self.silent[a] = None
            if task.activity == STARTING and not task.asked:
                self.tasks[a] = ArmTask(picked=task.picked, failed=task.failed)

    def ready(self, a: int) -> bool:
        """Whether arm ``a`` may be given a fruit: its planner is there and answers."""
        return self.available[a] and self.silent[a] is None

    def frame_sent(self, a: int) -> None:
        """Return a detection frame went to arm ``a``'s planner."""
        self.tasks[a].frames += 1

    def ripe_for(self, a: int) -> list[str]:
        """Return the fruits arm ``a``'s planner is to see ripe: the one it was given.

        The others are obstacles to it.
        """
        task = self.tasks[a]
        if task.activity in (STARTING, PICKING) and task.fruit in self.fruits:
            return [task.fruit]
        return []

    def answered(self, a: int, accepted: bool, message: str, wall: float) -> None:
        """Take the planner's answer to ``pick_next``.

        An answer after the planner went silent says it lives again; one that takes the pick it
        was silent on makes that pick the arm's again, unless the fruit went to another arm or
        was cut meanwhile.
        """
        task = self.tasks[a]
        left = self.silent[a]
        if left is not None:
            self.silent[a] = None
            held = {t.fruit for t in self.tasks if t.activity in (STARTING, PICKING)}
            if (accepted and task.activity == IDLE and left.fruit not in held
                    and left.fruit not in self.picked):
                self.tasks[a] = ArmTask(PICKING, left.fruit, left.target, left.start,
                                        left.finish, wall, picked=task.picked,
                                        failed=task.failed)
            return
        if task.activity != STARTING or not task.asked:
            return
        task.asked = False
        if accepted:
            task.activity, task.since = PICKING, wall
        elif any(words in message for words in NOT_NOW) and task.retries < self.max_retries:
            task.retries += 1
            task.frames = 0
        else:
            self._end(a, False)

    def unanswered(self, a: int) -> None:
        """Arm ``a``'s planner did not answer ``pick_next`` in time: it is silent."""
        task = self.tasks[a]
        if task.activity == STARTING and task.asked:
            self._silence(a)

    def reported(self, a: int, success: bool) -> None:
        """Arm ``a``'s pick report (its outcome); ignored unless the arm is picking.

        A cut reported after its planner went silent is that planner's pick, ended late: the fruit
        is cut, and the planner lives. A late miss says nothing of the planner (the allocator's
        own moves home are reported too) and is ignored.
        """
        task = self.tasks[a]
        left = self.silent[a]
        if left is not None and task.activity == IDLE:
            if success:
                self.silent[a] = None
                if left.fruit not in self.picked:
                    self.picked.append(left.fruit)
                    task.picked += 1
            return
        if task.activity == PICKING or (task.activity == STARTING and task.asked):
            self._end(a, success)

    def homed(self, a: int) -> None:
        if self.tasks[a].activity == HOMING:
            self.tasks[a].activity = IDLE

    def _end(self, a: int, success: bool) -> None:
        task = self.tasks[a]
        if success:
            self.picked.append(task.fruit)
            task.picked += 1
        else:
            key = (self.arms[a].name, task.fruit)
            self.failures[key] = self.failures.get(key, 0) + 1
            task.failed += 1
        self.tasks[a] = ArmTask(picked=task.picked, failed=task.failed)

    def _silence(self, a: int) -> None:
        """Arm ``a``'s planner went silent on its task: the fruit goes back, uncharged."""
        task = self.tasks[a]
        self.silent[a] = task
        self.tasks[a] = ArmTask(picked=task.picked, failed=task.failed)

    def settled(self, decision: Decision) -> bool:
        """Whether nothing more is to come for a fruit left hanging, as its reason says.

        Out of reach, and given up by every arm that reaches it (``failed_too_often``), are
        settled. So is one waiting for an arm that may take none (its planner gone or silent:
        that arm gave it up). One held back from an arm (``too_close_to_other_arm``) is settled
        only while every other arm stands idle at home, from where it can go no further; waiting
        for an arm that can take it is not.
        """
        if decision.reason in (OUT_OF_REACH, FAILED):
            return True
        names = [arm.name for arm in self.arms]
        a = names.index(decision.arm) if decision.arm in names else -1
        if decision.reason == WAITING:
            return a >= 0 and not self.ready(a)
        if decision.reason == TOO_CLOSE:
            return all(self.tasks[b].activity == IDLE and self.at_home(b)
                       for b in range(len(self.arms)) if b != a)
        return False

    # the allocation
    def at_home(self, a: int) -> bool:
        return float(np.linalg.norm(self.positions[a] - self.homes[a])) <= self.home_tolerance

    def states(self) -> list[ArmState]:
        """Each arm's :class:`ArmState` for :func:`allocate`."""
        states = []
        for a, task in enumerate(self.tasks):
            if task.activity in (STARTING, PICKING):
                states.append(ArmState(task.target, task.finish, task.fruit, task.start))
            elif task.activity == HOMING:
                states.append(ArmState(self.homes[a], start=self.positions[a]))
            else:
                states.append(ArmState(self.positions[a]))
        return states

    def step(self, now: float, wall: float) -> Step:
        """Allocate at ``now`` (the allocation's clock), ``wall`` seconds (steady) for timeouts."""
        for a, task in enumerate(self.tasks):
            late = wall - task.since > self.timeout
            if late and (task.activity == PICKING or (task.activity == STARTING and task.asked)):
                self._silence(a)
            elif late and task.activity == HOMING:
                task.activity = IDLE
        picked = set(self.picked)
        fruits = {f: p for f, p in self.fruits.items() if f not in picked}
        for task in self.tasks:      # a fruit being picked stays its arm's until the report
            if task.activity in (STARTING, PICKING):
                fruits.setdefault(task.fruit, task.target)
        ids = list(fruits)
        positions = np.array([fruits[f] for f in ids], dtype=float).reshape(-1, 3)
        ready = [self.ready(a) for a in range(len(self.arms))]
        usable = [ok and task.activity != HOMING for ok, task in zip(ready, self.tasks)]
        decisions = allocate(ids, positions, self.arms, self.states(), now, self.settings,
                             self.failures, usable)
        names = [arm.name for arm in self.arms]
        started = False
        for d in decisions:
            a = names.index(d.arm) if d.new else -1
            if a >= 0 and self.tasks[a].activity == IDLE:
                task = self.tasks[a]
                self.tasks[a] = ArmTask(STARTING, d.fruit_id, fruits[d.fruit_id].copy(),
                                        self.positions[a].copy(), d.finish, wall,
                                        picked=task.picked, failed=task.failed)
                self.assignments.append((d.fruit_id, d.arm))
                started = True
        pick = []
        for a, task in enumerate(self.tasks):
            if (task.activity == STARTING and not task.asked and ready[a]
                    and task.frames >= self.frames_before_pick):
                task.asked, task.since = True, wall
                pick.append(a)
        idle = [task.activity == IDLE for task in self.tasks]
        home = sent_home(decisions, self.arms, idle,
                         [self.at_home(a) for a in range(len(self.arms))], ready)
        for a in home:
            self.tasks[a].activity, self.tasks[a].since = HOMING, wall
        finished = self.seen and not started and not home and all(
            task.activity == IDLE for task in self.tasks) and all(
            self.settled(d) for d in decisions)
        return Step(decisions, pick, home, finished)
