# C_VI: the target occluded by a stiff inclined stem-fruit on one side and a straight stem-fruit on the other, at one level
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
description: 'C_VI: the target occluded by a stiff inclined stem-fruit on one side
  and a straight stem-fruit on the other, at one level'
frame_id: arm_base
table_top_z: 0.4
fruits:
- id: target
  ripe: true
  position: [0.0, 0.25, 0.3]
  stem_root: [0.0, 0.25, 0.4]
- id: n1
  ripe: false
  position: [-0.018, 0.238, 0.26]
  stem_root: [-0.001119, 0.238, 0.4]
  stiffness: 0.5
- id: n2
  ripe: false
  position: [0.02, 0.25, 0.265]
  stem_root: [0.02, 0.25, 0.4]
