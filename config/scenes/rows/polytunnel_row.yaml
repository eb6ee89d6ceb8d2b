# A polytunnel row for the two-arm robot (issue 13): config/arms.yaml's arms at x = -0.2 and +0.2 m
# reach it from where the robot stands. Robot frame (docs/paper-reading.md): x along the row, y across
# towards the table, z up (m). Clusters as the bundled C_I / C_II scenes, 0.1 m apart.
description: 'A polytunnel row for the two-arm robot: 10 clusters 0.1 m apart along the row (x from -0.45
  to 0.45 m, robot frame), each a ripe target with two unripe neighbours (C_I level, C_II below, C_I
  below in turn)'
frame_id: robot_base
table_top_z: 0.4
fruits:
- id: c0_target
  ripe: true
  position: [-0.45, 0.25, 0.3]
  stem_root: [-0.45, 0.25, 0.4]
- id: c0_n1
  ripe: false
  position: [-0.415, 0.25, 0.3]
  stem_root: [-0.415, 0.25, 0.4]
- id: c0_n2
  ripe: false
  position: [-0.47, 0.275, 0.3]
  stem_root: [-0.47, 0.275, 0.4]
- id: c1_target
  ripe: true
  position: [-0.35, 0.26, 0.26]
  stem_root: [-0.35, 0.26, 0.4]
- id: c1_n1
  ripe: false
  position: [-0.325, 0.26, 0.31]
  stem_root: [-0.35, 0.26, 0.4]
- id: c1_n2
  ripe: false
  position: [-0.37, 0.27, 0.3]
  stem_root: [-0.35, 0.26, 0.4]
- id: c2_target
  ripe: true
  position: [-0.25, 0.25, 0.27]
  stem_root: [-0.25, 0.25, 0.4]
- id: c2_n1
  ripe: false
  position: [-0.22, 0.255, 0.31]
  stem_root: [-0.22, 0.255, 0.4]
- id: c2_n2
  ripe: false
  position: [-0.28, 0.245, 0.3]
  stem_root: [-0.28, 0.245, 0.4]
- id: c3_target
  ripe: true
  position: [-0.15, 0.27, 0.3]
  stem_root: [-0.15, 0.27, 0.4]
- id: c3_n1
  ripe: false
  position: [-0.115, 0.27, 0.3]
  stem_root: [-0.115, 0.27, 0.4]
- id: c3_n2
  ripe: false
  position: [-0.17, 0.295, 0.3]
  stem_root: [-0.17, 0.295, 0.4]
- id: c4_target
  ripe: true
  position: [-0.05, 0.25, 0.26]
  stem_root: [-0.05, 0.25, 0.4]
- id: c4_n1
  ripe: false
  position: [-0.025, 0.25, 0.31]
  stem_root: [-0.05, 0.25, 0.4]
- id: c4_n2
  ripe: false
  position: [-0.07, 0.26, 0.3]
  stem_root: [-0.05, 0.25, 0.4]
- id: c5_target
  ripe: true
  position: [0.05, 0.26, 0.27]
  stem_root: [0.05, 0.26, 0.4]
- id: c5_n1
  ripe: false
  position: [0.08, 0.265, 0.31]
  stem_root: [0.08, 0.265, 0.4]
- id: c5_n2
  ripe: false
  position: [0.02, 0.255, 0.3]
  stem_root: [0.02, 0.255, 0.4]
- id: c6_target
  ripe: true
  position: [0.15, 0.25, 0.3]
  stem_root: [0.15, 0.25, 0.4]
- id: c6_n1
  ripe: false
  position: [0.185, 0.25, 0.3]
  stem_root: [0.185, 0.25, 0.4]
- id: c6_n2
  ripe: false
  position: [0.13, 0.275, 0.3]
  stem_root: [0.13, 0.275, 0.4]
- id: c7_target
  ripe: true
  position: [0.25, 0.27, 0.26]
  stem_root: [0.25, 0.27, 0.4]
- id: c7_n1
  ripe: false
  position: [0.275, 0.27, 0.31]
  stem_root: [0.25, 0.27, 0.4]
- id: c7_n2
  ripe: false
  position: [0.23, 0.28, 0.3]
  stem_root: [0.25, 0.27, 0.4]
- id: c8_target
  ripe: true
  position: [0.35, 0.26, 0.27]
  stem_root: [0.35, 0.26, 0.4]
- id: c8_n1
  ripe: false
  position: [0.38, 0.265, 0.31]
  stem_root: [0.38, 0.265, 0.4]
- id: c8_n2
  ripe: false
  position: [0.32, 0.255, 0.3]
  stem_root: [0.32, 0.255, 0.4]
- id: c9_target
  ripe: true
  position: [0.45, 0.25, 0.3]
  stem_root: [0.45, 0.25, 0.4]
- id: c9_n1
  ripe: false
  position: [0.485, 0.25, 0.3]
  stem_root: [0.485, 0.25, 0.4]
- id: c9_n2
  ripe: false
  position: [0.43, 0.275, 0.3]
  stem_root: [0.43, 0.275, 0.4]
