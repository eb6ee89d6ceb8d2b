"""The robot model and the interface packages it and the reports need, without a ROS graph.

tf2_msgs/msg/TFMessage is wire-identical to upstream Jazzy's (its RIHS01 hash equals the one
rosbags computes from its own copy of the Jazzy definitions), so RViz, Foxglove and tf2 take our
/tf; the iprompt_msgs definitions a bag stores hash to the RIHS01 of the built package; the URDF's
link frames, as harvester_sim_node publishes them, put the gripper where the planner's kinematics
does; bad URDFs are refused with a clear error.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

pytest.importorskip('rclpy')


from iprompt_ros.bag import definitions  # noqa: E402
from iprompt_ros.config.params import PlannerParams  # noqa: E402
from iprompt_ros.planning.kinematics import ScaraKinematics  # noqa: E402
from iprompt_ros.sim.frames import (UrdfError, chain_transform, quaternion_from_rpy,  # noqa: E402
                                    rotate, urdf_joints)
from iprompt_ros.sim.params import SimParams  # noqa: E402
from iprompt_ros.sim.urdf import robot_urdf, robot_urdf_of_arms  # noqa: E402

from helpers.optional import require  # noqa: E402

require('hypothesis')
require('rosbags')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

#: tf2_msgs/msg/TFMessage of ROS 2 Jazzy (ros2/geometry2 0.36.x).
UPSTREAM_TF_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
REPORTS = [
    'iprompt_msgs/msg/PlanReport',
    'iprompt_msgs/msg/PickReport',
    'iprompt_msgs/msg/Neighbour',
    'iprompt_msgs/msg/Push',
    'iprompt_msgs/msg/ViaPoint',
    'iprompt_msgs/msg/FruitDistances',
]


def test_tf_message_is_upstream_jazzys():
    from tf2_msgs.msg import TFMessage

    assert TFMessage.get_fields_and_field_types() == {
        'transforms': 'sequence<geometry_msgs/TransformStamped>'
    }
    jazzy = get_typestore(Stores.ROS2_JAZZY)  # rosbags' copy of the Jazzy definitions
    assert jazzy.hash_rihs01('tf2_msgs/msg/TFMessage') == UPSTREAM_TF_HASH
    assert (
        definitions.type_hash('tf2_msgs/msg/TFMessage') == UPSTREAM_TF_HASH
    )  # the built package's .json
    # The text a bag stores for it hashes to the same, computed by rosbags from that text alone.
    store = get_typestore(Stores.EMPTY)
    store.register(
        get_types_from_msg(
            definitions.definition_text('tf2_msgs/msg/TFMessage'), 'tf2_msgs/msg/TFMessage'
        )
    )
    assert store.hash_rihs01('tf2_msgs/msg/TFMessage') == UPSTREAM_TF_HASH


@pytest.mark.parametrize('type_name', REPORTS)
def test_report_definitions_hash_to_the_built_packages_hash(type_name):
    text = definitions.definition_text(type_name)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    assert store.hash_rihs01(type_name) == definitions.type_hash(type_name)
    assert definitions.type_hash(type_name).startswith('RIHS01_')


def test_report_constants_are_what_the_nodes_write():
    from iprompt_msgs.msg import Neighbour, PickReport, ViaPoint

    assert {
        PickReport.OUTCOME_CUT,
        PickReport.OUTCOME_NOT_DETECTED,
        PickReport.OUTCOME_ESCAPED,
        PickReport.OUTCOME_ABORTED,
    } == {'cut', 'not_detected', 'escaped', 'aborted'}  # PickResult.outcome
    assert {
        Neighbour.ACTION_PUSH,
        Neighbour.ACTION_CLEAR,
        Neighbour.ACTION_DROPPED,
        Neighbour.ACTION_OFF,
    } == {'push', 'clear', 'dropped', 'off'}  # iprompt_ros.planning.sip.Decision.action
    assert {
        ViaPoint.KIND_START,
        ViaPoint.KIND_APPROACH,
        ViaPoint.KIND_CONTACT,
        ViaPoint.KIND_RELEASE,
        ViaPoint.KIND_BELOW_TARGET,
        ViaPoint.KIND_TARGET,
    } == {'start', 'approach', 'contact', 'release', 'below_target', 'target'}  # Plan.via_kinds


def test_plan_report_of_a_real_plan():
    """Every push, via-point and cluster neighbour of a Fig. 7b plan, field by field."""
    from builtin_interfaces.msg import Time
    from iprompt_msgs.msg import Neighbour

    from iprompt_ros.config.resources import config_path
    from iprompt_ros.planning.planner import IProMPPlanner
    from iprompt_ros.planning.scene import Scene
    from iprompt_ros.ros.reports import direction_label, plan_report, point

    planner = IProMPPlanner()
    scene = Scene.from_yaml(config_path('scenes', 'fig7b.yaml'))
    plan = planner.plan(np.asarray(planner.params.arm.home_position), 'target', scene)
    report = plan_report(
        plan, 'arm_base', Time(sec=3, nanosec=5), Time(sec=2, nanosec=7), scene='fig7b'
    )
    assert (report.header.frame_id, report.header.stamp.sec, report.detections_stamp.nanosec) == (
        'arm_base',
        3,
        7,
    )
    assert (
        report.target_id == 'target'
        and report.scene == 'fig7b'
        and report.plan_time == plan.plan_time_s
    )
    np.testing.assert_array_equal(point(report.start), plan.start)
    assert [n.fruit_id for n in report.neighbours] == list(plan.sip.cluster)
    for neighbour in report.neighbours:
        if neighbour.role == Neighbour.ROLE_BOTTOM:
            decision = next(d for d in plan.sip.decisions if d.fruit_id == neighbour.fruit_id)
            assert (neighbour.action, neighbour.reason) == (decision.action, decision.reason)
        else:
            assert neighbour.action == '' and math.isnan(neighbour.theta_0)
    assert [(p.fruit_id, direction_label(p)) for p in report.pushes] == [
        (p.fruit_id, f'{p.direction_name}{"+" if p.direction.sum() > 0 else "-"}')
        for p in plan.pushes
    ]
    for message, push in zip(report.pushes, plan.pushes):
        np.testing.assert_array_equal(point(message.pushed_pose.position), push.pushed_position)
        u = message.pushed_pose.orientation  # +z of the pushed pose points at the stem's root
        z_axis = rotate(np.array([u.x, u.y, u.z, u.w]), np.array([0.0, 0.0, 1.0]))
        towards_root = (push.root - push.pushed_position) / np.linalg.norm(
            push.root - push.pushed_position
        )
        np.testing.assert_allclose(z_axis, towards_root, atol=1e-12)
    kinds = [f'{v.kind}:{v.fruit_id}' if v.fruit_id else v.kind for v in report.via_points]
    assert kinds == list(plan.via_kinds)
    times = [v.time_from_start.sec + v.time_from_start.nanosec * 1e-9 for v in report.via_points]
    np.testing.assert_allclose(times, plan.via_times, atol=1e-9)
    np.testing.assert_array_equal([v.error for v in report.via_points], plan.via_errors)


# ------------------------------------------------------------------------------------------ frames


def test_gripper_frame_of_the_urdf_is_the_planners_kinematics():
    params = PlannerParams.default()
    joints = urdf_joints(robot_urdf(params.arm, params.gripper, SimParams.default()))
    kinematics = ScaraKinematics(params.arm)
    rng = np.random.default_rng(3)
    low, high = np.array(params.arm.position_min), np.array(params.arm.position_max)
    for q in rng.uniform(low, high, size=(50, 3)):
        positions = dict(zip(params.arm.joint_names, q))
        translation, rotation = chain_transform(joints, positions, 'arm_base', 'gripper_frame')
        np.testing.assert_allclose(translation, kinematics.forward(q)[0], atol=1e-12)
        # A SCARA: the gripper's z axis stays vertical, turned by theta1 + theta2 about it.
        np.testing.assert_allclose(
            rotate(rotation, np.array([0.0, 0.0, 1.0])), [0.0, 0.0, 1.0], atol=1e-12
        )
        heading = rotate(rotation, np.array([1.0, 0.0, 0.0]))
        assert math.atan2(heading[1], heading[0]) == pytest.approx(
            math.remainder(q[1] + q[2], 2 * math.pi)
        )


@functools.cache
def two_arm_model():
    from iprompt_ros.config.arms import robot_arms
    from iprompt_ros.config.params import RobotArmsParams

    defaults = RobotArmsParams.default()
    planner = PlannerParams.default()
    arms = robot_arms(dataclasses.replace(defaults.arms, count=2), planner)
    text = robot_urdf_of_arms([(a.name, a.frame_id, a.mount, a.arm) for a in arms],
                              defaults.robot_frame, planner.gripper, SimParams.default())
    return arms, defaults.robot_frame, text


@settings(max_examples=30, deadline=None)
@given(fractions=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_each_arm_of_the_two_arm_urdf_is_its_planners_kinematics_at_its_mount(fractions):
    arms, robot_frame, text = two_arm_model()
    joints = urdf_joints(text)
    positions = {}
    for arm, f in zip(arms, (fractions[:3], fractions[3:])):
        low, high = np.array(arm.arm.position_min), np.array(arm.arm.position_max)
        positions.update(zip(arm.arm.joint_names, low + np.array(f) * (high - low)))
    for arm in arms:
        q = np.array([positions[n] for n in arm.arm.joint_names])
        gripper = f'{arm.name}_gripper_frame'
        # in the arm's own base frame, the frame its planner plans in ...
        inside, _ = chain_transform(joints, positions, arm.frame_id, gripper)
        np.testing.assert_allclose(inside, ScaraKinematics(arm.arm).forward(q)[0], atol=1e-12)
        # ... which stands at the arm's mount in the robot frame, the detections' frame
        there, _ = chain_transform(joints, positions, robot_frame, gripper)
        np.testing.assert_allclose(there, arm.mount + inside, atol=1e-12)


def test_the_two_arm_urdf_moves_exactly_both_arms_joints():
    from builtin_interfaces.msg import Time

    from iprompt_ros.ros.robot_model import RobotModel

    arms, robot_frame, text = two_arm_model()
    model = RobotModel(text)
    names = [n for arm in arms for n in arm.arm.joint_names]
    assert sorted(j.name for j in model.moving) == sorted(names)
    links = [j.child for j in model.joints]
    assert len(links) == len(set(links))                        # a tree: one parent per link
    static = {(t.header.frame_id, t.child_frame_id)
              for t in model.static_transforms(Time()).transforms}
    assert ('base_footprint', robot_frame) in static
    assert {(robot_frame, arm.frame_id) for arm in arms} <= static
    moving = model.transforms(Time(), names, [0.1] * len(names))
    assert {t.child_frame_id for t in moving.transforms} == {
        f'{arm.name}_scara_{link}' for arm in arms for link in ('carriage', 'link1', 'link2')}


def test_rpy_is_urdfs_fixed_axis_convention():
    roll, pitch, yaw = 0.3, -0.4, 1.1
    q = quaternion_from_rpy(roll, pitch, yaw)
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    for v in np.eye(3):
        np.testing.assert_allclose(rotate(q, v), rz @ ry @ rx @ v, atol=1e-12)


def test_robot_model_messages():
    from builtin_interfaces.msg import Time

    from iprompt_ros.ros.robot_model import RobotModel

    params = PlannerParams.default()
    model = RobotModel(robot_urdf(params.arm, params.gripper, SimParams.default()))
    static = model.static_transforms(Time(sec=1))
    assert {(t.header.frame_id, t.child_frame_id) for t in static.transforms} == {
        ('base_footprint', 'base_link'),
        ('base_footprint', 'punnet'),
        ('base_footprint', 'arm_base'),
        ('scara_link2', 'gripper_frame'),
    }
    moving = model.transforms(Time(sec=2, nanosec=9), params.arm.joint_names, [0.1, 0.2, 0.3])
    assert [t.child_frame_id for t in moving.transforms] == [
        'scara_carriage',
        'scara_link1',
        'scara_link2',
    ]
    assert all((t.header.stamp.sec, t.header.stamp.nanosec) == (2, 9) for t in moving.transforms)
    assert moving.transforms[0].transform.translation.z == pytest.approx(
        params.arm.base_offset[2] + 0.1
    )
    with pytest.raises(UrdfError, match='scara_elbow_joint'):
        model.transforms(Time(), params.arm.joint_names[:2], [0.1, 0.2])


@pytest.mark.parametrize(
    'text, message',
    [
        ('<robot', 'not a URDF'),
        ('<model name="x"/>', 'not <robot>'),
        (
            '<robot><joint name="j" type="floating"><parent link="a"/><child '
            'link="b"/></joint></robot>',
            "type 'floating' is not supported",
        ),
        (
            '<robot><joint name="j" type="fixed"><parent link="a"/></joint></robot>',
            'needs a name, a type',
        ),
        (
            '<robot><joint name="j" type="fixed"><parent link="a"/><child link="b"/><origin '
            'xyz="1 2"/></joint>'
            '</robot>',
            'is not three finite numbers',
        ),
        (
            '<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis '
            'xyz="0 0 0"/></joint>'
            '</robot>',
            'its axis is zero',
        ),
    ],
)
def test_bad_urdfs_are_refused_with_the_reason(text, message):
    with pytest.raises(UrdfError, match=message):
        urdf_joints(text)


# ------------------------------------------------------------------------------------------
# viewers


def _recorded_topics() -> set[str]:
    from iprompt_ros.nodes.run_recorder_node import DEFAULT_TOPICS

    return {'/' + t.lstrip('/') for t in DEFAULT_TOPICS}


def test_rviz_config_shows_what_a_run_publishes():
    import yaml

    from iprompt_ros.config.resources import config_path

    config = yaml.safe_load(config_path('harvester.rviz').read_text())['Visualization Manager']
    assert config['Global Options']['Fixed Frame'] == PlannerParams.default().frame_id
    displays = {d['Class']: d for d in config['Displays']}
    model = displays['rviz_default_plugins/RobotModel']
    assert (
        model['Description Source'] == 'Topic'
        and model['Description Topic']['Value'] == '/robot_description'
    )
    assert (
        model['Description Topic']['Durability Policy'] == 'Transient Local'
    )  # latched: a late viewer
    topics = {d['Topic']['Value'] for d in config['Displays'] if 'Topic' in d}
    assert (
        topics == {'/planned_path', '/fruits/ripe', '/fruits/unripe'}
        and topics <= _recorded_topics()
    )
    # A Reliable subscription never connects to a best-effort publisher (a camera's detector, the
    # QoS docs/perception.md recommends); a best-effort one takes both.
    fruits = [d['Topic'] for d in config['Displays'] if d.get('Topic', {}).get('Value', '')
              .startswith('/fruits/')]
    assert [t['Reliability Policy'] for t in fruits] == ['Best Effort', 'Best Effort']
    markers = displays['rviz_default_plugins/MarkerArray']
    assert set(markers['Namespaces']) == {
        'mean_path',
        'tube_2sigma',
        'via_points',
        'pushed_poses',
        'pushed_stems',
    }


def test_foxglove_layout_shows_what_a_run_publishes():
    import json

    from iprompt_ros.config.resources import config_path

    layout = json.loads(config_path('harvester.foxglove.json').read_text())
    panels = layout['configById']
    three_d = panels['3D!harvester']
    assert three_d['followTf'] == PlannerParams.default().frame_id
    urdf = [layer for layer in three_d['layers'].values() if layer['layerId'] == 'foxglove.Urdf']
    assert [(u['sourceType'], u['topic']) for u in urdf] == [('topic', '/robot_description')]
    paths = [p['topicPath'] for p in panels.values() if 'topicPath' in p]
    paths += [p['value'] for panel in panels.values() for p in panel.get('paths', [])]
    topics = {path.split('.')[0] for path in paths} | set(three_d['topics'])
    assert topics <= _recorded_topics() and '/planner_node/plan_report' in topics

    def panel_ids(node):
        return (
            [node]
            if isinstance(node, str)
            else panel_ids(node['first']) + panel_ids(node['second'])
        )

    assert sorted(panel_ids(layout['layout'])) == sorted(panels)  # every panel is placed
