"""control_msgs/action/FollowJointTrajectory is the Jazzy (5.x) type, wire-identical to upstream.

On a real Jazzy install control_msgs comes from apt; here it comes from
interfaces/control_msgs built by scripts/build_interfaces.sh. Either way the
fields, constants and RIHS01 type hash must be the upstream Jazzy ones, or
MoveIt 2 / ros2_control peers will not match our action endpoints.
"""

import ctypes
import json
import os
import pathlib
import random
import sys

import pytest

try:
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointComponentTolerance, JointTolerance
except ImportError as exc:  # pragma: no cover - only without control_msgs
    raise ImportError(
        'control_msgs is not importable; on a machine without apt ROS run '
        'scripts/build_interfaces.sh <venv>') from exc

# The RIHS01 hash of control_msgs/action/FollowJointTrajectory from the
# upstream Jazzy sources (control_msgs 5.x). master (6.x) is a different type.
EXPECTED_FJT_HASH = 'RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6'
FJT = 'control_msgs/action/FollowJointTrajectory'


def _share_dir():
    """share/control_msgs of the install that provides the imported module."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(pathlib.Path(get_package_share_directory('control_msgs')))
    except Exception:  # AMENT_PREFIX_PATH unset (pip wheels) or package not indexed
        pass
    candidates.append(pathlib.Path(sys.prefix) / 'share' / 'control_msgs')
    for cand in candidates:
        if (cand / 'action' / 'FollowJointTrajectory.json').is_file():
            return cand
    pytest.fail(f'FollowJointTrajectory.json not found in {candidates}')


def _json_hashes():
    """Type name -> RIHS01 string, from the generated type description."""
    path = _share_dir() / 'action' / 'FollowJointTrajectory.json'
    data = json.loads(path.read_text())
    return {h['type_name']: h['hash_string'] for h in data['type_hashes']}


class _RosidlTypeHash(ctypes.Structure):
    # rosidl_runtime_c/type_hash.h: struct { uint8_t version; uint8_t value[32]; }
    _fields_ = [('version', ctypes.c_uint8), ('value', ctypes.c_uint8 * 32)]


def _c_type_hash(symbol):
    """RIHS01 string returned by the generated C type support at run time."""
    # Found through LD_LIBRARY_PATH: the venv's lib/ (set by the wheels'
    # bootstrapper) or /opt/ros/jazzy/lib (set by setup.bash).
    lib = ctypes.CDLL('libcontrol_msgs__rosidl_generator_c.so')
    func = getattr(lib, symbol)
    func.restype = ctypes.POINTER(_RosidlTypeHash)
    func.argtypes = [ctypes.c_void_p]
    h = func(None).contents
    assert h.version == 1
    return 'RIHS01_' + bytes(h.value).hex()


def test_goal_fields():
    goal = FollowJointTrajectory.Goal()
    assert list(goal.get_fields_and_field_types().items()) == [
        ('trajectory', 'trajectory_msgs/JointTrajectory'),
        ('multi_dof_trajectory', 'trajectory_msgs/MultiDOFJointTrajectory'),
        ('path_tolerance', 'sequence<control_msgs/JointTolerance>'),
        ('component_path_tolerance', 'sequence<control_msgs/JointComponentTolerance>'),
        ('goal_tolerance', 'sequence<control_msgs/JointTolerance>'),
        ('component_goal_tolerance', 'sequence<control_msgs/JointComponentTolerance>'),
        ('goal_time_tolerance', 'builtin_interfaces/Duration'),
    ]


def test_result_fields_and_error_codes():
    result = FollowJointTrajectory.Result()
    assert result.get_fields_and_field_types() == {
        'error_code': 'int32', 'error_string': 'string'}
    R = FollowJointTrajectory.Result
    assert (R.SUCCESSFUL, R.INVALID_GOAL, R.INVALID_JOINTS, R.OLD_HEADER_TIMESTAMP,
            R.PATH_TOLERANCE_VIOLATED, R.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)


def test_feedback_fields():
    fb = FollowJointTrajectory.Feedback()
    assert list(fb.get_fields_and_field_types().items()) == [
        ('header', 'std_msgs/Header'),
        ('joint_names', 'sequence<string>'),
        ('desired', 'trajectory_msgs/JointTrajectoryPoint'),
        ('actual', 'trajectory_msgs/JointTrajectoryPoint'),
        ('error', 'trajectory_msgs/JointTrajectoryPoint'),
        ('multi_dof_joint_names', 'sequence<string>'),
        ('multi_dof_desired', 'trajectory_msgs/MultiDOFJointTrajectoryPoint'),
        ('multi_dof_actual', 'trajectory_msgs/MultiDOFJointTrajectoryPoint'),
        ('multi_dof_error', 'trajectory_msgs/MultiDOFJointTrajectoryPoint'),
    ]


def test_tolerance_messages():
    # Jazzy's JointTolerance has no effort field (added on master).
    assert JointTolerance.get_fields_and_field_types() == {
        'name': 'string', 'position': 'double', 'velocity': 'double', 'acceleration': 'double'}
    assert JointComponentTolerance.get_fields_and_field_types() == {
        'joint_name': 'string', 'component': 'uint16',
        'position': 'double', 'velocity': 'double', 'acceleration': 'double'}
    C = JointComponentTolerance
    assert (C.X_AXIS, C.Y_AXIS, C.Z_AXIS, C.TRANSLATION, C.ROTATION) == (1, 2, 3, 4, 5)


def test_type_hash_in_type_description_json():
    assert _json_hashes()[FJT] == EXPECTED_FJT_HASH


def test_type_hash_in_c_type_support():
    assert _c_type_hash('control_msgs__action__FollowJointTrajectory__get_type_hash') \
        == EXPECTED_FJT_HASH


@pytest.fixture
def ros_context():
    import rclpy
    from rclpy.context import Context

    # A random domain and localhost-only discovery keep parallel runs and
    # other machines' ROS traffic out of this test. rcl reads both at init.
    os.environ['ROS_DOMAIN_ID'] = str(random.randint(1, 200))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


def test_action_server_and_client_exchange_goal(ros_context):
    import rclpy
    from action_msgs.msg import GoalStatus
    from builtin_interfaces.msg import Duration
    from rclpy.action import ActionClient, ActionServer
    from rclpy.executors import SingleThreadedExecutor
    from trajectory_msgs.msg import JointTrajectoryPoint

    from iprompt_ros.graph import spin_until

    action_name = '/test_fjt/follow_joint_trajectory'
    received = {}

    def execute(goal_handle):
        goal = goal_handle.request
        received['joint_names'] = list(goal.trajectory.joint_names)
        received['positions'] = [list(p.positions) for p in goal.trajectory.points]
        received['path_tolerance'] = [(t.name, t.position) for t in goal.path_tolerance]
        received['component'] = [(t.joint_name, t.component)
                                 for t in goal.component_goal_tolerance]
        received['goal_time_tolerance'] = goal.goal_time_tolerance.nanosec
        fb = FollowJointTrajectory.Feedback()
        fb.joint_names = list(goal.trajectory.joint_names)
        fb.desired = goal.trajectory.points[-1]
        goal_handle.publish_feedback(fb)
        goal_handle.succeed()
        result = FollowJointTrajectory.Result()
        result.error_code = FollowJointTrajectory.Result.SUCCESSFUL
        result.error_string = f'{len(goal.trajectory.points)} points'
        return result

    node = rclpy.create_node('test_fjt_node', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    server = ActionServer(node, FollowJointTrajectory, action_name, execute)
    client = ActionClient(node, FollowJointTrajectory, action_name)
    try:
        assert client.wait_for_server(timeout_sec=10.0)

        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = ['z', 'theta1', 'theta2']
        goal.trajectory.points = [
            JointTrajectoryPoint(positions=[0.0, 0.1, 0.2],
                                 time_from_start=Duration(sec=0, nanosec=500_000_000)),
            JointTrajectoryPoint(positions=[0.3, 0.4, 0.5], time_from_start=Duration(sec=1)),
        ]
        goal.path_tolerance = [JointTolerance(name='theta1', position=0.05)]
        goal.component_goal_tolerance = [
            JointComponentTolerance(joint_name='stem', component=JointComponentTolerance.ROTATION)]
        goal.goal_time_tolerance = Duration(sec=0, nanosec=250_000_000)

        feedback = []
        send_future = client.send_goal_async(goal, feedback_callback=feedback.append)
        executor.spin_until_future_complete(send_future, timeout_sec=10.0)
        goal_handle = send_future.result()
        assert goal_handle is not None and goal_handle.accepted

        result_future = goal_handle.get_result_async()
        executor.spin_until_future_complete(result_future, timeout_sec=10.0)
        response = result_future.result()
        assert response is not None
        assert response.status == GoalStatus.STATUS_SUCCEEDED
        assert response.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
        assert response.result.error_string == '2 points'

        assert received == {
            'joint_names': ['z', 'theta1', 'theta2'],
            'positions': [[0.0, 0.1, 0.2], [0.3, 0.4, 0.5]],
            'path_tolerance': [('theta1', 0.05)],
            'component': [('stem', JointComponentTolerance.ROTATION)],
            'goal_time_tolerance': 250_000_000,
        }
        # Feedback travels on a topic; give it a moment if it trails the result.
        spin_until(executor, lambda: feedback, 5.0, period=0.1)
        assert feedback and list(feedback[0].feedback.joint_names) == ['z', 'theta1', 'theta2']
        assert list(feedback[0].feedback.desired.positions) == [0.3, 0.4, 0.5]

        # The hash the rmw announces for the feedback topic is the one in the
        # generated type description, i.e. it is derived from the same sources.
        infos = node.get_publishers_info_by_topic(action_name + '/_action/feedback')
        assert infos
        assert str(infos[0].topic_type_hash) == \
            _json_hashes()[FJT + '_FeedbackMessage']
    finally:
        client.destroy()
        server.destroy()
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
