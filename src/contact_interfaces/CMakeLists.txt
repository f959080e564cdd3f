cmake_minimum_required(VERSION 3.16)
project(contact_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# Every interface file of the package; later stages append theirs here.
set(interface_files
  "msg/ErrorCode.msg"
  "msg/ObjectCloud.msg"
  "msg/ObjectCloudArray.msg"
  # perception (contact_perception)
  "srv/SegmentObjects.srv"
  # planning (contact_planner)
  "srv/PlanObjectTrajectory.srv"
  # task level (contact_planner: decomposer; task runner)
  "msg/SubTask.msg"
  "srv/DecomposeTask.srv"
  "action/ExecuteTask.action"
  # simulation (sim_bridge): ground truth and scene services
  "msg/ObjectState.msg"
  "msg/SegmentationEntry.msg"
  "msg/SegmentationTable.msg"
  "srv/ResetScene.srv"
  "srv/SpawnObject.srv"
  "srv/RemoveObject.srv"
  "srv/GetObjectStates.srv"
  "srv/SetObjectPose.srv"
  "srv/SetJointPositions.srv"
  "srv/ApplyContactForces.srv"
  "srv/GetSoftBodyNodes.srv"
  # contact network (contact_net)
  "msg/ContactHeatmap.msg"
  "srv/PredictContacts.srv"
  # hand control (hand_controller: grasp refinement and execution)
  "srv/RefineGrasp.srv"
  "action/ExecuteGrasp.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${interface_files}
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
