# A kitchen counter: microwave and toaster on the table, a fridge on the floor beside it, and
# tableware and food in front.  The robot works from -x; cabinet fronts face it (yaw 180).
# Sizes and masses: the defaults of sim_bridge.core.objects (real-world values), unless given.
scene: kitchen
description: table with a microwave, toaster, plate with a slice of bread, cup, milk box; fridge beside it
physics:
  timestep_s: 1/240
  settle_s: 0.5
table:
  size_m: [0.8, 1.6]
  height_m: 0.75
view:                     # behind the robot, to its right: the microwave's and fridge's fronts, clear of the arm (test_scenes)
  eye: [-1.2, -1.1, 1.9]
  target: [0.1, -0.3, 0.75]
  fov_deg: 62
objects:
  - name: microwave          # links: body, door (joint door_hinge, 0..110 deg), handle
    type: microwave
    xy: [0.17, 0.42]
    yaw_deg: 180
  - name: fridge             # links: body, door (joint door_hinge, 0..120 deg), handle
    type: fridge
    support: floor
    xy: [0.075, -1.15]
    yaw_deg: 180
  - name: toaster
    type: toaster
    xy: [0.22, -0.35]
    yaw_deg: 90
  - name: plate
    type: plate
    xy: [-0.12, 0.05]
  - name: bread
    type: bread_slice
    support: plate
    xy: [-0.12, 0.05]
    yaw_deg: 20
    jitter: {yaw_deg: 15}
  - name: cup                # links: body, handle
    type: cup
    xy: [-0.16, -0.22]
    yaw_deg: -90
    jitter: {xy_m: 0.02, yaw_deg: 30}
  - name: milk
    type: milk_box
    xy: [0.1, -0.04]
    jitter: {xy_m: 0.02, yaw_deg: 20}
