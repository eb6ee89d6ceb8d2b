"""One mode of an evaluation over ROS: its own nodes on its own ROS domain, recorded into one bag.

:class:`Lane` starts ``run_recorder_node`` and, through
:class:`~iprompt_ros.evaluation.lane_graph.LaneGraph`, ``harvester_sim_node`` and ``planner_node``
(not for ``vertical``) as processes (:mod:`iprompt_ros.graph`), and makes every pick: load the
scene, wait until its detections flow, ``~/pick_next`` (or, ``vertical``, a goal of its own), wait
for the pick report, end its goal (:class:`~iprompt_ros.evaluation.lane_goals.LaneGoals`). A node
that dies or a pick that times out is a failed pick with its reason; the nodes are restarted.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from iprompt_ros.config.params import PlannerNodeParams
from iprompt_ros.evaluation import in_process as _evaluation
from iprompt_ros.evaluation.lane_goals import LaneGoals
from iprompt_ros.evaluation.lane_graph import (PLANNER, RECORDER, SIM, LaneGraph, PickFailure,
                                               Stopped)
from iprompt_ros.evaluation.picks import PickSpec, SetupError
from iprompt_ros.evaluation.results import PickRow, judge, row_from_reports
from iprompt_ros.perception.pairing import FramePairer

GOAL_TIME_TOLERANCE = PlannerNodeParams.default().goal_time_tolerance   # as planner_node's goals
#: Wall seconds a goal may run on after its pick was reported, before it is canceled.
GOAL_END = 5.0
# detections within this of the scene's rest positions are the new scene (m)
DETECTION_MATCH = 0.005
#: After the new scene's first detections, wait this long (wall s) for the planner to take them up:
#: the simulation runs far faster than real time, so three detection pairs pass in a few
#: milliseconds.
SETTLE = 0.1
STALE_ATTEMPTS = 3


class Stale(Exception):
    """The planner planned on detections from before the scene was loaded."""


class Lane:
    """Runs every pick in one mode: its own nodes, on its own ROS domain, recorded into one bag."""

    def __init__(
        self,
        mode: str,
        specs: Sequence[PickSpec],
        domain: int,
        output: Path,
        timeout: float,
        stop: threading.Event,
        on_pick: Callable[[PickRow], None],
        arguments: dict[str, list[str]] | None = None,
    ) -> None:
        self.mode, self.specs, self.domain, self.timeout = mode, list(specs), domain, timeout
        self.stop_event, self.on_pick = stop, on_pick
        self.bag = output / 'bags' / mode
        self.log_dir = output / 'logs' / mode
        self.graph = LaneGraph(mode, self.specs[0].source, domain, self.log_dir, stop, arguments)
        self.children = self.graph.children
        self.rows: list[PickRow] = []
        # picks tried again: the planner had not yet taken up the new scene
        self.retries = 0
        self.recorder_lost = ''
        self._planner = None

    # picks ---------------------------------------------------------------------------------------
    def _load(self, spec: PickSpec) -> float:
        """Load ``spec``'s scene and wait until its detections flow; their first stamp (sim s)."""
        from geometry_msgs.msg import PoseArray
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        from iprompt_ros.ros.conversions import to_seconds

        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=spec.source)
        request = SetParameters.Request(parameters=[Parameter(name='scene', value=value)])
        result = self.graph.call(self.graph.set_parameters, request, f'{SIM}: set scene',
                                 resend=2.0).results[0]
        if not result.successful:
            raise PickFailure('error', f'{SIM} refused the scene {spec.source}: {result.reason}')
        if PLANNER in self.graph.nodes:
            # the planner's label of its plan reports; a new scene also resets its fruit tracker
            # (detections_input: detection3d), whose fruits are none of the old scene's
            request = SetParameters.Request(parameters=[Parameter(
                name='scene', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                   string_value=spec.scene))])
            result = self.graph.call(self.graph.planner_parameters, request,
                                     f'{PLANNER}: set scene', resend=2.0).results[0]
            if not result.successful:
                raise PickFailure('error', f'{PLANNER} refused the scene label: {result.reason}')
        answer = self.graph.call(self.graph.reset, Trigger.Request(), f'{SIM}/reset', resend=2.0)
        if not answer.success:
            raise PickFailure('error', f'{SIM}/reset: {answer.message}')
        expected = spec.layout.positions
        pairer: FramePairer[PoseArray] = FramePairer()
        pairs: list[float] = []

        def on(kind: str, message) -> None:
            pair = pairer.add(kind, to_seconds(message.header.stamp), message)
            if pair is None:
                return
            ripe, unripe = pair
            seen = np.array(
                [[p.position.x, p.position.y, p.position.z] for p in [*ripe.poses, *unripe.poses]]
            )
            stamp = to_seconds(ripe.header.stamp)
            if pairs or (
                len(seen) == len(expected)
                and np.all(
                    np.min(np.linalg.norm(expected[:, None] - seen[None], axis=2), axis=1)
                    < DETECTION_MATCH
                )
            ):
                pairs.append(stamp)

        subscriptions = [
            self.graph.node.create_subscription(
                PoseArray, f'fruits/{kind}', lambda m, k=kind: on(k, m), 10
            )
            for kind in ('ripe', 'unripe')
        ]
        try:
            if self.graph.synchronous:
                # The reset came while the clock stood still: every frame from now on is the new
                # scene's, and the planner takes each one at its turn before this lane does.
                self.graph.wait(self.graph.harvester.wait_frames_condition(3), 20.0,
                                f'detections of {spec.scene}')
                return self._first_frame_after(3)
            # Three pairs of the new scene: by then the planner (same stream) holds it too.
            self.graph.wait(lambda: len(pairs) >= 3, 20.0, f'detections of {spec.scene}')
            self.graph.pause(SETTLE, f'{PLANNER} to take up the detections')
        finally:
            for subscription in subscriptions:
                self.graph.node.destroy_subscription(subscription)
        return pairs[0]

    def _first_frame_after(self, frames: int) -> float:
        """Return the stamp of the first of the last ``frames`` detection frames (sim s)."""
        harvester = self.graph.harvester
        return harvester.frame_stamps[-frames]

    def _unpicked(self, spec: PickSpec, outcome: str, reason: str, **figures: float) -> PickRow:
        """Return the row of a pick that ended without a pick report (:meth:`run` judges it)."""
        return PickRow(scene=spec.scene, target=spec.target, mode=self.mode, outcome=outcome,
                       reason=reason, **figures)

    def _pick_report(self, since: float):
        for report in self.pick_reports:
            if report.start_time.sec + report.start_time.nanosec * 1e-9 >= since - 1e-6:
                return report
        return None

    def _planned_pick(self, spec: PickSpec, since: float) -> PickRow:
        from std_srvs.srv import Trigger

        known = set(self.goals.status)
        for _ in range(100):
            answer = self.graph.call(self.graph.pick_next, Trigger.Request(),
                                     f'{PLANNER}/pick_next')
            if answer.success or not any(
                words in answer.message for words in ('in progress', 'no detections yet')
            ):
                break
            # that goal's result is on its way, or the planner's best-effort subscriptions still
            # match the simulation's (seen on a loaded machine: the lane had its pairs, the
            # planner none yet; loading the scene again does not help that)
            self.graph.pause(0.1, f'{PLANNER} to end its last pick or to hear the detections')
        if not answer.success and (answer.message == 'no ripe fruit detected'
                                   or answer.message.startswith('no detections yet')):
            raise Stale(f'{PLANNER} had not yet taken up the new scene: {answer.message}')
        if not answer.success:
            return self._unpicked(spec, 'no_plan', reason=f'{PLANNER}: {answer.message}')

        # plan_on_detections is off: the first plan report after pick_next is this pick's.
        self.graph.wait(lambda: bool(self.plan_reports), 10.0, f'the plan report of {spec.scene}')
        plan = self.plan_reports[0]
        planned_from = plan.detections_stamp.sec + plan.detections_stamp.nanosec * 1e-9
        if not planned_from >= since - 1e-6:
            goal = self.goals.new_goal(known, 5.0)
            if goal is not None:
                self.goals.end_goal(goal, 0.0)
            raise Stale(
                f'{PLANNER} planned on detections of {planned_from:.3f} s, before the scene was '
                f'loaded (first detected at {since:.3f} s)'
            )
        refused_at: list[float] = []

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            # this pick's goals, once every one is terminal (a re-plan's goal preempts the last)
            if not self.goals.all_ended(known):
                refused_at.clear()
            elif not refused_at:
                refused_at.append(time.monotonic())
            return bool(refused_at) and time.monotonic() - refused_at[0] > 2.0

        self.graph.wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            goal = self.goals.ended(known)[-1]
            return self._unpicked(spec, 'refused', reason=self.goals.refusal(goal),
                                  plan_time_s=float(plan.plan_time))
        goal = self.goals.new_goal(known, 5.0)
        if goal is not None:
            self.goals.end_goal(goal, GOAL_END)
        replans = sum(1 for p in self.plan_reports if p.replan > 0)
        return row_from_reports(spec, self.mode, report, plan, replans)

    def _vertical_pick(self, spec: PickSpec, since: float) -> PickRow:
        from builtin_interfaces.msg import Duration
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from iprompt_ros.errors import IPrompError
        from iprompt_ros.planning.planner import IProMPPlanner
        from iprompt_ros.ros.conversions import duration

        if self._planner is None:
            self._planner = IProMPPlanner()
        planner = self._planner
        try:
            path = _evaluation._vertical_trajectory(
                planner,
                np.asarray(planner.params.arm.home_position, dtype=float),
                spec.layout.fruit(spec.target).position,
            )
        except IPrompError as exc:
            return self._unpicked(spec, 'no_plan', reason=f'no vertical approach: {exc}')
        message = JointTrajectory(joint_names=list(planner.params.arm.joint_names))
        for t, q, qd in zip(
            path.times.tolist(), path.positions.tolist(), path.velocities.tolist()
        ):
            d = duration(t)
            message.points.append(
                JointTrajectoryPoint(
                    positions=q,
                    velocities=qd,
                    time_from_start=Duration(sec=d.sec, nanosec=d.nanosec),
                )
            )
        goal = FollowJointTrajectory.Goal(
            trajectory=message, goal_time_tolerance=duration(GOAL_TIME_TOLERANCE)
        )
        sent = self.graph.send_goal(goal)
        self.graph.wait(sent.done, 10.0, 'the controller to take the goal')
        handle = sent.result()
        if handle is None or not handle.accepted:
            return self._unpicked(spec, 'refused', reason='the controller rejected the goal')
        result = self.graph.result_of(handle)
        ended: list[float] = []

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            if result.done() and not ended:
                ended.append(time.monotonic())
            return bool(ended) and time.monotonic() - ended[0] > 2.0

        self.graph.wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            outcome = result.result().result
            return self._unpicked(spec, 'refused', reason=f'the controller: error_code '
                                  f'{outcome.error_code}: {outcome.error_string}')
        self.goals.end_goal(bytes(handle.goal_id.uuid), GOAL_END)
        return row_from_reports(spec, self.mode, report)

    def _one(self, spec: PickSpec) -> PickRow:
        for attempt in range(STALE_ATTEMPTS):
            self.pick_reports.clear()
            self.plan_reports.clear()
            since = self._load(spec)
            if self.mode == 'vertical':
                return self._vertical_pick(spec, since)
            try:
                return self._planned_pick(spec, since)
            except Stale as exc:
                # its goal is canceled: load the scene again and retry
                reason = str(exc)
                self.retries += 1
        raise PickFailure('error', f'{reason}, {STALE_ATTEMPTS} times')

    # the lane ------------------------------------------------------------------------------------
    def run(self) -> list[PickRow]:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._not_run = ''
        self.graph.open()
        self.goals = LaneGoals(self.graph)
        self.pick_reports = self.graph.harvester.pick_reports
        self.plan_reports = self.graph.harvester.plan_reports
        try:
            self.children.start(
                # log times on the simulation's clock, as the demo's
                RECORDER, ['-p', 'use_sim_time:=true', '-p', f'output:={self.bag.parent}',
                           '-p', f'bag_name:={self.mode}']
            )
            try:
                self.graph.start_nodes()
                # a graph wait: the clock stands still until the recorder listens, so the bag
                # starts at the same moment of the simulation however long the recorder took
                self.graph.wait(self.graph.recorder_listening, 20.0, f'{RECORDER} to subscribe',
                                graph=True)
            except PickFailure as exc:
                raise SetupError(f'{self.mode}: {exc.reason}') from None
            for spec in self.specs:
                if self.stop_event.is_set():
                    raise Stopped()
                if self._not_run:
                    row = self._unpicked(spec, 'not_run', self._not_run)
                else:
                    try:
                        row = self._one(spec)
                    except PickFailure as exc:
                        row = self._unpicked(spec, exc.outcome, exc.reason)
                        if exc.restart:
                            self._not_run = self.graph.restart(exc.reason)
                    except (Stopped, SetupError):
                        raise
                    # one pick's unexpected failure, not the run's
                    except Exception as exc:  # noqa: BLE001
                        row = self._unpicked(spec, 'error', f'{type(exc).__name__}: {exc}')
                    judge(row)
                if self.children.dead([RECORDER]) and not self.recorder_lost:
                    _name, code = self.children.dead([RECORDER])
                    self.recorder_lost = (
                        f'{RECORDER} exited with code {code}: {self.bag} may be incomplete '
                        f'(iprompt-bag recover; log {self.children.log(RECORDER)})'
                    )
                self.rows.append(row)
                self.on_pick(row)
        finally:
            try:
                self.graph.close()
            finally:
                # The publishers first; the recorder then has a moment to store what it has
                # received.
                self.children.stop(self.graph.nodes)
                time.sleep(1.0)
                self.children.stop()
        return self.rows
