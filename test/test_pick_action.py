"""planner_node's ~/pick action over DDS (iprompt_msgs/action/Pick, ros/pick_action.py).

With the simulation: a refused goal with its reason, a canceled one, a preempted one and the
successful one that preempted it, each with its result. With the test's own controller, which
finishes every trajectory, and its own gripper: a pick the gripper reports missed fails although
its trajectory finished, and one without a report fails GRIPPER_SILENT.
"""

from __future__ import annotations

import sys

import pytest

pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from helpers.planner import Client, fig7b_detections  # noqa: E402
from iprompt_msgs.action import Pick  # noqa: E402
from iprompt_msgs.msg import GripperReport  # noqa: E402
from rclpy.action import ActionClient, ActionServer  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from iprompt_ros.graph import node_argv  # noqa: E402

SIM = 'iprompt_ros.nodes.harvester_sim_node'
PLANNER = 'iprompt_ros.nodes.planner_node'
#: refusals that say to ask again (the planner has no detections newer than the last pick yet)
ASK_AGAIN = ('no detections yet', 'no detections stamped after', 'no detections newer')


class Picker:
    """The test's ~/pick client: goals, their feedback and results."""

    def __init__(self, node, spin_until) -> None:
        self.node, self.spin_until = node, spin_until
        self.client = ActionClient(node, Pick, '/planner_node/pick')
        self.feedback: dict[int, list] = {}

    def send(self, timeout: float = 30.0, **goal):
        """Send a goal; return its handle once accepted."""
        assert self.client.wait_for_server(timeout_sec=30.0), 'no ~/pick server'
        key = len(self.feedback)
        self.feedback[key] = []
        future = self.client.send_goal_async(
            Pick.Goal(**goal), feedback_callback=lambda f: self.feedback[key].append(f.feedback))
        assert self.spin_until(future.done, timeout), 'the goal was not answered'
        handle = future.result()
        assert handle.accepted
        handle.key = key
        return handle

    def result(self, handle, timeout: float = 60.0):
        future = handle.get_result_async()
        assert self.spin_until(future.done, timeout), 'no result'
        return future.result()

    def pick(self, timeout: float = 60.0, before=None, **goal):
        """Send a goal again while it is refused for want of fresh detections; its result.

        ``before()`` runs before each try (the test sends its detections).
        """
        for _ in range(100):
            if before is not None:
                before()
            handle = self.send(**goal)
            answer = self.result(handle, timeout)
            if not (answer.result.error_code == Pick.Result.REFUSED
                    and answer.result.message.startswith(ASK_AGAIN)):
                return handle, answer
            self.spin_until(lambda: False, 0.2)
        raise AssertionError(f'refused all along: {answer.result.message}')

    def started(self, timeout: float = 30.0, **goal):
        """Send a goal again until it runs (feedback: executing); its handle."""
        for _ in range(100):
            handle = self.send(**goal)
            running = self.spin_until(lambda: any(
                f.phase == f.PHASE_EXECUTING for f in self.feedback[handle.key]), 2.0)
            if running:
                return handle
            answer = self.result(handle)
            assert answer.result.message.startswith(ASK_AGAIN), answer.result.message
        raise AssertionError('the goal never ran')


def test_refused_canceled_preempted_and_successful_picks_over_the_action(harness):
    # in real time: a cancel or a newer goal lands while the first pick runs (at
    # real_time_factor 0 a pick takes a fraction of a wall second)
    sim = harness.start('harvester_sim_node', node_argv(SIM, scene='c_iv', real_time_factor=1.0))
    planner = harness.start('planner_node', node_argv(
        PLANNER, use_sim_time=True, detections_reliability='reliable',
        plan_on_detections=False))
    picker = Picker(harness.node, harness.spin_until)

    # refused, with the reason: a fruit the detections do not have
    _, refused = picker.pick(target='no_such_fruit')
    assert refused.status == GoalStatus.STATUS_ABORTED, refused
    assert refused.result.error_code == Pick.Result.REFUSED, refused.result
    assert 'no_such_fruit is not a ripe fruit' in refused.result.message, refused.result
    assert 'ripe_0' in refused.result.message and refused.result.attempted == 0

    # canceled while it runs: the arm holds, nothing cut
    handle = picker.started()
    cancel = handle.cancel_goal_async()
    assert harness.spin_until(cancel.done, 10.0)
    canceled = picker.result(handle)
    assert canceled.status == GoalStatus.STATUS_CANCELED, (canceled, planner.tail(20))
    assert canceled.result.error_code == Pick.Result.CANCELED, canceled.result
    assert canceled.result.attempted == 1 and canceled.result.picked == 0

    # preempted by a newer goal, which plans from where the arm is and picks the fruit
    assert harness.call(Trigger, '/harvester_sim_node/reset', Trigger.Request()).success
    first = picker.started()
    second = picker.send(target='ripe_0')
    preempted = picker.result(first)
    assert preempted.status == GoalStatus.STATUS_ABORTED, preempted
    assert preempted.result.error_code == Pick.Result.PREEMPTED, preempted.result
    assert preempted.result.message.startswith('preempted by goal '), preempted.result
    done = picker.result(second)
    assert done.status == GoalStatus.STATUS_SUCCEEDED, (done, planner.tail(30), sim.tail(30))
    assert done.result.error_code == Pick.Result.SUCCESSFUL, done.result
    assert (done.result.target, done.result.gripper_outcome) == ('ripe_0', 'cut'), done.result
    assert (done.result.attempted, done.result.picked) == (1, 1), done.result
    phases = [f.phase for f in picker.feedback[second.key]]
    assert Pick.Feedback.PHASE_EXECUTING in phases, phases
    # the feedback names the plan report it runs: the one the planner published
    assert any(f.plan_stamp.sec or f.plan_stamp.nanosec for f in picker.feedback[second.key])

    # every fruit: none ripe is left, and the reason says so
    _, nothing = picker.pick(all=True)
    assert nothing.result.error_code == Pick.Result.REFUSED, nothing.result
    assert 'no ripe fruit' in nothing.result.message, nothing.result


class FinishingController:
    """A FollowJointTrajectory server that finishes every trajectory at once, SUCCESSFUL."""

    def __init__(self, node) -> None:
        self.goals = 0
        self.server = ActionServer(node, FollowJointTrajectory,
                                   '/scara_arm_controller/follow_joint_trajectory', self._execute)

    def _execute(self, handle):
        self.goals += 1
        handle.succeed()
        return FollowJointTrajectory.Result(error_code=0, error_string='trajectory done')


def test_a_finished_trajectory_the_gripper_reports_missed_is_no_pick(spawn, ros_context):
    spawn([sys.executable, '-m', PLANNER, '--ros-args', '-p', 'plan_on_detections:=false',
           '-p', 'gripper_timeout:=1.0'])
    client = Client(ros_context)
    controller = FinishingController(client.node)
    gripper = client.node.create_publisher(GripperReport, 'gripper/report', 10)
    picker = Picker(client.node, client.wait)
    ripe, unripe, _ = fig7b_detections()
    try:
        client.wait_for_planner()
        client.plan_for(ripe, unripe)       # the planner holds the detections
        handle = picker.send()
        assert client.wait(lambda: controller.goals == 1, 20.0), 'no trajectory came'
        report = GripperReport(outcome=GripperReport.OUTCOME_MISSED,
                               message='no fruit entered the funnel')
        report.header.stamp = client.node.get_clock().now().to_msg()
        gripper.publish(report)
        missed = picker.result(handle)
        assert missed.status == GoalStatus.STATUS_ABORTED, missed
        assert missed.result.error_code == Pick.Result.MISSED, missed.result
        assert 'trajectory done' in missed.result.message, missed.result
        assert 'no fruit entered the funnel' in missed.result.message, missed.result
        assert (missed.result.gripper_outcome, missed.result.picked) == ('missed', 0)

        # on fresh detections, and this time the gripper says nothing
        def detections() -> None:
            client.send(ripe, unripe)
            client.wait(lambda: False, 0.2)

        _, silent = picker.pick(before=detections)
        assert silent.result.error_code == Pick.Result.GRIPPER_SILENT, silent.result
        assert 'gripper_timeout' in silent.result.message, silent.result
    finally:
        client.close()
