# C_I, isolated detached stems: the target below two unripe neighbours
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'C_I, isolated detached stems: the target below two unripe neighbours'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.26]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [0.02, 0.25, 0.31]
  stem_root: [0.02, 0.25, 0.4]
- id: n2
  ripe: false
  position: [-0.025, 0.255, 0.3]
  stem_root: [-0.025, 0.255, 0.4]
