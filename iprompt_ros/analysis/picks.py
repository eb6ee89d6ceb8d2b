"""The picks of a recorded run: what ``iprompt-report`` prints and draws.

Each pick report comes with the plan that was executed for it and its pushes, named by the
simulation's fruit ids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from iprompt_ros.ros import reports
from iprompt_ros.ros.decoding import (Decoded, PlanRecord, Recording, detection_pair,
                                      latest_pair_before, plan_records)
from iprompt_ros.ros.reports import stamp_ns
from iprompt_ros.sim.metrics import cycle_time


@dataclass
class Push:
    """A push of the executed plan.

    It holds the planner's detection id, the simulation's fruit id (None when the bag does not tell
    which fruit that is) and the direction (``v1+``: along the row, towards +x).
    """

    detection_id: str
    fruit_id: str | None
    direction: str


@dataclass
class Pick:
    """One recorded pick: the simulation's report and the plan that was executed.

    The report is an iprompt_msgs/PickReport (``report``); the plan is None if not in the bag.
    """

    number: int
    record: Decoded
    report: Any
    plan: PlanRecord | None = None
    pushes: list[Push] = field(default_factory=list)
    fruit_ids: dict[str, str] | None = None       # detection id -> fruit id, when known
    arm: str = ''                                 # the arm's namespace; '' for the single arm

    @property
    def target(self) -> str:
        return self.report.target_id

    @property
    def scene(self) -> str:
        """Scene the pick was made in (harvester_sim_node's ``scene``); '' in older bags."""
        return self.report.scene

    @property
    def success(self) -> bool:
        return bool(self.report.success)

    @property
    def outcome(self) -> str:
        return self.report.outcome

    @property
    def fruits(self) -> list[Any]:
        """Table I per fruit (iprompt_msgs/FruitDistances), in the scene's order."""
        return list(self.report.fruits)

    @property
    def start_ns(self) -> int:
        return stamp_ns(self.report.start_time)

    @property
    def start_time(self) -> float:
        return self.start_ns * 1e-9

    @property
    def duration_s(self) -> float:
        return float(self.report.execution_time)

    @property
    def end_ns(self) -> int:
        return self.record.stamp_ns

    @property
    def cycle_s(self) -> float:
        """Return the cycle time: the plan's answer time + execution to the cut.

        NaN without the plan report. The answer time is how long the arm waited for the plan on
        the simulation's clock (PlanReport.answer_time): its plan time in real time.
        :func:`iprompt_ros.sim.metrics.cycle_time`.
        """
        if self.plan is None:
            return math.nan
        return cycle_time(self.plan.answer_time_s, self.duration_s)


def picks(recording: Recording) -> list[Pick]:
    """Every recorded pick report with the plan that was executed for it.

    The executed plan of a pick is the last plan report stamped at or before the pick's start
    (``start_time``, simulation time, which the planner's stamps follow under ``use_sim_time``) and
    after the previous pick's start: planner_node plans nothing while a pick runs, and plans for
    execution just before it sends the goal. Its pushes are named by the simulation's fruit ids
    (:func:`iprompt_ros.ros.reports.detection_fruit_ids`, checked against the counts of the
    detection pair the plan names, else, for reports without a detections stamp, the last pair
    recorded before it).
    """
    plans = plan_records(recording)
    result: list[Pick] = []
    previous_start = -1
    for number, record in enumerate(recording['pick_report'], 1):
        pick = Pick(number, record, record.message)
        start = pick.start_ns
        executed = [
            p
            for p in plans
            if previous_start < p.stamp_ns <= start and p.record.index < record.index
        ]
        pick.plan = executed[-1] if executed else None
        previous_start = start
        if pick.plan is not None:
            pair = detection_pair(recording, pick.plan) or latest_pair_before(
                recording, pick.plan.record.index
            )
            if pair is not None:
                pick.fruit_ids = reports.detection_fruit_ids(
                    pick.report, len(pair[0].message.poses), len(pair[1].message.poses)
                )
            pick.pushes = [
                Push(*push) for push in reports.pushed_fruits(pick.plan.report, pick.fruit_ids)
            ]
        result.append(pick)
    return result
