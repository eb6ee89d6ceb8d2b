"""planner_node's FollowJointTrajectory client: the goal of the pick that runs.

One goal at a time. A newer goal (a closed-loop re-plan) preempts the one that runs, whose answers
are then ignored: each goal has a token, and only the newest goal's answers count. A pick succeeded
only if its goal SUCCEEDED with error_code SUCCESSFUL (:func:`verdict`). A goal that hears nothing
from its controller for ``timeout()`` wall seconds (no feedback, nor anything the node passes on
with :meth:`TrajectoryClient.heard`: joint_states, /clock) is given up, CONTROLLER_LOST: a killed
server never answers its futures.

Each goal sent ends once, with ``on_done(ok)``: rejected, its result, or lost; ``on_accepted()``
tells when the controller accepted it. A goal sent while another runs (a re-plan) and rejected
preempts nothing: the one that runs stays in charge, its result still counts, and
``on_refused(reason)`` tells the node (a refused re-plan used to end the pick in the planner while
the old goal went on and cut the fruit). On a synchronous simulation's clock the goal's id, its
answer and its result go through the node's :class:`~iprompt_ros.ros.lockstep.Participant`: the
clock waits for the goal, and the node takes its answers at its turns.
"""

from __future__ import annotations

import time
from typing import Callable

from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from iprompt_ros.errors import ERROR_NAMES
from iprompt_ros.ros.callbacks import CallbackGuard
from iprompt_ros.ros.conversions import duration
from iprompt_ros.ros.lockstep import Participant

STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_CANCELED: 'CANCELED',
                GoalStatus.STATUS_ABORTED: 'ABORTED'}

#: Steady seconds between two looks at the controller's silence.
WATCHDOG_PERIOD = 0.1


def verdict(status: int, error_code: int, error_string: str = '') -> tuple[bool, str]:
    """Whether a goal's end is a successful pick, and what to log of it.

    ``status`` is the goal's (action_msgs/GoalStatus), ``error_code`` and ``error_string`` its
    FollowJointTrajectory result's. error_code SUCCESSFUL of a goal that did not SUCCEED (canceled,
    aborted) is no successful pick.
    """
    code = ERROR_NAMES.get(error_code, error_code)
    ok = status == GoalStatus.STATUS_SUCCEEDED and error_code == 0
    if ok or status == GoalStatus.STATUS_SUCCEEDED:
        words = f'{code}'
    else:
        words = f'{STATUS_NAMES.get(status, f"status {status}")} (error_code {code})'
    return ok, f'{words} {error_string}'.rstrip()


class TrajectoryClient:
    """The FollowJointTrajectory client of a node that picks: one goal at a time.

    ``guard`` wraps its callbacks (:class:`~iprompt_ros.ros.callbacks.CallbackGuard`); its
    watchdog runs on a steady timer of ``node``: with use_sim_time a dead simulation also stops
    /clock, and ROS timers with it. ``participant``: the node's turns on a synchronous clock.
    """

    def __init__(self, node: Node, action_name: str, guard: CallbackGuard,
                 timeout: Callable[[], float], on_accepted: Callable[[], None],
                 on_done: Callable[[bool], None], participant: Participant | None = None,
                 on_refused: Callable[[str], None] | None = None) -> None:
        self.action_name = action_name
        self._node, self._guard, self._timeout = node, guard, timeout
        self._participant = participant
        self._on_accepted, self._on_done, self._on_refused = on_accepted, on_done, on_refused
        self._action = ActionClient(node, FollowJointTrajectory, action_name)
        self._sent = 0                      # goals sent so far: the newest one's token
        self._live: str | None = None       # the target of the goal that runs, None when none
        self._handle = None                 # its goal handle, once accepted
        self._current: int | None = None    # the token of the accepted goal whose result counts
        self._heard = time.monotonic()      # the controller's last sign of life (wall)
        self.last_feedback = None           # the running goal's last feedback
        self.last_end = ''                  # how the last goal ended, in words
        self._cancel_on_accept = False      # a cancel came before the controller took the goal
        self.lost = 0                       # goals given up on (CONTROLLER_LOST)
        node.create_timer(WATCHDOG_PERIOD, guard(self._watchdog),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def running(self) -> str | None:
        """Return the target of the goal that runs, None when none does."""
        return self._live

    def server_is_ready(self) -> bool:
        """Whether the action server is there (never a blocking wait)."""
        return self._action.server_is_ready()

    def heard(self) -> None:
        """Take note that the controller's process lives (it sent something)."""
        self._heard = time.monotonic()

    def send(self, trajectory: JointTrajectory, goal_time_tolerance: float,
             target_id: str) -> None:
        """Send ``trajectory`` as the goal of the pick of ``target_id``.

        It preempts the goal that runs, whose answers are then ignored (the token moves on).
        """
        goal = FollowJointTrajectory.Goal(trajectory=trajectory,
                                          goal_time_tolerance=duration(goal_time_tolerance))
        self._sent += 1
        token, self._live = self._sent, target_id
        self.heard()
        on_feedback = self._guard(self._on_feedback)
        on_response = self._guard(self._on_goal_response)
        uuid = self._participant.goal_uuid() if self._participant is not None else None
        done = self._answer('response', uuid, lambda f: on_response(token, f))
        self._action.send_goal_async(goal, feedback_callback=lambda f: on_feedback(token, f),
                                     goal_uuid=uuid).add_done_callback(done)

    def _answer(self, kind: str, uuid, callback: Callable) -> Callable:
        if self._participant is None:
            return callback
        return self._participant.answer(kind, uuid, callback)

    def _on_feedback(self, token: int, feedback) -> None:
        # the newest goal's (it may come before its acceptance), or the one that runs
        if token in (self._sent, self._current):
            self.heard()
            self.last_feedback = feedback.feedback

    def _on_goal_response(self, token: int, future) -> None:
        if token != self._sent or self._live is None:
            return                                 # a goal given up on (controller lost)
        handle = future.result()
        if handle is None or not handle.accepted:
            if self._current is not None:
                reason = 'the controller rejected the re-plan\'s goal'
                self._node.get_logger().warning(
                    f'pick of {self._live}: {reason}; the running goal goes on')
                if self._on_refused is not None:
                    self._on_refused(reason)
                return
            self._node.get_logger().error(f'goal for {self._live} was rejected by the controller')
            self._end(False, 'the goal was rejected')
            return
        self._handle, self._current = handle, token
        self.heard()
        self._on_accepted()
        if self._cancel_on_accept:
            self.cancel()
        on_result = self._guard(self._on_result)
        if self._participant is not None:
            self._participant.expect_result(handle.goal_id)
        handle.get_result_async().add_done_callback(
            self._answer('result', handle.goal_id, lambda f: on_result(token, f)))

    def _on_result(self, token: int, future) -> None:
        if token != self._current or self._live is None:
            return
        response = future.result()
        ok, words = verdict(response.status, response.result.error_code,
                            response.result.error_string)
        text = f'pick of {self._live}: {words}'
        # One call site per severity: rclpy refuses a logging line that changes its severity.
        if ok:
            self._node.get_logger().info(text)
        else:
            self._node.get_logger().error(text)
        self._end(ok, words)

    def _watchdog(self) -> None:
        """Fail a goal whose controller has gone silent."""
        if self._live is None:
            return
        silent = time.monotonic() - self._heard
        if silent > self._timeout():
            words = f'CONTROLLER_LOST no word from {self.action_name} for {silent:.1f} s'
            self._node.get_logger().error(f'pick of {self._live}: {words}')
            self.lost += 1
            self._end(False, words)

    def cancel(self) -> None:
        """Cancel the goal that runs: the controller holds the arm, and its result ends it."""
        if self._live is None:
            return
        if self._handle is None:
            self._cancel_on_accept = True       # the goal's answer is on its way
            return
        self._cancel_on_accept = False
        self._handle.cancel_goal_async()

    def _end(self, ok: bool, words: str) -> None:
        self.last_end = words
        self._live, self._handle, self._current = None, None, None
        self._cancel_on_accept = False
        self._on_done(ok)
