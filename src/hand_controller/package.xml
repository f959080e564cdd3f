<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hand_controller</name>
  <version>0.1.0</version>
  <description>Robot drivers behind the FollowJointTrajectory interface (LEAP Hand over Dynamixel, Flexiv RDK, the MOVO bridge, a mock) and the trajectory handling they share: validation against URDF limits, sampling, tolerances, watchdog and e-stop.</description>
  <maintainer email="maintainers@contact-manipulation.dev">Contact manipulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>contact_interfaces</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>contact_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>contact_description</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>dynamixel_sdk</exec_depend>
  <exec_depend>contact_geometry</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>ompl</exec_depend>
  <!-- pip-only (requirements/requirements.txt, pinned in constraints.txt): coal, qpsolvers, toppra, trimesh -->
  <!-- The grasp QP's solvers behind qpsolvers (DAQP, ProxQP) are pip packages of requirements.txt too. -->
  <!-- Not declared: flexivrdk (Flexiv's RDK, for backend:=flexiv_rdk), installed by hand where Flexiv ships it;
       driver_node says so when it is missing. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
