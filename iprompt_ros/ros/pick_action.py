"""planner_node's ``~/pick`` action server (iprompt_msgs/action/Pick): one goal's life.

The semantics are those of joint_trajectory_controller's FollowJointTrajectory, which the
planner itself speaks to:

* Every goal is accepted. One that cannot start ends at once, ABORTED, with ``REFUSED`` (or
  ``NO_PLAN``) and the reason in ``message``, as the services' refusals do.
* A new goal preempts the one that runs. That one ends ABORTED with ``PREEMPTED`` and
  ``preempted by goal <id>``. The new one plans from where the arm is, and its trajectory
  replaces the old one at the controller.
* A cancel is always accepted: the node cancels the controller's goal, the arm holds where it
  is, and the goal ends CANCELED.

A pick's end comes from two places (:mod:`iprompt_ros.behaviour.pick_outcome`). One is the
controller's result, which the node hands over with :meth:`PickActions.trajectory_ended`. The
other is the gripper's report on ``gripper/report``, which the node hands over with
:meth:`PickActions.gripper`, and which is waited for up to ``gripper_timeout`` wall seconds. The
pick sequence itself (pick_all's next pick, the cut stamp) goes on at the controller's result, as
for the services: only the action's result waits for the gripper.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Awaitable, Callable

from iprompt_msgs.action import Pick
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future

from iprompt_ros.behaviour.pick_outcome import (CANCELED, CONTROLLER_FAILED, PREEMPTED,
                                                SUCCESSFUL, GripperEvent, GripperReports,
                                                PickEnd, pick_end)
from iprompt_ros.ros.conversions import to_seconds


@dataclass
class _Attempt:
    """One pick sent for a goal: its target, when it began (node clock, s) and its ends."""

    target: str
    began: float
    trajectory: tuple[bool, str] | None = None     # the controller's (ok, words)
    ended_at: float = 0.0                          # wall s of the controller's result
    end: PickEnd | None = None


@dataclass
class _Goal:
    handle: Any
    future: Future
    all: bool
    attempts: list[_Attempt] = field(default_factory=list)
    running: bool = True               # the node may still start picks for it
    result: tuple[int, str] | None = None     # set once: how it ended (code, message)
    replans: int = 0

    @property
    def picked(self) -> int:
        """Return how many picks of this goal ended cut."""
        return sum(a.end is not None and a.end.cut for a in self.attempts)


class PickActions:
    """The ``~/pick`` action of one planner node.

    Parameters
    ----------
    node : Node
    name : str
        The action's name (``~/pick``).
    start : callable
        ``await start(goal)``: start the pick(s) of the request ``goal``; ``(error_code,
        reason)`` when none can start (REFUSED, NO_PLAN), else None. It may preempt the pick that
        runs.
    cancel : callable
        ``cancel()``: stop the pick that runs (the controller's goal canceled, pick_all ended).
    gripper_timeout : callable
        ``gripper_timeout()``: the wait for a gripper report (wall s; 0: none is asked for).
    callback_group : optional
        The server's callback group (a reentrant one: the execute coroutine awaits).
    """

    def __init__(self, node: Node, name: str,
                 start: Callable[[Any], Awaitable[tuple[int, str] | None]],
                 cancel: Callable[[], None], gripper_timeout: Callable[[], float],
                 callback_group: Any = None) -> None:
        self._node, self._start, self._cancel = node, start, cancel
        self._gripper_timeout = gripper_timeout
        self._reports = GripperReports()
        self._goal: _Goal | None = None
        self._server = ActionServer(node, Pick, name, execute_callback=self._execute,
                                    goal_callback=lambda _request: GoalResponse.ACCEPT,
                                    handle_accepted_callback=self._accepted,
                                    cancel_callback=self._on_cancel,
                                    callback_group=callback_group)

    # -- what the node tells ----------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether a goal runs whose picks the node is to report (started, not ended)."""
        return self._goal is not None and self._goal.running and self._goal.result is None

    def began(self, target: str, now: float, plan_stamp: Any) -> None:
        """Take note of a pick of ``target`` sent at ``now`` for the goal that runs."""
        if not self.active:
            return
        goal = self._goal
        goal.attempts.append(_Attempt(target, now))
        goal.replans = 0
        self._feedback(Pick.Feedback.PHASE_EXECUTING, target, plan_stamp)

    def replanned(self, plan_stamp: Any) -> None:
        if self.active and self._goal.attempts:
            self._goal.replans += 1
            self._feedback(Pick.Feedback.PHASE_EXECUTING, self._goal.attempts[-1].target,
                           plan_stamp)

    def trajectory_ended(self, ok: bool, words: str, more: bool) -> None:
        """End the last pick's trajectory (the controller's result); ``more``: pick_all goes on."""
        goal = self._goal
        if goal is None or goal.result is not None or not goal.attempts:
            return
        attempt = goal.attempts[-1]
        if attempt.trajectory is not None:
            return
        attempt.trajectory, attempt.ended_at = (ok, words), time.monotonic()
        goal.running = goal.all and more
        if ok and self._gripper_timeout() > 0:
            self._feedback(Pick.Feedback.PHASE_WAITING_GRIPPER, attempt.target, None)
        self._resolve()

    def stopped(self, code: int, message: str) -> None:
        """Stop the goal's picks: no (further) pick could start, for the reason ``message``."""
        goal = self._goal
        if goal is None or goal.result is not None:
            return
        goal.running = False
        if not goal.attempts:
            self._finish(goal, code, message)
        else:
            self._resolve(stop=(code, message))

    def gripper(self, event: GripperEvent) -> None:
        """Take a gripper report in: it may end a pick that waits for it."""
        self._reports.add(event)
        self._resolve()

    def check(self) -> None:
        """Give up waiting for gripper reports past ``gripper_timeout`` (call it periodically)."""
        if self._goal is not None and self._goal.result is None:
            self._resolve()

    # -- the goal's end ---------------------------------------------------------------------------
    def _resolve(self, stop: tuple[int, str] | None = None) -> None:
        goal = self._goal
        if goal is None or goal.result is not None:
            return
        timeout = self._gripper_timeout()
        for attempt in goal.attempts:
            if attempt.end is not None or attempt.trajectory is None:
                continue
            ok, words = attempt.trajectory
            report = self._reports.of_pick(attempt.began)
            waited = time.monotonic() - attempt.ended_at
            if ok and timeout > 0 and report is None and waited < timeout:
                continue                                    # the report may still come
            attempt.end = pick_end(ok, words, report, gripper=timeout > 0)
        pending = [a for a in goal.attempts if a.end is None]
        if goal.running or pending:
            return
        ends = [a.end for a in goal.attempts]
        picked = goal.picked
        failed = next((e for e in ends if not e.cut), None)
        if not goal.all:
            end = ends[-1]
            self._finish(goal, end.error_code, end.message)
        elif failed is None and stop is None:
            self._finish(goal, SUCCESSFUL, f'picked {picked} of {len(ends)}')
        elif failed is None:
            self._finish(goal, stop[0], f'picked {picked} of {len(ends)}, then: {stop[1]}')
        else:
            self._finish(goal, failed.error_code,
                         f'picked {picked} of {len(ends)}; first failure: {failed.message}')

    def _finish(self, goal: _Goal, code: int, message: str) -> None:
        if goal.result is None:
            goal.result = (code, message)
            goal.running = False
            if not goal.future.done():
                goal.future.set_result(goal.result)

    def _feedback(self, phase: str, target: str, plan_stamp: Any) -> None:
        goal = self._goal
        feedback = Pick.Feedback(phase=phase, target=target, replans=goal.replans,
                                 attempted=len(goal.attempts), picked=goal.picked)
        if plan_stamp is not None:
            feedback.plan_stamp = plan_stamp
        goal.handle.publish_feedback(feedback)

    # -- the action server's callbacks ------------------------------------------------------------
    def _accepted(self, handle: Any) -> None:
        old = self._goal
        if old is not None and old.result is None:
            self._finish(old, PREEMPTED,
                         f'preempted by goal {bytes(handle.goal_id.uuid).hex()[:8]}')
        self._goal = _Goal(handle, Future(), bool(handle.request.all))
        handle.execute()

    def _on_cancel(self, handle: Any) -> CancelResponse:
        goal = self._goal
        if goal is not None and goal.handle is handle and goal.result is None:
            goal.running = False
            if any(a.trajectory is None for a in goal.attempts):
                self._cancel()          # the controller's result ends it, canceled
            else:
                self._finish(goal, CANCELED, 'canceled: no pick was running')
        return CancelResponse.ACCEPT

    async def _execute(self, handle: Any) -> Any:
        goal = self._goal
        if goal is None or goal.handle is not handle:
            goal = _Goal(handle, Future(), False, result=(PREEMPTED, 'preempted'))
        elif goal.result is None:
            refusal = await self._start(handle.request)
            if refusal is not None and goal.result is None and not goal.attempts:
                self._finish(goal, *refusal)
        if not goal.future.done():
            await goal.future
        code, message = goal.result
        if handle.is_cancel_requested and code in (CONTROLLER_FAILED, CANCELED):
            code = CANCELED
            message = f'canceled: {message}'
        last = goal.attempts[-1] if goal.attempts else None
        result = Pick.Result(error_code=code, message=message,
                             target=last.target if last is not None else '',
                             gripper_outcome=(last.end.gripper_outcome
                                              if last is not None and last.end is not None
                                              else ''),
                             attempted=len(goal.attempts), picked=goal.picked)
        if not handle.is_active:
            return result
        if code == SUCCESSFUL:
            handle.succeed()
        elif code == CANCELED and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return result


def gripper_event(message: Any) -> GripperEvent:
    """Return a GripperReport as a :class:`GripperEvent` (its stamp in s)."""
    return GripperEvent(to_seconds(message.header.stamp), message.outcome, message.message)
