# A rope on a table: 20 rigid capsules joined by point-to-point constraints (links segment_00 ...).
scene: rope
description: a 0.6 m rope of 20 capsules on a table
table:
  size_m: [0.8, 1.2]
  height_m: 0.75
view:                     # above the table's robot end, clear of the arms at their start pose (test_scenes)
  eye: [-0.4, 0.0, 1.75]
  target: [0.1, 0.0, 0.75]
objects:
  - name: rope
    type: rope
    xy: [0.0, 0.0]
    yaw_deg: 90
    jitter: {yaw_deg: 20}
