"""planner_node across processes over DDS.

Detections go in, a JointTrajectory with the expected pushes comes out; bad detections are rejected
with a logged reason while the node keeps serving; parameters are validated.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray  # noqa: E402
from helpers.planner import CAMERA, Client, fig7b_detections, in_camera  # noqa: E402
from iprompt_msgs.msg import Neighbour, PlanReport, ViaPoint  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.action import ActionServer  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from iprompt_ros.config.params import PlannerParams  # noqa: E402
from iprompt_ros.planning.kinematics import ScaraKinematics  # noqa: E402

PARAMS = PlannerParams.default()


def pushes(report: PlanReport) -> list[tuple[str, str]]:
    return [(p.fruit_id, p.direction_name) for p in report.pushes]


def way(report: PlanReport) -> tuple[list[tuple[str, str]], dict[str, str], list[str]]:
    """How a plan clears Fig. 7b's occluders.

    It gives the pushes, SIP's decisions about the fruits in the way and the via-points' kinds.
    """
    return (pushes(report), {n.fruit_id: n.action for n in report.neighbours if n.selected},
            [v.kind for v in report.via_points])


#: Fig. 7b under the default (geometric) strategy: the opening rises beside n1 and n2 (unripe_0,
#: unripe_1) and through the gap above them, nothing pushed.
FIG7B_WAY = (
    [],
    {'unripe_0': Neighbour.ACTION_PASSED, 'unripe_1': Neighbour.ACTION_PASSED},
    [
        ViaPoint.KIND_START,
        ViaPoint.KIND_APPROACH,
        ViaPoint.KIND_PASS_LOW,
        ViaPoint.KIND_PASS_HIGH,
        ViaPoint.KIND_BELOW_TARGET,
        ViaPoint.KIND_TARGET,
    ],
)


@pytest.fixture
def planner(spawn, ros_context, tmp_path, request):
    # indirect parametrisation: extra planner_node parameters, e.g. the paper's pushes
    extra = getattr(request, 'param', [])
    arguments = ['--ros-args', *extra] if extra else []
    process = spawn([sys.executable, '-m', 'iprompt_ros.nodes.planner_node', *arguments])
    client = Client(ros_context)
    client.wait_for_planner()
    ripe, unripe, _ = fig7b_detections()
    # both ways matched
    assert client.plan_for(ripe, unripe) is not None, 'the planner never planned'
    yield client, process, tmp_path / 'process0.log'
    client.close()


@pytest.mark.parametrize('planner', [['-p', 'sip.strategy:=paper']], indirect=True, ids=['paper'])
def test_detections_in_trajectory_out_with_the_expected_pushes(planner):
    client, process, _ = planner
    ripe, unripe, scene = fig7b_detections()
    report = client.plan_for(ripe, unripe)
    assert report is not None, 'no plan report'
    assert client.wait(lambda: client.trajectories, 5.0)
    trajectory = client.trajectories[-1]
    assert list(trajectory.joint_names) == list(PARAMS.arm.joint_names)
    assert trajectory.header.frame_id == PARAMS.frame_id and len(trajectory.points) > 50
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in trajectory.points]
    assert all(b > a for a, b in zip(times, times[1:]))
    final = np.array(trajectory.points[-1].positions)
    target = scene.fruit('target').position
    np.testing.assert_allclose(ScaraKinematics(PARAMS.arm).forward(final)[0], target, atol=1e-3)
    # unripe detections come in scene order: n1 is unripe_0, n2 unripe_1 (Fig. 7b pushes n2 then
    # n1)
    assert pushes(report) == [('unripe_1', 'v1'), ('unripe_0', 'v1')]
    assert report.target_id == 'ripe_0' and 0 < report.plan_time < 0.1
    assert (
        report.header.stamp == trajectory.header.stamp
        and report.header.frame_id == PARAMS.frame_id
    )
    assert report.detections_stamp == ripe.header.stamp
    directions = {p.fruit_id: (p.direction.x, p.direction.y, p.direction.z) for p in report.pushes}
    assert directions == {'unripe_1': (1.0, 0.0, 0.0), 'unripe_0': (-1.0, 0.0, 0.0)}
    # Both pushed fruits are bottom neighbours SIP pushed, for a reason it gives.
    neighbours = {n.fruit_id: n for n in report.neighbours}
    for fruit in directions:
        assert (
            neighbours[fruit].role == Neighbour.ROLE_BOTTOM
            and neighbours[fruit].action == Neighbour.ACTION_PUSH
        )
        assert (
            neighbours[fruit].selected
            and neighbours[fruit].reason
            and math.isfinite(neighbours[fruit].theta_0)
        )
    # A push's pushed pose lies on its stem's arc: as far from the root as the fruit was.
    for push in report.pushes:
        root = np.array([push.root.x, push.root.y, push.root.z])
        before = np.array([push.position.x, push.position.y, push.position.z])
        after = np.array(
            [push.pushed_pose.position.x, push.pushed_pose.position.y, push.pushed_pose.position.z]
        )
        assert np.linalg.norm(after - root) == pytest.approx(
            np.linalg.norm(before - root), abs=1e-9
        )
        assert np.linalg.norm(after - before) == pytest.approx(push.displacement, abs=1e-9)
    kinds = [(v.kind, v.fruit_id) for v in report.via_points]
    assert kinds[:2] == [(ViaPoint.KIND_START, ''), (ViaPoint.KIND_APPROACH, '')]
    assert kinds[-1] == (ViaPoint.KIND_TARGET, '')
    assert (ViaPoint.KIND_CONTACT, 'unripe_1') in kinds and (
        ViaPoint.KIND_RELEASE,
        'unripe_0',
    ) in kinds
    np.testing.assert_allclose([report.via_points[-1].position.x, report.via_points[-1].position.y,
                                report.via_points[-1].position.z], target, atol=1e-12)
    assert max(v.error for v in report.via_points) < 0.01
    # what the arm executes, checked against plan_tolerance before the plan was published
    assert all(v.error <= v.executed_error <= 0.002 for v in report.via_points)
    assert (report.callback_errors, report.detections_refused, report.joint_states_refused,
            report.plans_refused, report.parameters_refused) == (0, 0, 0, 0, 0)
    assert process.poll() is None


def bad_pose(**fields) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = 0.0, 0.25, 0.3
    pose.orientation.w = 1.0
    for name, value in fields.items():
        owner, attribute = name.split('_')
        setattr(getattr(pose, {'p': 'position', 'q': 'orientation'}[owner]), attribute, value)
    return pose


def test_bad_detections_are_rejected_and_the_node_keeps_serving(planner):
    client, process, log = planner
    ripe, unripe, _ = fig7b_detections()

    def with_poses(message: PoseArray, poses) -> PoseArray:
        out = PoseArray(header=message.header)
        out.poses = list(poses)
        return out

    cases = {
        'NaN position': (with_poses(ripe, [bad_pose(p_x=math.nan)]), unripe, 'NaN or infinite'),
        'infinite position': (
            ripe,
            with_poses(unripe, [bad_pose(p_z=math.inf)]),
            'NaN or infinite',
        ),
        'empty arrays': (
            with_poses(ripe, []),
            with_poses(unripe, []),
            'both pose arrays are empty',
        ),
        'zero quaternion': (
            with_poses(ripe, [bad_pose(q_w=0.0)]),
            unripe,
            'quaternion has norm 0',
        ),
        'stem pointing down': (
            with_poses(ripe, [bad_pose(q_x=1.0, q_w=0.0)]),
            unripe,
            'does not reach the table',
        ),
        'unknown frame': (
            PoseArray(header=type(ripe.header)(frame_id='camera'), poses=ripe.poses),
            unripe,
            "ripe detections are in frame 'camera', expected 'arm_base': no transform is known",
        ),
        # 8,000 poses (450 kB): more would not come whole over best effort (UDP fragments,
        # unrecovered)
        '8,000 poses': (
            with_poses(ripe, [bad_pose()] * 8_000),
            unripe,
            '8000 poses exceed the limit of 5000',
        ),
    }
    for name, (bad_ripe, bad_unripe, reason) in cases.items():
        logged = log.read_text().count('detections rejected')
        client.send(bad_ripe, bad_unripe)
        assert client.wait(
            lambda: log.read_text().count('detections rejected') > logged, 20.0
        ), f'{name} not rejected'
        assert (
            reason in log.read_text().splitlines()[-1]
        ), f'{name}: the log line does not say "{reason}"'
        assert not client.planned_on(bad_ripe.header.stamp), f'{name} was planned'
        assert process.poll() is None, f'planner died on {name}'
        # ... and it still plans good detections right after
        assert client.plan_for(ripe, unripe) is not None, f'no plan after {name}'
    assert log.read_text().count('detections rejected') >= len(cases)


def set_parameter(client: Client, name: str, value: ParameterValue):
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    return client.call(SetParameters, 'planner_node/set_parameters', request).results[0]


def test_parameters_are_validated_at_run_time(planner):
    client, _, _ = planner
    ripe, unripe, _ = fig7b_detections()

    def double(v):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)

    refused = set_parameter(client, 'promp.switch_time', double(1.5))       # outside (0, T)
    assert not refused.successful and 'switch_time' in refused.reason
    # below its declared range
    refused = set_parameter(client, 'sip.cluster_radius', double(-1.0))
    assert not refused.successful
    accepted = set_parameter(client, 'sip.cluster_radius', double(0.06))
    assert accepted.successful
    assert way(client.plan_for(ripe, unripe)) == FIG7B_WAY
    answer = client.call(SetBool, 'planner_node/set_pushing', SetBool.Request(data=False))
    assert answer.success
    report = client.plan_for(ripe, unripe)
    assert report.pushes == [] and [v.kind for v in report.via_points] == [
        'start',
        'approach',
        'target',
    ]
    assert {n.action for n in report.neighbours if n.role == Neighbour.ROLE_BOTTOM} == {
        Neighbour.ACTION_OFF
    }


def test_an_integer_sets_a_double_parameter_and_a_bad_value_is_one_line(
    spawn, ros_context, ros_env
):
    from rcl_interfaces.srv import GetParameters

    spawn(
        [
            sys.executable,
            '-m',
            'iprompt_ros.nodes.planner_node',
            '--ros-args',
            '-p',
            'table_top_z:=1',
        ]
    )
    client = Client(ros_context)
    try:
        client.wait_for_planner()
        (value,) = client.call(GetParameters, 'planner_node/get_parameters',
                               GetParameters.Request(names=['table_top_z'])).values
        assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 1.0)
        integer = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=0)
        # range, not type
        assert set_parameter(client, 'sip.cluster_radius', integer).successful is False
        assert set_parameter(client, 'table_top_z', integer).successful
    finally:
        client.close()
    for argument, reason in (
        ('table_top_z:=abc', "'abc' of type 'STRING', expecting type 'DOUBLE'"),
        ('table_top_z:=100', 'out of range'),
        ('promp.switch_time:=2', 'must lie in (0, T)'),
    ):
        run = subprocess.run(
            [sys.executable, '-m', 'iprompt_ros.nodes.planner_node', '--ros-args', '-p', argument],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert run.returncode == 2, run.stderr
        assert (
            run.stderr.startswith('planner_node: cannot start: ') and reason in run.stderr
        ), run.stderr
        assert run.stderr.count('\n') == 1 and 'Traceback' not in run.stderr


def test_a_best_effort_detector_gets_plans(spawn, ros_context):
    """A camera driver's sensor-data publisher (best effort).

    A reliable subscription never matched it.
    """
    spawn([sys.executable, '-m', 'iprompt_ros.nodes.planner_node'])
    client = Client(ros_context, detections_qos=qos_profile_sensor_data)
    try:
        client.wait_for_planner()
        assert client.wait(lambda: client.ripe.get_subscription_count() > 0, 10.0)
        ripe, unripe, _ = fig7b_detections()
        report = client.plan_for(ripe, unripe)
        assert report is not None, 'no plan for best-effort detections'
        assert way(report) == FIG7B_WAY
    finally:
        client.close()


def test_detections_in_a_camera_frame_through_the_static_transform(spawn, ros_context, tmp_path):
    process = spawn(
        [
            sys.executable,
            '-m',
            'iprompt_ros.nodes.planner_node',
            '--ros-args',
            '-p',
            'detection_frame:=camera',
            '-p',
            f'detection_translation:={CAMERA.translation.tolist()}',
            '-p',
            f'detection_rotation:={CAMERA.rotation.tolist()}',
        ]
    )
    client = Client(ros_context)
    log = tmp_path / 'process0.log'
    try:
        client.wait_for_planner()
        ripe, unripe, scene = fig7b_detections()
        seen_ripe, seen_unripe = in_camera(ripe), in_camera(unripe)
        # really another frame: the camera looks down
        assert seen_ripe.poses[0].position.z > 0.2
        report = client.plan_for(seen_ripe, seen_unripe)
        assert report is not None, log.read_text()[-2000:]
        assert way(report) == FIG7B_WAY                                       # as in arm_base
        assert client.wait(lambda: client.trajectories, 5.0)
        final = np.array(client.trajectories[-1].points[-1].positions)
        np.testing.assert_allclose(ScaraKinematics(PARAMS.arm).forward(final)[0],
                                   scene.fruit('target').position, atol=1e-3)
        # A frame it has no transform for is refused with the reason; the node keeps planning.
        lidar = PoseArray(header=type(ripe.header)(frame_id='lidar'), poses=ripe.poses)
        client.send(lidar, unripe)
        assert client.wait(lambda: "in frame 'lidar'" in log.read_text(), 10.0)
        line = [x for x in log.read_text().splitlines() if "in frame 'lidar'" in x][-1]
        assert (
            'detections rejected' in line
            and 'no transform is known' in line
            and 'detection_frame:=lidar' in line
        )
        assert not client.planned_on(lidar.header.stamp) and process.poll() is None
        # A transform that is none is refused as a parameter, and the old one stays.
        bad = ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.0, 0.0, 0.0, 2.0]
        )
        refused = set_parameter(client, 'detection_rotation', bad)
        assert not refused.successful and 'norm 2' in refused.reason
        assert client.plan_for(seen_ripe, seen_unripe) is not None
    finally:
        client.close()


class HeldController:
    """A FollowJointTrajectory server that holds each goal until the test lets it succeed."""

    def __init__(self, client: Client) -> None:
        self.held: list = []                    # goal handles accepted, not yet executed
        self.server = ActionServer(
            client.node, FollowJointTrajectory, '/scara_arm_controller/follow_joint_trajectory',
            self._execute, handle_accepted_callback=self.held.append)

    def _execute(self, handle):
        handle.succeed()
        return FollowJointTrajectory.Result(error_code=0, error_string='done')


def test_a_use_sim_time_flip_during_a_pick_leaves_the_next_pick_on_the_detections_clock(
        spawn, ros_context, tmp_path):
    """Red team, round four (R4): use_sim_time off during a pick and on again.

    The pick's end was stamped on the wall clock, 1.8e9 s, and every pick_next after it was
    refused: no simulation-stamped detections ever came after it.
    """
    spawn([sys.executable, '-m', 'iprompt_ros.nodes.planner_node', '--ros-args',
           '-p', 'use_sim_time:=true', '-p', 'plan_on_detections:=false'])
    client = Client(ros_context)
    log = tmp_path / 'process0.log'
    clock = client.node.create_publisher(Clock, '/clock', 10)
    controller = HeldController(client)
    ripe, unripe, _ = fig7b_detections()
    sim = [1000.0]

    def stamp(seconds: float) -> Time:
        return Time(sec=int(seconds), nanosec=int(round((seconds % 1) * 1e9)))

    def frames(count: int, condition=lambda: False) -> bool:
        """Send ``count`` frames 0.1 s of simulated time apart, /clock first, then a pair."""
        for _ in range(count):
            sim[0] += 0.1
            clock.publish(Clock(clock=stamp(sim[0])))
            ripe.header.stamp = unripe.header.stamp = stamp(sim[0])
            client.ripe.publish(ripe)
            client.unripe.publish(unripe)
            if client.wait(condition, 0.1):
                return True
        return condition()

    def pick_next():
        return client.call(Trigger, 'planner_node/pick_next', Trigger.Request())

    try:
        client.wait_for_planner()
        for _ in range(20):
            frames(3)
            answer = pick_next()
            if not answer.message.startswith('no detections yet'):
                break
        assert answer.success, answer.message
        assert frames(30, lambda: controller.held), 'the goal never came'
        # the pick runs; the clock is switched to the wall clock, the pick ends, and back

        def boolean(v):
            return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)

        assert set_parameter(client, 'use_sim_time', boolean(False)).successful
        controller.held.pop().execute()
        assert frames(30, lambda: 'pick of ripe_0: SUCCESSFUL' in log.read_text()), \
            log.read_text()[-2000:]
        assert set_parameter(client, 'use_sim_time', boolean(True)).successful
        frames(3)
        answer = pick_next()
        assert answer.success, answer.message
    finally:
        client.close()
