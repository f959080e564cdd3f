<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contact_perception</name>
  <version>0.1.0</version>
  <description>RGB-D and camera info to labelled per-object point clouds with outward normals, from text prompts.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>contact_interfaces</exec_depend>
  <exec_depend>contact_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-open3d</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>contact_geometry</exec_depend>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): transformers -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
