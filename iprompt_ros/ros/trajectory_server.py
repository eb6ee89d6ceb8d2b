"""One simulated arm's controller interface: FollowJointTrajectory goals wired to its executor.

As joint_trajectory_controller's (docs/controller.md): the action server
``<prefix>/<controller>/follow_joint_trajectory`` and the topic ``.../joint_trajectory`` feed one
:class:`~iprompt_ros.sim.execution.TrajectoryExecutor`, which judges, runs, cancels and preempts
the goals without ROS; this class turns its verdicts and endings into goal states, results and
feedback, and publishes the arm's ``joint_states`` and ``pick_report``. Every goal is accepted;
an invalid one is aborted at once with its error code and reason, without disturbing the goal
that runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time
from control_msgs.action import FollowJointTrajectory
from iprompt_msgs.msg import GripperReport, PickReport
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMessage
from trajectory_msgs.msg import JointTrajectoryPoint

from iprompt_ros.config.params import ArmParams
from iprompt_ros.errors import ERROR_NAMES, INVALID_GOAL, GoalError, IPrompError
from iprompt_ros.sim.controller import ControllerState
from iprompt_ros.sim.execution import (CANCELED, SUCCEEDED, Accepted, Execution, GoalLimits,
                                       TrajectoryExecutor)
from iprompt_ros.sim.harvester import Harvester, PickResult

Result = FollowJointTrajectory.Result

#: Seconds a goal's result is kept for late requests after the goal ends. rclpy keeps it 15 min by
#: default: the simulation grew by about 40 kB per goal over a soak. Clients ask for the result
#: when the goal is accepted (rclpy's and the ros2 CLI's do), so a result is delivered long before
#: this.
RESULT_TIMEOUT = 10


class ArmInterface:
    """One simulated arm's ROS interface: its executor, action server, topics and goals.

    Parameters
    ----------
    node : Node
        Where the server, the subscription and the publishers are created.
    name : str
        The arm's name, its namespace ('' for the single arm: the single-arm names).
    harvester : Harvester
        The arm's simulation; ``arm`` its joint names and limits (config/planner.yaml).
    controller : str
        ``controller_name``.
    reliable, latched : QoSProfile
        For the topics and joint_states; for the (transient local) pick reports.
    clock : callable
        The simulation's time (s).
    limits : callable
        The goal limits in force now (the node's parameters); read as each goal is judged.
    on_report : callable
        ``on_report(arm, result)`` after each pick, to publish :attr:`report_pub`'s report.
    log_refusal : callable
        ``log_refusal(line, error=False)``: logs a refused goal or message (throttled).
    on_goal : callable, optional
        ``on_goal(kind, goal_id)`` when a goal is taken (``'accepted'``, judged whatever the
        verdict) and when it ends (``'ended'``): the synchronous clock's turns
        (:class:`~iprompt_ros.ros.turns.Turns`).
    """

    def __init__(self, node: Node, name: str, harvester: Harvester, arm: ArmParams,
                 controller: str, reliable: QoSProfile, latched: QoSProfile, *,
                 clock: Callable[[], float], limits: Callable[[], GoalLimits],
                 on_report: Callable[['ArmInterface', PickResult], None],
                 log_refusal: Callable[..., None],
                 on_goal: Callable[[str, Any], None] | None = None) -> None:
        self.name, self.harvester, self.arm = name, harvester, arm
        self._on_goal_event = on_goal or (lambda kind, goal_id: None)
        self._limits, self._log_refusal = limits, log_refusal
        prefix = f'/{name}' if name else ''
        # accepted goal id -> Future of its result, or its refusal
        self.goals: dict[bytes, object] = {}
        self.trajectories = TrajectoryExecutor(harvester, arm, clock=clock, on_end=self._on_end,
                                               on_report=lambda result: on_report(self, result),
                                               logger=node.get_logger())
        self.state_pub = node.create_publisher(JointState, f'{prefix}/joint_states' if name
                                               else 'joint_states', reliable)
        self.report_pub = node.create_publisher(PickReport, f'{prefix}/pick_report' if name
                                                else '~/pick_report', latched)
        # what a real gripper would tell the planner of each pick (its ~/pick action ends on it)
        self.gripper_pub = node.create_publisher(GripperReport, f'{prefix}/gripper/report',
                                                 reliable)
        self.action_name = f'{prefix}/{controller}/follow_joint_trajectory'
        self.action = ActionServer(node, FollowJointTrajectory, self.action_name,
                                   execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   handle_accepted_callback=self._on_accepted,
                                   cancel_callback=self._on_cancel,
                                   result_timeout=RESULT_TIMEOUT)
        node.create_subscription(JointTrajectoryMessage, f'{prefix}/{controller}/joint_trajectory',
                                 self._on_trajectory, reliable)

    def _judge(self, message: Any, goal: Any = None) -> Accepted:
        """:meth:`TrajectoryExecutor.judge` with the current limits; GoalError if refused."""
        self.trajectories.limits = self._limits()
        return self.trajectories.judge(message, goal)

    def _on_end(self, execution: Execution) -> None:
        """Return an execution ended: an action goal takes its terminal state and result."""
        if execution.owner is None:
            return
        handle, future = execution.owner
        ending = execution.ending
        if handle.is_active:
            if ending.state == SUCCEEDED:
                handle.succeed()
            elif ending.state == CANCELED and handle.is_cancel_requested:
                handle.canceled()
            else:   # ABORTED, or a cancel the goal never took up
                handle.abort()
        if not future.done():
            future.set_result(Result(error_code=ending.code, error_string=ending.text))
        self._on_goal_event('ended', handle.goal_id)

    # -- action -----------------------------------------------------------------------------------
    def _on_goal(self, goal: Any) -> GoalResponse:
        # Every goal is accepted; an invalid one is aborted at once with its error code and reason
        # (docs/controller.md), without disturbing the goal that runs.
        return GoalResponse.ACCEPT

    def _on_accepted(self, goal_handle: Any) -> None:
        key = bytes(goal_handle.goal_id.uuid)
        label = f'{self.name + " " if self.name else ""}goal {key.hex()[:8]}'
        try:
            accepted = self._judge(goal_handle.request.trajectory, goal_handle.request)
            future = Future()
            self.trajectories.begin(accepted, label, owner=(goal_handle, future))
            self.goals[key] = future
        except GoalError as exc:
            self._log_refusal(
                f'{label} refused ({ERROR_NAMES[exc.error_code]}): {exc.error_string}'
            )
            self.goals[key] = Result(error_code=exc.error_code, error_string=exc.error_string)
        except IPrompError as exc:
            # the trajectory passed the checks and the simulation still refused it
            self._log_refusal(f'{label} refused: {exc}', error=True)
            self.goals[key] = Result(error_code=INVALID_GOAL, error_string=str(exc))
        self._on_goal_event('accepted', goal_handle.goal_id)
        if isinstance(self.goals[key], Result):
            self._on_goal_event('ended', goal_handle.goal_id)
        goal_handle.execute()

    async def _execute(self, goal_handle: Any) -> Result:
        outcome = self.goals.pop(bytes(goal_handle.goal_id.uuid), None)
        if isinstance(outcome, Result):
            if goal_handle.is_active:
                goal_handle.abort()
            return outcome
        if outcome is None:
            goal_handle.abort()
            return Result(error_code=INVALID_GOAL, error_string='goal unknown to the controller')
        return await outcome

    def _on_cancel(self, goal_handle: Any) -> CancelResponse:
        execution = self.trajectories.execution
        if execution is not None and execution.owner is not None and \
                bytes(execution.owner[0].goal_id.uuid) == bytes(goal_handle.goal_id.uuid):
            # Hold now; it ends canceled after this callback (publish_feedback).
            self.trajectories.cancel(execution)
        return CancelResponse.ACCEPT

    # -- topic ------------------------------------------------------------------------------------
    def _on_trajectory(self, message: JointTrajectoryMessage) -> None:
        try:
            self.trajectories.begin(self._judge(message), 'topic trajectory', action=False)
        except GoalError as exc:
            self._log_refusal(f'joint_trajectory message refused ({ERROR_NAMES[exc.error_code]}): '
                              f'{exc.error_string}')
        except IPrompError as exc:
            self._log_refusal(f'joint_trajectory message refused: {exc}', error=True)

    # -- publishing -------------------------------------------------------------------------------
    def publish_state(self, now_msg: Time) -> None:
        """joint_states: the arm's position, velocity and effort now."""
        state = self.harvester.controller.state
        self.state_pub.publish(JointState(
            header=Header(stamp=now_msg), name=list(self.arm.joint_names),
            position=state.actual_positions.tolist(),
            velocity=state.actual_velocities.tolist(), effort=state.effort.tolist()))

    def publish_feedback(self, now: float, now_msg: Time, rate: float) -> None:
        """After a batch of steps: the action goal's feedback when due, or its cancel concluded."""
        execution = self.trajectories.execution
        if execution is None or execution.owner is None:
            return
        handle = execution.owner[0]
        if execution.canceled:
            if handle.is_cancel_requested:
                self.trajectories.conclude_cancel()
            return
        if execution.feedback_due(now, rate):
            handle.publish_feedback(self._feedback(self.harvester.controller.state, now_msg))

    def _feedback(self, state: ControllerState, now_msg: Time) -> FollowJointTrajectory.Feedback:
        return FollowJointTrajectory.Feedback(
            header=Header(stamp=now_msg), joint_names=list(self.arm.joint_names),
            desired=JointTrajectoryPoint(positions=state.desired_positions.tolist(),
                                         velocities=state.desired_velocities.tolist(),
                                         accelerations=state.desired_accelerations.tolist()),
            actual=JointTrajectoryPoint(positions=state.actual_positions.tolist(),
                                        velocities=state.actual_velocities.tolist()),
            error=JointTrajectoryPoint(positions=state.error_positions.tolist(),
                                       velocities=state.error_velocities.tolist()))
