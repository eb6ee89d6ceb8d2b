# Simulated harvester (pybullet), in the ROS 2 parameter-file format.
#
# The arm's link lengths, joint limits and speed limits and the gripper's radii are NOT here: they live in
# planner.yaml (arm.*, gripper.*) and the simulation reads them from there, so the simulated arm and the
# planned arm cannot disagree. This file holds what only the simulation needs.
# Values only: each parameter is declared once (type, range, description) in
# iprompt_ros/sim/params.py (SimParams); docs/parameters.md lists them. Nested keys become dotted
# ROS parameter names.
# Lengths in metres, angles in radians, times in seconds, masses in kg; frame: the arm base
# (docs/paper-reading.md).
/**:
  ros__parameters:
    physics:
      time_step: 0.004166666666666667   # 1/240 s; controller and IR sensors run every step
      solver_iterations: 50
      gravity: 9.81
    controller:
      # Computed torque tau = ID(q, qd, kp e + kd e' + qdd_ref): error dynamics e'' + kd e' + kp e = 0,
      # here omega = 30 rad/s, critically damped.
      kp: [900.0, 900.0, 900.0]
      kd: [60.0, 60.0, 60.0]
      effort_max: [150.0, 20.0, 10.0]   # N (z), N m (shoulder), N m (elbow); the URDF carries them too
      table_clearance: 0.005            # m; a goal whose reference comes closer to a table top is refused
      reference_effort: 0.8             # a goal whose reference needs more of effort_max is refused (the
                                        # planner's need at most 0.66 of z's, 0.42 and 0.23 of the others')
      arm_clearance: 0.03               # m, two arms: least gap along the row between their links that a
                                        # goal may leave; allocation.separation (arms.yaml) - 2
                                        # sip.cluster_radius (planner.yaml): a pick's pushes may leave the
                                        # allocator's footprint by a cluster radius
    stem:
      radius: 0.003                     # authors' ROS 1 scenes
      mass: 0.002
      default_stiffness: 0.2            # N m/rad, hinge spring where the scene gives no stiffness
      default_damping: 0.004            # N m s/rad (damping ratio ~0.2 on a 0.15 m stem, 20 g fruit)
      gravity_preload: true             # the scene pose is the rest pose, also for inclined stems
      stability_bound: 1.0              # sqrt(k/I) dt <= this (explicit springs diverge above 2)
      buckling: true                    # a fruit pushed towards its root shortens its stem (real stems
      compression_stiffness: 10.0       # buckle) against 10 N/m: 0.2 N, a fruit's weight, per 2 cm;
      axial_damping: 0.1                # false: rigid in length, a fruit's underside is a rigid stop
      max_compression: 0.05
    fruit:
      radius: 0.0135                    # a 27 mm strawberry; must not exceed gripper.fruit_radius_max
      mass: 0.02
      friction: 0.5
    funnel:
      height: 0.08                      # cone from the opening (r_g_max, planner.yaml) down to ...
      bottom_radius: 0.008              # ... this radius, smaller than a fruit
      segments: 8                       # flat finger plates approximating the cone
      wall_thickness: 0.002
      mass: 0.3
      ir_depth: 0.01                    # three infra-red beams across the funnel at this depth,
      ir_angles: [0.0, 1.0471975511965976, 2.0943951023931953]   # 60 degrees apart, through the axis
      ir_inset: 0.001
      ir_min_beams: 2                   # a fruit blocking two of the three beams is inside
      cut_lift: 0.02                    # on detecting the target the arm rises 2 cm, then cuts (paper)
      lift_duration: 0.2
      cut_delay: 0.05
      detect_timeout: 0.5
    robot:
      arm_base_height: 0.8              # the table-top plane is then 1.2 m above the ground
      link_drop: 0.1                    # links run under the funnel, which swallows fruits from below
      link_width: 0.04
      link_thickness: 0.02
      carriage_mass: 1.0
      link1_mass: 0.6
      link2_mass: 0.4
      chassis_size: [1.2, 0.6, 0.1]
      wheel_radius: 0.2
      punnet_position: [-0.35, 0.0, -0.3]   # on the chassis, behind the arm, below the links' sweep
      punnet_size: [0.12, 0.12, 0.05]
    tunnel:
      table_near_y: 0.15                # the table in front (+j) spans y in [0.15, 0.55] ...
      table_width: 0.4
      table_thickness: 0.04             # ... above z = table_top_z; the second table mirrors it at -y
      row_length: 6.0
      hoop_spacing: 1.5
      tunnel_height: 1.2
    metrics:
      altitude_tolerance: 0.002         # Table I: gripper "at a fruit's altitude" when |dz| <= 2 mm
      log_max_duration: 120.0           # the per-step log restarts with each pick and stops after this
    sync:                               # real_time_factor 0: the clock waits for the nodes' turns
      enabled: true
      timeout: 5.0                      # wall s a participant may take to answer a turn
      wait_for: ''                      # e.g. '/planner_node,/harvester_demo': before the first step
      join_timeout: 60.0
    camera:                             # an RGB-D camera on the robot (docs/perception.md)
      # Three views, robot frame: high on the arm's left, and low on either side of it. Chosen on
      # 300 tuning clusters (no held-out one looked at): with the two views before (beside the
      # column and low on its left) 13 clusters had a fruit hidden from both, the funnel then
      # swallowing it unseen; with these three, none. Each view costs about 2.6 ms a frame.
      positions: [-0.2, -0.05, 0.35, 0.25, 0.05, 0.05, -0.25, 0.05, 0.05]
      look_at: [0.0, 0.25, 0.30, 0.0, 0.25, 0.30, 0.0, 0.25, 0.30]   # the clusters' middle
      width: 320
      height: 240
      horizontal_fov: 69.0              # Intel RealSense D435 colour imager
      near: 0.05
      far: 3.0
      publish_images: false             # true: sensor_msgs/Image and CameraInfo per view
    detector:                           # what the planner is given (docs/perception.md, sources)
      source: truth                     # truth | camera | noise
      seed: 0
      min_visible_pixels: 40            # about a sixth of a whole fruit at 0.35 m
      depth_noise: 0.001                # 1 mm at 0 m ...
      depth_noise_quadratic: 0.008      # ... + 8 mm/m^2 z^2: 2 mm at 0.35 m (RGB-D, 2.1-3.1 mm RMSE)
      lateral_noise: 1.0                # the mask's edge: 1 px, 1.5 mm at 0.35 m
      persistent_error: 0.0015          # each fruit's own 1.5 mm per axis
      centre: sphere                    # fit the known radius to the visible surface
      miss_probability: 0.05            # a visible fruit missed in 5 % of frames
      ripeness_error: 0.05              # ripeness about 95 % right
      noise_sigma: 0.0025               # source noise: 2.5 mm per axis per frame
      noise_persistent: 0.0
      noise_drop: 0.0
    # Node settings, under /** too: a node-name section would override -p arguments and launch files
    # (rcl files -p values under /**, and a node's own section wins over it).
    gui: false
    scene: ''                           # e.g. c_iv (config/scenes/c_iv.yaml) or a path
    real_time_factor: 1.0               # 0: step as fast as possible
    controller_name: scara_arm_controller   # as in a ros2_control controllers file
    publish_robot_model: true
    clock_period: 0.01                  # one /clock message per 10 ms of simulated time
    detection_rate: 10.0                # Hz of simulated time, as a camera's
    detection_noise: 0.0
    detection_seed: 0
    state_rate: 50.0
    feedback_rate: 20.0
    default_path_tolerance: [0.0, 0.0, 0.0]   # 0: not checked, as JTC's defaults
    default_goal_tolerance: [0.0, 0.0, 0.0]
    stopped_velocity_tolerance: 0.01
    default_goal_time_tolerance: 1.0
    start_tolerance: 0.05
    max_trajectory_duration: 300.0
    max_trajectory_points: 5000
    max_scene_fruits: 200
