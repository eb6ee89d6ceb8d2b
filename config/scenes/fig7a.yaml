# Fig. 7a: the target occluded by one stiff inclined stem and an unripe fruit
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'Fig. 7a: the target occluded by one stiff inclined stem and an unripe
  fruit'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.31]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [-0.015, 0.265, 0.27]
  stem_root: [-0.001956, 0.265, 0.4]
  stiffness: 0.5
