<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contact_planner</name>
  <version>0.1.0</version>
  <description>Object-centric motion planning over point clouds: OMPL RRT-Connect with compiled sphere-tree vs cell-grid collision checks (python-fcl as an alternative), from sparse waypoints to dense, collision-free, time-parameterised object trajectories; and the task decomposer (rules or an OpenAI-compatible language model) that turns an instruction into sub-tasks with object waypoints.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>contact_interfaces</exec_depend>
  <exec_depend>contact_common</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>ompl</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-requests</exec_depend>
  <exec_depend>contact_geometry</exec_depend>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): pydantic, python-fcl -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
