"""``allocator_node``: who of a two-arm robot's arms picks which ripe fruit (issue 13).

A node of its own, not a role of the planners: the decision needs every arm's state at once
(where each is, what it works on, who failed on what), which one place holds without the
planners agreeing with each other; and a planner that dies leaves the allocation standing, so its
arm's fruits go to the other arm. The node only wires: the decisions are
:class:`iprompt_ros.behaviour.dispatch.Dispatcher`'s.

Interface
---------
Subscribes
    ``fruits/ripe``, ``fruits/unripe`` (geometry_msgs/PoseArray in ``robot_frame``, the
    simulation's detections); per arm ``/<arm>/joint_states`` (where its gripper is) and
    ``/<arm>/pick_report`` (iprompt_msgs/PickReport: how its pick ended).
Publishes
    Per arm ``/<arm>/fruits/ripe`` and ``/<arm>/fruits/unripe``: every detection frame again (of
    the detector the fruits are named by, when another disagrees: R10), with only the fruit given
    to that arm ripe and every other fruit, ripe or not, among the unripe
    (obstacles to its planner, which plans the nearest ripe fruit). ``~/allocation``
    (iprompt_msgs/Allocation, transient local): the decisions, whenever one changes.
Calls
    Per arm ``/<arm>/planner_node/pick_next`` (std_srvs/Trigger) to start a pick, once its planner
    has had ``frames_before_pick`` frames with its fruit ripe; an arm whose service is gone (its
    planner died) is given no fruit, and a fruit given to it and not yet asked for is given back.
    So is one whose planner leaves the request unanswered, or the pick unreported (dead or
    stalled, its service still in the graph): it is given nothing until it answers again
    (``available`` false in ``~/allocation``), and the fruit is not charged.
Action client
    Per arm ``/<arm>/scara_arm_controller/follow_joint_trajectory``: an idle arm that keeps the
    other from a fruit, or has nothing left to do, is sent home
    (:func:`iprompt_ros.behaviour.dispatch.home_trajectory`: down, then the revolute joints, at
    rest at both waypoints, within the arm's velocity and acceleration limits).
Parameters
    ``arms.*``, ``allocation.*``, ``robot_frame`` (config/arms.yaml) and the planner's it models
    (``arm.*``, ``gripper.*``, ``promp.approach_offset``, ``timing.push_speed_max``,
    ``sip.cluster_radius``; config/planner.yaml); docs/parameters.md lists them. ``arms.count``
    must be 2.

Failures: a refused pick (other than "not now": a pick in progress, no fresh detections) or a
pick report that did not cut counts against that arm and fruit; ``allocation.max_attempts`` of
them and the arm leaves the fruit. No answer or no report within ``allocation.pick_timeout`` wall
seconds is the planner's failure, not the fruit's (above).

On a synchronous simulation's clock (harvester_sim_node with real_time_factor 0) the node takes
turns (:class:`~iprompt_ros.ros.lockstep.Participant`, a relay: after the planners, before the
clients): its frames, joint states, pick reports and goal answers are taken at its turns, it
allocates at every turn instead of on its wall timer, waits for the planners' answers within the
turn, and its timeouts run on the simulation's clock.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import Point, PoseArray
from iprompt_msgs.msg import Allocation, AllocationDecision, ArmActivity, PickReport
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from iprompt_ros.behaviour.allocation import REASONS, AllocationSettings, ArmModel
from iprompt_ros.behaviour.dispatch import Dispatcher, Step, home_trajectory
from iprompt_ros.config.arms import RobotArm, robot_arms
from iprompt_ros.config.params import (ALLOCATOR_NODE, PlannerNodeParams, PlannerParams,
                                       RobotArmsParams)
from iprompt_ros.errors import IPrompError
from iprompt_ros.perception.pairing import FramePairer
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.ros.callbacks import CallbackGuard, ThrottledLog
from iprompt_ros.ros.conversions import (JointStateError, arm_joint_positions, duration,
                                         pose_values, time_stamp, to_seconds)
from iprompt_ros.ros.declare import (accept_integers_for_doubles, declare_parameters,
                                     parameter_values)
from iprompt_ros.ros.lockstep import RELAY, Participant, header_stamp
from iprompt_ros.ros.node_main import run_node

#: Detection frames an arm's planner gets with its new fruit ripe before it is asked to pick: the
#: planner plans on the latest pair it holds, and the first may cross the request on the wire.
FRAMES_BEFORE_PICK = 2
#: The pick reports kept by the simulation's transient local publisher (and so the depth here).
REPORTS_DEPTH = 10


class AllocatorNode(Node):
    """Feeds a :class:`Dispatcher` from the graph and carries out its steps."""

    def __init__(self) -> None:
        super().__init__('allocator_node')
        self._log = ThrottledLog(self.get_logger(), period=5.0)
        self._guard = guard = CallbackGuard(self._log)
        accept_integers_for_doubles(self)
        declare_parameters(self, ALLOCATOR_NODE)   # iprompt_ros/config/params.py, config/*.yaml
        robot = RobotArmsParams.from_flat(parameter_values(
            self, [s.name for s in RobotArmsParams.specs()]))
        planner = PlannerParams.from_flat(parameter_values(
            self, [s.name for s in ALLOCATOR_NODE.parts[1].specs()]), base=PlannerParams.default())
        if robot.arms.count != 2:
            raise IPrompError('allocator_node allocates between the two arms of a two-arm robot: '
                              f'arms.count must be 2, got {robot.arms.count}')
        self.robot_frame = robot.robot_frame
        self.arms: list[RobotArm] = robot_arms(robot.arms, planner)
        models = [ArmModel(a.name, a.mount, ScaraKinematics(a.arm)) for a in self.arms]
        self.kinematics = [m.kinematics for m in models]
        allocation = robot.allocation
        # an arm standing idle pushes no fruit: only the working arm's pushes (a cluster radius)
        # eat into the gap the controller keeps
        settings = AllocationSettings(allocation.separation, allocation.max_attempts,
                                      planner.promp.approach_offset, planner.timing.push_speed_max,
                                      allocation.pick_overhead,
                                      allocation.separation - planner.sip.cluster_radius)
        self.dispatcher = Dispatcher(models, settings, gate=planner.sip.cluster_radius,
                                     timeout=allocation.pick_timeout,
                                     frames_before_pick=FRAMES_BEFORE_PICK)
        self._joints: list[np.ndarray | None] = [None] * len(self.arms)
        # node clock when pick_next was called; a report before this node's first call is not its
        # pick (another run's, from the publisher's transient local history)
        self._asked_at = [float('inf')] * len(self.arms)
        # two detectors' arrays interleave (R10): each paired with its own stamp's partner
        self._pairs: FramePairer[PoseArray] = FramePairer()
        self._published: tuple | None = None
        self.frames_refused = 0

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=REPORTS_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        # Its turns on a synchronous simulation's clock. At a turn: goal answers (rank 0), the
        # arms' states, their pick reports, then the frames.
        self._sync = sync = Participant(self, RELAY, log=self._log)
        sync.on_turn = guard(self._on_timer)
        for topic, callback in (('fruits/ripe', self._on_ripe),
                                ('fruits/unripe', self._on_unripe)):
            sync.subscribe(PoseArray, topic, guard(callback), reliable, rank=3,
                           stamp=header_stamp, latest=True)
        self._ripe_pubs, self._unripe_pubs, self._picks, self._homes = [], [], [], []
        action = PlannerNodeParams.default().action_name    # the single arm's, namespaced below
        for a, arm in enumerate(self.arms):
            self._ripe_pubs.append(sync.output(self.create_publisher(
                PoseArray, arm.topic('fruits/ripe'), reliable)))
            self._unripe_pubs.append(sync.output(self.create_publisher(
                PoseArray, arm.topic('fruits/unripe'), reliable)))
            sync.subscribe(JointState, arm.topic('joint_states'),
                           guard(lambda m, a=a: self._on_joint_state(a, m)), reliable, rank=1,
                           state=True, stamp=header_stamp, latest=True)
            sync.subscribe(PickReport, arm.topic('pick_report'),
                           guard(lambda m, a=a: self._on_pick_report(a, m)), latched, rank=2,
                           stamp=header_stamp)
            self._picks.append(self.create_client(Trigger, arm.topic('planner_node/pick_next')))
            self._homes.append(ActionClient(self, FollowJointTrajectory, arm.topic(action)))
        decisions = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._report_pub = sync.output(self.create_publisher(Allocation, '~/allocation',
                                                             decisions))
        # Steady time: the timeouts are wall seconds, whatever the simulation's clock does (on a
        # synchronous clock the turns allocate instead, on the simulation's time).
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(allocation.period, guard(self._on_wall_timer), clock=self._steady)
        sync.announce()
        self.get_logger().info(f'allocating between {", ".join(a.name for a in self.arms)} '
                               f'in {self.robot_frame}')

    # -- inputs -----------------------------------------------------------------------------------
    def _on_ripe(self, message: PoseArray) -> None:
        self._on_array('ripe', message)

    def _on_unripe(self, message: PoseArray) -> None:
        self._on_array('unripe', message)

    def _on_array(self, kind: str, message: PoseArray) -> None:
        pair = self._pairs.add(kind, to_seconds(message.header.stamp), message)
        if pair is not None:
            self._on_frame(*pair)

    def _on_frame(self, ripe: PoseArray, unripe: PoseArray) -> None:
        """Take a ripe and an unripe array of one stamp: a frame to follow the fruits by.

        Each arm's planner is given the frame too, when it is of the detector the fruits were
        named by (:attr:`iprompt_ros.behaviour.fruit_names.Naming.reference`).
        """
        if ripe.header.frame_id != self.robot_frame or unripe.header.frame_id != self.robot_frame:
            self.frames_refused += 1
            self._log('warning', f'detections refused: in frame {ripe.header.frame_id!r} / '
                                 f'{unripe.header.frame_id!r}, expected {self.robot_frame!r}')
            return
        ripe_poses = pose_values(ripe.poses)
        if not np.isfinite(ripe_poses).all():
            self.frames_refused += 1
            self._log('warning', 'detections refused: a ripe pose is not finite')
            return
        naming = self.dispatcher.observe(ripe_poses[:, :3])
        warning = naming.warning(self.dispatcher.gate)
        if warning:
            self._log('warning', warning)
        if not naming.reference:
            return
        index = {f: i for i, f in enumerate(self.dispatcher.fruits)}     # in the frame's order
        for a in range(len(self.arms)):
            mine = {index[f] for f in self.dispatcher.ripe_for(a) if f in index}
            header = Header(stamp=ripe.header.stamp, frame_id=ripe.header.frame_id)
            self._sync.publish(self._ripe_pubs[a], PoseArray(header=header, poses=[
                ripe.poses[i] for i in sorted(mine)]))
            self._sync.publish(self._unripe_pubs[a], PoseArray(
                header=header,
                poses=list(unripe.poses) + [p for i, p in enumerate(ripe.poses) if i not in mine]))
            self.dispatcher.frame_sent(a)

    def _on_joint_state(self, a: int, message: JointState) -> None:
        try:
            q = arm_joint_positions(message.name, message.position, message.velocity,
                                    message.effort, self.arms[a].arm.joint_names)
        except JointStateError as exc:
            self._log('warning', f'{self.arms[a].name} joint_states refused: {exc}')
            return
        self._joints[a] = q
        self.dispatcher.set_position(a, self.kinematics[a].forward(q)[0] + self.arms[a].mount)

    def _on_pick_report(self, a: int, report: PickReport) -> None:
        # The publisher is transient local: reports of picks before this one's request (another
        # run's) arrive too, and are not this pick's.
        stamp = to_seconds(report.header.stamp)
        task = self.dispatcher.tasks[a]
        if stamp + 1e-9 < self._asked_at[a]:
            return
        self.get_logger().info(f'{self.arms[a].name} pick report ({task.activity} {task.fruit}): '
                               f'{report.outcome} {report.target_id}')
        self.dispatcher.reported(a, bool(report.success))
        self._allocate()

    def _sim_now(self) -> float:
        now = self._sync.now()
        return now if now is not None else self.get_clock().now().nanoseconds * 1e-9

    def _wall(self) -> float:
        """Return the timeouts' clock: wall time, or the simulation's on a synchronous clock."""
        now = self._sync.now()
        return now if now is not None else time.monotonic()

    # -- allocating -------------------------------------------------------------------------------
    def _on_wall_timer(self) -> None:
        if not self._sync.synchronous:
            self._on_timer()

    def _on_timer(self) -> None:
        for a, client in enumerate(self._picks):
            self.dispatcher.set_available(a, client.service_is_ready())
        self._allocate()

    def _allocate(self) -> None:
        step = self.dispatcher.step(self._sim_now(), self._wall())
        for a in step.pick:
            self._ask(a)
        for a in step.home:
            self._send_home(a)
        self._publish(step)

    def _ask(self, a: int) -> None:
        self._asked_at[a] = self._sim_now()
        self._sync.call(self._picks[a], Trigger.Request(),
                        self._guard(lambda f, a=a: self._on_answer(a, f)))

    def _on_answer(self, a: int, future) -> None:
        answer = future.result()
        fruit = self.dispatcher.tasks[a].fruit
        if answer is None:      # the turn's wait for it ran out: a dead or stalled planner
            self.get_logger().warning(f'{self.arms[a].name} pick_next for {fruit}: no answer; '
                                      'its arm is given nothing until its planner answers again')
            self.dispatcher.unanswered(a)
            self._allocate()
            return
        line = f'{self.arms[a].name} pick_next for {fruit}: {answer.message}'
        if answer.success:      # one call site per severity (rclpy)
            self.get_logger().info(line)
        else:
            self.get_logger().warning(line)
        self.dispatcher.answered(a, answer.success, answer.message, self._wall())
        self._allocate()

    def _send_home(self, a: int) -> None:
        arm, client, q = self.arms[a], self._homes[a], self._joints[a]
        if q is None or not client.server_is_ready():
            self._log('warning', f'{arm.name} cannot go home: no joint_states or no controller')
            self.dispatcher.homed(a)
            return
        times, positions = home_trajectory(self.kinematics[a], q)
        points = [JointTrajectoryPoint(positions=[float(v) for v in p], velocities=[0.0] * 3,
                                       time_from_start=duration(float(t)))
                  for t, p in zip(times, positions)]
        goal = FollowJointTrajectory.Goal(trajectory=JointTrajectory(
            joint_names=list(arm.arm.joint_names), points=points))
        self.get_logger().info(f'{arm.name} goes home ({times[-1]:.2f} s)')
        uuid = self._sync.goal_uuid()
        client.send_goal_async(goal, goal_uuid=uuid).add_done_callback(self._sync.answer(
            'response', uuid, self._guard(lambda f, a=a: self._on_home_goal(a, f))))

    def _on_home_goal(self, a: int, future) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            self._log('warning', f'{self.arms[a].name}: the move home was rejected')
            self.dispatcher.homed(a)
            return
        self._sync.expect_result(handle.goal_id)
        handle.get_result_async().add_done_callback(self._sync.answer(
            'result', handle.goal_id, self._guard(lambda f, a=a: self._on_home_result(a, f))))

    def _on_home_result(self, a: int, future) -> None:
        result = future.result().result
        if result.error_code != 0:
            self._log('warning', f'{self.arms[a].name}: the move home ended with error '
                                 f'{result.error_code} {result.error_string}')
        self.dispatcher.homed(a)

    # -- the report -------------------------------------------------------------------------------
    def _publish(self, step: Step) -> None:
        """``~/allocation`` when a decision or an arm's activity changed since the last one."""
        dispatcher = self.dispatcher
        arms = [(arm.name, task.activity, dispatcher.ready(a), task.fruit, task.picked,
                 task.failed) for a, (arm, task) in enumerate(zip(self.arms, dispatcher.tasks))]
        decisions = [(d.fruit_id, d.reason, d.arm, d.new) for d in step.decisions]
        signature = (tuple(arms), tuple(decisions), len(dispatcher.picked), step.finished)
        if signature == self._published:
            return
        self._published = signature
        failures: dict[str, int] = {}
        for (_, fruit), count in dispatcher.failures.items():
            failures[fruit] = failures.get(fruit, 0) + count
        fruits = dispatcher.fruits
        message = Allocation(header=Header(stamp=time_stamp(self._sim_now()),
                                           frame_id=self.robot_frame),
                             picked=list(dispatcher.picked), finished=step.finished)
        for a, (name, activity, available, fruit, picked, failed) in enumerate(arms):
            message.arms.append(ArmActivity(
                name=name, activity=activity, available=available, fruit_id=fruit,
                position=_point(dispatcher.positions[a]), picked=picked, failed=failed))
        for d in step.decisions:
            task = next((t for t in dispatcher.tasks if t.fruit == d.fruit_id), None)
            where = fruits.get(d.fruit_id, task.target if task is not None else None)
            message.decisions.append(AllocationDecision(
                fruit_id=d.fruit_id, position=_point(where), reason=REASONS.index(d.reason),
                arm=d.arm, finish=d.finish, started=d.new, failures=failures.get(d.fruit_id, 0)))
        self._sync.publish(self._report_pub, message)

    def destroy_node(self) -> None:
        self._sync.leave()
        super().destroy_node()


def _point(value) -> Point:
    if value is None:
        return Point(x=float('nan'), y=float('nan'), z=float('nan'))
    x, y, z = (float(v) for v in value)
    return Point(x=x, y=y, z=z)


def main(args: list[str] | None = None) -> int:
    return run_node('allocator_node', AllocatorNode, (IPrompError, ParameterException), args)


if __name__ == '__main__':
    sys.exit(main())
