<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contact_description</name>
  <version>0.1.0</version>
  <description>Robot models (URDF + meshes of the LEAP Hand, Allegro, a parallel gripper, Flexiv Rizon 4s and Kinova MOVO arm) and the ROS-free assembly of arm + hand robots from them, with controller groups, limits and tip frames.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <!-- The Python code; the vendored models keep their own licences (MIT, BSD-2-Clause, BSD-3-Clause,
       Apache-2.0), see contact_description/robots/SOURCES.md and the LICENSE files beside each model. -->
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>contact_geometry</exec_depend>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): trimesh -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
