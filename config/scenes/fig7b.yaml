# Fig. 7b: the target occluded by two stiff unripe stem-fruits, one on each side (the paper's timing scene)
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'Fig. 7b: the target occluded by two stiff unripe stem-fruits, one on
  each side (the paper''s timing scene)'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.31]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [-0.022, 0.243, 0.29]
  stem_root: [-0.015392, 0.243, 0.4]
  stiffness: 0.5
- id: n2
  ripe: false
  position: [0.018, 0.254, 0.268]
  stem_root: [0.011394, 0.254, 0.4]
  stiffness: 0.5
