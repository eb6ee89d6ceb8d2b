"""``harvester_sim_node``: the pybullet harvester behind a ROS interface.

The interface is like joint_trajectory_controller's.

Interface (docs/controller.md is the user's description of the controller's semantics)
-------------------------------------------------------------------------------------
Publishes
    ``/clock`` (rosgraph_msgs/Clock) after every batch of physics steps: the simulation's time; far
    below real time also while no step is due, at least every 50 ms of wall time (a sign of life,
    the same time). ``joint_states`` (sensor_msgs/JointState): the arm's position, velocity and
    effort at ``state_rate``. ``fruits/ripe``, ``fruits/unripe`` (geometry_msgs/PoseArray in
    ``frame_id``, pose convention of docs/paper-reading.md): ground-truth detections of the hanging
    fruits at ``detection_rate``, with optional Gaussian noise ``detection_noise`` on the centres;
    cut fruits are gone. ``~/pick_report`` (iprompt_msgs/PickReport, transient local): after every
    pick, its scene (the ``scene`` parameter it was loaded from), its outcome and Table I (d_min,
    d_max at the fruit's altitude, contact) for the target and every other fruit.
    ``gripper/report`` (iprompt_msgs/GripperReport): after every pick too, what a real gripper
    would say of it (cut, missed, aborted), on which planner_node's ``~/pick`` action ends.
    ``/robot_description`` (std_msgs/String, transient local): the URDF simulated; ``/tf_static``
    (its fixed joints, transient local) and ``/tf`` (the arm's joints, with every joint_states) as
    tf2_msgs/TFMessage, unless ``publish_robot_model`` is false (robot_state_publisher does it
    then, from joint_states).
Action server
    ``/<controller_name>/follow_joint_trajectory`` (control_msgs/action/FollowJointTrajectory).
Subscribes
    ``/<controller_name>/joint_trajectory`` (trajectory_msgs/JointTrajectory): the same, without a
    result.
Services
    ``~/reset`` (std_srvs/Trigger): reload the scene named by ``scene``, arm home, punnet empty.
Parameters
    Every simulation parameter of config/harvester_sim.yaml (dotted names, read-only), the arm's
    and the gripper's of config/planner.yaml (``arm.*``, ``gripper.*``, read-only: the limits every
    goal is checked against), and the node's own (:class:`iprompt_ros.sim.params.SimParams`,
    docs/parameters.md). Stamps are simulation time.

Two arms (``arms.count`` 2, config/arms.yaml): the world's origin is the robot frame
(``robot_frame``, the detections' frame); each arm of ``arms.names`` stands at its mount and has
its own interface under its namespace: ``/<arm>/joint_states``, ``/<arm>/pick_report``,
``/<arm>/gripper/report``, ``/<arm>/<controller_name>/follow_joint_trajectory`` and
``.../joint_trajectory``, each executed by its own TrajectoryExecutor. A goal whose reference would
bring the arm's links within ``controller.arm_clearance`` along the row of the other arm's (where
it stands, or on the rest of its running goal; the allocator's measure) is refused before the arm
moves (INVALID_GOAL, the other arm and the gap named). Should the arms touch all the same, the
contact between their moving links aborts the goal of each arm touching (PATH_TOLERANCE_VIOLATED,
the links named) and is logged. ``/robot_description`` and ``/tf`` hold both arms: ``robot_frame``
at arm-base height above ``base_footprint``, each arm's base frame (the frame its planner plans in,
``<arm>_base``) at its mount, its links named after it (``<arm>_gripper_frame``). With one arm, the
names above are the single-arm ones.

The node wires ROS to tested classes: the arms, their scene and the clock are a
:class:`~iprompt_ros.sim.simulation.Simulation`, each arm's goals and topics an
:class:`~iprompt_ros.ros.trajectory_server.ArmInterface`, the synchronous clock's turns a
:class:`~iprompt_ros.ros.turns.Turns`. The simulation steps on a wall timer keeping simulated time
at ``real_time_factor`` x wall time, or, with ``real_time_factor`` 0, as fast as it can in
:func:`main`'s loop: with ``sync.enabled`` (the default) its clock stands still after every batch
while the participants due take their turns (docs/controller.md, "Time"), else it serves ROS
callbacks between batches (at most every ``SERVE_PERIOD`` of wall time).
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage
from vision_msgs.msg import Detection3DArray

from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.params import ArmMountParams, PlannerParams
from iprompt_ros.control.trajectory_goals import Tolerances
from iprompt_ros.errors import IPrompError, SceneError
from iprompt_ros.perception.camera import Camera
from iprompt_ros.perception.detections import Detections
from iprompt_ros.perception.detector import detector_model
from iprompt_ros.planning.scene import Scene, load_scene
from iprompt_ros.ros.callbacks import CallbackGuard, ThrottledLog, service_failed
from iprompt_ros.ros.camera_images import camera_info, camera_transform, images, optical_frame
from iprompt_ros.ros.conversions import pose
from iprompt_ros.ros.conversions import time_stamp as stamp
from iprompt_ros.ros.declare import (accept_integers_for_doubles, check_changes,
                                     declare_parameters, parameter_values, reader)
from iprompt_ros.ros.parameter_changes import check_failed
from iprompt_ros.ros.reports import gripper_report, harvester_pick_report
from iprompt_ros.ros.robot_model import LATCHED_QOS, TF_QOS, RobotModel
from iprompt_ros.ros.trajectory_server import ArmInterface
from iprompt_ros.ros.turns import Turns
from iprompt_ros.ros.vision import detection_array
from iprompt_ros.sim.camera import observe
from iprompt_ros.sim.execution import GoalLimits, step_arms
from iprompt_ros.sim.harvester import PickResult
from iprompt_ros.sim.params import SIM_NODE, SimParams
from iprompt_ros.sim.simulation import Simulation
from iprompt_ros.sim.urdf import robot_urdf, robot_urdf_of_arms

#: Largest number of steps one wall tick may take when the simulation falls behind (x the nominal
#: batch).
CATCH_UP = 10
#: Most ready callbacks served in one pass with real_time_factor 0.
SERVE_BUDGET = 50
#: With real_time_factor 0, ROS callbacks are served between batches at most this often (wall s):
#: one pass of rclpy's executor costs about 0.4 ms, four physics steps' worth; every batch it would
#: halve the speed.
SERVE_PERIOD = 0.002
#: Refusals of goals and messages logged per second at most; the rest are counted, and the next
#: line logged says how many were not (a sender can make thousands a second).
REFUSALS_PER_SECOND = 10


class HarvesterSimNode(Node):
    """Steps the simulated harvester, executes joint trajectories as picks, publishes its state."""

    def __init__(self) -> None:
        super().__init__('harvester_sim_node')
        accept_integers_for_doubles(self)       # real_time_factor:=0 is an integer to ROS
        self._value = reader(self)              # a parameter's current value, the one way
        declare_parameters(self, SIM_NODE)      # iprompt_ros/sim/params.py, config/*.yaml
        sim = SimParams.from_flat(parameter_values(self, [s.name for s in SimParams.specs()]))
        arm = [name for name in SIM_NODE.names() if name.startswith(('arm.', 'gripper.'))]
        planner = PlannerParams.from_flat(parameter_values(self, arm),
                                          base=PlannerParams.default())
        mounts = ArmMountParams(**{name.split('.', 1)[1]: self._value(name)
                                   for name in SIM_NODE.names() if name.startswith('arms.')})
        arms = robot_arms(mounts, planner)
        self.arm = arms[0].arm
        name = self._value('scene')
        # the arms, their scene (named in the reports) and the clock across resets
        self.simulation = Simulation(
            arms, sim, planner, gui=self._value('gui'),
            scene=load_scene(name, self._value('max_scene_fruits')), scene_name=name)
        # checked by _on_set_parameters
        self._accepted_scene: tuple[str, Scene | None] | None = None
        self.harvester, self.world = self.simulation.harvester, self.simulation.world
        self.collisions = 0                 # arm-arm contacts that ended goals or were logged
        self._dt = self.world.time_step
        # the synchronous clock's turns (real_time_factor 0): simulate() serves them
        self.turns = Turns(self, alive=self._clock_alive)
        self._read_settings()
        self._rng = np.random.default_rng(self._value('detection_seed'))
        self._refusals = ThrottledLog(self.get_logger(), 1.0, REFUSALS_PER_SECOND, by_kind=False)
        # an error inside a callback is logged and counted, and the simulation goes on
        self._guard = CallbackGuard(ThrottledLog(self.get_logger(), period=5.0))
        self._next_state = self._next_detection = 0.0
        self._debt, self._last_tick = 0.0, time.monotonic()

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._clock_pub = self.create_publisher(ClockMessage, '/clock', reliable)
        controller = self._value('controller_name')
        # The goals' state machines, one per arm; the node wires ROS to them.
        self.arms = [ArmInterface(self, a.name, h, a.arm, controller, reliable, latched,
                                  clock=self.sim_time, limits=lambda: self._limits,
                                  on_report=self._report, log_refusal=self._log_refusal,
                                  on_goal=self._on_goal_event)
                     for a, h in zip(arms, self.simulation.harvesters)]
        self.trajectories = self.arms[0].trajectories
        self._ripe_pub = self.create_publisher(PoseArray, 'fruits/ripe', reliable)
        self._unripe_pub = self.create_publisher(PoseArray, 'fruits/unripe', reliable)
        # What a detector sees (detector.source): the same detections on both interfaces, the
        # PoseArray pair and vision_msgs/Detection3DArray (with each centre's covariance).
        self._detections_pub = self.create_publisher(Detection3DArray, 'detections', reliable)
        self._source = sim.detector.source
        self._detector = detector_model(sim.detector)
        self._views = Camera.views(sim.camera)
        self._images = sim.camera.publish_images
        self._image_pubs = [tuple(self.create_publisher(kind, f'camera_{k}/{topic}', reliable)
                                  for kind, topic in ((Image, 'color/image_raw'),
                                                      (Image, 'depth/image_raw'),
                                                      (CameraInfo, 'color/camera_info')))
                            for k in range(len(self._views))] if self._images else []
        self._fruit_radius = sim.fruit.radius
        # The URDF as robot_state_publisher would serve it: controller limits, no token root
        # inertia; two arms in the robot frame, each at its mount.
        self._robot_model = RobotModel(
            robot_urdf(planner.arm, planner.gripper, sim) if len(arms) == 1
            else robot_urdf_of_arms([(a.name, a.frame_id, a.mount, a.arm) for a in arms],
                                    self._value('robot_frame'), planner.gripper, sim))
        self._tf_pub = None
        self._model_joints = [n for arm in self.arms for n in arm.arm.joint_names]  # /tf's order
        if self._value('publish_robot_model'):
            self._description_pub = self.create_publisher(
                String, '/robot_description', LATCHED_QOS
            )
            self._description_pub.publish(String(data=self._robot_model.urdf))
            self._tf_static_pub = self.create_publisher(TFMessage, '/tf_static', LATCHED_QOS)
            static = self._robot_model.static_transforms(stamp(self.sim_time()))
            # the cameras' optical frames in the same latched message (a second would replace it)
            static.transforms += [
                camera_transform(view, self._frame_id, optical_frame(f'camera_{k}'),
                                 stamp(self.sim_time()))
                for k, view in enumerate(self._views) if self._images]
            self._tf_static_pub.publish(static)
            self._tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self.create_service(Trigger, '~/reset',
                            self._guard(self._on_reset, on_error=service_failed))
        self._timer = None
        self._make_timer()
        self.add_on_set_parameters_callback(
            self._guard(self._on_set_parameters, on_error=check_failed))
        self.add_post_set_parameters_callback(self._guard(self._on_parameters_set))
        self.get_logger().info(
            f'scene {self._value("scene") or "(empty)"}, time step '
            f'{self._dt * 1e3:.3f} ms, real_time_factor {self._rtf:g}; controller(s) '
            f'{", ".join(a.action_name for a in self.arms)}; detections: {self._source}'
            + (f' ({len(self._views)} view(s))' if self._source == 'camera' else '')
        )

    # -- parameters -------------------------------------------------------------------------------
    def _read_settings(self) -> None:
        get = self._value
        self._rtf = float(get('real_time_factor'))
        self._frame_id = get('frame_id') if get('arms.count') == 1 else get('robot_frame')
        self._rates = {
            name: float(get(name)) for name in ('detection_rate', 'feedback_rate', 'state_rate')
        }
        self._noise = float(get('detection_noise'))
        self.turns.enabled = bool(get('sync.enabled'))
        self.turns.timeout = float(get('sync.timeout'))
        self._batch = max(1, int(round(float(get('clock_period')) / self._dt)))
        stopped = float(get('stopped_velocity_tolerance'))
        defaults = Tolerances(
            path_position=tuple(float(v) for v in get('default_path_tolerance')),
            goal_position=tuple(float(v) for v in get('default_goal_tolerance')),
            goal_velocity=(stopped,) * 3,
            goal_time=float(get('default_goal_time_tolerance')),
        )
        # what every goal is judged against from now on
        self._limits = GoalLimits(defaults, float(get('start_tolerance')),
                                  float(get('max_trajectory_duration')),
                                  int(get('max_trajectory_points')))

    def _on_set_parameters(self, changes) -> SetParametersResult:
        self._accepted_scene = None
        scene_change, max_fruits = None, self._value('max_scene_fruits')
        reason = check_changes(SIM_NODE, changes)   # what ROS does not check: lengths, elements
        if reason is not None:
            return self._refuse(reason)
        for change in changes:
            if change.name == 'scene':
                scene_change = change
            elif change.name == 'max_scene_fruits':
                max_fruits = change.value
        if scene_change is not None:
            # last: the costliest check, once the rest of the set holds
            try:
                self._accepted_scene = (
                    scene_change.value,
                    self.simulation.check_scene(scene_change.value, max_fruits),
                )
            except (SceneError, TypeError) as exc:
                return self._refuse(str(exc))
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self.get_logger().warning(f'parameter change refused: {reason}')
        return SetParametersResult(successful=False, reason=reason)

    def _on_parameters_set(self, changes) -> None:
        names = {change.name for change in changes}
        self._read_settings()
        if names & {'real_time_factor', 'clock_period'}:
            self._make_timer()
        if 'scene' in names:
            accepted, self._accepted_scene = self._accepted_scene, None
            self.reset(f'scene set to {self._value("scene") or "(empty)"}',
                       accepted[1] if accepted is not None else None, accepted is not None)

    # -- stepping ---------------------------------------------------------------------------------
    @property
    def free_running(self) -> bool:
        """real_time_factor is 0: :func:`main` steps as fast as it can."""
        return self._rtf <= 0.0

    def sim_time(self) -> float:
        """Return the simulation's clock (s), monotonic across resets."""
        return self.simulation.time

    @property
    def synchronous(self) -> bool:
        """Whether the clock waits for the participants' turns (real_time_factor 0, sync on)."""
        return self.free_running and self.turns.enabled

    def settle(self) -> int:
        """Give the participants due their turns now (synchronous), or let them go (not)."""
        if not self.synchronous:
            self.turns.asynchronous()
            return 0
        return self.turns.settle(self.sim_time())

    def _clock_alive(self) -> None:
        self._clock_pub.publish(ClockMessage(clock=stamp(self.sim_time())))

    def _on_goal_event(self, kind: str, goal_id) -> None:
        if kind == 'accepted':
            self.turns.goal_accepted(goal_id)
        else:
            self.turns.goal_ended(goal_id)

    def _make_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self._debt, self._last_tick = 0.0, time.monotonic()
        if not self.synchronous:
            self.turns.asynchronous()
        if not self.free_running:
            period = min(max(self._batch * self._dt / self._rtf, 1e-3), 0.05)
            self._timer = self.create_timer(
                period, self._guard(self._on_tick), clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def _on_tick(self) -> None:
        """Wall timer: the steps that keep simulated time at real_time_factor x wall time."""
        now = time.monotonic()
        self._debt += (now - self._last_tick) * self._rtf / self._dt
        self._last_tick = now
        steps = int(self._debt)
        if steps > CATCH_UP * self._batch:
            # too slow for this factor: drop the backlog, stay responsive
            steps, self._debt = CATCH_UP * self._batch, 0.0
        else:
            self._debt -= steps
        if steps:
            self.advance(steps)
        else:
            # far below real time no step is due yet: /clock, unchanged, still says the simulation
            # lives
            self._clock_pub.publish(ClockMessage(clock=stamp(self.sim_time())))

    def advance(self, steps: int | None = None) -> None:
        """Step the physics ``steps`` times (default one batch), watching the goal.

        Then publish what is due.
        """
        executors = [arm.trajectories for arm in self.arms]
        for _ in range(self._batch if steps is None else steps):
            if len(executors) == 1:
                executors[0].step()
                continue
            for text in step_arms(executors, self.world)[1]:
                self.collisions += 1
                self._log_refusal(f'arm-arm contact: {text}', error=True)
        self._publish()

    # -- refusals, reset -------------------------------------------------------------------------
    def _log_refusal(self, line: str, error: bool = False) -> None:
        """Log a refused goal or message, at most REFUSALS_PER_SECOND a second.

        The next line logged says how many were not (the action's result still carries every
        refusal's reason).
        """
        self._refusals('error' if error else 'warning', line)

    def _on_reset(self, request, response):
        response.success, response.message = self.reset('~/reset')
        return response

    def reset(
        self, reason: str, scene: Scene | None = None, checked: bool = False
    ) -> tuple[bool, str]:
        """Reload the scene of the ``scene`` parameter, the arm home, the punnet empty.

        When ``checked``, the scene is ``scene``: the one :meth:`_on_set_parameters` read and
        checked. The clock runs on; the first detections and joint states of the scene come at the
        next batch.

        A scene file that no longer reads or loads leaves the scene loaded before in place
        (reloaded, at rest), and the answer says so.
        """
        for arm in self.arms:
            arm.trajectories.preempt(f'aborted: {reason}')
        loaded, message = self.simulation.reload(self._value('scene'),
                                                 self._value('max_scene_fruits'),
                                                 scene, checked)
        # The reloaded scene's first detections and states come now, whatever the clock read: what
        # follows a reset does not depend on when it came.
        self._next_state = self._next_detection = 0.0
        if loaded:
            self.get_logger().info(f'{reason}: {message}')
        else:
            self.get_logger().error(message)
        return loaded, message

    # -- publishing -------------------------------------------------------------------------------
    def _publish(self) -> None:
        """Publish /clock after a batch of steps, and what is due of the rest.

        The rest is joint_states, detections and feedback.
        """
        now = self.sim_time()
        now_msg = stamp(now)
        self._clock_pub.publish(ClockMessage(clock=now_msg))
        if self.harvester.controller.state is None:
            return
        rate = self._rates['state_rate']
        if rate > 0 and now >= self._next_state - 1e-9:
            self._next_state = max(self._next_state + 1.0 / rate, now)
            for arm in self.arms:
                arm.publish_state(now_msg)
                self.turns.published(arm.state_pub.topic_name, now)
            if self._tf_pub is not None:
                positions = [q for arm in self.arms
                             for q in arm.harvester.controller.state.actual_positions.tolist()]
                self._tf_pub.publish(self._robot_model.transforms(now_msg, self._model_joints,
                                                                  positions))
        rate = self._rates['detection_rate']
        if rate > 0 and now >= self._next_detection - 1e-9:
            self._next_detection = max(self._next_detection + 1.0 / rate, now)
            self._publish_detections(now_msg)
        for arm in self.arms:
            arm.publish_feedback(now, now_msg, self._rates['feedback_rate'])

    def _detect(self) -> tuple[Detections, np.ndarray]:
        """Return the detections ``detector.source`` makes of this frame, and their stems' ends.

        ``truth``: the hanging fruits in the scene's order, with ``detection_noise``; else the
        detector model, on rendered views for ``camera``. Each view's images go out with them
        when ``camera.publish_images`` asks. The stems' ends, shape (n, 3), are where each
        detection's stem starts: the true centre for the truth (noise moves the fruit, not its
        stem), the detected one for a detector.
        """
        now = self.sim_time()
        if self.world.fruits is None:
            return Detections.empty(now, self._frame_id), np.zeros((0, 3))
        rendered = self._source == 'camera' or self._images
        observation = observe(self.world, now, self._frame_id,
                              self._views if rendered else (), rgb=self._images)
        if self._images:
            self._publish_images(observation.frames, stamp(now))
        found = self._detector(observation)
        if self._source != 'truth':
            return found, found.positions
        centres = found.positions
        if self._noise > 0:
            found = dataclasses.replace(
                found, positions=centres + self._rng.normal(0.0, self._noise, centres.shape),
                covariances=np.broadcast_to(np.eye(3) * self._noise ** 2,
                                            (len(found), 3, 3)).copy())
        return found, centres

    def _publish_images(self, frames, when: Time) -> None:
        for k, frame in enumerate(frames):
            header = Header(stamp=when, frame_id=optical_frame(f'camera_{k}'))
            colour, depth = images(frame, header)
            for publisher, message in zip(self._image_pubs[k],
                                          (colour, depth, camera_info(frame.camera, header))):
                publisher.publish(message)

    def _publish_detections(self, now_msg: Time) -> None:
        header = Header(stamp=now_msg, frame_id=self._frame_id)
        ripe, unripe = PoseArray(header=header), PoseArray(header=header)
        found, centres = self._detect()
        for k in range(len(found)):
            target = ripe if found.ripe[k] else unripe
            target.poses.append(pose(found.positions[k], found.stem_roots[k] - centres[k]))
        vision = detection_array(self._frame_id, now_msg, found.positions, found.covariances,
                                 found.ripe, found.scores, [''] * len(found), self._fruit_radius,
                                 stem_directions=found.stem_roots - centres)
        for publisher, message in ((self._ripe_pub, ripe), (self._unripe_pub, unripe),
                                   (self._detections_pub, vision)):
            publisher.publish(message)
            self.turns.published(publisher.topic_name, self.sim_time())

    def _report(self, arm: ArmInterface, result: PickResult) -> None:
        """~/pick_report: the pick's outcome and Table I for every fruit hanging at its start."""
        arm.report_pub.publish(harvester_pick_report(
            arm.harvester, result, stamp=stamp(self.sim_time()),
            start_time=stamp(self.simulation.clock_offset + result.start_time),
            scene=self.simulation.scene_name))
        self.turns.published(arm.report_pub.topic_name, self.sim_time())
        arm.gripper_pub.publish(gripper_report(result, stamp=stamp(self.sim_time()),
                                               punnet_count=arm.harvester.world.punnet_count))
        self.turns.published(arm.gripper_pub.topic_name, self.sim_time())

    def destroy_node(self) -> None:
        self.simulation.close()
        super().destroy_node()


def serve_ready(executor: SingleThreadedExecutor, budget: int = SERVE_BUDGET) -> None:
    """Run the callbacks ready now (one pass of the executor's wait set), without blocking."""
    for _ in range(budget):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return
        handler()
        if handler.exception() is not None:
            raise handler.exception()


def main(args: list[str] | None = None) -> int:
    from iprompt_ros.ros.node_main import run_node
    return run_node('harvester_sim_node', HarvesterSimNode,
                    (IPrompError, ParameterException, InvalidParameterTypeException), args,
                    exit_code=1, spin=simulate)


def simulate(node: HarvesterSimNode) -> None:
    """Step the simulation and serve the node's callbacks until shutdown.

    With real_time_factor 0 and sync.enabled, the participants due have their turns after every
    batch (:meth:`HarvesterSimNode.settle`), the clock standing still meanwhile; before the first
    step the clock waits for ``sync.wait_for``.
    """
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.turns.serve = lambda seconds: executor.spin_once(timeout_sec=seconds)
    if node.synchronous:
        sync = node.get_parameter
        node.turns.wait_to_start(
            [n.strip() for n in sync('sync.wait_for').value.split(',') if n.strip()],
            float(sync('sync.join_timeout').value))
    next_serve = 0.0
    try:
        while rclpy.ok():
            try:
                if node.free_running:
                    if node.settle() == 0:
                        now = time.monotonic()
                        if now >= next_serve:
                            next_serve = now + SERVE_PERIOD
                            serve_ready(executor)
                    node.advance()
                else:
                    executor.spin_once(timeout_sec=0.05)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            # a failing callback must not end the simulation
            except Exception as exc:  # noqa: BLE001
                node.get_logger().error(
                    f'callback failed, still serving: {type(exc).__name__}: {exc}'
                )
                for arm in node.arms:
                    arm.trajectories.abandon(f'internal error: {type(exc).__name__}: {exc}')
    finally:
        executor.remove_node(node)


if __name__ == '__main__':
    sys.exit(main())
