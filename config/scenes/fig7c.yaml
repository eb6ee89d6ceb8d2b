# Fig. 7c: the target occluded by two stiff stem-fruits, one above and one below
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'Fig. 7c: the target occluded by two stiff stem-fruits, one above and
  one below'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.29]
  stem_root: [0.0, 0.25, 0.4]
- id: n_above
  ripe: false
  position: [0.015, 0.258, 0.325]
  stem_root: [0.015, 0.258, 0.4]
  stiffness: 0.5
- id: n_below
  ripe: false
  position: [-0.012, 0.238, 0.255]
  stem_root: [-0.001833, 0.238, 0.4]
  stiffness: 0.5
