<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sim_bridge</name>
  <version>0.1.0</version>
  <description>pybullet stand-ins of the robot cell: robots with the ROS interface of their real drivers, an RGB-D camera in the RealSense layout, seeded scenes (rigid, articulated, cloth, rope, plasticine) and ground-truth services.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>contact_interfaces</exec_depend>
  <exec_depend>contact_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>contact_description</exec_depend>
  <exec_depend>hand_controller</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-open3d</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>contact_geometry</exec_depend>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): pybullet, trimesh -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-opencv</test_depend>
  <test_depend>contact_perception</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
