# LEAP Hand (right): the hand model contact synthesis and grasp refinement share (contact_description.hands).
# Frames: the URDF root `world` (ManiFM's empty frame, fixed to palm_lower); metres, radians. The motor map of the
# real hand is leap_hand_dynamixel.yaml (see README.md here).
name: leap_hand
urdf: leap_hand_right               # a part of contact_description.paths
root_frame: world
palm_frame: palm_lower
approach: [0.0, 0.0, -1.0]          # in palm_frame: from the palm towards a grasped object
tip_radius_m: 0.0134                # fingertip sphere (the URDF's *_tip spheres); the tip frame is its centre
contact_band_m: [0.01, 0.02]        # touching fingertip: sphere-centre distance to the surface (the reference's)
fingers:                            # joints in each finger's vector order (URDF names: map by name, never order)
  - {name: index, joints: ["0", "1", "2", "3"], tip_frame: index_tip}
  - {name: middle, joints: ["4", "5", "6", "7"], tip_frame: middle_tip}
  - {name: ring, joints: ["8", "9", "10", "11"], tip_frame: ring_tip}
  - {name: thumb, joints: ["12", "13", "14", "15"], tip_frame: thumb_tip}
open_pose: {}                       # joint -> value; joints not named: 0 (the flat open hand)
contact_counts: [1, 2, 3, 4]
standoff_range_m: [0.01, 0.08]
trainable: true
cloud_skip_links: [index_tip, middle_tip, ring_tip, thumb_tip]   # marker spheres, not hand surface
# Finger-finger collision: every pair of different fingers (index-{middle, ring, thumb}, middle-{ring, thumb},
# ring-thumb), as the reference. Collision spheres: fitted from the link meshes; overrides per link here.
collision_pairs: all
collision_spheres: {}               # link -> [{centre: [x, y, z] (link frame, m), radius: m}, ...]
# Motor ids 0-15 of the real hand (LEAP_Hand_API): index, middle, ring, thumb, each MCP-side, MCP-forward, PIP,
# DIP. In the URDF joint "1" (MCP forward) is the parent of "0".
hardware_joint_order: ["0", "1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13", "14", "15"]
mounts:                             # robot (config/robots/<name>.yaml) -> the link the hand is mounted on there
  flexiv_leap: flange
