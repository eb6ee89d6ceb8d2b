"""The tests' side of planner_node.

It holds a client that publishes detections and collects what the planner publishes, Fig. 7b's
detections, and a camera frame to send them in.
"""

from __future__ import annotations

import math

import numpy as np
import rclpy
from geometry_msgs.msg import Pose, PoseArray
from iprompt_msgs.msg import PlanReport
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from iprompt_ros.config.resources import config_path
from iprompt_ros.graph import spin_until
from iprompt_ros.planning.frames import FrameTransform, quaternion_multiply, rotation_matrix
from iprompt_ros.planning.scene import Scene
from iprompt_ros.ros.conversions import pose_arrays_from_scene

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


class Client:
    """The test's side of the graph: publishes detections, collects what the planner publishes."""

    def __init__(self, context, detections_qos=10) -> None:
        self.node = rclpy.create_node('planner_test_client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.ripe = self.node.create_publisher(PoseArray, 'fruits/ripe', detections_qos)
        self.unripe = self.node.create_publisher(PoseArray, 'fruits/unripe', detections_qos)
        self.trajectories: list[JointTrajectory] = []
        self.reports: list[PlanReport] = []
        self.node.create_subscription(
            JointTrajectory, 'planned_trajectory', self.trajectories.append, LATCHED
        )
        self.node.create_subscription(
            PlanReport, 'planner_node/plan_report', self.reports.append, 10
        )

    def wait(self, condition, timeout: float = 10.0) -> bool:
        return spin_until(self.executor, condition, timeout, period=0.05)

    def wait_for_planner(self) -> None:
        assert self.wait(
            lambda: self.ripe.get_subscription_count() > 0
            and self.unripe.get_subscription_count() > 0,
            30.0,
        ), 'planner_node did not start'

    def send(self, ripe: PoseArray, unripe: PoseArray) -> None:
        stamp = self.node.get_clock().now().to_msg()
        ripe.header.stamp = unripe.header.stamp = stamp
        self.ripe.publish(ripe)
        self.unripe.publish(unripe)

    def plan_for(self, ripe: PoseArray, unripe: PoseArray, timeout: float = 10.0,
                 resend: float = 1.0) -> PlanReport | None:
        """Return the plan report of this pair, sent again every ``resend`` s until it comes.

        The planner's subscriptions are best effort, and a pair sent while the endpoints still
        match is lost.
        """
        before = len(self.reports)

        def send_and_wait() -> None:
            self.send(ripe, unripe)
            self.wait(lambda: len(self.reports) > before, resend)

        spin_until(
            None, lambda: len(self.reports) > before, timeout, period=0.0, between=send_and_wait
        )
        return self.reports[-1] if len(self.reports) > before else None

    def planned_on(self, stamp) -> list[PlanReport]:
        """Return the plan reports of detections stamped ``stamp`` (builtin_interfaces/Time).

        By the detections' stamp, not by counting: under load the report of a pair that
        :meth:`plan_for` sent again comes in after the next case's pair was sent.
        """
        return [r for r in self.reports if r.detections_stamp == stamp]

    def call(self, service_type, name: str, request):
        """Return the answer of service ``name``.

        A parameter service's request is sent again when no answer came: ``wait_for_service``
        returns once the server has the client's request reader matched, and a server that
        answers before it has matched the client's response reader drops the answer (a quiet
        clean-clone run logged ``failed to send response (timeout): client will not receive
        response`` and the test waited 10 s for nothing). Asking twice for a parameter changes
        nothing; a pick request is never sent twice.
        """
        client = self.node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=10.0), name
        tries = 3 if service_type.__module__.startswith('rcl_interfaces.') else 1
        futures = []
        for _ in range(tries):
            futures.append(client.call_async(request))
            # any answer counts, a late one to an earlier request too
            if self.wait(lambda: any(f.done() for f in futures), 10.0 if tries == 1 else 5.0):
                return next(f for f in futures if f.done()).result()
        raise AssertionError(f'{name} did not answer')

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def fig7b_detections() -> tuple[PoseArray, PoseArray, Scene]:
    scene = Scene.from_yaml(config_path('scenes', 'fig7b.yaml'))
    ripe, unripe = pose_arrays_from_scene(scene, stamp=None)
    return ripe, unripe, scene


#: The camera's pose in arm_base: 0.6 m up, looking down (180 deg about x), turned 30 deg about z.
CAMERA = FrameTransform.from_values(
    'arm_base',
    'camera',
    [0.05, -0.3, 0.6],
    quaternion_multiply(
        [0.0, 0.0, math.sin(math.pi / 12), math.cos(math.pi / 12)], [1.0, 0.0, 0.0, 0.0]
    ),
)


def in_camera(message: PoseArray) -> PoseArray:
    """Return the poses of an arm_base PoseArray as the camera sees them.

    CAMERA's inverse is applied by hand.
    """
    out = PoseArray(header=type(message.header)(frame_id='camera'))
    rotation = rotation_matrix(CAMERA.rotation)
    inverse = CAMERA.rotation * [-1, -1, -1, 1]
    for pose in message.poses:
        p = rotation.T @ (
            np.array([pose.position.x, pose.position.y, pose.position.z]) - CAMERA.translation
        )
        o = pose.orientation
        q = quaternion_multiply(inverse, [o.x, o.y, o.z, o.w])
        seen = Pose()
        seen.position.x, seen.position.y, seen.position.z = p.tolist()
        seen.orientation.x, seen.orientation.y, seen.orientation.z, seen.orientation.w = q.tolist()
        out.poses.append(seen)
    return out
