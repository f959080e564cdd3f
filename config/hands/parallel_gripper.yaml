# The project's two-jaw parallel gripper (robots/parallel_gripper, project-authored). No Python of its own.
name: parallel_gripper
urdf: parallel_gripper
root_frame: base_link
palm_frame: base_link
approach: [0.0, 0.0, 1.0]
tip_radius_m: 0.0
contact_band_m: [0.0, 0.005]
fingers:
  - {name: left, joints: [finger_left_joint], tip_frame: finger_left_tip}
  - {name: right, joints: [finger_right_joint], tip_frame: finger_right_tip}
open_pose: {}
open_at_upper_limit: true           # open: both jaws at their upper limit
contact_counts: [2]
standoff_range_m: [0.005, 0.035]
palm_sampler: antipodal             # jaws on a pair of opposite surface points
trainable: true
cloud_skip_links: []
collision_pairs: all
collision_spheres: {}
hardware_joint_order: [finger_left_joint, finger_right_joint]
mounts: {}
