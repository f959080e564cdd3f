# Kinova KG-3 three-finger gripper of the MOVO arms: the MOVO URDF's sub-tree below right_gripper_base_link
# (contact_description.hands.subtree_urdf_xml), plus one pad frame per finger on the inner face of its distal
# link (the MOVO URDF has no fingertip frames). No Python of its own: everything is here.
name: kg3_gripper
urdf: movo_jaco7_kg3
subtree_root: right_gripper_base_link
urdf_note: "Source and licence: see movo_right_jaco7_kg3.urdf's header (Kinova Robotics, BSD-3-Clause). Added: fixed right_gripper_finger<i>_pad frames on the fingers' inner distal faces."
# The pad point in right_gripper_finger<i>_finger_tip_link: the surface point of finger_tip.stl nearest to the
# inner distal corner of the finger (the most distal mesh point closest to the gripper axis over the closing
# range, projected onto the mesh; outward normal there (0.65, -0.76, 0)).
extra_frames:
  - {name: right_gripper_finger1_pad, parent: right_gripper_finger1_finger_tip_link, xyz: [-0.0223, -0.0302, 0.0]}
  - {name: right_gripper_finger2_pad, parent: right_gripper_finger2_finger_tip_link, xyz: [-0.0223, -0.0302, 0.0]}
  - {name: right_gripper_finger3_pad, parent: right_gripper_finger3_finger_tip_link, xyz: [-0.0223, -0.0302, 0.0]}
root_frame: right_gripper_base_link
palm_frame: right_gripper_base_link
approach: [0.0, 0.0, -1.0]
tip_radius_m: 0.0                   # flat pads
contact_band_m: [0.0, 0.005]
fingers:
  - {name: finger1, joints: [right_gripper_finger1_joint], tip_frame: right_gripper_finger1_pad}
  - {name: finger2, joints: [right_gripper_finger2_joint], tip_frame: right_gripper_finger2_pad}
  - {name: finger3, joints: [right_gripper_finger3_joint], tip_frame: right_gripper_finger3_pad}
open_pose: {}
contact_counts: [2, 3]
standoff_range_m: [0.02, 0.07]
trainable: true
cloud_skip_links: []
collision_pairs: all
collision_spheres: {}
hardware_joint_order: [right_gripper_finger1_joint, right_gripper_finger2_joint, right_gripper_finger3_joint]
mounts:
  movo: right_ee_link               # the right arm's; the left gripper is the same part renamed left_
