"""One mode of an evaluation over ROS: its own nodes on its own ROS domain, recorded into one bag.

:class:`Lane` starts ``harvester_sim_node``, ``planner_node`` (not for ``vertical``) and
``run_recorder_node`` as processes (:mod:`iprompt_ros.graph`), and makes every pick: load the
scene, wait until its detections flow, ``~/pick_next`` (or, ``vertical``, a goal of its own), wait
for the pick report. A node that dies or a pick that times out is a failed pick with its reason;
the nodes are restarted.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from iprompt_ros.evaluation import in_process as _evaluation
from iprompt_ros.graph import HarvesterClient, Processes, node_env, spin_until
from iprompt_ros.params import PlannerNodeParams
from iprompt_ros.sim.params import SimParams
from iprompt_ros.evaluation.picks import PickSpec, SetupError
from iprompt_ros.evaluation.results import PickRow, judge, row_from_reports

#: How many times a mode's simulation and planner are restarted after a death or a timeout.
MAX_RESTARTS = 3
#: Wall seconds for the nodes to come up.
START_TIMEOUT = 60.0
SIM, PLANNER, RECORDER = 'harvester_sim_node', 'planner_node', 'run_recorder_node'
ACTION = f'/{SimParams.default().controller_name}/follow_joint_trajectory'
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


class PickFailure(Exception):
    """The pick under way cannot be completed.

    ``outcome`` is one of the harness outcomes or ``refused``.
    """

    def __init__(self, outcome: str, reason: str, restart: bool = False) -> None:
        super().__init__(reason)
        self.outcome, self.reason, self.restart = outcome, reason, restart


class Stale(Exception):
    """The planner planned on detections from before the scene was loaded."""


class Stopped(Exception):
    """The user interrupted the run."""


class Children:
    """The node processes of one mode.

    (:class:`iprompt_ros.graph.Processes`), a log file per start.
    """

    def __init__(self, log_dir: Path, env: dict[str, str]) -> None:
        self.log_dir, self.env = log_dir, env
        self.processes = Processes()
        self.starts: dict[str, int] = {}

    def start(self, name: str, arguments: list[str]) -> None:
        self.starts[name] = self.starts.get(name, 0) + 1
        argv = [sys.executable, '-m', f'iprompt_ros.nodes.{name}', '--ros-args', *arguments]
        self.processes.start(name, argv, self.log(name), self.env)

    def log(self, name: str) -> Path:
        count = self.starts.get(name, 1)
        return self.log_dir / (f'{name}.log' if count == 1 else f'{name}.{count}.log')

    def dead(self, names: Sequence[str]) -> tuple[str, int] | None:
        for process in self.processes.running(names):
            if not process.alive():
                return process.name, process.popen.returncode
        return None

    def stop(self, names: Sequence[str] | None = None, grace: float = 10.0) -> None:
        """SIGINT (the nodes' clean exit; the recorder finishes its bag).

        Then SIGKILL after ``grace`` s.
        """
        self.processes.stop(names, grace)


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
    ) -> None:
        self.mode, self.specs, self.domain, self.timeout = mode, list(specs), domain, timeout
        self.stop_event, self.on_pick = stop, on_pick
        self.bag = output / 'bags' / mode
        self.log_dir = output / 'logs' / mode
        self.children = Children(
            self.log_dir, node_env(domain, localhost=False, source_tree=False)
        )
        self.nodes = (SIM,) if mode == 'vertical' else (SIM, PLANNER)
        self.rows: list[PickRow] = []
        self.restarts = 0
        # picks tried again: the planner had not yet taken up the new scene
        self.retries = 0
        self.recorder_lost = ''
        self._planner = None

    # ROS set-up ----------------------------------------------------------------------------------
    def _init_ros(self) -> None:
        import rclpy
        from action_msgs.msg import GoalStatusArray
        from action_msgs.srv import CancelGoal
        from rclpy.action import ActionClient
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import SetBool, Trigger
        from control_msgs.action import FollowJointTrajectory

        self.context = Context()
        rclpy.init(
            context=self.context,
            domain_id=self.domain,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node(f'iprompt_evaluate_{self.mode}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # The plan and pick reports, and the services (one client each).
        self.harvester = HarvesterClient(self.node, self.executor)
        self.pick_reports = self.harvester.pick_reports
        self.plan_reports = self.harvester.plan_reports
        self.goal_status: dict[bytes, int] = {}     # latest action_msgs/GoalStatus per goal id
        node = self.node
        status_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(
            GoalStatusArray, f'{ACTION}/_action/status', self._on_status, status_qos
        )
        client = self.harvester.client
        self.set_parameters = client(SetParameters, f'/{SIM}/set_parameters')
        self.reset = client(Trigger, f'/{SIM}/reset')
        self.pick_next = client(Trigger, f'/{PLANNER}/pick_next')
        self.set_pushing = client(SetBool, f'/{PLANNER}/set_pushing')
        self.action = ActionClient(node, FollowJointTrajectory, ACTION)
        self.cancel = client(CancelGoal, f'{ACTION}/_action/cancel_goal')

    def _on_status(self, message) -> None:
        for status in message.status_list:
            self.goal_status[bytes(status.goal_info.goal_id.uuid)] = status.status

    def _close_ros(self) -> None:
        try:
            self.action.destroy()
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()

    # waiting -------------------------------------------------------------------------------------
    def _wait(self, condition: Callable[[], bool], seconds: float, what: str) -> None:
        """Serve callbacks until ``condition()``.

        PickFailure on a dead node or after ``seconds``.
        """
        def abort() -> None:
            if self.stop_event.is_set():
                raise Stopped()
            dead = self.children.dead(self.nodes)
            if dead is not None:
                name, code = dead
                raise PickFailure(
                    'node_died',
                    f'{name} exited with code {code} while waiting for {what} '
                    f'(log: {self.children.log(name)})',
                    restart=True,
                )

        if not spin_until(self.executor, condition, seconds, period=0.02, between=abort):
            raise PickFailure(
                'timeout', f'timed out after {seconds:g} s waiting for {what}', restart=True
            )

    def _pause(self, seconds: float, what: str) -> None:
        until = time.monotonic() + seconds
        self._wait(lambda: time.monotonic() >= until, seconds + 1.0, what)

    def _call(
        self, client, request, what: str, seconds: float = 20.0, resend: float | None = None
    ):
        """Call a service; an idempotent one.

        (``resend`` s) is asked again while it does not answer.

        A node killed outright stays in the graph until its lease runs out, so a request can go to
        that ghost (and be lost) before the restarted node is matched.
        """
        if not client.service_is_ready():
            self._wait(client.service_is_ready, seconds, f'service {client.srv_name}')
        deadline = time.monotonic() + seconds
        futures = [client.call_async(request)]
        while True:
            step = resend if resend is not None else seconds
            try:
                self._wait(
                    lambda: any(f.done() for f in futures),
                    min(step, max(0.0, deadline - time.monotonic())),
                    what,
                )
                break
            except PickFailure as exc:
                if exc.outcome != 'timeout' or resend is None or time.monotonic() >= deadline:
                    if exc.outcome == 'timeout':
                        exc.reason = f'timed out after {seconds:g} s waiting for {what}'
                    raise
                futures.append(client.call_async(request))
        future = next(f for f in futures if f.done())
        for other in futures:
            if other is not future:
                client.remove_pending_request(other)
        if future.result() is None:
            raise PickFailure('error', f'{what}: {future.exception()}', restart=True)
        return future.result()

    # nodes ---------------------------------------------------------------------------------------
    def _start_nodes(self) -> None:
        # The first scene from the start: an empty world makes the planner log every empty
        # detection pair.
        self.children.start(SIM, ['-p', 'real_time_factor:=0.0', '-p', 'gui:=false',
                                  '-p', f'scene:={self.specs[0].source}'])
        if PLANNER in self.nodes:
            self.children.start(
                PLANNER,
                [
                    '-p',
                    'use_sim_time:=true',
                    '-p',
                    'plan_on_detections:=false',
                    '-p',
                    f'sip.pushing:={"true" if self.mode == "iprompt" else "false"}',
                ],
            )
        self._wait(self.reset.service_is_ready, START_TIMEOUT, f'{SIM} to come up')
        self._wait(self.set_parameters.service_is_ready, START_TIMEOUT, f'{SIM} parameters')
        from std_srvs.srv import Trigger
        # it serves
        self._call(self.reset, Trigger.Request(), f'{SIM}/reset', START_TIMEOUT, resend=2.0)
        if PLANNER in self.nodes:
            self._wait(self.pick_next.service_is_ready, START_TIMEOUT, f'{PLANNER} to come up')
            from std_srvs.srv import SetBool
            answer = self._call(self.set_pushing, SetBool.Request(data=self.mode == 'iprompt'),
                                f'{PLANNER}/set_pushing', resend=2.0)
            if not answer.success:
                raise SetupError(f'{PLANNER} refused set_pushing: {answer.message}')
        else:
            self._wait(
                lambda: self.action.server_is_ready(), START_TIMEOUT, f'the action server {ACTION}'
            )

    def _restart(self, reason: str) -> bool:
        if self.restarts >= MAX_RESTARTS:
            return False
        self.restarts += 1
        self.children.stop(self.nodes)
        try:
            self._start_nodes()
        except PickFailure as exc:
            self.restarts = MAX_RESTARTS
            self._not_run = f'the nodes did not come back after {reason}: {exc.reason}'
            return False
        return True

    def _recorder_listening(self) -> bool:
        return any(info.node_name == RECORDER
                   for info in self.node.get_subscriptions_info_by_topic(f'/{SIM}/pick_report'))

    # picks ---------------------------------------------------------------------------------------
    def _load(self, spec: PickSpec) -> float:
        """Load ``spec``'s scene and wait until its detections flow; their first stamp (sim s)."""
        from geometry_msgs.msg import PoseArray
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=spec.source)
        request = SetParameters.Request(parameters=[Parameter(name='scene', value=value)])
        result = self._call(self.set_parameters, request, f'{SIM}: set scene', resend=2.0).results[
            0
        ]
        if not result.successful:
            raise PickFailure('error', f'{SIM} refused the scene {spec.source}: {result.reason}')
        answer = self._call(self.reset, Trigger.Request(), f'{SIM}/reset', resend=2.0)
        if not answer.success:
            raise PickFailure('error', f'{SIM}/reset: {answer.message}')
        expected = spec.layout.positions
        latest: dict[str, object] = {}
        pairs: list[float] = []

        def on(kind: str, message) -> None:
            latest[kind] = message
            ripe, unripe = latest.get('ripe'), latest.get('unripe')
            if ripe is None or unripe is None or ripe.header.stamp != unripe.header.stamp:
                return
            seen = np.array(
                [[p.position.x, p.position.y, p.position.z] for p in [*ripe.poses, *unripe.poses]]
            )
            stamp = ripe.header.stamp.sec + ripe.header.stamp.nanosec * 1e-9
            if pairs or (
                len(seen) == len(expected)
                and np.all(
                    np.min(np.linalg.norm(expected[:, None] - seen[None], axis=2), axis=1)
                    < DETECTION_MATCH
                )
            ):
                pairs.append(stamp)
            latest.clear()

        subscriptions = [
            self.node.create_subscription(
                PoseArray, f'fruits/{kind}', lambda m, k=kind: on(k, m), 10
            )
            for kind in ('ripe', 'unripe')
        ]
        try:
            # Three pairs of the new scene: by then the planner (same stream) holds it too.
            self._wait(lambda: len(pairs) >= 3, 20.0, f'detections of {spec.scene}')
            self._pause(SETTLE, f'{PLANNER} to take up the detections')
        finally:
            for subscription in subscriptions:
                self.node.destroy_subscription(subscription)
        return pairs[0]

    def _pick_report(self, since: float):
        for report in self.pick_reports:
            if report.start_time.sec + report.start_time.nanosec * 1e-9 >= since - 1e-6:
                return report
        return None

    def _planned_pick(self, spec: PickSpec, since: float) -> PickRow:
        from std_srvs.srv import Trigger

        known = set(self.goal_status)
        for _ in range(50):
            answer = self._call(self.pick_next, Trigger.Request(), f'{PLANNER}/pick_next')
            if answer.success or 'in progress' not in answer.message:
                break
            # that goal's result is on its way
            self._pause(0.1, f'{PLANNER} to end its last pick')
        if not answer.success and answer.message in (
            'no ripe fruit detected',
            'no detections yet',
        ):
            raise Stale(f'{PLANNER} had not yet taken up the new scene: {answer.message}')
        if not answer.success:
            return judge(
                PickRow(
                    scene=spec.scene,
                    target=spec.target,
                    mode=self.mode,
                    outcome='no_plan',
                    reason=f'{PLANNER}: {answer.message}',
                )
            )

        # plan_on_detections is off: the first plan report after pick_next is this pick's.
        self._wait(lambda: bool(self.plan_reports), 10.0, f'the plan report of {spec.scene}')
        plan = self.plan_reports[0]
        planned_from = plan.detections_stamp.sec + plan.detections_stamp.nanosec * 1e-9
        if not planned_from >= since - 1e-6:
            goal = self._new_goal(known, 5.0)
            if goal is not None:
                self._end_goal(goal, 0.0)
            raise Stale(
                f'{PLANNER} planned on detections of {planned_from:.3f} s, before the scene was '
                f'loaded (first detected at {since:.3f} s)'
            )
        refused_at: list[float] = []

        def ended() -> list[bytes]:
            # this pick's goal, once terminal (SUCCEEDED 4, CANCELED 5, ABORTED 6)
            return [
                goal
                for goal, status in self.goal_status.items()
                if goal not in known and status >= 4
            ]

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            if not refused_at and ended():
                refused_at.append(time.monotonic())
            return bool(refused_at) and time.monotonic() - refused_at[0] > 2.0

        self._wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            goal = ended()[0]
            return judge(
                PickRow(
                    scene=spec.scene,
                    target=spec.target,
                    mode=self.mode,
                    outcome='refused',
                    plan_time_s=float(plan.plan_time),
                    reason=self._refusal(goal),
                )
            )
        goal = self._new_goal(known, 5.0)
        if goal is not None:
            self._end_goal(goal, GOAL_END)
        return row_from_reports(spec, self.mode, report, plan)

    def _new_goal(self, known: set[bytes], seconds: float) -> bytes | None:
        """Return the id of the goal that appears in the action's status beside ``known``.

        (None after ``seconds``).
        """
        def new() -> list[bytes]:
            return [goal for goal in self.goal_status if goal not in known]

        try:
            self._wait(lambda: bool(new()), seconds, 'the goal to show in the action status')
        except PickFailure as exc:
            if exc.outcome != 'timeout':
                raise
            return None
        return new()[0]

    def _end_goal(self, goal: bytes, seconds: float) -> None:
        """Let ``goal`` end within ``seconds``, else cancel it.

        (the arm holds, the goal ends CANCELED).

        A pick reports when it is decided; its goal can run on (a missed target waits out its goal
        tolerance). The next ``~/reset`` would abort it, and an aborted goal is an error to its
        client; a cancel is not.
        """
        from action_msgs.msg import GoalInfo
        from action_msgs.srv import CancelGoal
        from unique_identifier_msgs.msg import UUID

        def ended() -> bool:
            return self.goal_status.get(goal, 0) >= 4          # SUCCEEDED 4, CANCELED 5, ABORTED 6

        try:
            self._wait(ended, seconds, 'the goal to end')
            return
        except PickFailure as exc:
            if exc.outcome != 'timeout':
                raise
        request = CancelGoal.Request(goal_info=GoalInfo(goal_id=UUID(uuid=list(goal))))
        self._call(self.cancel, request, f'{ACTION}: cancel goal {goal.hex()[:8]}')
        self._wait(ended, 10.0, f'goal {goal.hex()[:8]} to end after its cancel')

    def _refusal(self, goal: bytes) -> str:
        """Why the simulation refused a goal, from its log.

        (the planner is the client, not this tool).
        """
        label = f'goal {goal.hex()[:8]} refused'
        try:
            for line in self.children.log(SIM).read_text(errors='replace').splitlines():
                if label in line:
                    return 'the controller ' + line.split(']: ', 1)[-1]
        except OSError:
            pass
        return f'the controller ended the goal without a pick (see {self.children.log(SIM)})'

    def _vertical_pick(self, spec: PickSpec, since: float) -> PickRow:
        from builtin_interfaces.msg import Duration
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from iprompt_ros.errors import IPrompError
        from iprompt_ros.planner import IProMPPlanner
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
            return judge(
                PickRow(
                    scene=spec.scene,
                    target=spec.target,
                    mode=self.mode,
                    outcome='no_plan',
                    reason=f'no vertical approach: {exc}',
                )
            )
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
        sent = self.action.send_goal_async(goal)
        self._wait(sent.done, 10.0, 'the controller to take the goal')
        handle = sent.result()
        if handle is None or not handle.accepted:
            return judge(
                PickRow(
                    scene=spec.scene,
                    target=spec.target,
                    mode=self.mode,
                    outcome='refused',
                    reason='the controller rejected the goal',
                )
            )
        result = handle.get_result_async()
        ended: list[float] = []

        def done() -> bool:
            if self._pick_report(since) is not None:
                return True
            if result.done() and not ended:
                ended.append(time.monotonic())
            return bool(ended) and time.monotonic() - ended[0] > 2.0

        self._wait(done, self.timeout, f'the pick report of {spec.scene}')
        report = self._pick_report(since)
        if report is None:
            outcome = result.result().result
            return judge(
                PickRow(
                    scene=spec.scene,
                    target=spec.target,
                    mode=self.mode,
                    outcome='refused',
                    reason=f'the controller: error_code {outcome.error_code}: '
                           f'{outcome.error_string}',
                )
            )
        self._end_goal(bytes(handle.goal_id.uuid), GOAL_END)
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
        self._init_ros()
        try:
            self.children.start(
                RECORDER, ['-p', f'output:={self.bag.parent}', '-p', f'bag_name:={self.mode}']
            )
            try:
                self._start_nodes()
                self._wait(self._recorder_listening, 20.0, f'{RECORDER} to subscribe')
            except PickFailure as exc:
                raise SetupError(f'{self.mode}: {exc.reason}') from None
            for spec in self.specs:
                if self.stop_event.is_set():
                    raise Stopped()
                if self._not_run:
                    row = PickRow(
                        scene=spec.scene,
                        target=spec.target,
                        mode=self.mode,
                        outcome='not_run',
                        reason=self._not_run,
                    )
                else:
                    try:
                        row = self._one(spec)
                    except PickFailure as exc:
                        row = PickRow(
                            scene=spec.scene,
                            target=spec.target,
                            mode=self.mode,
                            outcome=exc.outcome,
                            reason=exc.reason,
                        )
                        if exc.restart and not self._restart(exc.reason):
                            self._not_run = self._not_run or (
                                f'not run: {MAX_RESTARTS} restarts used up, last '
                                f'after: {exc.reason}'
                            )
                    except (Stopped, SetupError):
                        raise
                    except Exception as exc:  # noqa: BLE001 - one pick's unexpected failure, not the run's
                        row = PickRow(
                            scene=spec.scene,
                            target=spec.target,
                            mode=self.mode,
                            outcome='error',
                            reason=f'{type(exc).__name__}: {exc}',
                        )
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
                self._close_ros()
            finally:
                # The publishers first; the recorder then has a moment to store what it has
                # received.
                self.children.stop(self.nodes)
                time.sleep(1.0)
                self.children.stop()
        return self.rows
