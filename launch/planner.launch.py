"""Launch the I-ProMP planner alone, for a robot of your own (docs/real_robot.md).

    ros2 launch iprompt_ros planner.launch.py detections_input:=detection3d record:=true

planner_node with the bundled config/planner.yaml and config/planner_node.yaml (or your own
files: ``planner_params:=``, ``node_params:=``), executing through the FollowJointTrajectory
action ``action_name`` of a joint_trajectory_controller (config/ros2_control/ has the example).
No simulation: detections come from your detector, joint states from your robot. With
``record:=true``, run_recorder_node records the run to MCAP under ``output``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('iprompt_ros'), 'config')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true: run on /clock (a simulation or a bag replayed '
                              'with --clock)'),
        DeclareLaunchArgument('planner_params', default_value=os.path.join(config, 'planner.yaml'),
                              description="the planner's parameter file (arm, gripper, ProMP, "
                              'SIP)'),
        DeclareLaunchArgument('node_params',
                              default_value=os.path.join(config, 'planner_node.yaml'),
                              description="planner_node's own parameter file (topics, timeouts)"),
        DeclareLaunchArgument('action_name',
                              default_value='/scara_arm_controller/follow_joint_trajectory',
                              description="the arm controller's FollowJointTrajectory action"),
        DeclareLaunchArgument('detections_input', default_value='poses',
                              description='poses (PoseArray pair) or detection3d '
                              '(vision_msgs/Detection3DArray)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='true: record the run with run_recorder_node'),
        DeclareLaunchArgument('output', default_value='runs/{stamp}',
                              description="the recorder's bag directory"),
        Node(package='iprompt_ros', executable='planner_node', name='planner_node',
             output='screen', parameters=[
                 LaunchConfiguration('planner_params'), LaunchConfiguration('node_params'),
                 {'use_sim_time': use_sim_time,
                  'action_name': LaunchConfiguration('action_name'),
                  'detections_input': LaunchConfiguration('detections_input')}]),
        Node(package='iprompt_ros', executable='run_recorder_node', name='run_recorder_node',
             output='screen', condition=IfCondition(LaunchConfiguration('record')),
             parameters=[os.path.join(config, 'run_recorder.yaml'),
                         {'use_sim_time': use_sim_time,
                          'output': LaunchConfiguration('output')}]),
    ])
