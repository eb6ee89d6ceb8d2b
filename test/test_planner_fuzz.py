"""Hostile detections: 10,000 generated PoseArray pairs through a real planner_node.

The node runs in this process. Whatever arrives, no exception escapes the callbacks, every pair is
either planned or refused with a logged reason, and no planned trajectory leaves the joint limits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from iprompt_ros.nodes.planner_node import PlannerNode  # noqa: E402

from helpers.optional import require  # noqa: E402

require('hypothesis')
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

finite = st.floats(-1e6, 1e6, allow_nan=False)
special = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, 0.0, -0.0])
coordinate = st.one_of(st.floats(-0.5, 0.5), finite, special)
near_cluster = st.tuples(st.floats(-0.08, 0.08), st.floats(0.18, 0.32), st.floats(0.2, 0.39))
quaternion = st.one_of(
    st.just((0.0, 0.0, 0.0, 1.0)),                                     # vertical stem
    st.just((0.0, 0.0, 0.0, 0.0)),                                     # zero
    st.just((1.0, 0.0, 0.0, 0.0)),                                     # stem pointing down
    st.just((0.7071068, 0.0, 0.0, 0.7071068)),                         # stem parallel to the table
    st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.just(0.0), st.just(1.0)),   # not unit
    st.tuples(coordinate, coordinate, coordinate, coordinate),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))


@st.composite
def poses(draw) -> Pose:
    pose = Pose()
    x, y, z = draw(st.one_of(near_cluster, st.tuples(coordinate, coordinate, coordinate)))
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    q = draw(quaternion)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return pose


@st.composite
def pose_arrays(draw, frame: str) -> PoseArray:
    message = PoseArray()
    message.header.frame_id = draw(st.sampled_from([frame] * 6 + ['camera', '']))
    base = draw(st.lists(poses(), min_size=0, max_size=6))
    if draw(st.integers(0, 20)) == 0:
        # duplicated, oversized, stacked
        base = base * draw(st.integers(2, 400))
    message.poses = base
    return message


@pytest.fixture(scope='module')
def planner():
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=231)   # the node is driven directly: nothing crosses DDS
    node = PlannerNode(context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


def within_limits(node: PlannerNode) -> bool:
    plan = node.last_plan
    low, high = np.array(node._params.arm.position_min), np.array(node._params.arm.position_max)
    q = plan.joint_positions
    speed_ok = np.all(
        np.abs(plan.joint_velocities) <= np.array(node._params.arm.velocity_max) * (1 + 1e-9)
    )
    return bool(np.all(q >= low - 1e-12) and np.all(q <= high + 1e-12) and speed_ok)


COUNT = {'pairs': 0, 'planned': 0, 'refused': 0, 'unplannable': 0}


@settings(max_examples=10_000, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_any_detection_pair(planner, data):
    ripe = data.draw(pose_arrays(planner._params.frame_id))
    unripe = data.draw(pose_arrays(planner._params.frame_id))
    ripe.header.stamp = unripe.header.stamp = planner.get_clock().now().to_msg()
    before = (planner.planned, planner.rejected, planner.unplannable)
    planner._on_ripe(serialize_message(ripe))        # what the raw subscriptions hand over
    planner._on_unripe(serialize_message(unripe))
    after = (planner.planned, planner.rejected, planner.unplannable)
    changed = [b - a for a, b in zip(before, after)]
    has_ripe = bool(ripe.poses)
    # every pair ends one way: planned, refused with a reason, or valid but with no plan (reason
    # logged); a valid pair without any ripe fruit has nothing to plan
    assert sum(changed) == 1 or (sum(changed) == 0 and not has_ripe and planner._scene is not None)
    if changed[1] or changed[2]:
        assert planner.last_reason and ':' in planner.last_reason
    if changed[0]:
        assert within_limits(planner)
    COUNT['pairs'] += 1
    for key, change in zip(('planned', 'refused', 'unplannable'), changed):
        COUNT[key] += change


def test_count_of_pairs_tried():
    # the figures of the issue: pairs tried, planned, refused with a logged reason, valid but
    # unplannable; an exception escaping a callback would have failed test_any_detection_pair
    print(
        f"detection fuzz: {COUNT['pairs']} pairs, {COUNT['planned']} planned, {COUNT['refused']} "
        "refused with a "
        f"reason, {COUNT['unplannable']} valid but unplannable (reason logged), escapes 0"
    )
    assert COUNT['pairs'] >= 10_000
    assert COUNT['planned'] > 0 and COUNT['refused'] > 0, COUNT
