"""harvester_sim_node over ROS.

The node runs in a subprocess (real_time_factor 0), the clients in this process. Each test starts
its own node on its own ROS domain (conftest's ``spawn`` and ``ros_context``).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus  # noqa: E402
from builtin_interfaces.msg import Duration, Time  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from iprompt_msgs.msg import FruitDistances, PickReport  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from iprompt_ros.config.params import PlannerParams  # noqa: E402
from iprompt_ros.graph import spin_for, spin_until  # noqa: E402
from iprompt_ros.ros.conversions import duration  # noqa: E402

ARM = PlannerParams.default().arm
NAMES = list(ARM.joint_names)
R = FollowJointTrajectory.Result
ACTION = '/scara_arm_controller/follow_joint_trajectory'
TOPIC = '/scara_arm_controller/joint_trajectory'
NODE = [
    sys.executable,
    '-m',
    'iprompt_ros.nodes.harvester_sim_node',
    '--ros-args',
    '-p',
    'scene:=c_iv',
    '-p',
    'real_time_factor:=0.0',
]


def trajectory(rows, times, names=None, velocities=None) -> JointTrajectory:
    message = JointTrajectory(joint_names=list(NAMES if names is None else names))
    for i, (row, t) in enumerate(zip(rows, times)):
        point = JointTrajectoryPoint(
            positions=[float(v) for v in row], time_from_start=duration(t)
        )
        if velocities is not None:
            point.velocities = [float(v) for v in velocities[i]]
        message.points.append(point)
    return message


class Client:
    """This test's side of the graph: an action client, subscriptions, services.

    The subscriptions keep what arrived.
    """

    def __init__(self, context) -> None:
        self.node = rclpy.create_node('sim_test_client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        fast = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.clock: list[float] = []
        self.joints: JointState | None = None
        self.ripe: PoseArray | None = None
        self.unripe: PoseArray | None = None
        self.reports: list[PickReport] = []
        self.states: list[JointState] = []
        self.tf: list[TFMessage] = []
        self.tf_static: list[TFMessage] = []
        self.description: list[String] = []
        self.feedback: list = []
        node = self.node
        node.create_subscription(
            Clock,
            '/clock',
            lambda m: self.clock.append(m.clock.sec + m.clock.nanosec * 1e-9),
            fast,
        )
        node.create_subscription(JointState, 'joint_states', self._on_joints, fast)
        node.create_subscription(
            PoseArray, 'fruits/ripe', lambda m: setattr(self, 'ripe', m), fast
        )
        node.create_subscription(
            PoseArray, 'fruits/unripe', lambda m: setattr(self, 'unripe', m), fast
        )
        node.create_subscription(
            PickReport, '/harvester_sim_node/pick_report', self.reports.append, latched
        )
        node.create_subscription(String, '/robot_description', self.description.append, latched)
        node.create_subscription(TFMessage, '/tf_static', self.tf_static.append, latched)
        node.create_subscription(TFMessage, '/tf', self.tf.append, 100)
        self.action = ActionClient(node, FollowJointTrajectory, ACTION)
        self.topic = node.create_publisher(JointTrajectory, TOPIC, 10)
        self.reset_client = node.create_client(Trigger, '/harvester_sim_node/reset')
        self.parameters = node.create_client(SetParameters, '/harvester_sim_node/set_parameters')

    def _on_joints(self, message: JointState) -> None:
        self.joints = message
        self.states.append(message)

    def spin_until(self, condition, timeout: float = 10.0) -> bool:
        return spin_until(self.executor, condition, timeout, period=0.02)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds, period=0.02)

    def wait_ready(self) -> None:
        assert self.action.wait_for_server(timeout_sec=20.0), 'no action server'
        assert self.spin_until(
            lambda: self.joints is not None and self.ripe is not None and len(self.clock) > 2, 20.0
        ), 'no joint_states, detections or /clock'

    def position(self) -> np.ndarray:
        self.joints = None
        assert self.spin_until(lambda: self.joints is not None)
        return np.array(self.joints.position)

    def now(self) -> float:
        count = len(self.clock)
        assert self.spin_until(lambda: len(self.clock) > count)
        return self.clock[-1]

    def send(self, goal: FollowJointTrajectory.Goal, feedback: bool = False):
        future = self.action.send_goal_async(
            goal, feedback_callback=self.feedback.append if feedback else None
        )
        assert self.spin_until(future.done), 'goal not answered'
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle, timeout: float = 30.0):
        future = handle.get_result_async()
        assert self.spin_until(future.done, timeout), 'no result'
        return future.result()

    def run(self, goal: FollowJointTrajectory.Goal, **kwargs):
        return self.result(self.send(goal, **kwargs))

    def call(self, client, request, timeout: float = 10.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout)
        return future.result()

    def set_scene(self, name: str):
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=name)
        response = self.call(
            self.parameters,
            SetParameters.Request(parameters=[Parameter(name='scene', value=value)]),
        )
        return response.results[0]

    def close(self) -> None:
        self.action.destroy()
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def sim(spawn, ros_context, tmp_path):
    process = spawn(NODE)
    client = Client(ros_context)
    client.log = tmp_path / 'process0.log'
    try:
        client.wait_ready()
        yield client
    finally:
        client.close()
    assert process.poll() is None, 'the node died'


# -- streams --------------------------------------------------------------------------------------
def test_clock_joint_states_and_detections(sim):
    first = sim.now()
    sim.spin_for(0.5)
    # sim time runs faster than the wall (real_time_factor 0)
    assert sim.now() > first + 0.5
    assert all(b >= a for a, b in zip(sim.clock, sim.clock[1:]))
    joints = sim.joints
    assert list(joints.name) == NAMES
    assert len(joints.position) == len(joints.velocity) == len(joints.effort) == 3
    assert np.all(np.asarray(joints.position) >= np.asarray(ARM.position_min) - 1e-6)
    assert sim.ripe.header.frame_id == sim.unripe.header.frame_id == 'arm_base'
    assert len(sim.ripe.poses) == 1 and len(sim.unripe.poses) == 1      # C_IV: the target and n1
    target = sim.ripe.poses[0].position
    assert (target.x, target.y, target.z) == pytest.approx((0.0, 0.25, 0.3), abs=2e-3)
    # The stamps are simulation time: on the clock that started at 0 with the node, not the wall's
    # (1.8e9 s). Not "within 5 s of now()": now() waits for a newer /clock, and at
    # real_time_factor 0 the simulation runs 5 s in a fraction of a wall second; a clean-clone run
    # beside a sweep saw the stamp 6.8 s behind.
    stamp = sim.ripe.header.stamp.sec + sim.ripe.header.stamp.nanosec * 1e-9
    assert 0.0 < stamp <= sim.now() < 1e6


# -- refusals -------------------------------------------------------------------------------------
def refusal_cases(here: np.ndarray, now: float):
    q = here.copy()
    q[0] = min(q[0] + 0.01, ARM.position_max[0])
    high = here.copy()
    high[0] = ARM.position_max[0] + 0.05
    fast = here.copy()
    fast[0] = max(here[0] - 0.1, 0.0) if here[0] > 0.05 else here[0] + 0.1
    nan = q.copy()
    nan[1] = math.nan
    goals = {
        'empty points': (
            FollowJointTrajectory.Goal(trajectory=JointTrajectory(joint_names=NAMES)),
            R.INVALID_GOAL,
            'no points',
        ),
        'unknown joint': (
            FollowJointTrajectory.Goal(trajectory=trajectory([q], [1.0], NAMES[:2] + ['wrist'])),
            R.INVALID_JOINTS,
            'wrist',
        ),
        'missing joint': (
            FollowJointTrajectory.Goal(trajectory=trajectory([q[:2]], [1.0], NAMES[:2])),
            R.INVALID_JOINTS,
            'missing',
        ),
        'joint twice': (
            FollowJointTrajectory.Goal(
                trajectory=trajectory([q], [1.0], [NAMES[0]] * 2 + NAMES[1:2])
            ),
            R.INVALID_JOINTS,
            'twice',
        ),
        'times': (
            FollowJointTrajectory.Goal(trajectory=trajectory([q, q], [1.0, 1.0])),
            R.INVALID_GOAL,
            'increase strictly',
        ),
        'nan': (
            FollowJointTrajectory.Goal(trajectory=trajectory([nan], [1.0])),
            R.INVALID_GOAL,
            'non-finite',
        ),
        'limits': (
            FollowJointTrajectory.Goal(trajectory=trajectory([high], [5.0])),
            R.INVALID_GOAL,
            'upper limit',
        ),
        'velocity': (
            FollowJointTrajectory.Goal(
                trajectory=trajectory([q], [1.0], velocities=[[0.0, 5.0, 0.0]])
            ),
            R.INVALID_GOAL,
            'exceeds its limit',
        ),
        'implied speed': (
            FollowJointTrajectory.Goal(trajectory=trajectory([fast], [0.1])),
            R.INVALID_GOAL,
            'average',
        ),
        'tolerance joint': (
            FollowJointTrajectory.Goal(
                trajectory=trajectory([q], [1.0]),
                path_tolerance=[JointTolerance(name='wrist', position=0.1)],
            ),
            R.INVALID_JOINTS,
            'wrist',
        ),
    }
    old = trajectory([q], [1.0])
    old.header.stamp = Time(sec=int(now) - 2, nanosec=0)  # 1 s long, ended a second ago
    goals['old stamp'] = (
        FollowJointTrajectory.Goal(trajectory=old),
        R.OLD_HEADER_TIMESTAMP,
        'in the past',
    )
    return goals


def test_every_refusal_over_the_action(sim):
    here = sim.position()
    assert sim.spin_until(lambda: sim.now() > 4.0)
    for name, (goal, code, word) in refusal_cases(here, sim.now()).items():
        response = sim.run(goal)
        assert response.status == GoalStatus.STATUS_ABORTED, name
        assert response.result.error_code == code, (name, response.result.error_string)
        assert word in response.result.error_string, (name, response.result.error_string)
    np.testing.assert_allclose(sim.position(), here, atol=1e-4)     # none of them moved the arm
    assert 'refused (INVALID_JOINTS)' in sim.log.read_text()


# -- goals ----------------------------------------------------------------------------------------
def test_goal_succeeds_with_feedback(sim):
    # Feedback is a volatile topic: what the server sends before its publisher has matched this
    # client's subscription is lost (DDS discovery, one way at a time, took longer than the goal
    # under two busy loops: 3 of 10 arrived). Goals that hold the arm where it is, until one's
    # feedback arrives, make sure the match is made before the goal under test.
    for _ in range(20):
        hold = sim.send(FollowJointTrajectory.Goal(trajectory=trajectory([sim.position()], [1.0])),
                        feedback=True)
        sim.result(hold)
        if sim.feedback:
            break
    assert sim.feedback, 'no feedback from 20 goals'
    sim.feedback.clear()
    start = sim.position()
    target = start + [-0.02, 0.05, -0.05]
    response = sim.run(
        FollowJointTrajectory.Goal(
            trajectory=trajectory([target], [1.0]),
            goal_tolerance=[JointTolerance(name=n, position=0.005) for n in NAMES],
        ),
        feedback=True,
    )
    assert response.status == GoalStatus.STATUS_SUCCEEDED
    assert response.result.error_code == R.SUCCESSFUL
    assert 'within the goal tolerance' in response.result.error_string
    assert 'no fruit cut' in response.result.error_string
    np.testing.assert_allclose(sim.position(), target, atol=5e-3)
    sim.spin_until(lambda: len(sim.feedback) > 3, 2.0)
    assert len(sim.feedback) > 3
    last = sim.feedback[-1].feedback
    assert list(last.joint_names) == NAMES
    assert (
        len(last.desired.positions) == len(last.actual.positions) == len(last.error.positions) == 3
    )
    np.testing.assert_allclose(
        np.subtract(last.desired.positions, last.actual.positions),
        last.error.positions,
        atol=1e-12,
    )


def test_path_tolerance_violation(sim):
    start = sim.position()
    target = start + [0.0, 0.4, -0.4]
    goal = FollowJointTrajectory.Goal(
        trajectory=trajectory([target], [0.5]),
        path_tolerance=[JointTolerance(name=NAMES[1], position=1e-5)],
    )
    response = sim.run(goal)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == R.PATH_TOLERANCE_VIOLATED
    assert (
        'path tolerance' in response.result.error_string
        and NAMES[1] in response.result.error_string
    )
    # The arm stopped near the start and holds there.
    held = sim.position()
    assert np.abs(held - start).max() < 0.05
    sim.spin_for(0.3)
    np.testing.assert_allclose(sim.position(), held, atol=1e-3)
    assert sim.spin_until(lambda: sim.reports, 5.0)
    assert sim.reports[-1].outcome == PickReport.OUTCOME_ABORTED and not sim.reports[-1].success


def test_goal_tolerance_violation(sim):
    start = sim.position()
    target = start + [-0.03, 0.1, 0.1]
    goal = FollowJointTrajectory.Goal(
        trajectory=trajectory([target], [0.6]),
        goal_tolerance=[JointTolerance(name=NAMES[0], position=1e-9)],
        goal_time_tolerance=duration(0.001),
    )
    response = sim.run(goal)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == R.GOAL_TOLERANCE_VIOLATED
    assert (
        'goal tolerance' in response.result.error_string
        and NAMES[0] in response.result.error_string
    )


def test_cancel_holds_the_arm(sim):
    start = sim.position()
    target = start + [-0.05, 0.5, -0.5]
    handle = sim.send(
        FollowJointTrajectory.Goal(trajectory=trajectory([target], [20.0])), feedback=True
    )
    assert sim.spin_until(lambda: len(sim.feedback) > 2)
    cancel = handle.cancel_goal_async()
    assert sim.spin_until(cancel.done)
    response = sim.result(handle)
    assert response.status == GoalStatus.STATUS_CANCELED
    assert (
        response.result.error_code == R.SUCCESSFUL and 'canceled' in response.result.error_string
    )
    stopped = sim.position()
    assert np.abs(stopped - target).max() > 0.1         # stopped on the way
    # The first joint_states after the result may come while the hold still brakes the speed the
    # arm had at the cancel (a clean-clone run: 0.16 mrad on, the arm moving at 20 s per half a
    # radian): judged from where it came to rest, and that within a braking distance of it.
    sim.spin_for(0.2)
    held = sim.position()
    assert np.abs(held - stopped).max() < 2e-3
    sim.spin_for(0.5)                                   # several simulated seconds
    np.testing.assert_allclose(sim.position(), held, atol=1e-4)


def test_a_new_goal_preempts(sim):
    start = sim.position()
    first = sim.send(
        FollowJointTrajectory.Goal(trajectory=trajectory([start + [0.0, 0.5, -0.5]], [20.0]))
    )
    sim.spin_for(0.2)
    second_target = start + [-0.02, -0.05, 0.05]
    second = sim.send(FollowJointTrajectory.Goal(trajectory=trajectory([second_target], [1.0])))
    old = sim.result(first)
    assert old.status == GoalStatus.STATUS_ABORTED
    assert old.result.error_code == R.INVALID_GOAL and 'preempted' in old.result.error_string
    new = sim.result(second)
    assert new.status == GoalStatus.STATUS_SUCCEEDED and new.result.error_code == R.SUCCESSFUL
    np.testing.assert_allclose(sim.position(), second_target, atol=5e-3)


def test_a_goal_preempting_a_pick_takes_the_pick_over(sim):
    """A goal preempting a pick takes the pick over, as the in-process Harvester.preempt does.

    The first goal ends aborted (preempted), the pick goes on along the second trajectory; one
    report, of the pick begun with the first goal.
    """
    start = sim.position()
    began = sim.now()
    first = sim.send(FollowJointTrajectory.Goal(trajectory=trajectory([start + [0.0, 0.5, -0.5]],
                                                                      [20.0])))
    sim.spin_for(0.2)
    before_second = sim.now()
    goal = FollowJointTrajectory.Goal(trajectory=trajectory([start + [-0.02, -0.05, 0.05]], [1.0]))
    second = sim.send(goal)
    old = sim.result(first)
    assert old.status == GoalStatus.STATUS_ABORTED and 'preempted' in old.result.error_string
    new = sim.result(second)
    assert new.status == GoalStatus.STATUS_SUCCEEDED
    assert 'no fruit cut' in new.result.error_string, new.result.error_string
    assert sim.spin_until(lambda: sim.reports, 5.0)
    sim.spin_for(0.3)
    assert [r.outcome for r in sim.reports] == [PickReport.OUTCOME_NOT_DETECTED]
    began_at = sim.reports[0].start_time.sec + sim.reports[0].start_time.nanosec * 1e-9
    assert began <= began_at < before_second            # the pick that began with the first goal


# -- topic ----------------------------------------------------------------------------------------
def test_joint_trajectory_topic_and_malformed_messages(sim):
    assert sim.spin_until(lambda: sim.node.count_subscribers(TOPIC) > 0)
    start = sim.position()
    nan = start.copy()
    nan[2] = math.nan
    sim.topic.publish(trajectory([nan], [1.0]))
    sim.topic.publish(trajectory([start], [1.0], names=['a', 'b', 'c']))
    sim.spin_for(0.5)
    np.testing.assert_allclose(sim.position(), start, atol=1e-4)   # refused: the arm did not move
    log = sim.log.read_text()
    assert 'joint_trajectory message refused (INVALID_GOAL)' in log and 'non-finite' in log
    assert 'joint_trajectory message refused (INVALID_JOINTS)' in log
    target = start + [-0.02, 0.05, -0.05]
    order = [2, 0, 1]       # any joint order
    sim.topic.publish(trajectory([target[order]], [0.5], names=[NAMES[k] for k in order]))
    assert sim.spin_until(lambda: np.abs(sim.position() - target).max() < 5e-3, 10.0)
    # And the action still serves.
    response = sim.run(FollowJointTrajectory.Goal(trajectory=trajectory([start], [0.5])))
    assert response.result.error_code == R.SUCCESSFUL


def test_oversized_goals_are_refused_and_a_storm_of_refusals_is_throttled_not_lost(sim):
    # 300,000 points held the simulation for seconds; every refusal was a log line.
    assert sim.spin_until(lambda: sim.node.count_subscribers(TOPIC) > 0)
    start = sim.position()
    many = trajectory([start] * 5001, 0.01 * (1 + np.arange(5001)))
    began = time.monotonic()
    response = sim.run(FollowJointTrajectory.Goal(trajectory=many))
    assert (
        response.result.error_code == R.INVALID_GOAL
        and 'max_trajectory_points' in response.result.error_string
    )
    assert time.monotonic() - began < 5.0
    late = trajectory([start], [1.0])
    late.points[0].time_from_start = Duration(sec=0, nanosec=2_000_000_000)
    response = sim.run(FollowJointTrajectory.Goal(trajectory=late))
    assert (
        response.result.error_code == R.INVALID_GOAL and 'nanosec' in response.result.error_string
    )
    bad = FollowJointTrajectory.Goal(trajectory=trajectory([start], [1.0], names=['a', 'b', 'c']))
    for _ in range(10):
        # 80 within a second or so, 8 at a time (the action's
        sent = [sim.action.send_goal_async(bad) for _ in range(8)]      # request queues keep 10)
        assert sim.spin_until(lambda: all(f.done() for f in sent), 10.0)
        results = [f.result().get_result_async() for f in sent]
        assert sim.spin_until(lambda: all(r.done() for r in results), 10.0)
        assert all(r.result().result.error_code == R.INVALID_JOINTS for r in results)
    sim.spin_for(1.2)
    # a second later: logged, with the count
    sim.topic.publish(trajectory([start], [1.0], names=['a', 'b', 'c']))
    assert sim.spin_until(
        lambda: 'joint_trajectory message refused (INVALID_JOINTS)' in sim.log.read_text(), 5.0
    )
    lines = [
        line for line in sim.log.read_text().splitlines() if 'refused (INVALID_JOINTS)' in line
    ]
    held = sum(
        int(line.split('[')[-1].split()[0]) for line in lines if 'not logged before' in line
    )
    # few lines, every one counted
    assert len(lines) <= 40 and len(lines) + held == 81, (len(lines), held)
    response = sim.run(FollowJointTrajectory.Goal(trajectory=trajectory([start], [0.5])))
    assert response.result.error_code == R.SUCCESSFUL


def test_a_scene_that_cannot_be_loaded_is_refused_and_reset_keeps_the_scene(sim, tmp_path):
    # It was accepted ("successful"), then failed to load and left the world empty.
    short = tmp_path / 'short_stem.yaml'
    short.write_text(
        'table_top_z: 0.4\nfruits:\n  - {id: s, ripe: true, position: [0.0, 0.3, 0.395], '
        'stem_root: [0.0, 0.3, 0.4]}\n'
    )
    refused = sim.set_scene(str(short))
    assert not refused.successful and 'stem length' in refused.reason
    sim.ripe = sim.unripe = None
    assert sim.spin_until(lambda: sim.ripe is not None and sim.unripe is not None)
    assert (len(sim.ripe.poses), len(sim.unripe.poses)) == (1, 1)           # still C_IV
    good = tmp_path / 'good.yaml'
    good.write_text(
        'table_top_z: 0.4\nfruits:\n'
        + ''.join(
            f'  - {{id: f{i}, ripe: true, position: [{0.05 * i}, 0.3, 0.3], stem_root: '
            f'[{0.05 * i}, 0.3, 0.4]}}\n'
            for i in range(3)
        )
    )
    assert sim.set_scene(str(good)).successful
    sim.ripe = None
    assert sim.spin_until(lambda: sim.ripe is not None and len(sim.ripe.poses) == 3)
    good.unlink()                                   # gone: ~/reset says so and keeps the scene
    response = sim.call(sim.reset_client, Trigger.Request())
    assert not response.success and 'kept' in response.message, response.message
    sim.ripe = None
    assert sim.spin_until(lambda: sim.ripe is not None) and len(sim.ripe.poses) == 3


# -- reset and scene parameter --------------------------------------------------------------------
def test_reset_and_scene_parameter(sim):
    home = sim.position()
    sim.run(FollowJointTrajectory.Goal(trajectory=trajectory([home + [-0.05, 0.1, 0.1]], [0.5])))
    assert np.abs(sim.position() - home).max() > 0.04
    before = sim.now()
    response = sim.call(sim.reset_client, Trigger.Request())
    assert response.success and 'c_iv' in response.message
    np.testing.assert_allclose(sim.position(), home, atol=1e-3)
    assert sim.now() >= before                       # the clock never goes back
    refused = sim.set_scene('no_such_scene')
    assert not refused.successful and 'unknown scene' in refused.reason
    accepted = sim.set_scene('c_vi')
    assert accepted.successful
    sim.ripe = sim.unripe = None
    assert sim.spin_until(lambda: sim.ripe is not None and sim.unripe is not None)
    assert len(sim.ripe.poses) + len(sim.unripe.poses) > 2          # C_VI's fruits, not C_IV's two


# -- the pick -------------------------------------------------------------------------------------
def test_c_iv_pick_from_a_planned_trajectory(sim):
    from iprompt_ros.config.resources import config_path
    from iprompt_ros.planning.planner import IProMPPlanner
    from iprompt_ros.planning.scene import Scene
    from iprompt_ros.ros.conversions import joint_trajectory

    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    planner = IProMPPlanner()
    plan = planner.plan(np.asarray(planner.params.arm.home_position), 'target', scene)
    goal = FollowJointTrajectory.Goal(trajectory=joint_trajectory(plan, 'arm_base'))
    response = sim.run(goal)
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.error_string
    assert response.result.error_code == R.SUCCESSFUL
    assert "picked 'target'" in response.result.error_string
    assert sim.spin_until(lambda: sim.reports, 5.0)
    report = sim.reports[-1]
    assert (
        report.success
        and report.outcome == PickReport.OUTCOME_CUT
        and report.target_id == 'target'
    )
    assert (
        report.scene == 'c_iv' and report.punnet_count == 1 and report.target_displacement < 0.05
    )
    assert report.clean == (
        not report.others_inside and report.target_displacement <= report.knock_tolerance
    )
    assert 0 < report.detect_after < report.cut_after <= report.execution_time and math.isnan(
        report.cycle_time
    )
    assert report.contact_radius == pytest.approx(0.045)
    fruits = {f.fruit_id: f for f in report.fruits}
    assert [f.fruit_id for f in report.fruits] == ['target', 'n1']           # the scene's order
    assert fruits['target'].role == FruitDistances.ROLE_TARGET and fruits['target'].ripe
    assert fruits['n1'].role == FruitDistances.ROLE_NEIGHBOUR and not fruits['n1'].ripe
    for row in fruits.values():
        if row.reached:
            assert 0 <= row.d_min <= row.d_max and row.samples > 0
            assert row.contact == (0 < row.d_min <= report.contact_radius)
        else:
            assert math.isnan(row.d_min) and not row.contact
    # The cut fruit is gone from the detections.
    # (a pair published just before the cut may still be on its way: wait for one without the
    # target)
    sim.ripe = None
    assert sim.spin_until(lambda: sim.ripe is not None and len(sim.ripe.poses) == 0, 5.0)
    assert len(sim.unripe.poses) == 1


def test_real_time_factor_keeps_pace(spawn, ros_context):
    # Integers, as ROS types them (the launch argument's help says 0): a double parameter takes
    # them, at start (it stopped with "INTEGER ... expecting type DOUBLE") and at run time.
    process = spawn(NODE[:-1] + ['real_time_factor:=0', '-p', 'default_goal_tolerance:=[0, 0, 0]'])
    client = Client(ros_context)

    def rate() -> float:
        first, wall = client.now(), time.monotonic()
        client.spin_for(1.0)
        return (client.now() - first) / (time.monotonic() - wall)

    try:
        client.wait_ready()
        assert process.poll() is None
        (value,) = client.call(
            client.node.create_client(GetParameters, '/harvester_sim_node/get_parameters'),
            GetParameters.Request(names=['real_time_factor']),
        ).values
        # as fast as it can
        assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 0.0)
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=2)
        result = client.call(client.parameters, SetParameters.Request(
            parameters=[Parameter(name='real_time_factor', value=value)])).results[0]
        assert result.successful, result.reason
        client.spin_for(0.2)
        assert 1.6 < rate() < 2.4
        start = client.position()
        response = client.run(
            FollowJointTrajectory.Goal(trajectory=trajectory([start + [-0.02, 0.05, 0.0]], [0.5]))
        )
        assert response.result.error_code == R.SUCCESSFUL
    finally:
        client.close()


# -- the robot model ------------------------------------------------------------------------------
def transform_matrix(transform) -> np.ndarray:
    """4 x 4 homogeneous matrix of a geometry_msgs Transform."""
    x, y, z, w = (
        transform.rotation.x,
        transform.rotation.y,
        transform.rotation.z,
        transform.rotation.w,
    )
    matrix = np.eye(4)
    matrix[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    matrix[:3, 3] = [transform.translation.x, transform.translation.y, transform.translation.z]
    return matrix


def test_robot_description_and_transforms_follow_the_arm(sim):
    """/robot_description is the simulated URDF.

    /tf_static and /tf, composed as tf2 would, put the gripper frame where the planner's kinematics
    puts it for the joint_states of the same stamp.
    """
    from iprompt_ros.planning.kinematics import ScaraKinematics
    from iprompt_ros.sim.params import SimParams
    from iprompt_ros.sim.urdf import robot_urdf

    planner = PlannerParams.default()
    assert sim.spin_until(
        lambda: sim.description and sim.tf_static, 10.0
    ), 'no robot model (latched topics)'
    assert sim.description[-1].data == robot_urdf(
        planner.arm, planner.gripper, SimParams.default()
    )
    static = {t.child_frame_id: t for t in sim.tf_static[-1].transforms}
    assert {t.header.frame_id for t in static.values()} == {'base_footprint', 'scara_link2'}
    assert set(static) == {'base_link', 'punnet', 'arm_base', 'gripper_frame'}
    start = sim.position()
    handle = sim.send(
        FollowJointTrajectory.Goal(trajectory=trajectory([start + [-0.02, 0.3, -0.4]], [0.6]))
    )
    sim.tf.clear()
    sim.states.clear()
    assert sim.result(handle).result.error_code == R.SUCCESSFUL
    sim.spin_for(0.2)
    states = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in sim.states}
    kinematics = ScaraKinematics(ARM)
    compared, moved = 0, []
    for message in sim.tf:
        frames = {t.child_frame_id: t for t in message.transforms}
        assert set(frames) == {'scara_carriage', 'scara_link1', 'scara_link2'}
        stamp = frames['scara_link1'].header.stamp
        state = states.get((stamp.sec, stamp.nanosec))
        if state is None:
            continue
        chain = np.eye(4)
        for child in ('scara_carriage', 'scara_link1', 'scara_link2'):
            chain = chain @ transform_matrix(frames[child].transform)
        gripper = (chain @ transform_matrix(static['gripper_frame'].transform))[:3, 3]
        q = np.array([state.position[state.name.index(n)] for n in NAMES])
        np.testing.assert_allclose(gripper, kinematics.forward(q)[0], atol=1e-9)
        moved.append(q)
        compared += 1
    assert compared > 10
    # every joint moved in the messages compared
    assert np.ptp(np.array(moved), axis=0).min() > 0.01
