"""The arms of a robot (issue 13): each one's name, mounting and parameters, from config/arms.yaml.

ROS-free. With ``arms.count`` 1 the robot is the single arm of ``config/planner.yaml`` at the
origin of the robot frame, under the single-arm names (no namespace): nothing changes. With 2,
each arm of ``arms.names`` stands at ``(arms.mount_x[k], arms.mount_y, arms.mount_z)`` in the robot
frame, facing the same table, with its own joint names (``<name>_`` before the single arm's), base
frame (``<name>_base``), and, for the ``arms.mirrored`` one, the mirrored elbow branch and limits.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from iprompt_ros.params import ArmMountParams, ArmParams, PlannerParams


@dataclass(frozen=True)
class RobotArm:
    """One arm of the robot.

    Attributes
    ----------
    name : str
        Its namespace ('' for the single arm).
    mount : array, shape (3,)
        Its base frame's origin in the robot frame (m).
    arm : ArmParams
        Its parameters in its own base frame (joint names, elbow branch, limits).
    frame_id : str
        Its base frame's name.
    """

    name: str
    mount: np.ndarray
    arm: ArmParams
    frame_id: str

    def planner_overrides(self, robot_frame: str) -> dict[str, object]:
        """planner_node parameters of this arm (dotted names).

        Its frame, joints, branch, limits, and the robot frame's pose in its base frame for the
        detections (detection_frame).
        """
        return {'frame_id': self.frame_id, 'arm.joint_names': list(self.arm.joint_names),
                'arm.elbow': self.arm.elbow, 'arm.position_min': list(self.arm.position_min),
                'arm.position_max': list(self.arm.position_max),
                'detection_frame': robot_frame,
                'detection_translation': (-self.mount).tolist(),
                'detection_rotation': [0.0, 0.0, 0.0, 1.0]}


def mirrored(arm: ArmParams) -> ArmParams:
    """Return the arm on the other elbow branch.

    ``elbow`` negated and the elbow joint's limits mirrored (theta_2 in [-max, -min]); the home
    position stays, reached on the new branch.
    """
    low, high = list(arm.position_min), list(arm.position_max)
    low[2], high[2] = -arm.position_max[2], -arm.position_min[2]
    return dataclasses.replace(arm, elbow=-arm.elbow, position_min=tuple(low),
                               position_max=tuple(high))


def robot_arms(arms: ArmMountParams, planner: PlannerParams) -> list[RobotArm]:
    """Return the robot's arms, in the order of ``arms.names`` (left to right as mounted)."""
    if arms.count == 1:
        return [RobotArm('', np.zeros(3), planner.arm, planner.frame_id)]
    result = []
    for name, x in zip(arms.names, arms.mount_x):
        arm = dataclasses.replace(planner.arm, joint_names=tuple(
            f'{name}_{joint}' for joint in planner.arm.joint_names))
        if name == arms.mirrored:
            arm = mirrored(arm)
        result.append(RobotArm(name, np.array([x, arms.mount_y, arms.mount_z], dtype=float), arm,
                               f'{name}_base'))
    return result
