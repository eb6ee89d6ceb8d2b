"""Trajectory and tolerance checks of the simulated controller, no ROS graph.

The checks are those of iprompt_ros.control.trajectory_goals.
"""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointComponentTolerance, JointTolerance
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectoryPoint

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.control.interpolation import reference_spline
from iprompt_ros.control.trajectory_goals import (GOAL_TOLERANCE_VIOLATED, INVALID_GOAL,
                                                  INVALID_JOINTS, OLD_HEADER_TIMESTAMP,
                                                  PATH_TOLERANCE_VIOLATED, SUCCESSFUL, GoalError,
                                                  Tolerances, check_trajectory, parse_trajectory,
                                                  resolve_tolerances, violation, within)
from iprompt_ros.ros.conversions import duration, time_stamp

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ARM = PlannerParams.default().arm
NAMES = list(ARM.joint_names)
LOW, HIGH = np.asarray(ARM.position_min), np.asarray(ARM.position_max)
VMAX = np.asarray(ARM.velocity_max)
MID = (LOW + HIGH) / 2


def message(rows, times, names=None, velocities=None, stamp=None) -> JointTrajectory:
    points = []
    for i, (row, t) in enumerate(zip(rows, times)):
        point = JointTrajectoryPoint(
            positions=[float(v) for v in row], time_from_start=duration(t)
        )
        if velocities is not None and velocities[i] is not None:
            point.velocities = [float(v) for v in velocities[i]]
        points.append(point)
    trajectory = JointTrajectory(
        joint_names=list(NAMES if names is None else names), points=points
    )
    if stamp is not None:
        trajectory.header.stamp = time_stamp(stamp)
    return trajectory


def refused(code: int, *words: str, **kwargs):
    """Assert that parse_trajectory refuses with ``code``, its error_string naming ``words``."""
    msg = kwargs.pop('msg')
    with pytest.raises(GoalError) as info:
        parse_trajectory(msg, ARM, **kwargs)
    assert info.value.error_code == code, info.value.error_string
    for word in words:
        assert word in info.value.error_string, info.value.error_string
    assert check_trajectory(msg, ARM, **kwargs) == (code, info.value.error_string)
    return info.value.error_string


def test_error_codes_are_control_msgs_ones():
    r = FollowJointTrajectory.Result
    assert (
        SUCCESSFUL,
        INVALID_GOAL,
        INVALID_JOINTS,
        OLD_HEADER_TIMESTAMP,
        PATH_TOLERANCE_VIOLATED,
        GOAL_TOLERANCE_VIOLATED,
    ) == (
        r.SUCCESSFUL,
        r.INVALID_GOAL,
        r.INVALID_JOINTS,
        r.OLD_HEADER_TIMESTAMP,
        r.PATH_TOLERANCE_VIOLATED,
        r.GOAL_TOLERANCE_VIOLATED,
    )


def test_one_table_of_error_names_is_the_interfaces():
    from iprompt_ros import errors
    from iprompt_ros.control import trajectory_goals
    from iprompt_ros.ros import trajectory_client, trajectory_server

    r = FollowJointTrajectory.Result
    names = [n for n in dir(r) if n.isupper() and isinstance(getattr(r, n), int)]
    assert sorted(errors.ERROR_NAMES.values()) == sorted(names)
    assert all(errors.ERROR_NAMES[getattr(r, n)] == n for n in names)
    # the action's client (planner_node's) and server (the simulation's) name codes from it
    assert (trajectory_client.ERROR_NAMES is trajectory_server.ERROR_NAMES
            is trajectory_goals.ERROR_NAMES is errors.ERROR_NAMES)


def test_valid_trajectory_is_reordered_to_the_arm():
    rows = [MID, MID + [0.01, 0.05, -0.05]]
    order = [2, 0, 1]
    msg = message([r[order] for r in rows], [0.5, 1.0], names=[NAMES[k] for k in order],
                  velocities=[np.zeros(3), np.zeros(3)])
    parsed = parse_trajectory(msg, ARM)
    np.testing.assert_allclose(parsed.positions, rows)
    np.testing.assert_allclose(parsed.times, [0.5, 1.0])
    assert parsed.velocities.shape == (2, 3) and parsed.start_delay == 0.0
    assert [NAMES[k] for k in order][parsed.order[0]] == NAMES[0]
    assert check_trajectory(msg, ARM) == (SUCCESSFUL, '')


def test_limits_are_inclusive():
    msg = message([LOW, HIGH], [10.0, 20.0])
    assert check_trajectory(msg, ARM) == (SUCCESSFUL, '')


@pytest.mark.parametrize('names, word', [([], 'empty'), ([NAMES[0], NAMES[0], NAMES[1]], 'twice'),
                                         ([NAMES[0], NAMES[1], 'wrist'], 'unknown'),
                                         (NAMES[:2], 'missing')])
def test_joint_names_refused(names, word):
    msg = message([MID[:len(names)] if names else []], [1.0], names=names)
    refused(INVALID_JOINTS, word, msg=msg)


def test_empty_points_refused():
    refused(INVALID_GOAL, 'no points', msg=JointTrajectory(joint_names=NAMES))


def test_point_shapes_refused():
    msg = message([MID, MID], [1.0, 2.0])
    msg.points[1].positions = []
    refused(INVALID_GOAL, 'point 1 has no positions', msg=msg)
    msg = message([MID, MID[:2]], [1.0, 2.0])
    refused(INVALID_GOAL, 'point 1 has 2 positions', msg=msg)
    msg = message([MID, MID], [1.0, 2.0], velocities=[np.zeros(3), np.zeros(2)])
    refused(INVALID_GOAL, 'point 1 has 2 velocities', msg=msg)
    msg = message([MID, MID], [1.0, 2.0], velocities=[np.zeros(3), None])
    refused(INVALID_GOAL, 'some points but not for point 1', msg=msg)
    msg = message([MID], [1.0])
    msg.points[0].accelerations = [0.0]
    refused(INVALID_GOAL, 'accelerations', msg=msg)
    # Accelerations (not used) may be given for some points only.
    msg = message([MID, MID], [1.0, 2.0])
    msg.points[1].accelerations = [0.0, 0.0, 0.0]
    assert check_trajectory(msg, ARM) == (SUCCESSFUL, '')


@pytest.mark.parametrize('field', ['positions', 'velocities', 'accelerations'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_values_refused(field, bad):
    msg = message([MID, MID], [1.0, 2.0], velocities=[np.zeros(3), np.zeros(3)])
    msg.points[1].accelerations = [0.0, 0.0, 0.0]
    values = list(getattr(msg.points[1], field))
    values[2] = bad
    setattr(msg.points[1], field, values)
    refused(INVALID_GOAL, 'non-finite', field, repr(NAMES[2]), msg=msg)


def test_times_refused():
    refused(INVALID_GOAL, 'increase strictly', 'point 1', msg=message([MID, MID], [1.0, 1.0]))
    refused(
        INVALID_GOAL, 'increase strictly', 'point 2', msg=message([MID, MID, MID], [1.0, 2.0, 1.5])
    )
    msg = message([MID], [1.0])
    msg.points[0].time_from_start = Duration(sec=-1, nanosec=0)
    refused(INVALID_GOAL, 'negative time_from_start', msg=msg)
    refused(INVALID_GOAL, 'longer than', msg=message([MID, MID], [1.0, 50.0]), max_duration=10.0)


@pytest.mark.parametrize('joint', [0, 1, 2])
@pytest.mark.parametrize('side', ['lower', 'upper'])
def test_positions_outside_limits_refused(joint, side):
    q = MID.copy()
    q[joint] = LOW[joint] - 0.01 if side == 'lower' else HIGH[joint] + 0.01
    text = refused(
        INVALID_GOAL,
        f'{side} limit',
        repr(NAMES[joint]),
        'point 1',
        msg=message([MID, q], [5.0, 10.0]),
    )
    assert ('m' if joint == 0 else 'rad') in text


def test_velocity_above_limit_refused():
    v = np.zeros(3)
    v[1] = VMAX[1] * 1.01
    refused(INVALID_GOAL, 'velocity', 'exceeds its limit', repr(NAMES[1]),
            msg=message([MID, MID + [0, 0.1, 0]], [1.0, 2.0], velocities=[np.zeros(3), v]))


def test_average_speed_between_points_refused():
    q = MID.copy()
    q[0] += 0.1
    refused(INVALID_GOAL, 'average', 'from point 0 to point 1', repr(NAMES[0]),
            msg=message([MID, q], [1.0, 1.0 + 0.1 / (VMAX[0] * 1.05)]))


def test_interpolated_speed_refused():
    # Rest to rest over one segment, a cubic peaks at 1.5 x the average speed: average 0.8 x the
    # limit.
    start = LOW + 0.1
    q = start.copy()
    q[2] += 0.8 * VMAX[2] * 1.0
    refused(INVALID_GOAL, 'interpolation', repr(NAMES[2]), msg=message([start, q], [1.0, 2.0]))
    # Velocities at the points that keep the Hermite spline below the limit make it acceptable.
    v = [np.zeros(3), np.zeros(3)]
    ok = message([start, q], [1.0, 2.0], velocities=[np.array([0, 0, 0.8 * VMAX[2]])] * 2)
    assert check_trajectory(ok, ARM) == (SUCCESSFUL, '')
    assert check_trajectory(message([start, q], [1.0, 2.0], velocities=v), ARM)[0] == INVALID_GOAL


def test_first_segment_from_the_arm():
    far = MID.copy()
    far[0] = LOW[0]
    near = far.copy()
    near[0] += 0.4
    # From where the arm is to point 0 in 0.5 s: 0.8 m/s on z.
    refused(
        INVALID_GOAL, 'from where the arm is to point 0', msg=message([near], [0.5]), current=far
    )
    assert check_trajectory(message([near], [5.0]), ARM, current=far) == (SUCCESSFUL, '')
    # A first point at time 0 is a jump unless it is where the arm is.
    refused(
        INVALID_GOAL,
        'time 0',
        'start_tolerance',
        msg=message([near, near], [0.0, 1.0]),
        current=far,
        start_tolerance=0.05,
    )
    assert check_trajectory(message([far, near], [0.0, 5.0]), ARM, current=far + 0.01,
                            start_tolerance=0.05) == (SUCCESSFUL, '')


def test_header_stamps():
    rows, times = [MID, MID + 0.01, MID + 0.02], [1.0, 2.0, 3.0]
    parsed = parse_trajectory(message(rows, times, stamp=105.0), ARM, now=100.0)
    assert parsed.start_delay == pytest.approx(5.0) and parsed.skipped == 0
    refused(
        INVALID_GOAL,
        'ahead of the controller clock',
        msg=message(rows, times, stamp=1.7e9),
        now=100.0,
    )
    refused(OLD_HEADER_TIMESTAMP, 'in the past', msg=message(rows, times, stamp=90.0), now=100.0)
    # Part-way: started 1.5 s ago, the first point is past, the others shifted.
    parsed = parse_trajectory(message(rows, times, stamp=98.5), ARM, now=100.0)
    assert parsed.skipped == 1 and parsed.start_delay == 0.0
    np.testing.assert_allclose(parsed.times, [0.5, 1.5])
    np.testing.assert_allclose(parsed.positions, rows[1:])
    # A zero stamp (or no clock) means now.
    assert parse_trajectory(message(rows, times), ARM, now=100.0).start_delay == 0.0
    assert parse_trajectory(message(rows, times, stamp=1.7e9), ARM).start_delay == 0.0


# -- tolerances -----------------------------------------------------------------------------------
DEFAULTS = Tolerances(
    path_position=(0.1, 0.1, 0.1),
    goal_position=(0.01, 0.02, 0.03),
    goal_velocity=(0.01,) * 3,
    goal_time=0.5,
)


def goal(path=(), goal_tol=(), goal_time=0.0):
    return FollowJointTrajectory.Goal(path_tolerance=list(path), goal_tolerance=list(goal_tol),
                                      goal_time_tolerance=duration(goal_time))


def test_tolerance_defaults_override_and_erase():
    assert resolve_tolerances(goal(), ARM, DEFAULTS) == DEFAULTS
    resolved = resolve_tolerances(
        goal(
            path=[JointTolerance(name=NAMES[1], position=0.5, velocity=0.2)],
            goal_tol=[
                JointTolerance(name=NAMES[0], position=-1.0, velocity=-1.0),
                JointTolerance(name=NAMES[2], position=0.0),
            ],
            goal_time=2.0,
        ),
        ARM,
        DEFAULTS,
    )
    assert resolved.path_position == (0.1, 0.5, 0.1)
    assert resolved.path_velocity == (0.0, 0.2, 0.0)
    assert resolved.goal_position == (0.0, 0.02, 0.03)       # erased, default, default
    assert resolved.goal_velocity == (0.0, 0.01, 0.01)
    assert resolved.goal_time == 2.0
    # Any negative value erases, as -1 does; infinity is no limit either.
    resolved = resolve_tolerances(
        goal(
            path=[
                JointTolerance(name=NAMES[0], position=-7.0),
                JointTolerance(name=NAMES[1], position=math.inf),
            ]
        ),
        ARM,
        DEFAULTS,
    )
    assert resolved.path_position[0] == 0.0 and resolved.path_position[1] == math.inf


@pytest.mark.parametrize(
    'request_, code, word',
    [
        (goal(path=[JointTolerance(name='wrist', position=0.1)]), INVALID_JOINTS, 'wrist'),
        (goal(goal_tol=[JointTolerance(name=NAMES[0], position=math.nan)]), INVALID_GOAL, 'NaN'),
        (
            goal(goal_tol=[JointTolerance(name=NAMES[0], acceleration=math.nan)]),
            INVALID_GOAL,
            'acceleration',
        ),
        (goal(goal_time=-1.0), INVALID_GOAL, 'negative'),
    ],
)
def test_tolerances_refused(request_, code, word):
    with pytest.raises(GoalError) as info:
        resolve_tolerances(request_, ARM, DEFAULTS)
    assert info.value.error_code == code and word in info.value.error_string


def test_multi_dof_refused():
    request_ = goal()
    request_.multi_dof_trajectory.joint_names = ['base']
    request_.multi_dof_trajectory.points = [MultiDOFJointTrajectoryPoint()]
    with pytest.raises(GoalError, match='multi_dof'):
        resolve_tolerances(request_, ARM, DEFAULTS)
    request_ = goal()
    request_.component_goal_tolerance = [JointComponentTolerance(joint_name='base', component=1)]
    with pytest.raises(GoalError, match='component_goal_tolerance'):
        resolve_tolerances(request_, ARM, DEFAULTS)


def test_violation():
    tol = (0.01, 0.0, 0.02)
    # inclusive, 0 unchecked
    assert violation([0.01, 5.0, -0.02], [0, 0, 0], tol, (0, 0, 0), NAMES) is None
    text = violation([0.0, 0.0, -0.021], [0, 0, 0], tol, (0, 0, 0), NAMES)
    assert NAMES[2] in text and 'position error' in text and 'rad' in text
    text = violation([0, 0, 0], [0.0, 0.3, 0.0], tol, (0.0, 0.2, 0.0), NAMES)
    assert NAMES[1] in text and 'velocity error' in text
    assert violation([math.nan, 0, 0], [0, 0, 0], tol, (0, 0, 0), NAMES) is not None
    assert within([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], DEFAULTS, goal=True)
    assert not within([0.02, 0.0, 0.0], [0.0, 0.0, 0.0], DEFAULTS, goal=True)
    assert within([0.02, 0.0, 0.0], [0.0, 0.0, 0.0], DEFAULTS, goal=False)


# -- properties -----------------------------------------------------------------------------------
fractions = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(fractions, fractions, fractions), min_size=1, max_size=6),
       st.permutations([0, 1, 2]), st.floats(2.0, 10.0))
def test_slow_trajectories_within_limits_are_accepted_in_any_joint_order(rows, order, step):
    positions = LOW + np.asarray(rows) * (HIGH - LOW)
    times = step * (1 + np.arange(len(rows)))
    # Slow enough: at most ~1/step of the range per segment, far below the speed limits.
    if len(rows) > 1 and np.any(np.abs(np.diff(positions, axis=0)) / step * 1.6 > VMAX):
        return
    msg = message(positions[:, order], times, names=[NAMES[k] for k in order])
    parsed = parse_trajectory(msg, ARM)
    np.testing.assert_allclose(parsed.positions, positions)
    np.testing.assert_allclose(parsed.times, times, atol=1e-9)


def test_velocities_that_carry_the_interpolation_past_a_limit_are_refused():
    # The elbow reaches its lower limit at 1.5 rad/s: the Hermite segment dips below it before
    # point 1.
    low = float(LOW[2])
    rows = [[MID[0], MID[1], low], [MID[0], MID[1], low + 0.3]]
    msg = message(rows, [0.4, 0.8], velocities=[[0.0, 0.0, -1.5], [0.0, 0.0, 0.0]])
    with pytest.raises(GoalError) as refused:
        parse_trajectory(
            msg, ARM, current=np.array([MID[0], MID[1], low + 0.5]), current_velocity=np.zeros(3)
        )
    assert refused.value.error_code == INVALID_GOAL
    text = refused.value.error_string
    assert NAMES[2] in text and 'below its lower limit' in text and 'velocities' in text
    # The same points without velocities cannot overshoot: accepted.
    parse_trajectory(message(rows, [0.4, 0.8]), ARM, current=np.array([MID[0], MID[1], low + 0.5]))


def test_an_arm_resting_just_beyond_a_limit_may_leave_it():
    current = np.array([MID[0], MID[1], float(HIGH[2]) + 1e-4])    # pressed against its hard stop
    parse_trajectory(message([MID], [2.0]), ARM, current=current, current_velocity=np.zeros(3))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(fractions, fractions, fractions), min_size=2, max_size=6),
       st.lists(st.tuples(fractions, fractions, fractions), min_size=6, max_size=6))
def test_accepted_trajectories_stay_within_the_limits(rows, speeds):
    positions = LOW + np.asarray(rows) * (HIGH - LOW)
    times = 3.0 * (1 + np.arange(len(rows)))
    velocities = (np.asarray(speeds[:len(rows)]) - 0.5) * VMAX
    code, _ = check_trajectory(message(positions, times, velocities=velocities), ARM)
    if code == SUCCESSFUL:
        reference = reference_spline(times, positions, velocities)(
            np.linspace(times[0], times[-1], 2001)
        )
        assert np.all(reference >= LOW - 1e-9) and np.all(reference <= HIGH + 1e-9)


# -- hostile input, round two ---------------------------------------------------------------------
@pytest.mark.parametrize('joint', [0, 1, 2])
def test_a_last_point_on_a_limit_while_moving_is_refused(joint):
    # Accepted and reported SUCCESSFUL, it let the arm coast about 0.025 rad past the limit.
    rows = np.array([MID, MID])
    rows[1, joint] = HIGH[joint]
    rows[0, joint] = HIGH[joint] - 0.4 * VMAX[joint]
    ending = np.zeros((2, 3))
    ending[:, joint] = 0.5 * VMAX[joint]
    text = refused(INVALID_GOAL, NAMES[joint], 'upper limit', 'acceleration_max',
                   msg=message(rows, [1.0, 1.8], velocities=ending))
    assert 'last point' in text
    # Towards the lower limit too, with the stopping distance v^2 / (2 a) just beyond it.
    speed = 0.5 * VMAX[joint]
    stop = speed ** 2 / (2 * ARM.acceleration_max[joint])
    rows = np.array([MID, MID])
    rows[1, joint] = LOW[joint] + 0.9 * stop
    rows[0, joint] = rows[1, joint] + 0.8 * speed
    refused(INVALID_GOAL, 'lower limit', msg=message(rows, [1.0, 2.0], velocities=-np.abs(ending)))
    # Room to stop: accepted.
    rows[1, joint] = LOW[joint] + 1.1 * stop
    rows[0, joint] = rows[1, joint] + 0.8 * speed
    parse_trajectory(message(rows, [1.0, 2.0], velocities=-np.abs(ending)), ARM)


def test_durations_with_nanosec_of_a_second_or_more_are_refused():
    msg = message([MID, MID], [1.0, 2.0])
    msg.points[1].time_from_start = Duration(sec=1, nanosec=1_500_000_000)
    refused(INVALID_GOAL, 'point 1', 'nanosec', msg=msg)
    msg = message([MID], [1.0], stamp=5.0)
    msg.header.stamp = Time(sec=5, nanosec=4_000_000_000)
    refused(INVALID_GOAL, 'header.stamp', 'nanosec', msg=msg, now=5.0)
    goal = FollowJointTrajectory.Goal(trajectory=message([MID], [1.0]),
                                      goal_time_tolerance=Duration(sec=0, nanosec=1_000_000_000))
    with pytest.raises(GoalError, match='goal_time_tolerance has nanosec'):
        resolve_tolerances(goal, ARM, Tolerances())
    # The largest valid one is taken as it is.
    msg = message([MID], [1.0])
    msg.points[0].time_from_start = Duration(sec=0, nanosec=999_999_999)
    assert parse_trajectory(msg, ARM).times[0] == pytest.approx(0.999999999)


def test_more_points_than_allowed_are_refused_before_they_are_read():
    rows = np.repeat(MID[None], 50, axis=0)
    msg = message(rows, 0.1 * (1 + np.arange(50)))
    msg.points[10].positions = [math.nan] * 3         # never looked at: the count comes first
    refused(INVALID_GOAL, '50 points', 'max_trajectory_points', msg=msg, max_points=49)
    msg.points[10].positions = [float(v) for v in MID]
    assert len(parse_trajectory(msg, ARM, max_points=50).times) == 50
