"""Who picks which ripe fruit: target allocation between the arms of one robot (issue 13).

ROS-free. Every position is in the *robot frame* (the Thorvald's: i along the row, j across it
towards the table, k up; docs/paper-reading.md); each arm is mounted in it at ``mount`` (a
translation: the arms stand side by side along the row, facing the same table) and reaches in its
own base frame through its :class:`~iprompt_ros.kinematics.ScaraKinematics`.

The rules, each giving a fruit its :data:`REASONS` entry:

* **reach**: an arm is sent only to a fruit whose centre p_ts and approach point
  p_bs = p_ts - [0, 0, approach_offset] it reaches within its joint limits (``out_of_reach``);
* **attempts**: an arm that failed on a fruit ``max_attempts`` times is not sent to it again; a
  fruit every reaching arm gave up on is dropped (``failed_too_often``);
* **separation**: two arms never work near each other. An arm's work occupies an interval along
  the row, its *footprint* (:func:`footprint`): the x-range of its links (base, elbow, gripper,
  padded by half a link width) over its move from where it is to p_bs and the target. The arms'
  footprints keep their mounting order along the row and stay ``separation`` apart
  (``too_close_to_other_arm``). The default separation is ``2 sip.cluster_radius +
  gripper.opening_radius`` (0.13 m): the clusters about the two targets (radius r each, the
  fruits a pick may push) are disjoint, with the funnel's rim r_g_max between them;
* **who first**: a fruit reachable by several arms goes to the arm that finishes it first, by the
  travel-time model :func:`pick_duration` from the time the arm is free (``assigned``); an idle arm
  takes one fruit at a time, the one it finishes first; the rest wait (``waiting``).

No fruit is assigned twice: the fruit an arm is working on stays its own (``assigned``), and an
arm is given at most one new fruit per allocation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from iprompt_ros.errors import ShapeError
from iprompt_ros.kinematics import ScaraKinematics

ASSIGNED, OUT_OF_REACH, TOO_CLOSE = 'assigned', 'out_of_reach', 'too_close_to_other_arm'
FAILED, WAITING = 'failed_too_often', 'waiting'
#: Every reason a decision can give, in the order of iprompt_msgs/Allocation's constants.
REASONS = (ASSIGNED, OUT_OF_REACH, TOO_CLOSE, FAILED, WAITING)


@dataclass(frozen=True)
class ArmModel:
    """One arm of the robot.

    Attributes
    ----------
    name : str
        The arm's name (its ROS namespace: ``left_arm``).
    mount : array, shape (3,)
        Origin of the arm's base frame in the robot frame (m); same orientation.
    kinematics : ScaraKinematics
        The arm in its own base frame (limits included).
    link_half_width : float
        Half the width of its links (m): the footprint's padding.
    """

    name: str
    mount: np.ndarray
    kinematics: ScaraKinematics
    link_half_width: float = 0.02


@dataclass(frozen=True)
class ArmState:
    """What an arm is doing.

    Attributes
    ----------
    position : array, shape (3,)
        Where its gripper is (idle), or will be when its pick ends (the target), robot frame (m).
    busy_until : float
        Estimated time its pick ends (s, the allocation's clock); <= now: free.
    target : str or None
        The fruit it is working on (None: idle).
    start : array, shape (3,), optional
        Where the pick under way started (robot frame): with ``position`` the span of its
        footprint. Default: ``position``.
    """

    position: np.ndarray
    busy_until: float = 0.0
    target: str | None = None
    start: np.ndarray | None = None


@dataclass(frozen=True)
class AllocationSettings:
    """The allocation's parameters (``allocation.*`` of config/arms.yaml).

    Attributes
    ----------
    separation : float
        Least gap between two arms' footprints along the row (m).
    max_attempts : int
        Failed picks of one fruit by one arm after which that arm leaves it.
    approach_offset : float
        p_bs = p_ts - [0, 0, approach_offset] (m), ``promp.approach_offset``.
    approach_speed : float
        Gripper speed from p_bs to the target (m/s), ``timing.push_speed_max``.
    pick_overhead : float
        Seconds a pick takes beyond its travel: detection, lift, cut (s).
    """

    separation: float
    max_attempts: int
    approach_offset: float
    approach_speed: float
    pick_overhead: float


@dataclass(frozen=True)
class Decision:
    """The allocation's word on one fruit.

    Attributes
    ----------
    fruit_id : str
    reason : str
        One of :data:`REASONS`.
    arm : str
        The arm it is assigned to (``assigned``), or the arm it waits for / is kept from (the
        best one that reaches it); empty when no arm reaches it.
    finish : float
        Estimated time the arm named finishes it (s); NaN when none is named.
    new : bool
        Assigned by this allocation (the arm is to start it now), not already under way.
    """

    fruit_id: str
    reason: str
    arm: str = ''
    finish: float = float('nan')
    new: bool = False


def _trapezoid(distance: np.ndarray, speed: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Time to move ``distance`` from rest to rest at most at ``speed`` and ``acceleration``
    (a trapezoidal, or when short a triangular, speed profile), elementwise."""
    distance = np.abs(distance)
    short = distance < speed * speed / acceleration
    return np.where(short, 2.0 * np.sqrt(distance / acceleration),
                    distance / speed + speed / acceleration)


def approach_point(target: np.ndarray, settings: AllocationSettings) -> np.ndarray:
    """p_bs below ``target (3,)`` or ``(n, 3)``: the point MP1 reaches before MP2 rises."""
    return np.asarray(target, dtype=float) - np.array([0.0, 0.0, settings.approach_offset])


def reachable(arm: ArmModel, targets: np.ndarray, settings: AllocationSettings) -> np.ndarray:
    """Whether ``arm`` reaches each of ``targets (n, 3)`` (robot frame) and its p_bs, shape
    (n,)."""
    targets = _rows('targets', targets)
    local = targets - arm.mount
    return (arm.kinematics.reachable(local)
            & arm.kinematics.reachable(approach_point(local, settings)))


def pick_duration(arm: ArmModel, start: np.ndarray, targets: np.ndarray,
                  settings: AllocationSettings) -> np.ndarray:
    """The travel-time model: seconds a pick of each of ``targets (n, 3)`` takes from ``start
    (3,)`` (robot frame), shape (n,).

    Joint space, as the arm moves: from the joints at ``start`` to those at p_bs every joint
    follows a rest-to-rest trapezoidal profile at its ``velocity_max`` and ``acceleration_max``,
    all arriving together (the slowest sets the time); then p_bs to the target at
    ``approach_speed``; then ``pick_overhead``. A lower bound on the planner's timing (which
    follows a curved path), the same for every arm: it ranks arms, it does not promise times.
    A start the arm cannot reach (it never is) counts from home.
    """
    targets = _rows('targets', targets)
    kin = arm.kinematics
    local_start = np.asarray(start, dtype=float).reshape(1, 3) - arm.mount
    if not kin.reachable(local_start)[0]:
        local_start = np.asarray(kin.arm.home_position, dtype=float).reshape(1, 3)
    q0 = kin.inverse(local_start)[0]
    q_bs = kin.inverse(approach_point(targets - arm.mount, settings))
    travel = _trapezoid(q_bs - q0, kin.velocity_max, kin.acceleration_max).max(axis=1)
    return travel + settings.approach_offset / settings.approach_speed + settings.pick_overhead


def footprint(arm: ArmModel, start: np.ndarray, target: np.ndarray,
              settings: AllocationSettings, samples: int = 8) -> tuple[float, float]:
    """The interval along the row (x, robot frame) that the arm's links occupy on a pick from
    ``start (3,)`` to ``target (3,)`` (either may equal the other: an idle arm), as (low, high).

    The links' points (base, elbow, gripper) at ``samples`` configurations on the joint-space line
    from ``start`` to p_bs, and at p_bs and the target, padded by ``link_half_width``. Positions
    the arm cannot reach count as its base only (they are refused before this matters).
    """
    kin = arm.kinematics
    ends = [np.asarray(start, dtype=float), approach_point(target, settings),
            np.asarray(target, dtype=float)]
    local = np.stack(ends) - arm.mount
    ok = kin.reachable(local)
    xs = [float(arm.mount[0])]
    if ok.all():
        q = kin.inverse(local)
        s = np.linspace(0.0, 1.0, samples)[:, None]
        path = np.concatenate([q[0] + s * (q[1] - q[0]), q[1:]])
        theta1 = path[:, 1]
        elbow = kin.base[0] + kin.l1 * np.cos(theta1)
        gripper = kin.forward(path)[:, 0]
        xs += (arm.mount[0] + elbow).tolist() + (arm.mount[0] + gripper).tolist()
    return min(xs) - arm.link_half_width, max(xs) + arm.link_half_width


def apart(low_a: tuple[float, float], a_left: bool, low_b: tuple[float, float],
          separation: float) -> bool:
    """Whether two footprints keep their mounting order along the row (``a_left``: arm a is
    mounted left of b, at smaller x) and are at least ``separation`` apart."""
    if a_left:
        return low_b[0] - low_a[1] >= separation
    return low_a[0] - low_b[1] >= separation


def _rows(name: str, value: np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 1 and array.size == 0:
        array = array.reshape(0, 3)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ShapeError(f'{name} must have shape (n, 3), got {np.shape(value)}')
    return array


def allocate(fruit_ids: Sequence[str], positions: np.ndarray, arms: Sequence[ArmModel],
             states: Sequence[ArmState], now: float, settings: AllocationSettings,
             failures: Mapping[tuple[str, str], int] | None = None,
             available: Sequence[bool] | None = None) -> list[Decision]:
    """Assign ripe fruits to arms by the module's rules; one :class:`Decision` per fruit, in the
    order of ``fruit_ids``.

    Parameters
    ----------
    fruit_ids : sequence of str, length n
        The ripe fruits still hanging (those picked are left out by the caller).
    positions : array, shape (n, 3)
        Their centres, robot frame (m).
    arms : sequence of ArmModel, length m
    states : sequence of ArmState, length m
        What each arm is doing, in the order of ``arms``.
    now : float
        The allocation's clock (s), as ``states``' ``busy_until``.
    settings : AllocationSettings
    failures : mapping (arm name, fruit id) -> int, optional
        Failed picks so far.
    available : sequence of bool, length m, optional
        Which arms may be given a fruit (default all). An arm that may not (its planner is gone,
        it is on its way home) gets none and is no fruit's best arm, but its footprint counts; a
        fruit only such arms reach waits for the first of them (``waiting``).
    """
    positions = _rows('positions', positions)
    if len(fruit_ids) != len(positions):
        raise ShapeError(f'{len(fruit_ids)} fruit ids for {len(positions)} positions')
    if len(arms) != len(states):
        raise ShapeError(f'{len(arms)} arms but {len(states)} states')
    failures = failures or {}
    n, m = len(fruit_ids), len(arms)
    index = {fruit_id: i for i, fruit_id in enumerate(fruit_ids)}
    reach = np.array([reachable(arm, positions, settings) for arm in arms]).reshape(m, n)
    tried_out = np.array([[failures.get((arm.name, f), 0) >= settings.max_attempts
                           for f in fruit_ids] for arm in arms], dtype=bool).reshape(m, n)
    untried = reach & ~tried_out
    usable = np.ones(m, dtype=bool) if available is None else np.asarray(available, dtype=bool)
    if usable.shape != (m,):
        raise ShapeError(f'{len(usable)} availability flags for {m} arms')
    able = untried & usable[:, None]
    free = np.array([max(now, s.busy_until) for s in states])
    finish = np.full((m, n), np.inf)
    for a, (arm, state) in enumerate(zip(arms, states)):
        if able[a].any():
            finish[a, able[a]] = free[a] + pick_duration(arm, state.position,
                                                         positions[able[a]], settings)
    decisions: list[Decision | None] = [None] * n
    # Work under way: the footprint of each arm as it stands.
    spans = [footprint(arm, s.start if s.start is not None else s.position, s.position, settings)
             for arm, s in zip(arms, states)]
    busy = [s.target is not None and s.target in index for s in states]
    for a, state in enumerate(states):
        if busy[a]:
            i = index[state.target]
            decisions[i] = Decision(state.target, ASSIGNED, arms[a].name, float(state.busy_until))
    left = [[float(arms[a].mount[0]) < float(arms[b].mount[0]) for b in range(m)]
            for a in range(m)]

    def fits(a: int, span: tuple[float, float]) -> bool:
        return all(apart(span, left[a][b], spans[b], settings.separation)
                   for b in range(m) if b != a)

    # Each fruit's best arm: the one that finishes it first (ties: the first arm).
    best = np.argmin(finish, axis=0) if m else np.zeros(n, dtype=int)
    # Idle arms choose in the order they are free, each its earliest-finishing fruit that fits.
    idle = [a for a in range(m) if not busy[a]]
    for a in sorted(idle, key=lambda k: (free[k], k)):
        order = [i for i in np.argsort(finish[a], kind='stable')
                 if decisions[i] is None and best[i] == a and np.isfinite(finish[a, i])]
        for i in order:
            span = footprint(arms[a], states[a].position, positions[i], settings)
            if fits(a, span):
                decisions[i] = Decision(fruit_ids[i], ASSIGNED, arms[a].name,
                                        float(finish[a, i]), new=True)
                spans[a] = span
                break
    for i in range(n):
        if decisions[i] is not None:
            continue
        if not reach[:, i].any():
            decisions[i] = Decision(fruit_ids[i], OUT_OF_REACH)
            continue
        if not untried[:, i].any():
            a = int(np.flatnonzero(reach[:, i])[0])
            decisions[i] = Decision(fruit_ids[i], FAILED, arms[a].name)
            continue
        if not able[:, i].any():
            a = int(np.flatnonzero(untried[:, i])[0])
            decisions[i] = Decision(fruit_ids[i], WAITING, arms[a].name)
            continue
        a = int(best[i])
        span = footprint(arms[a], states[a].position, positions[i], settings)
        reason = WAITING if fits(a, span) else TOO_CLOSE
        decisions[i] = Decision(fruit_ids[i], reason, arms[a].name, float(finish[a, i]))
    return [d for d in decisions if d is not None]


# -- following the fruits ------------------------------------------------------------------------
def track(known: Mapping[str, np.ndarray], detected: np.ndarray, gate: float,
          next_id: int) -> tuple[dict[str, np.ndarray], int]:
    """Name the ripe fruits of one detection frame by those of the last.

    Detections carry no identity (a PoseArray), and a cut fruit leaves the frame, so the k-th
    detection is not the k-th fruit for long. Each known fruit takes the nearest detection within
    ``gate`` (pairs matched closest first, each side once); a known fruit left without one is
    gone, a detection left without one is a new fruit ``ripe_<next_id>``.

    Parameters
    ----------
    known : mapping of fruit id to array, shape (3,)
    detected : array, shape (n, 3)
        This frame's ripe fruit centres (robot frame).
    gate : float
        Farthest a fruit moves between two frames (m): ``sip.cluster_radius``, which a pushed
        fruit stays within and which ripe fruits of different clusters are apart by.

    Returns
    -------
    dict of fruit id to array, shape (3,)
        The fruits of this frame, in the order of ``detected``.
    int
        The next free id number.
    """
    detected = _rows('detected', detected)
    ids = list(known)
    matched: dict[int, str] = {}
    if ids and len(detected):
        old = np.array([known[f] for f in ids], dtype=float).reshape(-1, 3)
        distance = np.linalg.norm(old[:, None, :] - detected[None, :, :], axis=2)
        taken: set[str] = set()
        for flat in np.argsort(distance, axis=None, kind='stable'):
            k, j = divmod(int(flat), len(detected))
            if distance[k, j] > gate:
                break
            if ids[k] not in taken and j not in matched:
                matched[j] = ids[k]
                taken.add(ids[k])
    fruits = {}
    for j, position in enumerate(detected):
        if j not in matched:
            matched[j] = f'ripe_{next_id}'
            next_id += 1
        fruits[matched[j]] = position.copy()
    return fruits, next_id


# -- going home -----------------------------------------------------------------------------------
def home_trajectory(kinematics: ScaraKinematics, q: np.ndarray,
                    margin: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """Joint waypoints taking an arm from ``q (3,)`` to its home position, at rest at each:
    first straight down to the home height (the fruits hang above the gripper, from stems above
    them), then the two revolute joints to home.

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
    """The idle arms to send home after an allocation, by index.

    An idle arm stays where its last pick ended, and its footprint there counts: it can keep the
    other arm from a fruit (``too_close_to_other_arm``) as long as it stays. So an idle arm away
    from home goes home when it was given nothing and another arm is kept from a fruit, when no
    fruit waits for it, or when it may take none (its planner is gone). The home footprints are
    far apart (each arm's home is on its own side of its base).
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
#: Words of a planner's refusal that say "not now", not "this fruit failed": asked again.
NOT_NOW = ('in progress', 'no ripe fruit detected', 'no detections')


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
        Fruits were seen, every arm is idle and nothing more was started: nothing will happen
        until something changes (a fruit appears, a planner comes back).
    """

    decisions: list[Decision]
    pick: list[int]
    home: list[int]
    finished: bool


class Dispatcher:
    """The allocation's state between detections, planners and pick reports: which fruits hang,
    which are picked, who failed on what, what each arm does. ROS-free: allocator_node feeds it
    and carries out its :class:`Step`.

    Parameters
    ----------
    arms : sequence of ArmModel
    settings : AllocationSettings
    gate : float
        :func:`track`'s gate (m).
    timeout : float
        Wall seconds a request, a pick or a move home may take before it counts as failed.
    frames_before_pick : int
        Detection frames an arm's planner gets with its new fruit ripe before it is asked: the
        planner plans on the latest frame it has, which must be one of these.
    max_retries : int
        "Not now" answers (:data:`NOT_NOW`) to one request after which it counts as failed.
    home_tolerance : float
        Distance from home within which an arm counts as home (m).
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
        self.tasks = [ArmTask() for _ in self.arms]
        self.fruits: dict[str, np.ndarray] = {}        # ripe fruits hanging, robot frame
        self.picked: list[str] = []                    # in the order cut
        self.failures: dict[tuple[str, str], int] = {}
        self.assignments: list[tuple[str, str]] = []   # (fruit, arm), every fruit given
        self.seen = False
        self._next_id = 0

    # inputs
    def observe(self, ripe: np.ndarray) -> None:
        """A detection frame's ripe fruit centres (n, 3), robot frame."""
        self.fruits, self._next_id = track(self.fruits, ripe, self.gate, self._next_id)
        self.seen = True

    def set_position(self, a: int, position: np.ndarray) -> None:
        """Where arm ``a``'s gripper is (robot frame), from its joint states."""
        self.positions[a] = np.asarray(position, dtype=float).reshape(3)

    def set_available(self, a: int, available: bool) -> None:
        """Whether arm ``a``'s planner is there. A fruit given to an arm whose planner went before
        it was asked is given back."""
        self.available[a] = bool(available)
        task = self.tasks[a]
        if not available and task.activity == STARTING and not task.asked:
            self.tasks[a] = ArmTask(picked=task.picked, failed=task.failed)

    def frame_sent(self, a: int) -> None:
        """A detection frame went to arm ``a``'s planner."""
        self.tasks[a].frames += 1

    def ripe_for(self, a: int) -> list[str]:
        """The fruits arm ``a``'s planner is to see ripe: the one it was given (the others are
        obstacles to it)."""
        task = self.tasks[a]
        if task.activity in (STARTING, PICKING) and task.fruit in self.fruits:
            return [task.fruit]
        return []

    def answered(self, a: int, accepted: bool, message: str, wall: float) -> None:
        """The planner's answer to ``pick_next``."""
        task = self.tasks[a]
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

    def reported(self, a: int, success: bool) -> None:
        """Arm ``a``'s pick report (its outcome); ignored unless the arm is picking."""
        task = self.tasks[a]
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
                self._end(a, False)
            elif late and task.activity == HOMING:
                task.activity = IDLE
        picked = set(self.picked)
        fruits = {f: p for f, p in self.fruits.items() if f not in picked}
        for task in self.tasks:      # a fruit being picked stays its arm's until the report
            if task.activity in (STARTING, PICKING):
                fruits.setdefault(task.fruit, task.target)
        ids = list(fruits)
        positions = np.array([fruits[f] for f in ids], dtype=float).reshape(-1, 3)
        usable = [ok and task.activity != HOMING for ok, task in zip(self.available, self.tasks)]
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
            if (task.activity == STARTING and not task.asked and self.available[a]
                    and task.frames >= self.frames_before_pick):
                task.asked, task.since = True, wall
                pick.append(a)
        idle = [task.activity == IDLE for task in self.tasks]
        home = sent_home(decisions, self.arms, idle,
                         [self.at_home(a) for a in range(len(self.arms))], self.available)
        for a in home:
            self.tasks[a].activity, self.tasks[a].since = HOMING, wall
        finished = self.seen and not started and not home and all(
            task.activity == IDLE for task in self.tasks)
        return Step(decisions, pick, home, finished)
