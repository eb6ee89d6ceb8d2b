"""Validate joint trajectories and tolerances for the arm, as joint_trajectory_controller does.

No node.

Every check returns, or raises as :class:`GoalError`, an ``(error_code, error_string)`` pair with
the codes of control_msgs/action/FollowJointTrajectory's result, so the action server, the topic
subscription and the tests share one set of rules. What is refused, and why (docs/controller.md has
the user's view):

``INVALID_JOINTS``
    No joint names, a name twice, a name the arm does not have, or one of the arm's joints missing
    (all three must be given; their order is free: the trajectory is reordered to the arm's order).
    Tolerances naming a joint the arm does not have.
``INVALID_GOAL``
    No points; a point without positions, or with positions / velocities / accelerations of the
    wrong length; velocities given for some points but not others; a NaN or infinite value;
    time_from_start negative or not strictly increasing; more points than allowed; a Duration or
    Time whose nanosec is 1e9 or more; a position outside the joint limits; a velocity above
    ``arm.velocity_max``, an average speed between consecutive points above it, or the controller's
    interpolation exceeding it; the interpolation leaving the joint limits between points (given
    velocities can carry it past them); a last point whose velocity would carry the arm past a
    limit before it can stop at ``arm.acceleration_max``; a first point at time 0 away from where
    the arm is (a jump); a trajectory longer than the allowed duration; a header stamp implausibly
    far in the future; NaN or malformed tolerances; multi-DOF trajectories or component tolerances
    (the arm has no multi-DOF joints).
``OLD_HEADER_TIMESTAMP``
    A header stamp so old that the whole trajectory lies in the past.

Tolerances follow control_msgs/JointTolerance: a positive value is the tolerance, 0 keeps the
default, a negative value (control_msgs' -1) erases it: no limit. A resolved tolerance of 0 means
"not checked".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

# The codes and the error are the core's (no ROS); imported from here too.
from iprompt_ros.errors import (ERROR_NAMES, GOAL_TOLERANCE_VIOLATED, INVALID_GOAL,  # noqa: F401
                                INVALID_JOINTS, OLD_HEADER_TIMESTAMP, PATH_TOLERANCE_VIOLATED,
                                SUCCESSFUL, GoalError)
from iprompt_ros.params import ArmParams
from iprompt_ros.sim.interpolation import peak_speeds, position_extremes, reference_spline

#: Units of the SCARA PRR arm's joints (prismatic z, then two revolute joints).
UNITS = ('m', 'rad', 'rad')
#: Positions may exceed the joint limits by this much (rounding of values clipped to the limits).
LIMIT_EPSILON = 1e-9
#: Relative slack on the speed limits (rounding).
SPEED_SLACK = 1e-6
#: A header stamp further than this ahead of the controller's clock is refused (s): it is almost
#: certainly on another clock (wall time instead of the simulation's /clock).
MAX_START_DELAY = 60.0
#: nanosec of a builtin_interfaces Duration or Time must stay below this.
NANOSEC_PER_SEC = 1_000_000_000


@dataclass(frozen=True)
class ParsedTrajectory:
    """A validated trajectory in the arm's joint order, times relative to its start.

    Attributes
    ----------
    times : array, shape (n,)
        Strictly increasing, >= 0 (s from the start of execution).
    positions : array, shape (n, 3)
    velocities : array, shape (n, 3) or None
        None when the message carried no velocities (the controller then interpolates at rest at
        both ends).
    start_delay : float
        Seconds to wait (holding) before starting: the header stamp lies that far in the future.
    skipped : int
        Points dropped because the header stamp lies in the past (JTC: execution starts part-way).
    order : tuple of int
        ``order[k]`` is the message's index of the arm's joint k.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    start_delay: float = 0.0
    skipped: int = 0
    order: tuple[int, ...] = (0, 1, 2)

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True)
class Tolerances:
    """Resolved tolerances, per arm joint (arm order); 0 = not checked.

    Attributes
    ----------
    path_position, path_velocity : tuple of 3 floats
        |desired - actual| allowed while the trajectory runs (m or rad, m/s or rad/s).
    goal_position, goal_velocity : tuple of 3 floats
        |last point - actual| required at the end, within ``goal_time`` after it.
    goal_time : float
        goal_time_tolerance (s).
    """

    path_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    path_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_time: float = 0.0


# -- helpers --------------------------------------------------------------------------------------
def seconds(value, label: str = 'a time') -> float:
    """Return a builtin_interfaces Duration or Time as float seconds.

    GoalError(INVALID_GOAL) for a nanosec field of a second or more (not normalised: the sender's
    arithmetic went wrong, and taken at face value 4.29e9 ns would add 4 s unseen).
    """
    if value.nanosec >= NANOSEC_PER_SEC:
        raise GoalError(
            INVALID_GOAL,
            f'{label} has nanosec = {value.nanosec}, not below 1e9: carry whole '
            f'seconds into sec',
        )
    return value.sec + value.nanosec * 1e-9


def _fmt(value: float) -> str:
    return f'{value:.6g}'


def joint_order(names: Sequence[str], arm: ArmParams) -> tuple[int, ...]:
    """Index in ``names`` of each arm joint.

    GoalError(INVALID_JOINTS) unless ``names`` is a permutation.
    """
    names = list(names)
    expected = list(arm.joint_names)
    if not names:
        raise GoalError(
            INVALID_JOINTS, f'joint_names is empty; expected the arm\'s joints {expected}'
        )
    seen = set()
    for name in names:
        if name in seen:
            raise GoalError(
                INVALID_JOINTS, f'joint {name!r} is named twice in joint_names {names}'
            )
        seen.add(name)
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise GoalError(
            INVALID_JOINTS, f'unknown joint(s) {unknown}: the arm\'s joints are {expected}'
        )
    missing = [n for n in expected if n not in seen]
    if missing:
        raise GoalError(
            INVALID_JOINTS,
            f'joint(s) {missing} missing: every joint of {expected} must be '
            f'given (partial goals are not allowed)',
        )
    return tuple(names.index(n) for n in expected)


def _field(points, attribute: str, names: Sequence[str], required: bool,
           all_or_none: bool = True) -> list[list[float]] | None:
    """Return the ``attribute`` of every point as rows (message joint order).

    None if no point has it.

    Checks the lengths (one value per joint name) and that every value is finite; with
    ``all_or_none``, that every point has the attribute when one has.
    """
    n_joints = len(names)
    rows, present = [], []
    for i, point in enumerate(points):
        values = list(getattr(point, attribute))
        present.append(bool(values))
        if values and len(values) != n_joints:
            raise GoalError(
                INVALID_GOAL, f'point {i} has {len(values)} {attribute} for {n_joints} joints'
            )
        rows.append(values)
    if not any(present):
        if required:
            raise GoalError(INVALID_GOAL, f'the points have no {attribute}')
        return None
    if all_or_none and not all(present):
        missing = present.index(False)
        if required:
            raise GoalError(INVALID_GOAL, f'point {missing} has no {attribute}')
        raise GoalError(
            INVALID_GOAL,
            f'{attribute} are given for some points but not for point {missing}: '
            f'give them for every point or for none',
        )
    array = np.asarray([row if row else [0.0] * n_joints for row in rows], dtype=float)
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise GoalError(
            INVALID_GOAL,
            f'point {i} has a non-finite {attribute} value ({array[i, j]}) for joint '
            f'{names[j]!r}',
        )
    return rows


# -- trajectories ---------------------------------------------------------------------------------
def parse_trajectory(
    message,
    arm: ArmParams,
    now: float | None = None,
    current: np.ndarray | None = None,
    start_tolerance: float = math.inf,
    max_duration: float = math.inf,
    current_velocity: np.ndarray | None = None,
    max_points: int | None = None,
) -> ParsedTrajectory:
    """Validate a trajectory_msgs/JointTrajectory; return it in the arm's joint order.

    Parameters
    ----------
    message : trajectory_msgs.msg.JointTrajectory
    arm : ArmParams
        Joint names, position limits and speed limits (config/planner.yaml).
    now : float, optional
        The controller's clock (s). A nonzero ``header.stamp`` is the start of execution on this
        clock: in the future, execution waits (``start_delay``); in the past, the points already
        due are dropped and the rest shifted (joint_trajectory_controller's semantics); all in the
        past: OLD_HEADER_TIMESTAMP. None: the stamp is ignored.
    current : array, shape (3,), optional
        Where the arm is (arm order). A first point after time 0 is reached from here: the speed of
        that first segment is checked too; a first point at time 0 must lie within
        ``start_tolerance`` of it.
    start_tolerance : float
        Largest jump (per joint, m or rad) a first point at time 0 may ask for.
    max_duration : float
        Longest trajectory accepted (s).
    current_velocity : array, shape (3,), optional
        The arm's joint velocities (default at rest), where the controller's interpolation starts
        from.
    max_points : int, optional
        Most points accepted (checked before any point is read: 300,000 points held the simulation
        for seconds); None: no bound.

    Raises
    ------
    GoalError
        With the control_msgs error code and a message saying what is wrong.
    """
    if getattr(message, 'points', None) is None or len(message.points) == 0:
        raise GoalError(INVALID_GOAL, 'the trajectory has no points')
    if max_points is not None and len(message.points) > max_points:
        raise GoalError(
            INVALID_GOAL,
            f'the trajectory has {len(message.points)} points, more than the '
            f'{max_points} allowed (max_trajectory_points): send it in parts',
        )
    names = list(message.joint_names)
    order = joint_order(names, arm)
    points = message.points
    positions = np.asarray(_field(points, 'positions', names, True), dtype=float)
    velocities = _field(points, 'velocities', names, False)
    # checked, not used (docs/controller.md)
    _field(points, 'accelerations', names, False, all_or_none=False)
    _field(points, 'effort', names, False, all_or_none=False)
    times = np.array([seconds(p.time_from_start, f'point {i}: time_from_start')
                      for i, p in enumerate(points)], dtype=float)
    for i, t in enumerate(times):
        if t < 0:
            raise GoalError(
                INVALID_GOAL, f'point {i} has a negative time_from_start ({_fmt(t)} s)'
            )
        if i > 0 and t <= times[i - 1]:
            raise GoalError(
                INVALID_GOAL,
                f'time_from_start must increase strictly: point {i} at {_fmt(t)} s '
                f'does not come after point {i - 1} at {_fmt(times[i - 1])} s',
            )
    if times[-1] > max_duration:
        raise GoalError(INVALID_GOAL, f'the trajectory lasts {_fmt(times[-1])} s, longer than the '
                                      f'{_fmt(max_duration)} s allowed')
    # Into the arm's joint order.
    positions = positions[:, order]
    velocity_array = None if velocities is None else np.asarray(velocities, dtype=float)[:, order]
    check_limits(positions, velocity_array, arm)

    start_delay, skipped = 0.0, 0
    stamp = (
        seconds(message.header.stamp, 'header.stamp')
        if getattr(message, 'header', None) is not None
        else 0.0
    )
    if now is not None and stamp != 0.0:
        if stamp > now:
            start_delay = stamp - now
            if start_delay > MAX_START_DELAY:
                raise GoalError(
                    INVALID_GOAL,
                    f'header.stamp is {_fmt(start_delay)} s ahead of the controller '
                    f'clock ({_fmt(now)} s): stamp with the simulation time '
                    f'(/clock, use_sim_time) or leave it zero to start now',
                )
        else:
            late = now - stamp
            if stamp + times[-1] < now:
                raise GoalError(
                    OLD_HEADER_TIMESTAMP,
                    f'header.stamp {_fmt(stamp)} s plus the trajectory\'s '
                    f'{_fmt(times[-1])} s lies before now ({_fmt(now)} s): '
                    f'the whole trajectory is in the past',
                )
            keep = times - late > 0.0
            skipped = int(np.count_nonzero(~keep))
            times = times[keep] - late
            positions = positions[keep]
            if velocity_array is not None:
                velocity_array = velocity_array[keep]
    if current is not None:
        current = np.asarray(current, dtype=float).reshape(3)
        if times[0] <= 0.0:
            jump = np.abs(positions[0] - current)
            j = int(np.argmax(jump))
            if jump[j] > start_tolerance:
                raise GoalError(
                    INVALID_GOAL,
                    f'the first point is at time 0 but {_fmt(jump[j])} {UNITS[j]} '
                    f'from where joint {arm.joint_names[j]!r} is (more than '
                    f'start_tolerance = {_fmt(start_tolerance)}): give it a '
                    f'time_from_start > 0 so that the arm can get there',
                )
    check_speeds(times, positions, velocity_array, arm, current, current_velocity)
    return ParsedTrajectory(times=times, positions=positions, velocities=velocity_array,
                            start_delay=float(start_delay), skipped=skipped, order=order)


def check_limits(positions: np.ndarray, velocities: np.ndarray | None, arm: ArmParams) -> None:
    """Check positions ``(n, 3)`` against the joint limits, velocities against ``velocity_max``."""
    low, high = np.asarray(arm.position_min), np.asarray(arm.position_max)
    for i, row in enumerate(positions):
        for j, q in enumerate(row):
            if q < low[j] - LIMIT_EPSILON or q > high[j] + LIMIT_EPSILON:
                side = 'below its lower' if q < low[j] else 'above its upper'
                limit = low[j] if q < low[j] else high[j]
                raise GoalError(
                    INVALID_GOAL,
                    f'point {i}: joint {arm.joint_names[j]!r} position {_fmt(q)} '
                    f'{UNITS[j]} is {side} limit {_fmt(limit)} {UNITS[j]}',
                )
    if velocities is None:
        return
    vmax = np.asarray(arm.velocity_max)
    for i, row in enumerate(velocities):
        for j, v in enumerate(row):
            if abs(v) > vmax[j] * (1 + SPEED_SLACK):
                raise GoalError(
                    INVALID_GOAL,
                    f'point {i}: joint {arm.joint_names[j]!r} velocity {_fmt(v)} '
                    f'{UNITS[j]}/s exceeds its limit {_fmt(vmax[j])} {UNITS[j]}/s',
                )


def check_speeds(
    times: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray | None,
    arm: ArmParams,
    current: np.ndarray | None = None,
    current_velocity: np.ndarray | None = None,
) -> None:
    """Average speeds between consecutive points, then the interpolated reference.

    Within velocity_max and within the joint position limits.

    With ``current`` and a first point after time 0, the segment from the arm's state at time 0
    (the controller prepends it) is included.
    """
    vmax = np.asarray(arm.velocity_max) * (1 + SPEED_SLACK)
    t, q, v = np.asarray(times, dtype=float), np.asarray(positions, dtype=float), velocities
    first, start_v = 0, None
    if current is not None and t[0] > 0.0:
        t = np.concatenate([[0.0], t])
        q = np.vstack([np.asarray(current, dtype=float).reshape(1, 3), q])
        start_v = (
            np.zeros(3)
            if current_velocity is None
            else np.asarray(current_velocity, dtype=float).reshape(3)
        )
        if v is not None:
            v = np.vstack([start_v.reshape(1, 3), v])
        first = -1   # segment 0 is the approach from the current state, at its velocity
    if len(t) < 2:
        return
    average = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    bad = np.argwhere(average > vmax)
    if bad.size:
        i, j = (int(x) for x in bad[0])
        segment = ('from where the arm is to point 0' if i + first < 0
                   else f'from point {i + first} to point {i + first + 1}')
        raise GoalError(
            INVALID_GOAL,
            f'joint {arm.joint_names[j]!r} must average {_fmt(average[i, j])} '
            f'{UNITS[j]}/s {segment} ({_fmt(t[i])} s to {_fmt(t[i + 1])} s), above '
            f'its limit {_fmt(arm.velocity_max[j])} {UNITS[j]}/s',
        )
    spline = reference_spline(t, q, v, start_v)
    peaks, where = peak_speeds(spline)
    bad = np.argwhere(peaks > vmax)
    if bad.size:
        i, j = (int(x) for x in bad[0])
        raise GoalError(
            INVALID_GOAL,
            f'the controller\'s cubic interpolation reaches {_fmt(peaks[i, j])} '
            f'{UNITS[j]}/s on joint {arm.joint_names[j]!r} at {_fmt(where[i, j])} s, '
            f'above its limit {_fmt(arm.velocity_max[j])} {UNITS[j]}/s: slow the '
            f'trajectory down or give velocities at the points',
        )
    moving = np.zeros(3) if start_v is None else start_v
    lowest, highest, when_lowest, when_highest = position_extremes(spline)
    low, high = np.asarray(arm.position_min), np.asarray(arm.position_max)
    if first < 0:   # an arm resting a hair beyond a limit (at its hard stop) may still leave it
        low, high = np.minimum(low, q[0]), np.maximum(high, q[0])
    for bad, values, when, limits, side in (
        (np.argwhere(lowest < low - LIMIT_EPSILON), lowest, when_lowest, low, 'below its lower'),
        (
            np.argwhere(highest > high + LIMIT_EPSILON),
            highest,
            when_highest,
            high,
            'above its upper',
        ),
    ):
        if bad.size:
            i, j = (int(x) for x in bad[0])
            raise GoalError(
                INVALID_GOAL,
                f'the controller\'s interpolation takes joint {arm.joint_names[j]!r} '
                f'to {_fmt(values[i, j])} {UNITS[j]} at {_fmt(when[i, j])} s, {side} '
                f'limit {_fmt(limits[j])} {UNITS[j]}: carried past it by the '
                f'velocities at the points, or by the arm\'s own ({_fmt(moving[j])} '
                f'{UNITS[j]}/s)',
            )
    if v is not None:
        check_final_velocity(q[-1], v[-1], arm)


def check_final_velocity(position: np.ndarray, velocity: np.ndarray, arm: ArmParams) -> None:
    """Return a last point that leaves the arm room to stop within the joint limits.

    The point ``position (3,)`` is reached at ``velocity (3,)``; the arm stops at
    ``arm.acceleration_max`` (stopping distance v^2 / (2 a)).

    After its last point the controller holds it: a joint still moving coasts on, and one on a
    limit at speed went 0.025 rad past it (reported SUCCESSFUL).
    """
    stopping = np.asarray(velocity, dtype=float) ** 2 / (2.0 * np.asarray(arm.acceleration_max))
    low, high = np.asarray(arm.position_min), np.asarray(arm.position_max)
    reach = np.where(velocity > 0, position + stopping, position - stopping)
    for j in range(3):
        if velocity[j] == 0.0 or low[j] - LIMIT_EPSILON <= reach[j] <= high[j] + LIMIT_EPSILON:
            continue
        side, limit = ('upper', high[j]) if velocity[j] > 0 else ('lower', low[j])
        raise GoalError(
            INVALID_GOAL,
            f'the last point leaves joint {arm.joint_names[j]!r} moving at '
            f'{_fmt(velocity[j])} {UNITS[j]}/s at {_fmt(position[j])} {UNITS[j]}: '
            f'stopping at arm.acceleration_max {_fmt(arm.acceleration_max[j])} '
            f'{UNITS[j]}/s^2 takes it to {_fmt(reach[j])} {UNITS[j]}, past its '
            f'{side} limit {_fmt(limit)} {UNITS[j]}: end at rest, or further from '
            f'the limit',
        )


def check_trajectory(message, arm: ArmParams, **kwargs) -> tuple[int, str]:
    """:func:`parse_trajectory` as an ``(error_code, error_string)`` pair.

    ``(SUCCESSFUL, '')`` when valid.
    """
    try:
        parse_trajectory(message, arm, **kwargs)
    except GoalError as exc:
        return exc.error_code, exc.error_string
    return SUCCESSFUL, ''


# -- tolerances -----------------------------------------------------------------------------------
def resolve_value(default: float, given: float, label: str) -> float:
    """control_msgs/JointTolerance semantics.

    > 0 this value, 0 the default, < 0 erased (0: not checked).
    """
    if math.isnan(given):
        raise GoalError(INVALID_GOAL, f'{label} is NaN')
    if given > 0:
        return math.inf if math.isinf(given) else float(given)
    if given == 0:
        return float(default)
    return 0.0


def _resolve_list(tolerances: Iterable, arm: ArmParams, label: str, position: list[float],
                  velocity: list[float]) -> None:
    names = list(arm.joint_names)
    for tolerance in tolerances:
        if tolerance.name not in names:
            raise GoalError(
                INVALID_JOINTS,
                f'{label} names joint {tolerance.name!r}; the arm\'s joints are ' f'{names}',
            )
        j = names.index(tolerance.name)
        position[j] = resolve_value(
            position[j], tolerance.position, f'{label} position of {tolerance.name!r}'
        )
        velocity[j] = resolve_value(
            velocity[j], tolerance.velocity, f'{label} velocity of {tolerance.name!r}'
        )
        if math.isnan(tolerance.acceleration):
            raise GoalError(INVALID_GOAL, f'{label} acceleration of {tolerance.name!r} is NaN')


def resolve_tolerances(goal, arm: ArmParams, defaults: Tolerances) -> Tolerances:
    """Return a FollowJointTrajectory goal's tolerances over ``defaults``.

    (the controller's parameters).

    ``path_tolerance`` and ``goal_tolerance`` per joint by name (position and velocity;
    acceleration is accepted but not checked: the simulation measures no joint acceleration),
    ``goal_time_tolerance`` (0: the default). A non-empty ``multi_dof_trajectory`` or component
    tolerance is refused.

    Raises
    ------
    GoalError
    """
    multi = getattr(goal, 'multi_dof_trajectory', None)
    if multi is not None and (len(multi.points) or len(multi.joint_names)):
        raise GoalError(
            INVALID_GOAL, 'multi_dof_trajectory is not supported: the arm has no multi-DOF joints'
        )
    for label in ('component_path_tolerance', 'component_goal_tolerance'):
        if len(getattr(goal, label, ()) or ()):
            raise GoalError(
                INVALID_GOAL,
                f'{label} is not supported: it applies to multi-DOF joints, which '
                f'the arm does not have',
            )
    path_p, path_v = list(defaults.path_position), list(defaults.path_velocity)
    goal_p, goal_v = list(defaults.goal_position), list(defaults.goal_velocity)
    _resolve_list(goal.path_tolerance, arm, 'path_tolerance', path_p, path_v)
    _resolve_list(goal.goal_tolerance, arm, 'goal_tolerance', goal_p, goal_v)
    goal_time = seconds(goal.goal_time_tolerance, 'goal_time_tolerance')
    if goal_time < 0:
        raise GoalError(INVALID_GOAL, f'goal_time_tolerance is negative ({_fmt(goal_time)} s)')
    return Tolerances(
        path_position=tuple(path_p),
        path_velocity=tuple(path_v),
        goal_position=tuple(goal_p),
        goal_velocity=tuple(goal_v),
        goal_time=goal_time if goal_time > 0 else defaults.goal_time,
    )


def violation(position_error: Sequence[float], velocity_error: Sequence[float],
              position_tolerance: Sequence[float], velocity_tolerance: Sequence[float],
              joint_names: Sequence[str]) -> str | None:
    """Return the first joint outside its tolerance, described.

    None when every checked joint is within.

    A tolerance of 0 is not checked; |error| <= tolerance passes (JTC's
    check_state_tolerance_per_joint).
    """
    for j, (e, tol) in enumerate(zip(position_error, position_tolerance)):
        if tol > 0 and not abs(e) <= tol:
            return (
                f'joint {joint_names[j]!r} position error {_fmt(e)} {UNITS[j]} exceeds the '
                f'tolerance {_fmt(tol)} {UNITS[j]}'
            )
    for j, (e, tol) in enumerate(zip(velocity_error, velocity_tolerance)):
        if tol > 0 and not abs(e) <= tol:
            return (
                f'joint {joint_names[j]!r} velocity error {_fmt(e)} {UNITS[j]}/s exceeds the '
                f'tolerance {_fmt(tol)} {UNITS[j]}/s'
            )
    return None


def within(
    position_error: Sequence[float],
    velocity_error: Sequence[float],
    tolerances: Tolerances,
    goal: bool,
) -> bool:
    """Whether errors are within the path (``goal`` False) or goal tolerances."""
    p = tolerances.goal_position if goal else tolerances.path_position
    v = tolerances.goal_velocity if goal else tolerances.path_velocity
    return violation(position_error, velocity_error, p, v, ('',) * 3) is None
