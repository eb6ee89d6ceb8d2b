<?xml version="1.0"?>
<!-- The SCARA arm's ros2_control description, to be placed inside the robot's URDF (<robot>) beside
     the joints of urdf/thorvald_scara.urdf. Joints and limits as in that URDF; the command interface
     is position, which most arm drives accept (an effort interface, as the simulation's computed
     torque controller, needs gravity compensation for scara_z_joint that joint_trajectory_controller's
     PID does not give). mock_components/GenericSystem echoes the commands, so that the controller and
     planner_node can be tried without the arm: replace it with the arm's hardware plugin. The mock
     starts at the planner's home (arm.home_position, joints by its inverse kinematics).
     test/test_ros2_control.py checks it against the URDF and the planner's parameters;
     docs/real_robot.md says how to use it. -->
<ros2_control name="scara_arm" type="system">
  <hardware>
    <plugin>mock_components/GenericSystem</plugin>
  </hardware>
  <joint name="scara_z_joint">
    <command_interface name="position">
      <param name="min">0.0</param>
      <param name="max">0.51</param>
    </command_interface>
    <state_interface name="position">
      <param name="initial_value">0.12</param>
    </state_interface>
    <state_interface name="velocity"/>
  </joint>
  <joint name="scara_shoulder_joint">
    <command_interface name="position">
      <param name="min">0.0</param>
      <param name="max">3.14159265359</param>
    </command_interface>
    <state_interface name="position">
      <param name="initial_value">0.443</param>
    </state_interface>
    <state_interface name="velocity"/>
  </joint>
  <joint name="scara_elbow_joint">
    <command_interface name="position">
      <param name="min">0.0</param>
      <param name="max">3.14159265359</param>
    </command_interface>
    <state_interface name="position">
      <param name="initial_value">2.098</param>
    </state_interface>
    <state_interface name="velocity"/>
  </joint>
</ros2_control>
