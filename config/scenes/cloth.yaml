# Two mass-spring cloths lying on a table: a square towel and a T-shirt (its mesh generated from
# the T outline).  Soft bodies: the world is made with RESET_USE_DEFORMABLE_WORLD.
scene: cloth
description: a square cloth and a T-shirt on a table
physics:
  settle_s: 0.5
table:
  size_m: [0.9, 1.4]
  height_m: 0.75
view:                     # above the table's robot end, clear of the arm at its start pose (test_scenes)
  eye: [-0.35, 0.0, 1.85]
  target: [0.1, -0.05, 0.75]
objects:
  - name: towel
    type: cloth
    xy: [0.0, 0.4]
    z: 0.01
  - name: tshirt             # hem towards +x, sleeves along y
    type: tshirt
    xy: [0.0, -0.22]
    z: 0.01
    yaw_deg: 90
