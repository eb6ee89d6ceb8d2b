# A short row for the two-arm robot (issue 13): four clusters of polytunnel_row.yaml, the two middle ones
# within reach of both arms. Robot frame (docs/paper-reading.md), m.
description: 'Four clusters of polytunnel_row (c1, c4, c6, c8: x = -0.35, -0.05, 0.15, 0.35 m, robot
  frame), for the tests and a quick look'
frame_id: robot_base
table_top_z: 0.4
fruits:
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
