"""Launch the two-arm robot (issue 13) on real ROS 2 Jazzy installs (`ros2 launch`).

    ros2 launch iprompt_ros two_arms.launch.py scene:=rows/polytunnel_row real_time_factor:=1.0

harvester_sim_node with config/arms.yaml's two arms, one planner_node per arm in its namespace
(its frame, joints, elbow branch, limits, controller and the robot frame's pose in its base
frame from iprompt_ros.config.arms.RobotArm.planner_overrides) and allocator_node, which starts the
picks. On machines without the launch packages, ``iprompt-demo --arms 2`` starts the same graph,
with a recorder, and prints the figures.

To watch both arms: ``rviz2 -d $(ros2 pkg prefix --share iprompt_ros)/config/two_arms.rviz``, or
Foxglove with the layout config/two_arms.foxglove.json.
"""

import dataclasses
import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.params import PlannerNodeParams, PlannerParams, RobotArmsParams
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('iprompt_ros'), 'config')
    scene = LaunchConfiguration('scene')
    rtf = LaunchConfiguration('real_time_factor')
    use_sim_time = LaunchConfiguration('use_sim_time')
    robot = RobotArmsParams.default()
    arms = robot_arms(dataclasses.replace(robot.arms, count=2), PlannerParams.default())
    action = PlannerNodeParams.default().action_name
    two = {'arms.count': 2}
    nodes = [
        Node(package='iprompt_ros', executable='harvester_sim_node', name='harvester_sim_node',
             output='screen', parameters=[
                 os.path.join(config, 'planner.yaml'), os.path.join(config, 'harvester_sim.yaml'),
                 os.path.join(config, 'arms.yaml'),
                 {**two, 'scene': scene, 'real_time_factor': rtf}]),
        Node(package='iprompt_ros', executable='allocator_node', name='allocator_node',
             output='screen', parameters=[
                 os.path.join(config, 'planner.yaml'), os.path.join(config, 'arms.yaml'),
                 {**two, 'use_sim_time': use_sim_time}]),
    ]
    for arm in arms:
        overrides = arm.planner_overrides(robot.robot_frame, action)
        # The allocator asks for each pick: no plan on every detection frame.
        overrides.update(plan_on_detections=False, use_sim_time=use_sim_time)
        nodes.append(Node(package='iprompt_ros', executable='planner_node', name='planner_node',
                          namespace=arm.name, output='screen', parameters=[
                              os.path.join(config, 'planner.yaml'),
                              os.path.join(config, 'planner_node.yaml'),
                              {**overrides, 'scene': scene}]))
    return LaunchDescription([
        DeclareLaunchArgument('scene', default_value='rows/polytunnel_row',
                              description='bundled scene (or row) name, or a path'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='0: as fast as possible'),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description="true: the planners and the allocator run on the "
                              "simulation's /clock"),
        *nodes,
    ])
