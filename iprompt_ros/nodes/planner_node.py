"""``planner_node``: fruit detections in, I-ProMP joint trajectories out, executed through an action.

Interface
---------
Subscribes
    ``fruits/ripe``, ``fruits/unripe`` (geometry_msgs/PoseArray, pose convention of
    docs/paper-reading.md): only the latest of each is kept; a pair whose stamps lie within
    ``sync_tolerance`` is planned. Best effort, depth 1, so both sensor-data
    (``qos_profile_sensor_data``) and reliable publishers connect. Detections in ``frame_id`` are
    used as they are; in ``detection_frame``, through the static transform
    ``detection_translation`` / ``detection_rotation`` (that frame's pose in ``frame_id``, as tf
    gives it); in any other frame, through tf2 where it is installed; else they are refused with
    the reason.
    ``joint_states`` (sensor_msgs/JointState): where the arm is, so where the next pick starts (without
    it, the last pick's target, as in the paper's cyclic picking). With ``/clock`` (only with use_sim_time)
    and the action feedback, a sign that the controller lives: a goal without any for ``feedback_timeout``
    wall seconds fails (CONTROLLER_LOST).
Publishes
    ``planned_trajectory`` (trajectory_msgs/JointTrajectory, transient local), ``planned_path``
    (visualization_msgs/MarkerArray, transient local), ``~/plan_report`` (diagnostic_msgs/DiagnosticArray).
Services
    ``~/pick_next``, ``~/pick_all`` (std_srvs/Trigger), ``~/set_pushing`` (std_srvs/SetBool).
Action client
    control_msgs/action/FollowJointTrajectory on ``action_name``.
Parameters
    Every planner parameter of ``config/planner.yaml`` (dotted names, ranges enforced, validated together
    on every change), plus the node's own below.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from control_msgs.action import FollowJointTrajectory
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionClient
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time as RosTime
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from diagnostic_msgs.msg import DiagnosticArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from iprompt_ros.errors import IPrompError, ParameterError
from iprompt_ros.frames import FrameTransform
from iprompt_ros.params import PlannerParams
from iprompt_ros.planner import IProMPPlanner, Plan
from iprompt_ros.ros.cdr import CdrError, decode_pose_array, encode_joint_trajectory
from iprompt_ros.ros.conversions import (DetectionError, duration, joint_trajectory, path_markers,
                                         plan_report, scene_from_arrays, to_seconds)
from iprompt_ros.ros.parameters import (accept_integers_for_doubles, apply_changes, declare,
                                        declare_planner_parameters, descriptor, planner_parameters)
from iprompt_ros.scene import Scene

try:        # tf2 where it is installed (apt's ros-jazzy-tf2-ros-py); the PyPI wheels have none
    from tf2_ros import Buffer as TransformBuffer, TransformException, TransformListener
except ImportError:
    TransformBuffer = TransformListener = None
    TransformException = Exception

#: The node's parameters of the static detection_frame -> frame_id transform.
TRANSFORM_PARAMETERS = ('detection_frame', 'detection_translation', 'detection_rotation')

#: History of the latched planned_trajectory publisher. Depth 1 lost plans: a reliable keep-last writer
#: drops a sample as soon as a newer one comes, so a subscriber that missed it on the wire (a recorder
#: on a busy machine) could never get it resent. 10 covers the plans made while a resend is asked for
#: (milliseconds on one host); late joiners get up to this many, the newest last.
TRAJECTORY_HISTORY = 10

ERROR_NAMES = {0: 'SUCCESSFUL', -1: 'INVALID_GOAL', -2: 'INVALID_JOINTS', -3: 'OLD_HEADER_TIMESTAMP',
               -4: 'PATH_TOLERANCE_VIOLATED', -5: 'GOAL_TOLERANCE_VIOLATED'}


@dataclass(frozen=True)
class _Detections:
    """One decoded PoseArray: header stamp and frame, poses (n, 7) [x, y, z, qx, qy, qz, qw]."""

    stamp: Time
    frame_id: str
    poses: np.ndarray


class PlannerNode(Node):
    """Plans on the latest detections and picks ripe fruits one after another through the action."""

    def __init__(self, **node_options) -> None:
        super().__init__('planner_node', **node_options)
        accept_integers_for_doubles(self)       # table_top_z:=1 is an integer to ROS
        defaults = PlannerParams.default()
        declare_planner_parameters(self, defaults)
        self._declare('table_top_z', 0.4, 'Height z_tt of the table-top plane in frame_id (m)', -10.0, 10.0)
        self._declare('max_fruits', 5000, 'Detections beyond this count are refused whole', 1, 10_000_000)
        self._declare('sync_tolerance', 0.05, 'Largest stamp difference of a ripe/unripe pair (s)', 0.0, 1e6)
        self._declare('plan_on_detections', True, 'Plan (and publish) the next pick on every detection pair')
        self._declare('action_name', '/scara_arm_controller/follow_joint_trajectory',
                      'FollowJointTrajectory action server that executes the plans')
        self._declare('goal_time_tolerance', 0.5, 'Allowed lateness of the goal at its end (s)', 0.0, 1e6)
        self._declare('server_timeout', 2.0, 'How long a pick waits for the action server (s)', 0.0, 1e6)
        self._declare('feedback_timeout', 1.0, 'A goal without feedback, joint_states or (use_sim_time) /clock '
                      'this long (wall s) means the controller is gone: the pick fails', 0.05, 1e6)
        self._declare('markers_period', 0.1, 'Least wall time between two planned_path marker arrays (s)',
                      0.0, 1e6)
        self._declare('scene', '', 'Name of the scene being picked: a label every plan report carries (the '
                      'planner plans on the detections); harvester_sim_node\'s scene, or a row name')
        self._declare('detection_frame', '', 'Frame of detections to take through the static transform below '
                      '(e.g. a camera\'s); empty: none')
        self._declare('detection_translation', [0.0, 0.0, 0.0],
                      'Position of detection_frame\'s origin in frame_id [x, y, z] (m)')
        self._declare('detection_rotation', [0.0, 0.0, 0.0, 1.0],
                      'Orientation of detection_frame in frame_id, a unit quaternion [x, y, z, w]')
        self._params = planner_parameters(self, defaults)
        self._planner = IProMPPlanner(self._params)
        self._transform = self._static_transform({})
        self.add_on_set_parameters_callback(self._on_set_parameters)

        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._ripe: _Detections | None = None
        self._unripe: _Detections | None = None
        self._scene: Scene | None = None
        self._scenes = 0                          # detection pairs accepted so far
        self._scene_stamp = None                  # header stamp of the pair self._scene came from
        self._joints: JointState | None = None
        # Raw: the poses are decoded straight into one numpy array (a PoseArray of 100,000 poses would
        # otherwise be 100,000 Python objects before it could even be refused).
        # Best effort matches both sensor-data (best-effort) and reliable publishers; a reliable subscription
        # never matches a camera driver's sensor-data publisher (nothing delivered, a QoS warning). Depth 1:
        # only the latest array of each is planned on, a queue would hand out stale ones.
        detections = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(PoseArray, 'fruits/ripe', self._on_ripe, detections, raw=True)
        self.create_subscription(PoseArray, 'fruits/unripe', self._on_unripe, detections, raw=True)
        self._tf = None
        if TransformBuffer is not None:
            self._tf = TransformBuffer()
            self._tf_listener = TransformListener(self._tf, self)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, latest)
        if self.get_parameter('use_sim_time').value:
            self.create_subscription(ClockMessage, '/clock', self._on_clock, qos_profile_sensor_data)
        self._trajectory_pub = self.create_publisher(JointTrajectory, 'planned_trajectory', QoSProfile(
            depth=TRAJECTORY_HISTORY, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._path_pub = self.create_publisher(MarkerArray, 'planned_path', latched)
        self._report_pub = self.create_publisher(DiagnosticArray, '~/plan_report', 10)
        self._action = ActionClient(self, FollowJointTrajectory, self.get_parameter('action_name').value)
        self.create_service(Trigger, '~/pick_next', self._on_pick_next)
        self.create_service(Trigger, '~/pick_all', self._on_pick_all)
        self.create_service(SetBool, '~/set_pushing', self._on_set_pushing)

        self._start = np.asarray(self._params.arm.home_position, dtype=float)
        self._markers_sent = -1e9
        self._active: Plan | None = None          # the plan being executed, None when idle
        self._goal_handle = None
        self._picks_left = 0                      # pick_all: how many more picks to try
        self._next_pick_scene = 0                 # pick_all: the next pick waits for this many pairs
        self.rejected = 0                         # detection pairs refused (each logged with its reason)
        self.planned = 0
        self.unplannable = 0                      # valid detections the planner found no plan for
        self.last_reason = ''
        self.last_plan: Plan | None = None
        self.lost_goals = 0
        self._goal_count = 0
        self._heard = time.monotonic()              # the controller's last sign of life (wall)
        # Steady time: with use_sim_time a dead simulation also stops /clock, and ROS timers with it.
        self.create_timer(0.1, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'planning for {self._params.frame_id}; executing on '
                               f'{self.get_parameter("action_name").value}')

    def _declare(self, name: str, value, description: str, low=None, high=None) -> None:
        declare(self, name, value, descriptor(name, value, description, low, high))

    # -- parameters --------------------------------------------------------------------------------
    def _on_set_parameters(self, changes):
        updated, result = apply_changes(self._params, changes)
        transform = self._transform
        if result.successful and any(p.name in TRANSFORM_PARAMETERS for p in changes):
            try:
                transform = self._static_transform({p.name: p.value for p in changes})
            except ParameterError as exc:
                result = SetParametersResult(successful=False, reason=str(exc))
        if not result.successful:
            self.get_logger().warning(f'parameter change refused: {result.reason}')
            return result
        self._transform = transform
        if updated is not None:
            self._params = updated
            self._planner = IProMPPlanner(updated)
        return result

    def _static_transform(self, changes: dict) -> FrameTransform | None:
        """The detection_frame -> frame_id transform of the parameters (``changes`` over the current
        values); None without a detection_frame. ParameterError if the values are not a transform."""
        value = lambda name: changes[name] if name in changes else self.get_parameter(name).value  # noqa: E731
        child = value('detection_frame')
        if not child:
            return None
        return FrameTransform.from_values(self._params.frame_id, child, value('detection_translation'),
                                          value('detection_rotation'))

    def _in_planning_frame(self, detections: _Detections, label: str) -> np.ndarray:
        """The poses (n, 7) of ``detections`` in frame_id: as they are, through the static transform, or
        through tf2. DetectionError (the reason) when no transform is known."""
        frame, target = detections.frame_id, self._params.frame_id
        if frame == target:
            return detections.poses
        if self._transform is not None and frame == self._transform.child:
            return self._transform.apply(detections.poses)
        if self._tf is None:
            raise DetectionError(
                f'{label} detections are in frame {frame!r}, expected {target!r}: no transform is known (set '
                f'detection_frame:={frame} with detection_translation and detection_rotation, its pose in '
                f'{target!r}; tf2 is not installed)')
        try:
            found = self._tf.lookup_transform(target, frame, RosTime.from_msg(detections.stamp))
        except TransformException as exc:
            raise DetectionError(f'{label} detections are in frame {frame!r}, expected {target!r}: tf2 has no '
                                 f'transform between them ({type(exc).__name__}: {exc})') from None
        t, q = found.transform.translation, found.transform.rotation
        try:
            return FrameTransform.from_values(target, frame, [t.x, t.y, t.z], [q.x, q.y, q.z, q.w]).apply(
                detections.poses)
        except ParameterError as exc:
            raise DetectionError(f'{label} detections: the tf2 transform is unusable: {exc}') from None

    # -- detections --------------------------------------------------------------------------------
    def _on_ripe(self, data: bytes) -> None:
        self._ripe = self._decode(data, 'ripe')
        self._try_scene()

    def _on_unripe(self, data: bytes) -> None:
        self._unripe = self._decode(data, 'unripe')
        self._try_scene()

    def _decode(self, data: bytes, label: str) -> _Detections | None:
        try:
            sec, nanosec, frame, poses = decode_pose_array(data, self.get_parameter('max_fruits').value)
        except CdrError as exc:
            self._refuse(f'{label} detections: {exc}')
            return None
        return _Detections(Time(sec=sec, nanosec=nanosec), frame, poses)

    def _refuse(self, reason: str) -> None:
        self.rejected += 1
        self.last_reason = f'detections rejected: {reason}'
        self.get_logger().warning(self.last_reason)

    def _on_joint_state(self, message: JointState) -> None:
        self._heard = time.monotonic()          # the controller's process is alive
        self._joints = message

    def _on_clock(self, message: ClockMessage) -> None:
        # A simulation far slower than real time sends feedback seldom, but /clock at a wall rate.
        self._heard = time.monotonic()

    def _try_scene(self) -> None:
        if self._ripe is None or self._unripe is None:
            return
        ripe, unripe, self._ripe, self._unripe = self._ripe, self._unripe, None, None
        gap = abs(to_seconds(ripe.stamp) - to_seconds(unripe.stamp))
        if gap > self.get_parameter('sync_tolerance').value:
            # Not a pair: keep the newer one and wait for its partner.
            if to_seconds(ripe.stamp) > to_seconds(unripe.stamp):
                self._ripe = ripe
            else:
                self._unripe = unripe
            return
        frame = self._params.frame_id
        try:
            scene = scene_from_arrays(frame, self._in_planning_frame(ripe, 'ripe'), frame,
                                      self._in_planning_frame(unripe, 'unripe'), frame,
                                      self.get_parameter('table_top_z').value,
                                      self.get_parameter('max_fruits').value)
        except IPrompError as exc:
            self._refuse(str(exc))
            return
        self._scene = scene
        self._scene_stamp = ripe.stamp
        self._scenes += 1
        if self._active is not None:
            return
        if self._picks_left > 0 and self._scenes >= self._next_pick_scene:
            self._pick()
        elif self.get_parameter('plan_on_detections').value and scene.ripe_ids:
            self._plan(scene)

    # -- planning ----------------------------------------------------------------------------------
    def _plan(self, scene: Scene, for_execution: bool = False) -> Plan | None:
        """Plan the next ripe fruit from the current start and publish it; None (logged) on failure."""
        start = self._start_point()
        if start is None:
            return None
        target = self._next_target(scene, start)
        try:
            plan = self._planner.plan(start, target, scene)
        except IPrompError as exc:
            self.unplannable += 1
            self.last_reason = f'no plan for {target}: {exc}'
            self.get_logger().warning(self.last_reason)
            return None
        stamp = self.get_clock().now().to_msg()
        frame = self._params.frame_id
        # Already serialised: building the message point by point would cost more than planning.
        self._trajectory_pub.publish(encode_joint_trajectory(
            stamp.sec, stamp.nanosec, frame, plan.joint_names, plan.times, plan.joint_positions,
            plan.joint_velocities, plan.joint_accelerations))
        self._report_pub.publish(plan_report(plan, self.get_name(), stamp, self._scene_stamp,
                                             self.get_parameter('scene').value))
        now = time.monotonic()
        if for_execution or now - self._markers_sent >= self.get_parameter('markers_period').value:
            self._markers_sent = now
            self._path_pub.publish(path_markers(plan, frame, stamp))
        self.planned += 1
        self.last_plan = plan
        return plan

    def _start_point(self) -> np.ndarray | None:
        """Where the next pick starts: where the arm is (joint_states), else where the last pick ended.

        None while an arm publishes joint_states that have not arrived yet: a planner (re)started next
        to a running arm plans from where the arm is, not from home.
        """
        if self._joints is None and self.count_publishers('joint_states') > 0:
            return None
        if self._joints is not None:
            try:
                return self._arm_position()
            except ValueError as exc:
                self.get_logger().warning(f'joint_states unusable ({exc}): starting from the last target',
                                          throttle_duration_sec=5.0)
        return self._start

    @staticmethod
    def _next_target(scene: Scene, start: np.ndarray) -> str:
        """The ripe fruit nearest to where the pick starts: cyclic picking along the row."""
        ripe = np.flatnonzero(scene.ripe)
        nearest = ripe[np.argmin(np.linalg.norm(scene.positions[ripe] - start, axis=1))]
        return scene.ids[int(nearest)]

    # -- picking -----------------------------------------------------------------------------------
    def _on_pick_next(self, request, response):
        response.success, response.message = self._pick()
        return response

    def _on_pick_all(self, request, response):
        if self._active is not None:
            response.success, response.message = False, 'a pick is in progress'
            return response
        count = len(self._scene.ripe_ids) if self._scene is not None else 0
        if count == 0:
            response.success, response.message = False, 'no ripe fruit detected'
            return response
        self._picks_left = count
        ok, message = self._pick()
        response.success, response.message = ok, f'picking {count} ripe fruit(s): {message}'
        return response

    def _on_set_pushing(self, request, response):
        result = self.set_parameters([rclpy.parameter.Parameter('sip.pushing', value=bool(request.data))])[0]
        response.success = result.successful
        response.message = f'pushing {"on" if request.data else "off"}' if result.successful else result.reason
        return response

    def _pick(self) -> tuple[bool, str]:
        """Plan the next ripe fruit and send it to the action server."""
        if self._active is not None:
            return False, 'a pick is in progress'
        if self._scene is None:
            return False, 'no detections yet'
        if not self._scene.ripe_ids:
            self._picks_left = 0
            return False, 'no ripe fruit detected'
        if not self._action.wait_for_server(timeout_sec=self.get_parameter('server_timeout').value):
            self._picks_left = 0
            return False, f'action server {self.get_parameter("action_name").value} is not available'
        if self._start_point() is None:
            return False, 'waiting for the first joint_states'
        plan = self._plan(self._scene, for_execution=True)
        if plan is None:
            self._picks_left = 0
            return False, 'planning failed (see the log)'
        goal = FollowJointTrajectory.Goal(trajectory=joint_trajectory(plan, self._params.frame_id),
                                          goal_time_tolerance=duration(
                                              self.get_parameter('goal_time_tolerance').value))
        self._active = plan
        self._goal_count += 1
        token = self._goal_count
        self._heard = time.monotonic()
        self._picks_left = max(0, self._picks_left - 1)
        self._action.send_goal_async(goal, feedback_callback=lambda f: self._on_feedback(token, f)
                                     ).add_done_callback(lambda f: self._on_goal_response(token, f))
        return True, (f'picking {plan.target_id}: {len(plan.pushes)} push(es), {plan.duration:.2f} s, '
                      f'planned in {plan.plan_time_s * 1e3:.2f} ms')

    def _on_feedback(self, token: int, feedback) -> None:
        if token == self._goal_count:
            self._heard = time.monotonic()
            self.last_feedback = feedback.feedback

    def _on_goal_response(self, token: int, future) -> None:
        if token != self._goal_count or self._active is None:
            return                                 # a goal given up on (controller lost)
        handle = future.result()
        if handle is None or not handle.accepted:
            self.get_logger().error(f'goal for {self._active.target_id} was rejected by the controller')
            self._finish(False)
            return
        self._goal_handle = handle
        self._heard = time.monotonic()
        handle.get_result_async().add_done_callback(lambda f: self._on_result(token, f))

    def _on_result(self, token: int, future) -> None:
        if token != self._goal_count or self._active is None:
            return
        result = future.result().result
        plan = self._active
        ok = result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
        text = f'pick of {plan.target_id}: {ERROR_NAMES.get(result.error_code, result.error_code)} ' \
               f'{result.error_string}'.rstrip()
        # One call site per severity: rclpy refuses a logging line that changes its severity.
        if ok:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text)
        self._finish(ok)

    def _watchdog(self) -> None:
        """A goal whose controller has gone silent fails: a killed server never answers its futures."""
        if self._active is None:
            return
        silent = time.monotonic() - self._heard
        if silent > self.get_parameter('feedback_timeout').value:
            self.get_logger().error(f'pick of {self._active.target_id}: CONTROLLER_LOST no word from '
                                    f'{self.get_parameter("action_name").value} for {silent:.1f} s')
            self.lost_goals += 1
            self._finish(False)

    def _finish(self, ok: bool) -> None:
        plan, self._active, self._goal_handle = self._active, None, None
        if ok:
            self._start = plan.target.copy()      # cyclic: without joint_states the next pick starts here
        # The next pick of pick_all plans on detections made after this one ended (the fruit is gone).
        self._next_pick_scene = self._scenes + 2
        if not ok:
            self._picks_left = 0

    def _arm_position(self) -> np.ndarray:
        """Where the gripper is, from the latest joint states."""
        names = list(self._joints.name)
        q = np.array([self._joints.position[names.index(n)] for n in self._params.arm.joint_names])
        return self._planner.kinematics.forward(q)[0]


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = PlannerNode()
    except (IPrompError, ParameterException) as exc:
        # A bad -p value or params file: one line that names it, not a traceback.
        print(f'planner_node: cannot start: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy may fail to take a message while the context shuts down under it: only then ignore it.
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
