# ros2_control's controller_manager with the SCARA arm's joint_trajectory_controller, for the lab's
# robot (docs/real_robot.md). The controller is named as harvester_sim_node's (controller_name in
# config/harvester_sim.yaml), so planner_node's default action_name,
# /scara_arm_controller/follow_joint_trajectory, reaches it unchanged; its tolerances are the
# simulation's, so that a goal the simulation accepts and ends the real controller treats alike.
# test/test_ros2_control.py checks both.
controller_manager:
  ros__parameters:
    update_rate: 240                  # Hz: the simulation's step (time_step 1/240 s)
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    scara_arm_controller:
      type: joint_trajectory_controller/JointTrajectoryController

scara_arm_controller:
  ros__parameters:
    joints: [scara_z_joint, scara_shoulder_joint, scara_elbow_joint]
    command_interfaces: [position]
    state_interfaces: [position, velocity]
    allow_partial_joints_goal: false
    constraints:
      stopped_velocity_tolerance: 0.01      # harvester_sim.yaml: stopped_velocity_tolerance
      goal_time: 1.0                        # harvester_sim.yaml: default_goal_time_tolerance
      scara_z_joint: {trajectory: 0.0, goal: 0.0}           # 0: not checked, as JTC's defaults
      scara_shoulder_joint: {trajectory: 0.0, goal: 0.0}
      scara_elbow_joint: {trajectory: 0.0, goal: 0.0}
