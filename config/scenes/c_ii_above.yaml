# C_II, connected stems (one root): the target above two unripe neighbours; one stem already leans clear (d_theta <= 0)
# Arm base frame (READING.md): x along the row, y across it away from the robot, z up; metres.
description: 'C_II, connected stems (one root): the target above two unripe neighbours;
  one stem already leans clear (d_theta <= 0)'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.3]
  stem_root: [-0.03, 0.25, 0.4]
- id: n1
  ripe: false
  position: [0.02, 0.25, 0.265]
  stem_root: [-0.03, 0.25, 0.4]
- id: n2
  ripe: false
  position: [-0.022, 0.232, 0.282]
  stem_root: [-0.03, 0.25, 0.4]
