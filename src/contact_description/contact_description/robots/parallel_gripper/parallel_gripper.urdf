<?xml version='1.0' encoding='utf-8'?>
<!-- Source: project-authored (contact-manipulation), Apache-2.0. A generic parallel-jaw gripper for contact data synthesis, primitive geometry only (no meshes). Frames: base_link is the root; the gripper approaches along base_link +z; the jaws close along y. Each prismatic finger joint is the distance (m) of its jaw's inner face from the gripper's centre plane y = 0: 0 = closed, 0.045 = fully open (90 mm stroke). The *_tip frames sit at the centre of each jaw's inner face, 15 mm from the jaw's end. -->
<robot name="parallel_gripper">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0" />
      <geometry>
        <box size="0.04 0.14 0.03" />
      </geometry>
      <material name="grey">
        <color rgba="0.5 0.5 0.5 1.0" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0" />
      <geometry>
        <box size="0.04 0.14 0.03" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0" />
      <mass value="0.3" />
      <inertia ixx="0.000513" ixy="0" ixz="0" iyy="0.0000625" iyz="0" izz="0.000530" />
    </inertial>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="base_link" />
    <child link="finger_left" />
    <origin xyz="0 0 0.03" rpy="0 0 0" />
    <axis xyz="0 1 0" />
    <limit lower="0.0" upper="0.045" effort="20.0" velocity="0.1" />
  </joint>
  <link name="finger_left">
    <visual>
      <origin xyz="0 0.005 0.025" rpy="0 0 0" />
      <geometry>
        <box size="0.02 0.01 0.05" />
      </geometry>
      <material name="dark">
        <color rgba="0.2 0.2 0.2 1.0" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0.005 0.025" rpy="0 0 0" />
      <geometry>
        <box size="0.02 0.01 0.05" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0 0.005 0.025" rpy="0 0 0" />
      <mass value="0.02" />
      <inertia ixx="0.00000433" ixy="0" ixz="0" iyy="0.00000483" iyz="0" izz="0.000000833" />
    </inertial>
  </link>
  <joint name="finger_left_tip_joint" type="fixed">
    <parent link="finger_left" />
    <child link="finger_left_tip" />
    <origin xyz="0 0 0.035" rpy="0 0 0" />
  </joint>
  <link name="finger_left_tip" />
  <joint name="finger_right_joint" type="prismatic">
    <parent link="base_link" />
    <child link="finger_right" />
    <origin xyz="0 0 0.03" rpy="0 0 0" />
    <axis xyz="0 -1 0" />
    <limit lower="0.0" upper="0.045" effort="20.0" velocity="0.1" />
  </joint>
  <link name="finger_right">
    <visual>
      <origin xyz="0 -0.005 0.025" rpy="0 0 0" />
      <geometry>
        <box size="0.02 0.01 0.05" />
      </geometry>
      <material name="dark">
        <color rgba="0.2 0.2 0.2 1.0" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 -0.005 0.025" rpy="0 0 0" />
      <geometry>
        <box size="0.02 0.01 0.05" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0 -0.005 0.025" rpy="0 0 0" />
      <mass value="0.02" />
      <inertia ixx="0.00000433" ixy="0" ixz="0" iyy="0.00000483" iyz="0" izz="0.000000833" />
    </inertial>
  </link>
  <joint name="finger_right_tip_joint" type="fixed">
    <parent link="finger_right" />
    <child link="finger_right_tip" />
    <origin xyz="0 0 0.035" rpy="0 0 0" />
  </joint>
  <link name="finger_right_tip" />
</robot>
