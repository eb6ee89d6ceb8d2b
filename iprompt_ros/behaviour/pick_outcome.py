"""How a pick ended: the controller's result and the gripper's report, without ROS.

A trajectory that finished is no pick: the fruit may have slipped past the funnel. planner_node's
``~/pick`` action (``interfaces/iprompt_msgs/action/Pick.action``) ends on both the controller's
result and the gripper's report (``GripperReport.msg``, topic ``gripper/report``): a real gripper
or cutter node publishes it after each attempt, harvester_sim_node the simulated one. The report
of a pick is the first one stamped at or after the pick began; a report of an earlier pick that
comes late is not taken for it.

The error codes are Pick.Result's. Times are seconds on the node's clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

# Pick.Result.error_code (interfaces/iprompt_msgs/action/Pick.action)
SUCCESSFUL, REFUSED, NO_PLAN, CONTROLLER_FAILED, MISSED, GRIPPER_SILENT, CANCELED, PREEMPTED = \
    range(8)
#: GripperReport.OUTCOME_CUT (this module imports no ROS): a fruit cut into the punnet
CUT = 'cut'
#: Reports kept: a pick takes the first one after its start, and picks take seconds.
KEPT_REPORTS = 32


@dataclass(frozen=True)
class GripperEvent:
    """One GripperReport: ``stamp`` (s), ``outcome`` (``cut``, ``missed``, ``aborted``), words."""

    stamp: float
    outcome: str
    message: str = ''


@dataclass(frozen=True)
class PickEnd:
    """How one pick ended: a Pick.Result error code and what to tell the caller."""

    error_code: int
    message: str
    gripper_outcome: str = ''

    @property
    def cut(self) -> bool:
        """Whether the gripper (or, without one, the controller) says the fruit was picked."""
        return self.error_code == SUCCESSFUL


class GripperReports:
    """The gripper's reports as they came, newest last (at most :data:`KEPT_REPORTS`)."""

    def __init__(self) -> None:
        self._events: deque[GripperEvent] = deque(maxlen=KEPT_REPORTS)

    def add(self, event: GripperEvent) -> None:
        self._events.append(event)

    def of_pick(self, began: float) -> GripperEvent | None:
        """Return the first report stamped at or after ``began`` (s), None when none came yet."""
        for event in self._events:
            if event.stamp >= began - 1e-9:
                return event
        return None


def pick_end(controller_ok: bool, controller_words: str, report: GripperEvent | None,
             gripper: bool = True) -> PickEnd:
    """Return how a pick ended, once its controller goal ended.

    ``controller_ok``: the goal SUCCEEDED with error_code SUCCESSFUL; ``controller_words`` how it
    ended. ``report``: the gripper's report of the pick (None: none came, within the wait).
    ``gripper`` False: the arm has no gripper that reports (``gripper_timeout`` 0), and a finished
    trajectory is taken for a pick, as the controller is all there is to ask.
    """
    if not controller_ok:
        return PickEnd(CONTROLLER_FAILED, f'the controller: {controller_words}',
                       report.outcome if report is not None else '')
    if not gripper:
        return PickEnd(SUCCESSFUL, f'{controller_words} (no gripper report asked for: '
                       'gripper_timeout is 0)')
    if report is None:
        return PickEnd(GRIPPER_SILENT, f'the trajectory ended ({controller_words}) but no '
                       'gripper report came (gripper/report) within gripper_timeout')
    if report.outcome == CUT:
        return PickEnd(SUCCESSFUL, f'cut: {report.message}'.rstrip(': '), report.outcome)
    return PickEnd(MISSED, f'the trajectory ended ({controller_words}) but the gripper reports '
                   f'{report.outcome}: {report.message}'.rstrip(': '), report.outcome)
