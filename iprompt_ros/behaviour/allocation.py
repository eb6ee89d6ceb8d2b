"""Who picks which ripe fruit: target allocation between the arms of one robot (issue 13).

ROS-free. Every position is in the *robot frame* (the Thorvald's: i along the row, j across it
towards the table, k up; docs/paper-reading.md); each arm is mounted in it at ``mount`` (a
translation: the arms stand side by side along the row, facing the same table) and reaches in its
own base frame through its :class:`~iprompt_ros.planning.kinematics.ScaraKinematics`.

The rules, each giving a fruit its :data:`REASONS` entry:

* **reach**: an arm is sent only to a fruit whose centre p_ts and approach point
  p_bs = p_ts - [0, 0, approach_offset] it reaches within its joint limits (``out_of_reach``);
* **attempts**: an arm that failed on a fruit ``max_attempts`` times is not sent to it again; a
  fruit every reaching arm gave up on is dropped (``failed_too_often``);
* **separation**: two arms never work near each other. An arm's work occupies an interval along
  the row, its *footprint* (:func:`footprint`): the x-range of its links (base, elbow, gripper,
  padded by half a link width: :func:`links_span`) over its move from where it is to p_bs and the
  target. The arms' footprints keep their mounting order along the row and stay ``separation``
  apart (:func:`row_gap`; ``too_close_to_other_arm``). The default separation is ``2
  sip.cluster_radius + gripper.opening_radius`` (0.13 m): the clusters about the two targets
  (radius r each, the fruits a pick may push) are disjoint, with the funnel's rim r_g_max between
  them. An arm that stands idle (no fruit, not moving) pushes nothing: a footprint is kept
  ``still_separation`` from its links (``separation - sip.cluster_radius``, 0.08 m: the working
  arm's pushes, a cluster radius, still leave the controller's clearance). Otherwise an arm
  resting at home, where it cannot go further, would hold the other arm back from the fruits
  between them for good (R9). The
  simulated controller refuses a goal by the same measure (:func:`links_span` and :func:`row_gap`
  over the goal's reference and the other arm's position and remaining path,
  :mod:`iprompt_ros.sim.goal_guard`) at a smaller gap, ``controller.arm_clearance`` (0.03 m =
  separation - 2 sip.cluster_radius): a plan that leaves its footprint by at most a cluster radius
  (its pushes) passes it;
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
from iprompt_ros.planning.kinematics import ScaraKinematics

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
    still_separation : float, optional
        Least gap between a footprint and the links of an arm standing idle (m): ``separation -
        sip.cluster_radius``, since only the working arm pushes fruits out of its footprint.
        None: ``separation`` (an idle arm holds the room of a working one).
    """

    separation: float
    max_attempts: int
    approach_offset: float
    approach_speed: float
    pick_overhead: float
    still_separation: float | None = None

    @property
    def still_gap(self) -> float:
        """Gap kept from an arm standing idle (m)."""
        return self.separation if self.still_separation is None else self.still_separation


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
    """Time to move ``distance`` from rest to rest at most at ``speed`` and ``acceleration``.

    The speed profile is trapezoidal, or triangular when short; the time is computed elementwise.
    """
    distance = np.abs(distance)
    short = distance < speed * speed / acceleration
    return np.where(short, 2.0 * np.sqrt(distance / acceleration),
                    distance / speed + speed / acceleration)


def approach_point(target: np.ndarray, settings: AllocationSettings) -> np.ndarray:
    """p_bs below ``target (3,)`` or ``(n, 3)``: the point MP1 reaches before MP2 rises."""
    return np.asarray(target, dtype=float) - np.array([0.0, 0.0, settings.approach_offset])


def reachable(arm: ArmModel, targets: np.ndarray, settings: AllocationSettings) -> np.ndarray:
    """Whether ``arm`` reaches each of ``targets (n, 3)`` (robot frame) and p_bs, shape (n,)."""
    targets = rows('targets', targets)
    local = targets - arm.mount
    return (arm.kinematics.reachable(local)
            & arm.kinematics.reachable(approach_point(local, settings)))


def pick_duration(arm: ArmModel, start: np.ndarray, targets: np.ndarray,
                  settings: AllocationSettings) -> np.ndarray:
    """Return the travel-time model: seconds a pick of each of ``targets (n, 3)`` takes.

    Each pick starts from ``start (3,)``; both are in the robot frame, and the result has shape
    (n,).

    Joint space, as the arm moves: from the joints at ``start`` to those at p_bs every joint
    follows a rest-to-rest trapezoidal profile at its ``velocity_max`` and ``acceleration_max``,
    all arriving together (the slowest sets the time); then p_bs to the target at
    ``approach_speed``; then ``pick_overhead``. A lower bound on the planner's timing (which
    follows a curved path), the same for every arm: it ranks arms, it does not promise times.
    A start the arm cannot reach (it never is) counts from home.
    """
    targets = rows('targets', targets)
    kin = arm.kinematics
    local_start = np.asarray(start, dtype=float).reshape(1, 3) - arm.mount
    if not kin.reachable(local_start)[0]:
        local_start = np.asarray(kin.arm.home_position, dtype=float).reshape(1, 3)
    q0 = kin.inverse(local_start)[0]
    q_bs = kin.inverse(approach_point(targets - arm.mount, settings))
    travel = _trapezoid(q_bs - q0, kin.velocity_max, kin.acceleration_max).max(axis=1)
    return travel + settings.approach_offset / settings.approach_speed + settings.pick_overhead


def links_span(arm: ArmModel, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the interval along the row that the arm's links occupy at each configuration.

    The x (robot frame) of its base, elbow and gripper at ``joints (n, 3)`` (z, shoulder,
    elbow), padded by ``link_half_width``: the links are straight between those points, so their
    x-range is that of the points. Returns (low, high), each shape (n,).
    """
    kin = arm.kinematics
    q = np.asarray(joints, dtype=float).reshape(-1, 3)
    base = float(arm.mount[0] + kin.base[0])
    elbow = base + kin.l1 * np.cos(q[:, 1])
    gripper = arm.mount[0] + kin.forward(q)[:, 0]
    low = np.minimum(np.minimum(elbow, gripper), base) - arm.link_half_width
    high = np.maximum(np.maximum(elbow, gripper), base) + arm.link_half_width
    return low, high


def footprint(arm: ArmModel, start: np.ndarray, target: np.ndarray,
              settings: AllocationSettings, samples: int = 8) -> tuple[float, float]:
    """Return the interval along the row that the arm's links occupy on a pick, as (low, high).

    The interval is in x, robot frame; the pick goes from ``start (3,)`` to ``target (3,)`` (either
    may equal the other: an idle arm).

    The links' points (base, elbow, gripper) at ``samples`` configurations on the joint-space line
    from ``start`` to p_bs, and at p_bs and the target, padded by ``link_half_width``
    (:func:`links_span`). Positions the arm cannot reach count as its base only (they are refused
    before this matters).
    """
    kin = arm.kinematics
    ends = [np.asarray(start, dtype=float), approach_point(target, settings),
            np.asarray(target, dtype=float)]
    local = np.stack(ends) - arm.mount
    if not kin.reachable(local).all():
        base = float(arm.mount[0] + kin.base[0])
        return base - arm.link_half_width, base + arm.link_half_width
    q = kin.inverse(local)
    s = np.linspace(0.0, 1.0, samples)[:, None]
    low, high = links_span(arm, np.concatenate([q[0] + s * (q[1] - q[0]), q[1:]]))
    return float(low.min()), float(high.max())


def row_gap(span_a: tuple[float, float], a_left: bool, span_b: tuple[float, float]) -> float:
    """Gap (m) along the row from footprint a to footprint b, in their mounting order.

    ``a_left``: arm a is mounted left of b (at smaller x). Negative when they overlap, or when one
    reaches past the other (the order is lost).
    """
    if a_left:
        return float(span_b[0] - span_a[1])
    return float(span_a[0] - span_b[1])


def apart(low_a: tuple[float, float], a_left: bool, low_b: tuple[float, float],
          separation: float) -> bool:
    """Whether two footprints keep their mounting order along the row and are far enough apart.

    ``a_left`` says that arm a is mounted left of b, at smaller x; the footprints must be at least
    ``separation`` apart (:func:`row_gap`).
    """
    return row_gap(low_a, a_left, low_b) >= separation


def mounted_left(a: ArmModel, b: ArmModel) -> bool:
    """Whether arm ``a``'s base stands left of ``b``'s along the row (at smaller x)."""
    return float(a.mount[0] + a.kinematics.base[0]) < float(b.mount[0] + b.kinematics.base[0])


def rows(name: str, value: np.ndarray) -> np.ndarray:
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
    """Assign ripe fruits to arms by the module's rules: one :class:`Decision` per fruit.

    The decisions come in the order of ``fruit_ids``.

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

    An arm standing idle (no target, ``start`` None or its position) keeps the others'
    footprints ``settings.still_gap`` away, a working or moving one ``settings.separation``.
    """
    positions = rows('positions', positions)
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
    # An arm at rest pushes no fruit: it needs only the room of its links, not of a pick.
    still = [s.target is None and (s.start is None or bool(np.allclose(s.start, s.position)))
             for s in states]
    left = [[mounted_left(arms[a], arms[b]) for b in range(m)] for a in range(m)]

    def fits(a: int, span: tuple[float, float]) -> bool:
        return all(apart(span, left[a][b], spans[b],
                         settings.still_gap if still[b] else settings.separation)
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
                spans[a], still[a] = span, False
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
