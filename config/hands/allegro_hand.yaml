# Allegro Hand v4 (right): EVALUATION ONLY, the paper's unseen hand (trainable: false). Frames: the URDF root
# `world1`; metres, radians.
name: allegro_hand
urdf: allegro_hand_right
root_frame: world1
palm_frame: palm_link
approach: [1.0, 0.0, 0.0]
tip_radius_m: 0.014
contact_band_m: [0.01, 0.0142]      # the reference's
fingers:
  - {name: index, joints: [joint_0.0, joint_1.0, joint_2.0, joint_3.0], tip_frame: link_3.0_tip}
  - {name: middle, joints: [joint_4.0, joint_5.0, joint_6.0, joint_7.0], tip_frame: link_7.0_tip}
  - {name: ring, joints: [joint_8.0, joint_9.0, joint_10.0, joint_11.0], tip_frame: link_11.0_tip}
  - {name: thumb, joints: [joint_12.0, joint_13.0, joint_14.0, joint_15.0], tip_frame: link_15.0_tip}
open_pose: {joint_12.0: 0.3}        # thumb rotation (docs/REFERENCE.md §2.8); the others 0
contact_counts: [1, 2, 3, 4]
standoff_range_m: [0.01, 0.08]
trainable: false
cloud_skip_links: []
collision_pairs: all
collision_spheres: {}
# The Allegro's CAN joint order: index, middle, ring, thumb, 4 joints each (joint_0.0 ... joint_15.0).
hardware_joint_order: [joint_0.0, joint_1.0, joint_2.0, joint_3.0, joint_4.0, joint_5.0, joint_6.0, joint_7.0,
                       joint_8.0, joint_9.0, joint_10.0, joint_11.0, joint_12.0, joint_13.0, joint_14.0, joint_15.0]
mounts:
  flexiv_allegro: flange
