# C_III: the target at the same level as its neighbours, and a second ripe fruit further along the row
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'C_III: the target at the same level as its neighbours, and a second
  ripe fruit further along the row'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.3]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [0.031, 0.25, 0.3]
  stem_root: [0.031, 0.25, 0.4]
- id: n2
  ripe: false
  position: [-0.031, 0.25, 0.3]
  stem_root: [-0.031, 0.25, 0.4]
- id: n3
  ripe: false
  position: [0.0, 0.281, 0.305]
  stem_root: [0.0, 0.281, 0.4]
- id: ripe2
  ripe: true
  position: [0.12, 0.26, 0.31]
  stem_root: [0.12, 0.26, 0.4]
