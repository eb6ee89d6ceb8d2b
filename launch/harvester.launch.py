"""Launch the simulated harvester and the I-ProMP planner.

(real ROS 2 Jazzy installs, `ros2 launch`).

    ros2 launch iprompt_ros harvester.launch.py scene:=fig7b real_time_factor:=1.0 gui:=false

The planner runs on the simulation's /clock and labels its plan reports with the scene's name. On
machines without the launch packages, ``ros2 run iprompt_ros iprompt-demo``
(iprompt_ros.cli.demo) starts the same pair, with a recorder, and picks every ripe fruit.

To watch it: ``rviz2 -d $(ros2 pkg prefix --share iprompt_ros)/config/harvester.rviz``, or
Foxglove with the layout config/harvester.foxglove.json.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch_ros.actions import Node

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('iprompt_ros'), 'config')
    scene = LaunchConfiguration('scene')
    rtf = LaunchConfiguration('real_time_factor')
    gui = LaunchConfiguration('gui')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'scene', default_value='c_iv', description='bundled scene name or a path'
            ),
            DeclareLaunchArgument(
                'real_time_factor', default_value='1.0', description='0: as fast as possible'
            ),
            DeclareLaunchArgument('gui', default_value='false', description='pybullet GUI'),
            DeclareLaunchArgument(
                'use_sim_time', default_value='true',
                description="true: the planner runs on the simulation's /clock (false: on wall "
                'time, detections stamped in wall time)'),
            Node(
                package='iprompt_ros',
                executable='harvester_sim_node',
                name='harvester_sim_node',
                output='screen',
                parameters=[
                    os.path.join(config, 'planner.yaml'),
                    os.path.join(config, 'harvester_sim.yaml'),
                    {'scene': scene, 'real_time_factor': rtf, 'gui': gui},
                ],
            ),
            Node(
                package='iprompt_ros',
                executable='planner_node',
                name='planner_node',
                output='screen',
                parameters=[
                    os.path.join(config, 'planner.yaml'),
                    {'use_sim_time': use_sim_time, 'scene': scene},
                ],
            ),
        ]
    )
