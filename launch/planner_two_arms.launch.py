"""Launch the two-arm planners and the allocator alone, for a robot of your own.

    ros2 launch iprompt_ros planner_two_arms.launch.py record:=true

One planner_node per arm of config/arms.yaml, in the arm's namespace (its frame, joints, elbow
branch, limits and controller from iprompt_ros.config.arms.RobotArm.planner_overrides), and
allocator_node, which shares the targets out and starts the picks. No simulation: the arms'
controllers are the robot's (``/<arm>/scara_arm_controller/follow_joint_trajectory``), the
detections its detector's. docs/real_robot.md; ``two_arms.launch.py`` is the same graph with the
simulation. The viewer configs config/two_arms.rviz and config/two_arms.foxglove.json show it
where the robot has the simulation's frames (robot_base, ``<arm>_base``) and one
/robot_description of both arms.
"""

import dataclasses
import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.params import PlannerNodeParams, PlannerParams, RobotArmsParams
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('iprompt_ros'), 'config')
    use_sim_time = LaunchConfiguration('use_sim_time')
    robot = RobotArmsParams.default()
    arms = robot_arms(dataclasses.replace(robot.arms, count=2), PlannerParams.default())
    action = PlannerNodeParams.default().action_name
    nodes = [
        Node(package='iprompt_ros', executable='allocator_node', name='allocator_node',
             output='screen', parameters=[
                 os.path.join(config, 'planner.yaml'), os.path.join(config, 'arms.yaml'),
                 {'arms.count': 2, 'use_sim_time': use_sim_time}]),
        Node(package='iprompt_ros', executable='run_recorder_node', name='run_recorder_node',
             output='screen', condition=IfCondition(LaunchConfiguration('record')),
             parameters=[os.path.join(config, 'run_recorder.yaml'),
                         {'use_sim_time': use_sim_time,
                          'output': LaunchConfiguration('output')}]),
    ]
    for arm in arms:
        overrides = arm.planner_overrides(robot.robot_frame, action)
        # The allocator asks for each pick: no plan on every detection frame.
        overrides.update(plan_on_detections=False)
        nodes.append(Node(package='iprompt_ros', executable='planner_node', name='planner_node',
                          namespace=arm.name, output='screen', parameters=[
                              os.path.join(config, 'planner.yaml'),
                              os.path.join(config, 'planner_node.yaml'),
                              {**overrides, 'use_sim_time': use_sim_time}]))
    return LaunchDescription([
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true: run on /clock (a simulation or a bag replayed '
                              'with --clock)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='true: record the run with run_recorder_node'),
        DeclareLaunchArgument('output', default_value='runs/{stamp}',
                              description="the recorder's bag directory"),
        *nodes,
    ])
