"""``planner_node``: fruit detections in, I-ProMP joint trajectories out, through an action.

Interface
---------
Subscribes
    ``fruits/ripe``, ``fruits/unripe`` (geometry_msgs/PoseArray, pose convention of
    docs/paper-reading.md): each array is paired with the other kind's of the nearest stamp
    within ``sync_tolerance`` (:class:`~iprompt_ros.perception.pairing.FramePairer`, the last 8 of
    each kind kept), and the pair is planned. Best effort, depth 1, so both sensor-data
    (``qos_profile_sensor_data``) and reliable publishers connect (``detections_reliability``
    reliable: nothing is lost of a reliable publisher, as a synchronous clock wants). Detections in
    ``frame_id`` are used as they are; in ``detection_frame``, through the static transform
    ``detection_translation`` / ``detection_rotation`` (that frame's pose in ``frame_id``, as tf
    gives it); in any other frame, through tf2 where it is installed; else they are refused with
    the reason.
    ``joint_states`` (sensor_msgs/JointState): where the arm is, so where the next pick starts
    (without it, the last pick's target, as in the paper's cyclic picking). With ``/clock`` (only
    with use_sim_time) and the action feedback, a sign that the controller lives: a goal without
    any for ``feedback_timeout`` wall seconds fails (CONTROLLER_LOST).
Publishes
    ``planned_trajectory`` (trajectory_msgs/JointTrajectory, transient local), ``planned_path``
    (visualization_msgs/MarkerArray, transient local), ``~/plan_report`` (iprompt_msgs/PlanReport:
    SIP's decisions, pushes, via-points, plan time, the detections planned on, the ``scene``
    parameter's label, the node's counters).
Action server
    ``~/pick`` (iprompt_msgs/action/Pick): a target, the next ripe fruit, or all of them; feedback
    (phase, re-plans, the PlanReport's stamp), a result with an error code and the reason, from the
    controller's result and the gripper's report (``gripper/report``, iprompt_msgs/GripperReport,
    awaited ``gripper_timeout`` s); cancelable and preemptible as joint_trajectory_controller's
    goals (:mod:`iprompt_ros.ros.pick_action`).
Services
    ``~/pick_next``, ``~/pick_all`` (std_srvs/Trigger; they answer once the pick is sent, and say
    nothing of its end: ``~/pick`` does), ``~/set_pushing`` (std_srvs/SetBool). The
    picking services serialise: while a pick runs, or pick_all has picks left, either is refused
    with the reason; a pick plans only on detections stamped after the last pick ended (pick_next
    waits up to ``detections_timeout`` for them, and up to ``server_timeout`` for the action
    server, without blocking the node).
Action client
    control_msgs/action/FollowJointTrajectory on ``action_name`` (read-only). A pick succeeded only
    if its goal SUCCEEDED with error_code SUCCESSFUL.
Parameters
    Every planner parameter of ``config/planner.yaml`` (dotted names, ranges enforced, validated
    together on every change: a set is accepted only if the planner it makes is within the plan
    budget and plans the reference scenes within ``plan_tolerance``; ``arm.home_position`` is
    read-only), plus the node's own (``config/planner_node.yaml``); docs/parameters.md lists them
    all.

Every callback is guarded (:mod:`iprompt_ros.ros.callbacks`): an error inside one is logged
(throttled), counted (``callback_errors`` in each plan report) and answered, and the node keeps
serving. Refused inputs (detections, joint states, parameters, plans) are logged throttled by kind
and counted.

On a synchronous simulation's clock (harvester_sim_node with real_time_factor 0) the node takes
turns (:class:`~iprompt_ros.ros.lockstep.Participant`): its detections, joint_states and goal
answers are taken at its turns, its decisions are stamped with the turn's time, and a pick request
never waits (the clock stands still while it is served): one that would wait for fresh detections
or for the action server is refused with the reason, to be asked again after the next frame. A
goal starts ``answer_time`` (or the plan's measured time) after the moment it was asked for.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray
from iprompt_msgs.msg import GripperReport, PlanReport
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory
from vision_msgs.msg import Detection3DArray
from visualization_msgs.msg import MarkerArray

from iprompt_ros.bag.cdr import CdrError, encode_joint_trajectory
from iprompt_ros.behaviour.closed_loop import ClosedLoop
from iprompt_ros.behaviour.pick_outcome import NO_PLAN, REFUSED
from iprompt_ros.behaviour.pick_sequence import PickSequence
from iprompt_ros.behaviour.plan_checks import (build_planner, check_quality, plan_budget,
                                               reference_scenes)
from iprompt_ros.config.params import PLANNER_NODE, PlannerParams
from iprompt_ros.errors import IPrompError
from iprompt_ros.perception.pairing import FramePairer
from iprompt_ros.perception.tracker import FruitTracker
from iprompt_ros.planning.picking import Plan, next_target
from iprompt_ros.planning.scene import Scene
from iprompt_ros.ros.awaiting import until
from iprompt_ros.ros.callbacks import CallbackGuard, ThrottledLog, service_failed
from iprompt_ros.ros.conversions import (JointStateError, arm_joint_positions,
                                         arm_joint_velocities, joint_trajectory, path_markers,
                                         time_stamp, to_seconds)
from iprompt_ros.ros.declare import (accept_integers_for_doubles, change_key, declare_parameters,
                                     planner_parameters, reader)
from iprompt_ros.ros.detections import (Detections, decode_detections, in_planning_frame,
                                        scene_of_pair, tf_buffer, tracked_scene)
from iprompt_ros.ros.lockstep import PLANNER, Participant, header_stamp, raw_stamp
from iprompt_ros.ros.node_main import run_node
from iprompt_ros.ros.parameter_changes import check_change, check_failed, static_transform
from iprompt_ros.ros.pick_action import PickActions, gripper_event
from iprompt_ros.ros.reports import plan_report, uncertainty
from iprompt_ros.ros.trajectory_client import TrajectoryClient

#: History of the latched planned_trajectory publisher. Depth 1 lost plans: a reliable keep-last
#: writer drops a sample as soon as a newer one comes, so a subscriber that missed it on the wire
#: (a recorder on a busy machine) could never get it resent. 10 covers the plans made while a
#: resend is asked for (milliseconds on one host); late joiners get up to this many, the newest
#: last.
TRAJECTORY_HISTORY = 10


class PlannerNode(Node):
    """Plans on the latest detections and picks ripe fruits one after another (the action)."""

    def __init__(self, **node_options) -> None:
        super().__init__('planner_node', **node_options)
        self._log = ThrottledLog(self.get_logger(), period=5.0)
        self._guard = CallbackGuard(self._log)
        accept_integers_for_doubles(self)       # table_top_z:=1 is an integer to ROS
        self._value = reader(self)              # a parameter's current value, the one way
        defaults = PlannerParams.default()
        declare_parameters(self, PLANNER_NODE)  # config/params.py (declared), config/planner*.yaml
        self._references = reference_scenes()
        self._params = planner_parameters(self, defaults)
        self._planner = build_planner(
            self._params, plan_budget(self._value), self._value('plan_tolerance'), self._references
        )
        self._transform = static_transform(self._value, self._params.frame_id)
        # a change is checked (the planner it makes is built and tried), then applied once set
        self._accepted: tuple | None = None   # (change_key, params, planner, transform)
        self.add_on_set_parameters_callback(
            self._guard(self._on_set_parameters, on_error=check_failed)
        )
        self.add_post_set_parameters_callback(self._guard(self._on_parameters_set))

        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._pairs: FramePairer[Detections] = FramePairer()
        self._scene: Scene | None = None
        self._scene_stamp = None                  # header stamp of the pair self._scene came from
        # the arm's joint positions and velocities (None: not sent), from the last usable state
        self._joints: np.ndarray | None = None
        self._joint_velocities: np.ndarray | None = None
        self._joint_states_seen = False
        guard = self._guard
        # Its turns on a synchronous simulation's clock (none on a real robot).
        self._sync = Participant(self, PLANNER, log=self._log)
        # Raw: the poses are decoded straight into one numpy array (a PoseArray of 100,000 poses
        # would otherwise be 100,000 Python objects before it could even be refused).
        # Best effort matches both sensor-data (best-effort) and reliable publishers; a reliable
        # subscription never matches a camera driver's sensor-data publisher (nothing delivered, a
        # QoS warning). Depth 1: only the latest array of each is planned on, a queue would hand
        # out stale ones.
        # At a turn: the goal answers (rank 0), the arm's state, then the detections by stamp.
        detections = QoSProfile(depth=1, reliability=(
            ReliabilityPolicy.RELIABLE if self._value('detections_reliability') == 'reliable'
            else ReliabilityPolicy.BEST_EFFORT))
        # detection3d: a detector's arrays fused per fruit over frames (perception.tracker)
        self._tracker = FruitTracker(self._params.tracking)
        if self._value('detections_input') == 'detection3d':
            self._sync.subscribe(Detection3DArray, 'detections', guard(self._on_detections),
                                 detections, rank=2, stamp=header_stamp, latest=True)
        else:
            for topic, on_detections in (('fruits/ripe', self._on_ripe),
                                         ('fruits/unripe', self._on_unripe)):
                self._sync.subscribe(PoseArray, topic, guard(on_detections), detections, rank=2,
                                     stamp=raw_stamp, latest=True, raw=True)
        self._tf, self._tf_listener = tf_buffer(self)
        self._sync.subscribe(JointState, 'joint_states', guard(self._on_joint_state), latest,
                             rank=1, state=True, stamp=header_stamp, latest=True)
        if self._value('use_sim_time'):
            self.create_subscription(
                ClockMessage, '/clock', guard(self._on_clock), qos_profile_sensor_data
            )
        history = QoSProfile(depth=TRAJECTORY_HISTORY, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._trajectory_pub = self.create_publisher(JointTrajectory, 'planned_trajectory',
                                                     history)
        self._path_pub = self.create_publisher(MarkerArray, 'planned_path', latched)
        self._report_pub = self._sync.output(
            self.create_publisher(PlanReport, '~/plan_report', 10))
        self._picks = PickSequence(self._params.arm.home_position)
        self._goals = TrajectoryClient(
            self, self._value('action_name'), guard, lambda: self._value('feedback_timeout'),
            on_accepted=lambda: self._picks.accepted(self._now()), on_done=self._finish,
            participant=self._sync, on_refused=self._picks.refused)
        # Reentrant: a pick request waiting for the server or for fresh detections must not hold
        # back the next request (which is refused at once) nor, in the default group, every other
        # callback.
        picking = ReentrantCallbackGroup()
        for name, callback in (('~/pick_next', self._on_pick_next),
                               ('~/pick_all', self._on_pick_all)):
            self.create_service(Trigger, name, guard(callback, on_error=service_failed),
                                callback_group=picking)
        self.create_service(
            SetBool, '~/set_pushing', guard(self._on_set_pushing, on_error=service_failed)
        )
        self._actions = PickActions(self, '~/pick', self._on_pick_goal, self._cancel_pick,
                                    lambda: self._value('gripper_timeout'), picking)
        self._sync.subscribe(GripperReport, 'gripper/report',
                             guard(lambda m: self._actions.gripper(gripper_event(m))),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                             rank=1, stamp=header_stamp)
        self.create_timer(0.05, guard(self._actions.check),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._plan_stamp = None                   # header.stamp of the last plan published

        self._markers_sent = -1e9
        self.rejected = 0                         # detection pairs refused (each logged, why)
        self.planned = 0
        self.unplannable = 0                      # valid detections the planner found no plan for
        self.plans_refused = 0                    # ... of which plans beyond plan_tolerance
        self.joint_states_refused = 0
        self.parameters_refused = 0
        self.last_reason = ''
        self.last_plan: Plan | None = None
        self.replans = 0                          # re-plans sent by the closed loop
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)    # for waits within callbacks
        self._sync.announce()
        self.get_logger().info(f'planning for {self._params.frame_id}; executing on '
                               f'{self._value("action_name")}')

    @property
    def callback_errors(self) -> int:
        """Errors caught at the callbacks' boundary so far (each logged, throttled)."""
        return self._guard.errors

    @property
    def lost_goals(self) -> int:
        """Goals given up on: no word from their controller (CONTROLLER_LOST)."""
        return self._goals.lost

    @property
    def counters(self) -> dict[str, int]:
        """Return the counters every plan report carries (PlanReport fields of the same names)."""
        return {
            'callback_errors': self.callback_errors,
            'detections_refused': self.rejected,
            'joint_states_refused': self.joint_states_refused,
            'plans_refused': self.plans_refused,
            'parameters_refused': self.parameters_refused,
        }

    # -- parameters -------------------------------------------------------------------------------
    def _now(self) -> float:
        """Return the node's clock, in seconds: the turn's time on a synchronous clock."""
        now = self._sync.now()
        return now if now is not None else self.get_clock().now().nanoseconds * 1e-9

    def _on_set_parameters(self, changes):
        """Check a set (nothing changes yet): its planner within budget, planning the references.

        And the detection_frame transform it gives is one (:func:`check_change`). What it builds
        is kept for :meth:`_on_parameters_set`, which applies it once ROS has set the values.
        """
        self._accepted = None
        result, updated, planner, transform = check_change(self._params, self._transform, changes,
                                                           self._value, self._references)
        if not result.successful:
            self.parameters_refused += 1
            self._log('warning', f'parameter change refused: {result.reason}')
            return result
        self._accepted = (change_key(changes), updated, planner, transform)
        return result

    def _on_parameters_set(self, changes) -> None:
        """Apply the set :meth:`_on_set_parameters` accepted, now that ROS holds its values."""
        accepted, self._accepted = self._accepted, None
        if accepted is None or accepted[0] != change_key(changes):
            return                  # not the set that was checked: nothing of it to apply
        _, updated, planner, self._transform = accepted
        if any(change.name == 'scene' for change in changes):
            self._tracker.reset()           # a new scene: its fruits are none of the old ones
        if updated is not None:
            if updated.arm.joint_names != self._params.arm.joint_names:
                # read for other joints: wait for a state naming these
                self._joints = self._joint_velocities = None
            if updated.tracking != self._params.tracking:
                self._tracker = FruitTracker(updated.tracking)
            self._params, self._planner = updated, planner

    # -- detections -------------------------------------------------------------------------------
    def _on_ripe(self, data: bytes) -> None:
        self._on_array('ripe', self._decode(data, 'ripe'))

    def _on_unripe(self, data: bytes) -> None:
        self._on_array('unripe', self._decode(data, 'unripe'))

    def _on_array(self, kind: str, detections: Detections | None) -> None:
        if detections is None:
            return
        self._pairs.tolerance = self._value('sync_tolerance')
        pair = self._pairs.add(kind, to_seconds(detections.stamp), detections)
        if pair is not None:
            self._try_scene(*pair)

    def _decode(self, data: bytes, label: str) -> Detections | None:
        try:
            return decode_detections(data, self._value('max_fruits'))
        except CdrError as exc:
            self._refuse(f'{label} detections: {exc}')
            return None

    def _in_planning_frame(self, detections: Detections, label: str) -> np.ndarray:
        return in_planning_frame(
            detections, label, self._params.frame_id, self._transform, self._tf
        )

    def _refuse(self, reason: str) -> None:
        self.rejected += 1
        self.last_reason = f'detections rejected: {reason}'
        self._log('warning', self.last_reason)

    def _on_joint_state(self, message: JointState) -> None:
        # the controller's process is alive, whatever it sends
        self._goals.heard()
        self._joint_states_seen = True
        try:
            self._joints = arm_joint_positions(message.name, message.position, message.velocity,
                                               message.effort, self._params.arm.joint_names)
            self._joint_velocities = arm_joint_velocities(message.name, message.velocity,
                                                          self._params.arm.joint_names)
        except JointStateError as exc:
            self.joint_states_refused += 1
            self._log('warning', f'joint_states refused: {exc}', key='joint_states')

    def _on_clock(self, message: ClockMessage) -> None:
        # A simulation far slower than real time sends feedback seldom, but /clock at a wall rate.
        self._goals.heard()

    def _on_detections(self, message: Detection3DArray) -> None:
        """Fuse a detector's frame into the tracked fruits, and go on with their estimates."""
        try:
            scene = tracked_scene(self._tracker, message, self._params, self._now(), self._value)
        except IPrompError as exc:
            self._refuse(str(exc))
            return
        if scene is not None:
            self._on_scene(scene, message.header.stamp)

    def _try_scene(self, ripe: Detections, unripe: Detections) -> None:
        try:
            scene = scene_of_pair(ripe, unripe, self._params.frame_id, self._in_planning_frame,
                                  self._now(), self._value, self._params.gripper.fruit_radius_max)
        except IPrompError as exc:
            self._refuse(str(exc))
            return
        self._on_scene(scene, ripe.stamp)

    def _on_scene(self, scene: Scene, stamp) -> None:
        """Go on with the detections ``scene`` of ``stamp``: follow the pick, start one, plan."""
        self._scene = scene
        self._scene_stamp = stamp
        self._picks.detected(to_seconds(stamp), self._now())
        if self._picks.plan is not None:
            self._closed_loop(scene)
            return
        if self._picks.continues():
            ok, message = self._pick()
            if not ok and self._picks.picks_left == 0:
                self._log('error', f'pick_all stopped: {message}')
                self._actions.stopped(REFUSED, message)
        elif self._value('plan_on_detections') and scene.ripe_ids:
            # a plan only shown: on a synchronous clock it need not hold the clock
            self._sync.after_turn(self._guard(lambda: self._plan(scene)))

    # -- planning ---------------------------------------------------------------------------------
    def _plan(self, scene: Scene, for_execution: bool = False,
              target: str | None = None) -> Plan | None:
        """Plan ``target`` (default: the next ripe fruit) from the current start; publish it.

        Returns None (logged) on failure.
        """
        start = self._start_point()
        if start is None:
            self._log('info', 'not planning: waiting for the first joint_states')
            return None
        target = target or next_target(scene, start)
        try:
            plan = self._planner.plan(start, target, scene)
        except IPrompError as exc:
            self.unplannable += 1
            self.last_reason = f'no plan for {target}: {exc}'
            self._log('warning', self.last_reason)
            return None
        return plan if self._publish(plan, for_execution) else None

    def _publish(self, plan: Plan, for_execution: bool, replan: int = 0, reason: str = '') -> bool:
        """Check the plan's quality and publish it: trajectory, report, markers.

        False (logged, counted) when it misses a via-point beyond plan_tolerance.
        """
        try:
            quality = check_quality(
                plan, self._planner.kinematics, self._value('plan_tolerance')
            )
        except IPrompError as exc:
            self.unplannable += 1
            self.plans_refused += 1
            self.last_reason = f'plan refused: {exc}'
            self._log('warning', self.last_reason)
            return False
        stamp = time_stamp(self._now())
        self._plan_stamp = stamp
        frame = self._params.frame_id
        # Already serialised: building the message point by point would cost more than planning.
        self._trajectory_pub.publish(encode_joint_trajectory(
            stamp.sec, stamp.nanosec, frame, plan.joint_names, plan.times, plan.joint_positions,
            plan.joint_velocities, plan.joint_accelerations))
        sigma, unsure = uncertainty(self._scene, plan.target_id,
                                    self._params.tracking.max_target_sigma)
        self._sync.publish(self._report_pub, plan_report(
            plan, frame, stamp, self._scene_stamp, scene=self._value('scene'),
            executed_errors=quality.errors, counters=self.counters, replan=replan,
            replan_reason=reason, answer_time=self._answer_time(plan), target_sigma=sigma,
            unsure_fruits=unsure))
        now = self._sync.now()
        now = time.monotonic() if now is None else now
        if for_execution or now - self._markers_sent >= self._value('markers_period'):
            self._markers_sent = now
            self._path_pub.publish(path_markers(plan, frame, stamp))
        self.planned += 1
        self.last_plan = plan
        return True

    def _start_point(self) -> np.ndarray | None:
        """Where the next pick starts: the arm's position (joint_states), else the last pick's end.

        None while an arm publishes joint_states that have not arrived yet: a planner (re)started
        next to a running arm plans from where the arm is, not from home. States that arrive but
        cannot say where the arm is (refused, logged) leave the last target.
        """
        if self._joints is not None:
            return self._arm_position()
        if self._joint_states_seen:
            self._log('warning',
                      'no usable joint_states (see the refusals): starting from the last target')
            return self._picks.start
        if self.count_publishers('joint_states') > 0:
            return None
        return self._picks.start

    def _arm_state(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Return the arm's joint positions and velocities (None: none, or without velocities)."""
        if self._joints is None or self._joint_velocities is None:
            return None
        return self._joints, self._joint_velocities

    def _arm_position(self) -> np.ndarray | None:
        """Where the arm is, from the last usable joint_states (None: none yet)."""
        if self._joints is None:
            return None
        return self._planner.kinematics.forward(self._joints)[0]

    # -- picking ----------------------------------------------------------------------------------
    async def _prepare(self) -> str | None:
        """Wait, without blocking the node, for the action server and for fresh detections.

        Fresh detections are newer than the last pick. Returns why not, or None when ready. Without
        any detections so far there is nothing to wait for: refused at once (a pick plans on
        detections that came, not on the first ones to come).
        """
        if self._scene is None:
            return 'no detections yet' + (f' ({self.rejected} refused; the last: '
                                          f'{self.last_reason})' if self.rejected else '')
        if self._sync.synchronous:
            # The clock stands still while a request is served: waiting would never end.
            if not self._goals.server_is_ready():
                return f'action server {self._goals.action_name} is not available'
            if not self._picks.fresh():
                return (f'no detections stamped after the last pick ended (at '
                        f'{self._picks.cut_stamp:.3f} s) yet: ask again after the next frame')
            return None
        self._picks.preparing = True
        try:
            # the executor serves every other callback meanwhile
            if not await until(self, self._goals.server_is_ready, self._value('server_timeout'),
                               self._guard, self._steady):
                return f'action server {self._goals.action_name} is not available'
            if not await until(self, self._picks.fresh, self._value('detections_timeout'),
                               self._guard, self._steady):
                return (
                    f'no detections stamped after the last pick ended (at '
                    f'{self._picks.cut_stamp:.3f} s) within detections_timeout'
                )
            return None
        finally:
            self._picks.preparing = False

    async def _on_pick_next(self, request, response):
        # busy: refused at once, without waiting
        refusal = self._picks.busy() or await self._prepare()
        response.success, response.message = (False, refusal) if refusal else self._pick()
        return response

    async def _on_pick_all(self, request, response):
        refusal = self._picks.busy() or await self._prepare()
        count = len(self._scene.ripe_ids) if self._scene is not None else 0
        # another request may have started a pick while this one waited
        refusal = refusal or self._picks.busy() or ('' if count else 'no ripe fruit detected')
        if refusal:
            response.success, response.message = False, refusal
            return response
        self._picks.picks_left = count
        ok, message = self._pick()
        response.success, response.message = ok, f'picking {count} ripe fruit(s): {message}'
        return response

    def _on_set_pushing(self, request, response):
        result = self.set_parameters(
            [rclpy.parameter.Parameter('sip.pushing', value=bool(request.data))]
        )[0]
        response.success = result.successful
        response.message = (
            f'pushing {"on" if request.data else "off"}' if result.successful else result.reason
        )
        return response

    def _pick(self, target: str | None = None) -> tuple[bool, str]:
        """Plan ``target`` (default: the next ripe fruit) and send it to the action server."""
        # never a blocking wait for the server here: see _prepare
        refusal = self._picks.refusal(self._scene, self._goals.server_is_ready,
                                      self._goals.action_name,
                                      self._params.tracking.max_target_sigma)
        if refusal is not None:
            return False, refusal
        if self._start_point() is None:
            return False, 'waiting for the first joint_states'
        plan = self._plan(self._scene, for_execution=True, target=target)
        if plan is None:
            self._picks.stop()
            return False, f'planning failed: {self.last_reason}'
        closed = self._params.closed_loop
        self._picks.began(ClosedLoop(self._planner, plan, self._scene, closed) if closed.enabled
                          else None)
        self._send(plan)
        self._actions.began(plan.target_id, self._now(), self._plan_stamp)
        return True, (
            f'picking {plan.target_id}: {len(plan.pushes)} push(es), {plan.duration:.2f} s, '
            f'planned in {plan.plan_time_s * 1e3:.2f} ms'
        )

    def _send(self, plan: Plan, first: int = 0) -> None:
        """Send ``plan`` (from sample ``first`` on) as the pick's goal; it preempts the last.

        On a synchronous clock the goal starts its answer time after the turn's moment.
        """
        now, start = self._sync.now(), None
        if now is not None and self._answer_time(plan) > 0:
            start = time_stamp(now + self._answer_time(plan))
        trajectory = joint_trajectory(plan, self._params.frame_id, stamp=start, first=first)
        self._picks.sent(plan)
        self._goals.send(trajectory, self._value('goal_time_tolerance'), plan.target_id)

    def _closed_loop(self, scene: Scene) -> None:
        """Check a pick under way against the detections ``scene``; re-plan and preempt if due."""
        attempt = self._picks.follow(self._now(), scene, self._arm_position, self._arm_state)
        if attempt is None:
            return                                # nothing checked, or the plan still holds
        reason = f'{attempt.trigger} at {attempt.elapsed:.3f} s'
        plan, replans = attempt.plan, len(self._picks.loop.replans)
        if plan is None or not self._publish(plan, True, replan=replans, reason=reason):
            self._log('warning', f'pick of {self._picks.plan.target_id}: re-plan ({reason}) '
                      f'failed: {attempt.error or self.last_reason}; the running plan goes on')
            return
        self.replans += 1
        self.get_logger().info(f'pick of {plan.target_id}: re-planned ({reason}), '
                               f'{len(plan.pushes)} push(es), {plan.duration:.2f} s')
        self._send(plan, first=1)
        self._actions.replanned(self._plan_stamp)

    def _answer_time(self, plan: Plan) -> float:
        """How long the arm waits for ``plan`` on the simulation's clock (s).

        Its measured time in real time; on a synchronous clock, where the clock stands still while
        the node plans, the modelled ``answer_time`` (or, ``answer_time_measured``, its measured
        time again).
        """
        if self._sync.synchronous and not self._value('answer_time_measured'):
            return float(self._value('answer_time'))
        return float(plan.plan_time_s)

    def _finish(self, ok: bool) -> None:
        """End the pick: its goal ended (:class:`TrajectoryClient` logged how).

        A tracked fruit picked is forgotten at once (not when it has been unseen long enough).
        """
        if ok and self._picks.plan is not None:
            self._tracker.forget(self._picks.plan.target_id)
        self._picks.finished(ok, self._now())
        self._actions.trajectory_ended(ok, self._goals.last_end, self._picks.picks_left > 0)

    # -- the ~/pick action ------------------------------------------------------------------------
    async def _on_pick_goal(self, goal) -> tuple[int, str] | None:
        """Start the pick(s) of a ~/pick goal; (error code, reason) when none can start.

        A pick that runs is preempted, as joint_trajectory_controller's goals are: the new plan
        replaces its trajectory, or, when none can be made, the arm holds.
        """
        target = goal.target.strip()
        if goal.all and target:
            return REFUSED, 'give a target or all, not both'
        running = self._picks.plan is not None or self._picks.picks_left > 0
        if running:
            self._picks.preempt()
        refusal = self._picks.busy() or await self._prepare()
        if refusal is None and target and target not in self._scene.ripe_ids:
            refusal = (f'{target} is not a ripe fruit of the latest detections (ripe: '
                       f'{", ".join(self._scene.ripe_ids[:10]) or "none"})')
        if refusal is None:
            if goal.all:
                self._picks.picks_left = len(self._scene.ripe_ids)
            ok, message = self._pick(target or None)
            if ok:
                return None
            refusal = message
        self._picks.stop()
        if running:
            self._goals.cancel()
        return (NO_PLAN if refusal.startswith('planning failed') else REFUSED), refusal

    def _cancel_pick(self) -> None:
        """Stop the pick that runs (a ~/pick goal canceled): the controller holds the arm."""
        self._picks.stop()
        self._goals.cancel()

    def destroy_node(self) -> None:
        self._sync.leave()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    # A bad -p value or params file, or parameters that cannot make a planner: one line that names
    # it, not a traceback.
    return run_node('planner_node', PlannerNode, (IPrompError, ParameterException), args)


if __name__ == '__main__':
    sys.exit(main())
