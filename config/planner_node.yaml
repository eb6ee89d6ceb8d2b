# planner_node's own settings, in the ROS 2 parameter-file format; the planner's parameters are in
# planner.yaml. Values only: each parameter is declared once (type, range, description) in
# iprompt_ros/config/params.py (PlannerNodeParams); docs/parameters.md lists them. Under /**: a node-name
# section would override -p arguments (rcl files -p values under /**; a node's own section wins).
/**:
  ros__parameters:
    table_top_z: 0.4                  # z_tt of the bundled scenes' table tops
    max_fruits: 5000
    sync_tolerance: 0.05
    detections_reliability: best_effort   # reliable: with the simulation (the demo, the evaluation)
    detections_input: poses           # detection3d: a detector's Detection3DArray, tracked per fruit
    plan_on_detections: true
    action_name: /scara_arm_controller/follow_joint_trajectory   # harvester_sim_node's controller
    goal_time_tolerance: 0.5
    server_timeout: 2.0
    detections_timeout: 2.0
    feedback_timeout: 1.0
    gripper_timeout: 2.0              # 0: no gripper report, a finished trajectory is a pick
    markers_period: 0.1
    answer_time: 0.0                  # synchronous clock: goals start when asked for
    answer_time_measured: false
    plan_tolerance: 0.002             # a plan missing a via-point by more than 2 mm is refused
    plan_memory_limit: 256.0          # MiB
    plan_work_limit: 0.5              # GFLOP
    overlap_tolerance: 0.015
    max_detection_age: 10.0
    max_clock_skew: 2.0
    scene: ''                         # a label only; the launch file sets harvester_sim_node's
    detection_frame: ''               # none: detections come in frame_id (or through tf2)
    detection_translation: [0.0, 0.0, 0.0]
    detection_rotation: [0.0, 0.0, 0.0, 1.0]
