"""Time-optimal timing of the planned path.

The tests check TOPP-RA's answer, the limits and caps held, and a consistent timing.
"""

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.config.resources import scene_paths
from iprompt_ros.control.interpolation import peak_speeds, reference_spline
from iprompt_ros.control.trajectory_goals import check_speeds
from iprompt_ros.errors import IPrompError, ParameterError, ShapeError
from iprompt_ros.planning.clusters import occluded_cluster, split_seeds
from iprompt_ros.planning.planner import IProMPPlanner
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.time_scaling import TimedJointPath
from iprompt_ros.planning.timing import (PathTiming, TimingLimits, at_rest_on_limits,
                                         for_the_controller, hermite_extremes, hermite_peak_speeds,
                                         within_reference_limits)
from iprompt_ros.sim.controller import JointTrajectory

from helpers.optional import require

require('toppra')
require('hypothesis')
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PARAMS = PlannerParams.default()
OPTIMAL = IProMPPlanner(PARAMS)
UNCAPPED = IProMPPlanner(
    PARAMS.replace(**{'timing.push_speed_max': 10.0, 'timing.target_speed_max': 10.0})
)
UNIFORM = IProMPPlanner(PARAMS.replace(**{'timing.mode': 'uniform'}))
KIN = OPTIMAL.kinematics
JOINT_LIMITS = TimingLimits(KIN.velocity_max, KIN.acceleration_max)
toppra.setup_logging('WARNING')


def bundled_picks():
    return [
        (path.stem, target) for path in scene_paths() for target in Scene.from_yaml(path).ripe_ids
    ]


def path_of(planner, name, target):
    """Return the plan, its nominal sample times and the sample where MP2 starts (p_bs)."""
    scene = Scene.from_yaml(next(p for p in scene_paths() if p.stem == name))
    plan = planner.plan(planner.params.arm.home_position, target, scene)
    layout = planner._mp2_layout(len(plan.via_points) - 3)
    return plan, layout.nominal_times, int(layout.differences.starts[1])


def toppra_duration(times, q, grid, sd_end=0.0):
    path = toppra.SplineInterpolator(times, q)
    constraints = [
        toppra.constraint.JointVelocityConstraint(
            np.stack([-KIN.velocity_max, KIN.velocity_max], 1)
        ),
        toppra.constraint.JointAccelerationConstraint(
            np.stack([-KIN.acceleration_max, KIN.acceleration_max], 1)
        ),
    ]
    algorithm = toppra.algorithm.TOPPRA(
        constraints, path, gridpoints=grid, parametrizer='ParametrizeConstAccel'
    )
    return algorithm.compute_trajectory(0.0, sd_end).duration


@pytest.mark.parametrize('name, target', bundled_picks())
def test_same_grid_same_answer_as_toppra(name, target):
    # The passes are TOPP-RA's on this problem: on toppra's grid and path they find its duration.
    plan, times, push_start = path_of(OPTIMAL, name, target)
    timing = PathTiming.for_plan(times, push_start, PARAMS.timing.junction_refinement)
    ours = timing.time(plan.joint_positions, TimingLimits(KIN.velocity_max, KIN.acceleration_max,
                                                          target_speed_max=0.0), KIN)
    assert ours.times[-1] == pytest.approx(
        toppra_duration(times, plan.joint_positions, timing.grid), rel=2e-3
    )


@pytest.mark.parametrize('name, target', bundled_picks())
def test_near_toppra_on_a_fine_grid(name, target):
    # Without the speed caps the plan lasts within a few percent of toppra's optimum on 400 grid
    # points with the same end speed (the acceptance figure of issue 12: median <= 1.05, max <=
    # 1.10).
    plan, times, _ = path_of(UNCAPPED, name, target)
    q = plan.joint_positions
    path_speed = np.linalg.norm(plan.joint_velocities[-1]) / np.linalg.norm(
        toppra.SplineInterpolator(times, q)(times[-1], 1))
    reference = toppra_duration(times, q, np.linspace(0.0, times[-1], 401), path_speed)
    assert 0.97 < plan.duration / reference < 1.06


@pytest.mark.parametrize('name, target', bundled_picks())
def test_limits_caps_and_consistency(name, target):
    plan, _, push_start = path_of(OPTIMAL, name, target)
    tp = PARAMS.timing
    v, a, t, q = plan.joint_velocities, plan.joint_accelerations, plan.times, plan.joint_positions
    assert np.all(np.abs(v) <= KIN.velocity_max * (1 + 1e-9))
    assert np.all(np.abs(a) <= KIN.acceleration_max * (1 + 1e-9))
    np.testing.assert_array_equal(v[0], 0.0)                         # from rest
    speed = KIN.cartesian_speed(q, v)
    assert speed[push_start:].max() <= tp.push_speed_max * (1 + 1e-9)
    assert speed[-1] <= tp.target_speed_max * (1 + 1e-9)
    # Velocities and accelerations belong to these times: per interval, the trapezoidal rule
    # recovers the displacement. Not in the last four intervals into p_bs, where MP1 meets MP2 at
    # an angle and the spline bends between samples (the uniform timing is off there too), nor in
    # the three intervals each side of a push's or passage's via-point, where the path turns as
    # sharply.
    dt = np.diff(t)[:, None]
    keep = (np.arange(len(dt)) < push_start - 4) | (np.arange(len(dt)) >= push_start)
    for k in np.searchsorted(t, plan.via_times[2:-1]):
        keep[max(0, k - 3):k + 3] = False
    moved = np.abs(np.diff(q, axis=0))[keep]
    assert np.all(
        np.abs(np.diff(q, axis=0) - 0.5 * (v[1:] + v[:-1]) * dt)[keep] <= 0.3 * moved + 2e-5
    )
    # The mean acceleration over an interval is within 10 % of the limits (the samples' own are
    # within them exactly; the uniform timing reaches 3.4 x on c_i_above).
    assert np.all((np.abs(np.diff(v, axis=0)) / dt)[keep] <= 1.1 * KIN.acceleration_max)
    # What the controller makes of it stays within the speed limits and the joint limits.
    check_speeds(t, q, v, PARAMS.arm)
    JointTrajectory.from_path(plan)


@pytest.mark.parametrize('name, target', bundled_picks())
def test_faster_than_uniform_and_at_a_limit(name, target):
    optimal, _, _ = path_of(OPTIMAL, name, target)
    uniform, _, _ = path_of(UNIFORM, name, target)
    assert optimal.timing == 'optimal' and uniform.timing == 'uniform'
    # the same path
    np.testing.assert_array_equal(optimal.joint_positions, uniform.joint_positions)
    assert optimal.duration < 0.9 * uniform.duration
    # Time-optimal: hardly a sample is away from every limit (bang-bang in path acceleration).
    use = np.maximum(np.abs(optimal.joint_accelerations) / KIN.acceleration_max,
                     np.abs(optimal.joint_velocities) / KIN.velocity_max).max(axis=1)
    assert np.median(use) > 0.9


def test_target_at_rest_and_push_cap_cost():
    plan, times, push_start = path_of(OPTIMAL, 'fig7b', 'target')
    timing = PathTiming.for_plan(times, push_start, 8)
    q = plan.joint_positions
    free = timing.time(q, JOINT_LIMITS, KIN)
    rest = timing.time(
        q, TimingLimits(KIN.velocity_max, KIN.acceleration_max, target_speed_max=0.0), KIN
    )
    slow = timing.time(
        q, TimingLimits(KIN.velocity_max, KIN.acceleration_max, push_speed_max=0.05), KIN
    )
    np.testing.assert_allclose(rest.velocities[-1], 0.0, atol=1e-12)
    assert np.linalg.norm(free.velocities[-1]) > 0.05
    assert free.times[-1] < rest.times[-1] < slow.times[-1]
    assert KIN.cartesian_speed(q, slow.velocities)[push_start:].max() <= 0.05 * (1 + 1e-9)
    # The cap holds only from p_bs on: MP1 is as fast as without it.
    np.testing.assert_allclose(slow.times[:push_start - 3], free.times[:push_start - 3])


def test_a_straight_joint_line_is_bang_bang():
    # q(s) linear: the optimum accelerates at the limit, then brakes at it; its duration is known.
    times = np.linspace(0.0, 1.0, 201)
    q = np.outer(times, [0.1, 0.4, 0.2])
    timed = PathTiming(times).time(
        q,
        TimingLimits(np.array([10.0, 10.0, 10.0]), KIN.acceleration_max, target_speed_max=0.0),
        KIN,
    )
    # shoulder binds: 0.4 rad, 8 rad/s^2 -> t = 2 sqrt(0.4 / 8)
    assert timed.times[-1] == pytest.approx(2 * np.sqrt(0.4 / 8.0), rel=1e-9)
    assert np.abs(timed.accelerations[:, 1]).max() == pytest.approx(8.0)


def test_a_path_that_does_not_move_is_timed():
    times = np.linspace(0.0, 1.0, 20)
    timed = PathTiming(times).time(np.ones((20, 3)), JOINT_LIMITS)
    assert np.all(np.diff(timed.times) > 0) and timed.times[-1] < 1e-3
    np.testing.assert_allclose(timed.velocities, 0.0, atol=1e-6)


def test_bad_input():
    times = np.linspace(0.0, 1.0, 20)
    with pytest.raises(ShapeError):
        PathTiming(times[::-1])
    with pytest.raises(ShapeError):
        PathTiming(times, push_start=10, refine=np.r_[np.ones(10, int), 2 * np.ones(9, int)])
    with pytest.raises(ShapeError):
        PathTiming(times).time(np.ones((19, 3)), JOINT_LIMITS)
    with pytest.raises(ShapeError):
        PathTiming(times).time(np.full((20, 3), np.nan), JOINT_LIMITS)
    with pytest.raises(ValueError, match='kinematics'):
        PathTiming(times, push_start=5).time(
            np.ones((20, 3)), TimingLimits(KIN.velocity_max, KIN.acceleration_max, 0.3)
        )


@pytest.mark.parametrize('name, value', [('timing.mode', 'fast'), ('timing.push_speed_max', 0.0),
                                         ('timing.target_speed_max', -1.0),
                                         ('timing.junction_refinement', 0),
                                         ('timing.junction_refinement', 2.5)])
def test_timing_parameters_are_checked(name, value):
    with pytest.raises(ParameterError, match='timing'):
        PARAMS.replace(**{name: value})


def hermite_samples(steps: list[float]):
    """Sample times from ``steps`` with positions and velocities (n, 3) for them."""
    times = np.concatenate([[0.0], np.cumsum(steps)])
    values = st.lists(st.floats(-2.0, 2.0), min_size=3 * len(times), max_size=3 * len(times))
    return st.tuples(st.just(times), values, values).map(
        lambda s: (s[0], np.reshape(s[1], (-1, 3)), np.reshape(s[2], (-1, 3))))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.01, 1.0), min_size=1, max_size=8).flatmap(hermite_samples))
def test_hermite_peaks_are_the_controllers(samples):
    # The planner's closed form agrees with the controller's own spline (scipy's Hermite, exact
    # extremes).
    times, q, v = samples
    ours = hermite_peak_speeds(times, q, v)
    theirs, _ = peak_speeds(reference_spline(times, q, v))
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_held_out_plans_are_goals_the_controller_takes():
    # Time-optimal samples sit at the speed limits, and the cubic Hermite between two of them
    # bulged to 2.005 rad/s on a 2 rad/s joint: over ROS the controller refused 3 of 30 held-out
    # picks. The plan is now stretched by that bulge (a few per mille at most).
    planned = 0
    # and 7 whose shoulder runs along its lower limit (refused in process once the node's goal
    # checks ran there: the Hermite through clipped samples dipped 0.5 mrad past the limit)
    edge = [1_200_000 + k for k in (63, 79, 103, 120, 129, 141, 252)]
    seeds = split_seeds('held_out', 30) + edge
    for seed in seeds:
        scene = occluded_cluster(seed)
        for planner in (OPTIMAL, UNIFORM):
            try:
                plan = planner.plan(PARAMS.arm.home_position, 'target', scene)
            except IPrompError:
                continue
            check_speeds(plan.times, plan.joint_positions, plan.joint_velocities, PARAMS.arm)
            planned += 1
    assert planned >= 50


def test_stretch_keeps_the_path_and_scales_time():
    t = np.array([0.0, 0.5, 1.0])
    q = np.array([[0.0, 0.0, 0.0], [0.1, 0.75, 0.0], [0.2, 1.5, 0.0]])
    v = np.array([[0.0, 0.0, 0.0], [0.3, 1.9, 0.0], [0.0, 0.0, 0.0]])
    timed = TimedJointPath(t, q, v, np.zeros_like(q), (1.0,))
    limits = np.array([0.5, 2.0, 2.0])
    # samples within 2, the Hermite beyond
    assert hermite_peak_speeds(t, q, v)[:, 1].max() > 2.04
    out = within_reference_limits(timed, limits)
    peaks = hermite_peak_speeds(out.times, out.positions, out.velocities)
    assert (peaks / limits).max() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(out.positions, q)
    assert out.times[-1] > 1.02 and out.scales[0] == pytest.approx(out.times[-1])
    assert within_reference_limits(out, limits) is out


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.01, 1.0), min_size=1, max_size=8).flatmap(hermite_samples))
def test_hermite_extremes_are_the_controllers(samples):
    from iprompt_ros.control.interpolation import position_extremes

    times, q, v = samples
    low, high = hermite_extremes(times, q, v)
    lowest, highest, _, _ = position_extremes(reference_spline(times, q, v))
    np.testing.assert_allclose(low, lowest, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(high, highest, rtol=1e-9, atol=1e-9)


def near_the_limits(steps: list[float]):
    """Return samples (times, positions, velocities) within 5 cm or rad of the limits, some on."""
    times = np.concatenate([[0.0], np.cumsum(steps)])
    n = len(times)
    offsets = st.lists(st.floats(-0.05, 0.05), min_size=3 * n, max_size=3 * n)
    sides = st.lists(st.booleans(), min_size=3 * n, max_size=3 * n)
    speeds = st.lists(st.floats(-2.0, 2.0), min_size=3 * n, max_size=3 * n)

    def build(drawn):
        offset, side, speed = (np.reshape(d, (n, 3)) for d in drawn)
        q = np.clip(np.where(side, KIN.lower + offset, KIN.upper + offset), KIN.lower, KIN.upper)
        return times, q, np.reshape(speed, (n, 3))

    return st.tuples(offsets, sides, speeds).map(build)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(0.005, 0.3), min_size=1, max_size=8).flatmap(near_the_limits))
def test_for_the_controller_is_rest_on_limits_then_the_stretch(samples):
    # Its shortcut (no exact extremes when every segment is surely clear of the limits) changes
    # nothing: the same goal as the two steps in turn.
    times, q, v = samples
    timed = TimedJointPath(times, q, v, np.ones_like(q), (1.0,))
    ours = for_the_controller(timed, KIN)
    theirs = within_reference_limits(at_rest_on_limits(timed, KIN.lower, KIN.upper),
                                     KIN.velocity_max)
    for name in ('times', 'positions', 'velocities', 'accelerations'):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name), name)
    assert ours.scales == theirs.scales
    low, high = hermite_extremes(ours.times, ours.positions, ours.velocities)
    assert np.all(low >= KIN.lower - 1e-12) and np.all(high <= KIN.upper + 1e-12)


def test_a_plan_clear_of_the_limits_takes_the_shortcut():
    # the bundled pick the bench times: no sample near a limit, so no exact extremes are needed
    from iprompt_ros.planning import timing

    plan = OPTIMAL.plan(PARAMS.arm.home_position, 'target',
                        Scene.from_yaml(next(p for p in scene_paths() if p.stem == 'fig7b')))
    timed = TimedJointPath(plan.times, plan.joint_positions, plan.joint_velocities,
                           plan.joint_accelerations, plan.time_scales)
    h, a, b = timing._hermite_velocity(timed.times, timed.positions, timed.velocities)
    assert timing._clear_of_limits(timed, h, a, b, KIN.lower, KIN.upper)
