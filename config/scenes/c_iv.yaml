# C_IV: the target occluded by one stiff inclined stem with an unripe fruit below it
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'C_IV: the target occluded by one stiff inclined stem with an unripe
  fruit below it'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.3]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [0.012, 0.262, 0.262]
  stem_root: [0.000936, 0.262, 0.4]
  stiffness: 0.5
