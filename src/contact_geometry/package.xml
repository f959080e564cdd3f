<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contact_geometry</name>
  <version>0.1.0</version>
  <description>The ROS-free math layer every package uses: rotations and transforms, farthest-point sampling, mass properties, cache files, strict configuration parsing, contact wrenches and the contact-force program.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <license>Apache-2.0</license>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): cvxpy -->

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
