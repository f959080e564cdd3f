# A table with objects drawn by seed from pybullet_data (random_urdfs/ plus the mug, the duck and
# the teddy), placed apart at random positions and yaws, then settled by simulation.
scene: tabletop
description: N seeded objects from pybullet_data on a table
physics:
  settle_s: 2.0
  rolling_friction: 0.002   # round blobs would otherwise keep rolling after the settle
  spinning_friction: 0.002
table:
  size_m: [0.8, 1.2]
  height_m: 0.75
view:                     # above the table's robot end, clear of the arm at its start pose (test_scenes)
  eye: [-0.35, 0.0, 1.75]
  target: [0.15, 0.0, 0.75]
random_objects:
  count: 5
  region_center_xy: [0.0, 0.0]
  region_size_m: [0.6, 0.9]
  min_gap_m: 0.02
  sources:
    - {urdf: "random_urdfs/*/*.urdf", weight: 2.0, label: blob}
    - {urdf: objects/mug.urdf, label: mug}
    - {urdf: duck_vhacd.urdf, label: duck}
    - {urdf: teddy_vhacd.urdf, label: teddy}
