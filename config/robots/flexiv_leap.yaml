# Flexiv Rizon 4s with the LEAP Hand (right) on its flange. Read by contact_description.load_robot("flexiv_leap");
# the format is documented in src/contact_description/contact_description/description.py.
#
# Frames (REP 103): base_link is the Rizon's base (the part's empty `world` link is dropped); flange is the
# Rizon's tool flange (z out of the flange face). Joint names are the URDFs' own: joint1..joint7 as in
# flexiv_description, "0".."15" as in the LEAP Hand URDF and config/hands/leap_hand_dynamixel.yaml.
# Known open point (robots/SOURCES.md): the Rizon joint7 origin of this model, (-0.055 0.070 0.11), differs by
# about 4 cm from the newer official one; check the flange pose on the real robot.
name: flexiv_leap
base_frame: base_link

parts:
  - urdf: flexiv_rizon4s
    root: base_link
  - urdf: leap_hand_right
    root: palm_lower          # the LEAP URDF's empty `world` frame (ManiFM's, no physical meaning) is dropped
    mount:
      parent: flange
      joint: flange_to_leap_palm
      # DEFAULT, NOT MEASURED: measure this on the real cell (e.g. touch the palm with the arm's TCP, or
      # hand-eye calibrate) and put the numbers here. What it assumes: the back (dorsal face) of the palm flat
      # on a 10 mm adapter plate on the flange, the palm facing away from the arm along flange +z, the fingers
      # along flange +x, the thumb towards flange -y, the centre of the palm's back on the flange axis.
      # In palm_lower coordinates the fingers point along +x and flex towards -z, so the back face is the
      # mesh's z = +0.0124, and the centre of the palm mesh is x = -0.0486, y = -0.0370. rpy (pi, 0, 0) maps
      # palm_lower (x, y, z) to flange (x, -y, -z); the back's centre (-0.0486, -0.0370, 0.0124) lands on the
      # adapter face (0, 0, 0.010) for xyz = (0.0486, -0.0370, 0.0124 + 0.010).
      xyz: [0.0486, -0.0370, 0.0224]
      rpy: [3.141592653589793, 0.0, 0.0]

groups:
  arm_controller: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  # Per finger (index "0"-"3", middle "4"-"7", ring "8"-"11"): MCP side-to-side, MCP forward, PIP, DIP; thumb "12"-"15".
  hand_controller: ["0", "1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13", "14", "15"]

end_effectors:
  arm_controller: flange
fingertips:
  hand_controller: [index_tip, middle_tip, ring_tip, thumb_tip]

default_pose:
  # Open: the flat hand, URDF 0 for every joint (LEAP's motor 180 deg; zero_ticks 2048 in the Dynamixel config).
  hand_controller: {"0": 0.0, "1": 0.0, "2": 0.0, "3": 0.0, "4": 0.0, "5": 0.0, "6": 0.0, "7": 0.0,
                    "8": 0.0, "9": 0.0, "10": 0.0, "11": 0.0, "12": 0.0, "13": 0.0, "14": 0.0, "15": 0.0}

# What the simulator needs beyond the URDF (sim_bridge.core.robot_physics; the real drivers never read it).
sim:
  effort_limits:
    # The LEAP driver runs its XC330-M288-T motors in current-based position control at Goal Current 350 mA
    # (config/hands/leap_hand_dynamixel.yaml). At the motor's stall figures (0.93 N m at 1.80 A, 5 V) that is a
    # torque cap of 0.93 * 0.350 / 1.80 = 0.18 N m per joint, not the URDF's 0.95 N m stall rating: the
    # simulated position servos push no harder than the real ones.
    hand_controller: 0.18
  link_dynamics:
    # The URDF's fingertips are rigid 13.4 mm spheres: a point contact with pybullet's default friction 0.5
    # (0.4 against the scenes' 0.8 objects, below the 0.5 refine_grasp assumes) and no torsional friction, so a
    # box held at two tips spins about the line through them. The real tips are pads that flatten against a
    # face: friction 1.0 of a rubber-like pad (0.8 against a 0.8 object, pybullet multiplies the two); spinning
    # friction 5 mm, which pybullet combines with the object's friction to a torque limit of 0.005 * 0.8 = 4 mm
    # per newton of normal force: the soft-finger limit (2/3) mu a N of a uniform-pressure patch of radius
    # a = 7.5 mm (the pads are about 2 cm wide).
    index_tip: {lateral_friction: 1.0, spinning_friction: 0.005}
    middle_tip: {lateral_friction: 1.0, spinning_friction: 0.005}
    ring_tip: {lateral_friction: 1.0, spinning_friction: 0.005}
    thumb_tip: {lateral_friction: 1.0, spinning_friction: 0.005}
