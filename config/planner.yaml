# I-ProMP planner parameters, in the ROS 2 parameter-file format.
#
# This file is the one place for the arm's geometry and limits, the gripper's radii and the planner's
# settings: the ROS-free core (iprompt_ros.config.params.PlannerParams.default()), the planner node and the
# simulation all read it. Values only: each parameter is declared once (type, range,
# description) in iprompt_ros/config/params.py; docs/parameters.md lists them. planner_node's own settings
# are in planner_node.yaml. Nested keys become dotted ROS parameter names (arm.link1_length, ...).
# Lengths in metres, angles in radians, times in seconds, frame: the arm base
# (docs/paper-reading.md).
/**:
  ros__parameters:
    frame_id: arm_base
    arm:
      # SCARA PRR: prismatic z, then two revolute joints about z (authors' ROS 1 code).
      joint_names: [scara_z_joint, scara_shoulder_joint, scara_elbow_joint]
      link1_length: 0.210
      link2_length: 0.1407
      gripper_length: 0.0893          # continues link 2 to the gripper frame
      base_offset: [0.0, 0.0, 0.0]    # gripper frame at q = 0, minus the link terms
      position_min: [0.0, 0.0, 0.0]
      position_max: [0.51, 3.141592653589793, 3.141592653589793]
      velocity_max: [0.5, 2.0, 2.0]
      acceleration_max: [2.0, 8.0, 8.0]
      elbow: 1                        # +1: elbow joint angle >= 0 branch, -1: the mirror branch
      home_position: [0.0, 0.22, 0.12]  # Cartesian start of the first pick
    gripper:
      opening_radius: 0.03            # r_g_max
      fruit_radius_max: 0.015         # r_f_max
    promp:
      duration: 1.0                   # T
      switch_time: 0.85               # t1, MP1 -> MP2
      mp1_n_basis: 4
      mp1_width: 0.02                 # h of exp(-(z - c)^2 / (2 h)), phase units squared
      mp2_n_basis: 5
      mp2_width: 0.02
      mp2_grow_basis: true            # at least one MP2 basis function per via-point (false: the paper's 5)
      regularisation: 1.0e-9          # lambda of Eq. (3)
      weight_prior_variance: 1.0e-2   # added to Sigma_w's diagonal, see docs/reading.md
      n_steps: 100                    # samples of the planned path over [0, T]
      desired_variance: 1.0e-8        # Sigma_x* at start, p_bs, below-target and target
      push_variance: 1.0e-8           # Sigma_x* at the pushing via-points
      approach_offset: 0.1            # p_bs = p_ts - [0, 0, approach_offset]
      below_target_margin: 0.001      # below-target point: r_f_max + margin under p_ts
    demos:
      n_nominal: 10
      n_samples: 10
      end_std: 0.001
      radius: 0.05                    # end points spread around the goal at this distance
      layout: sphere                  # sphere (all three axes vary) or circle (the paper's, horizontal)
      seed: 0
    sip:
      pushing: true
      cluster_radius: 0.05            # r of the radius nearest neighbours
      level_tolerance: 0.015          # |dz| under which two fruits are at quasi-equal level
      push_overlap: 0.006             # the rim presses 6 mm into a pushed fruit (paper: 0), docs/reading.md
      signed_inclination: true        # a stem leaning towards the target is pushed further (paper: false)
      strategy: geometric             # push what enters the funnel's swept volume (paper: Algorithm 1)
      # geometric: in the way when the centre is within r_g_max + this. Tuning clusters 300-899, truth /
      # camera, occluded clean, rescued, spoiled: 0.003 98.4/98.4/1.6 % and 97.8/95.2/1.3 %; 0.0
      # 99.0/96.1/0.0 % and 98.0/94.4/0.8 %; -0.003 97.2/89.8/0.3 % and 97.0/90.5/0.8 %. A fruit
      # 30-33 mm off the axis is nudged aside by the rim; pushed, it knocked the target.
      occlusion_margin: 0.0
      low_occlusion_margin: 0.006     # geometric: ... for a fruit wholly below the target (tuning)
      clearance_margin: 0.005         # geometric: a pushed fruit clears the funnel's column by 5 mm
      max_swing: 0.8                  # geometric: largest swing of a pushed stem (rad)
      passages: true                  # geometric: rise through a gap between fruits rather than push
      passage_margin: 0.0             # geometric: a passage keeps fruits this far clear of the rim
    timing:
      mode: optimal                   # time-optimal under the joint limits (uniform: the paper's scaling)
      push_speed_max: 0.3             # gripper speed cap from p_bs to the target (m/s), chosen on tuning
      target_speed_max: 0.1           # gripper speed cap on reaching the target (m/s, 0: at rest)
      junction_refinement: 8          # timing grid steps per sample interval just before p_bs
    closed_loop:
      # Re-planning while a pick executes (docs/reading.md): off by default; the evaluation's mode
      # iprompt_closed switches it on. Thresholds chosen on the tuning clusters only.
      enabled: false
      max_replans: 3                  # at most this many re-plans (attempts) per pick
      period: 0.05                    # detections checked every 50 ms (simulated time)
      target_tolerance: 0.003         # the target moved 3 mm from where the plan aims: re-plan
      fruit_tolerance: 0.01           # a fruit to push, or back in the way, moved 1 cm from the plan's idea
      intrusion_margin: 0.0           # in the way: the rest of the path rises past it within r_g_max
      freeze_distance: 0.03           # none once the opening is within 3 cm below the target's centre
      replan: rest                    # rest: MP2 from the arm's position; fresh: a new plan from it
      # Detections are matched to the pick's fruits by position (their order names nothing), within
      # this of where each was at the last check. Tuning clusters, plans on detections 5 mm off per
      # axis, shuffled detections: 1 cm 84.6 % clean, 2 to 10 cm 96.2 %, as with the true names.
      # Under 2 r_f_max = 3 cm, the closest two fruits' centres can be.
      match_distance: 0.025
      # Moved means beyond the tolerance + 3 sigmas of the two estimates compared (a 3-D error's
      # norm stays under 2.8 sigma 95 % of the time). Tuning clusters, noise 3 mm a frame, 30
      # picks: 0 sigmas re-planned 24 times on jitter alone (3.0-3.4 mm "moves").
      uncertainty_sigmas: 3.0
      blend_time: 0.25                # a re-plan blends from the arm's velocity into the plan
    tracking:
      # Detections fused per fruit over frames (docs/perception.md); chosen on the tuning clusters.
      process_noise: 0.002            # a hanging fruit wanders 2 mm per s^0.5 unseen
      gate: 4.0                       # a detection within 4 sigmas of a fruit's estimate is it
      min_gate: 0.008                 # ... or within 8 mm, however sure the estimate
      jump_gate: 0.02                 # a fruit pushed up to 2 cm between frames keeps its name (under
                                      # 2 r_f_max: two fruits' centres are never that close)
      confirm: 2                      # planned on from its second detection
      forget_after: 3.0               # forgotten after 3 s unseen (the funnel hides fruits)
      ripeness_error: 0.05            # the detector's ripeness is about 95 % right
      ripeness_memory: 12.0
      max_target_sigma: 0.003         # a target less sure than 3 mm is not picked (tuning: at 15 mm
                                      # a frame, 6 mm let swapped tracks through, 4.5 % spoiled)
      target_rise_sigmas: 0.0         # the plan ends this many sigmas above the target's estimate;
                                      # tuning, camera, 300 clusters: 0, 2 and 4 the same clean picks
