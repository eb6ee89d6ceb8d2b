"""The ROS graph of one evaluation lane: its node processes, and this process's side of it.

:class:`LaneGraph` starts ``harvester_sim_node`` and ``planner_node`` (not for ``vertical``) as
processes (:mod:`iprompt_ros.graph`) on the lane's own domain, restarts them after a death or a
timeout, and holds the rclpy node, executor, :class:`~iprompt_ros.graph.HarvesterClient` and
service and action clients of this process there. Its waits fail the pick under way
(:class:`PickFailure`) when a node dies or time runs out, and stop the lane (:class:`Stopped`) when
the user interrupts the run.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Callable, Sequence

from iprompt_ros.evaluation.picks import CLOSED_LOOP, SetupError
from iprompt_ros.graph import HarvesterClient, Processes, node_env
from iprompt_ros.sim.params import SimParams

#: How many times a mode's simulation and planner are restarted after a death or a timeout.
MAX_RESTARTS = 3
#: Wall seconds for the nodes to come up.
START_TIMEOUT = 60.0
SIM, PLANNER, RECORDER = 'harvester_sim_node', 'planner_node', 'run_recorder_node'
ACTION = f'/{SimParams.default().controller_name}/follow_joint_trajectory'


class PickFailure(Exception):
    """The pick under way cannot be completed.

    ``outcome`` is one of the harness outcomes or ``refused``.
    """

    def __init__(self, outcome: str, reason: str, restart: bool = False) -> None:
        super().__init__(reason)
        self.outcome, self.reason, self.restart = outcome, reason, restart


class Stopped(Exception):
    """The user interrupted the run."""


class Children:
    """The node processes of one mode (:class:`~iprompt_ros.graph.Processes`), a log per start."""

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
        """Stop the nodes: SIGINT, then SIGKILL after ``grace`` s.

        SIGINT is the nodes' clean exit; the recorder finishes its bag.
        """
        self.processes.stop(names, grace)


class LaneGraph:
    """The node processes of one mode on ``domain``, and a node of this process among them.

    Parameters
    ----------
    mode : str
        ``vertical`` runs the simulation alone (the lane sends its own goals), the other modes the
        planner too, pushing for ``iprompt`` and ``iprompt_closed``, its closed loop on for
        ``iprompt_closed``.
    first_scene : str
        The scene the simulation starts with.
    log_dir : Path
        A log file per node start.
    stop : threading.Event
        Set when the user interrupts the run: a wait then raises :class:`Stopped`.
    """

    def __init__(self, mode: str, first_scene: str, domain: int, log_dir: Path,
                 stop: threading.Event, arguments: dict[str, list[str]] | None = None) -> None:
        self.mode, self.first_scene, self.domain, self.stop_event = mode, first_scene, domain, stop
        # more ROS arguments per node (what the planner is told: ros_arguments of a perception)
        self.arguments = dict(arguments or {})
        self.children = Children(log_dir, node_env(domain, localhost=False, source_tree=False))
        self.nodes = (SIM,) if mode == 'vertical' else (SIM, PLANNER)
        self.pushing = mode in ('iprompt', CLOSED_LOOP)
        self.restarts = 0

    # ROS set-up ----------------------------------------------------------------------------------
    def open(self) -> None:
        import rclpy
        from control_msgs.action import FollowJointTrajectory
        from rcl_interfaces.srv import SetParameters
        from rclpy.action import ActionClient
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import SetBool, Trigger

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
        client = self.harvester.client
        self.set_parameters = client(SetParameters, f'/{SIM}/set_parameters')
        self.planner_parameters = client(SetParameters, f'/{PLANNER}/set_parameters')
        self.reset = client(Trigger, f'/{SIM}/reset')
        self.pick_next = client(Trigger, f'/{PLANNER}/pick_next')
        self.set_pushing = client(SetBool, f'/{PLANNER}/set_pushing')
        self.action = ActionClient(self.node, FollowJointTrajectory, ACTION)

    def send_goal(self, goal):
        """Send a goal of the lane's own (the clock waits for it); the future of its handle."""
        lockstep = self.harvester.lockstep
        uuid = lockstep.goal_uuid()
        future = self.action.send_goal_async(goal, goal_uuid=uuid)
        future.add_done_callback(lockstep.answer('response', uuid, lambda f: None))
        return future

    def result_of(self, handle):
        """Return the future of the result of the lane's own goal ``handle``."""
        lockstep = self.harvester.lockstep
        lockstep.expect_result(handle.goal_id)
        future = handle.get_result_async()
        future.add_done_callback(lockstep.answer('result', handle.goal_id, lambda f: None))
        return future

    def close(self) -> None:
        try:
            self.harvester.close()
            self.action.destroy()
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()

    # waiting -------------------------------------------------------------------------------------
    def _abort(self, what: str) -> None:
        """Raise Stopped when the user interrupts, PickFailure when a node has died."""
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

    def wait(self, condition: Callable[[], bool], seconds: float, what: str,
             between: Callable[[], None] | None = None, graph: bool = False) -> None:
        """Wait on the simulation until ``condition()``.

        ``graph``: wait for a node or a service instead, the simulation's clock standing still
        (:meth:`HarvesterClient.wait_graph`). PickFailure on a dead node or after ``seconds``;
        ``between`` is called on every pass too.
        """
        def abort() -> None:
            self._abort(what)
            if between is not None:
                between()

        waiting = self.harvester.wait_graph if graph else self.harvester.wait
        if not waiting(condition, seconds, abort):
            # where this lane stood on the simulation's clock: a wait that should have ended
            raise PickFailure(
                'timeout', f'timed out after {seconds:g} s waiting for {what} '
                f'({self.harvester.lockstep.describe()})', restart=True
            )

    @property
    def synchronous(self) -> bool:
        """Whether the simulation's clock gives this lane turns.

        It stands still while the lane acts.
        """
        return self.harvester.lockstep.synchronous

    def pause(self, seconds: float, what: str) -> None:
        """Let ``seconds`` pass: on a synchronous clock the next detection frame instead."""
        if self.synchronous:
            self.wait(self.harvester.wait_frames_condition(1), seconds + 10.0, what)
            return
        until = time.monotonic() + seconds
        self.wait(lambda: time.monotonic() >= until, seconds + 1.0, what)

    def call(self, client, request, what: str, seconds: float = 20.0, resend: float | None = None):
        """Call a service; an idempotent one is asked again while it does not answer.

        It is asked again every ``resend`` s.

        A node killed outright stays in the graph until its lease runs out, so a request can go to
        that ghost (and be lost) before the restarted node is matched.
        """
        if not client.service_is_ready():
            self.wait(client.service_is_ready, seconds, f'service {client.srv_name}', graph=True)
        futures = [client.call_async(request)]
        sent = [time.monotonic()]

        def again() -> None:
            if resend is not None and time.monotonic() - sent[0] >= resend:
                futures.append(client.call_async(request))
                sent[0] = time.monotonic()

        # the service answers at once: the simulation's clock stands still meanwhile
        self.wait(lambda: any(f.done() for f in futures), seconds, what, between=again,
                  graph=True)
        self.harvester.lockstep.called(client.srv_name)
        future = next(f for f in futures if f.done())
        for other in futures:
            if other is not future:
                client.remove_pending_request(other)
        if future.result() is None:
            raise PickFailure('error', f'{what}: {future.exception()}', restart=True)
        return future.result()

    # nodes ---------------------------------------------------------------------------------------
    def start_nodes(self) -> None:
        # The first scene from the start: an empty world makes the planner log every empty
        # detection pair.
        # the simulation's clock starts once this lane (and its planner) take turns
        participants = [self.node.get_fully_qualified_name()] + (
            [f'/{PLANNER}'] if PLANNER in self.nodes else [])
        self.children.start(SIM, ['-p', 'real_time_factor:=0.0', '-p', 'gui:=false',
                                  '-p', f'scene:={self.first_scene}',
                                  '-p', f'sync.wait_for:={",".join(participants)}',
                                  *self.arguments.get(SIM, [])])
        if PLANNER in self.nodes:
            self.children.start(
                PLANNER,
                [
                    '-p',
                    'use_sim_time:=true',
                    '-p',
                    'plan_on_detections:=false',
                    '-p',
                    'detections_reliability:=reliable',
                    '-p',
                    f'sip.pushing:={"true" if self.pushing else "false"}',
                    '-p',
                    f'closed_loop.enabled:={"true" if self.mode == CLOSED_LOOP else "false"}',
                    *self.arguments.get(PLANNER, []),
                ],
            )
        self.wait(self.reset.service_is_ready, START_TIMEOUT, f'{SIM} to come up', graph=True)
        self.wait(self.set_parameters.service_is_ready, START_TIMEOUT, f'{SIM} parameters',
                  graph=True)
        from std_srvs.srv import Trigger
        # it serves
        self.call(self.reset, Trigger.Request(), f'{SIM}/reset', START_TIMEOUT, resend=2.0)
        if PLANNER in self.nodes:
            self.wait(self.pick_next.service_is_ready, START_TIMEOUT, f'{PLANNER} to come up',
                      graph=True)
            from std_srvs.srv import SetBool
            answer = self.call(self.set_pushing, SetBool.Request(data=self.pushing),
                               f'{PLANNER}/set_pushing', resend=2.0)
            if not answer.success:
                raise SetupError(f'{PLANNER} refused set_pushing: {answer.message}')
        else:
            self.wait(lambda: self.action.server_is_ready(), START_TIMEOUT,
                      f'the action server {ACTION}', graph=True)
        if not self.harvester.wait_participants(participants, START_TIMEOUT):
            raise PickFailure('error', f'{", ".join(participants)} did not join the '
                              'simulation\'s clock', restart=True)

    def restart(self, reason: str) -> str:
        """Restart the nodes after ``reason``; '' when they are back, else why no pick can run."""
        if self.restarts >= MAX_RESTARTS:
            return f'not run: {MAX_RESTARTS} restarts used up, last after: {reason}'
        self.restarts += 1
        self.children.stop(self.nodes)
        try:
            self.start_nodes()
        except PickFailure as exc:
            self.restarts = MAX_RESTARTS
            return f'the nodes did not come back after {reason}: {exc.reason}'
        return ''

    def recorder_listening(self) -> bool:
        return any(info.node_name == RECORDER
                   for info in self.node.get_subscriptions_info_by_topic(f'/{SIM}/pick_report'))
