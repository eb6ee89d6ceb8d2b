# C_II, connected stems (one root): the target above two unripe neighbours; one stem already leans clear (d_theta <= 0)
# Stems do not cross: each occluder stem passes beside the target stem (C_II stems share one root).
# Arm base frame (docs/paper-reading.md): x along the row, y across away from the robot, z up (m).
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
  position: [0.015, 0.285, 0.275]
  stem_root: [-0.03, 0.25, 0.4]
- id: n2
  ripe: false
  position: [-0.018, 0.245, 0.257]
  stem_root: [-0.03, 0.25, 0.4]
