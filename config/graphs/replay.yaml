# Perception and planning on a recorded RGB-D bag: contact_bag play replays the bag once into segmentation_node
# (which keeps its latest frame), and the task decomposer, the object planner, the contact network and the grasp
# refinement serve their services — every stage of a task short of moving a robot, on your own recording.
#   REPLAY_BAG=my_bag contact_launch config/graphs/replay.yaml
#   REPLAY_BAG=my_bag contact_launch config/graphs/replay.yaml -p segmentation.detector:=ground_truth   # a bag of
#       sim_node with camera/segmentation and sim/segmentation_table (the parts of articulated objects)
# The bag: the RealSense topics (camera/color/image_raw, camera/aligned_depth_to_color/image_raw,
# camera/color/camera_info) and /tf_static with base_link -> the camera's optical frame, e.g.
#   contact_bag record -o my_bag /camera/color/image_raw /camera/aligned_depth_to_color/image_raw \
#       /camera/color/camera_info /tf_static
# Then call the services as the task runner does (segment_objects, decompose_task, plan_object_trajectory,
# predict_contacts, refine_grasp; examples/plan_waypoints.py), or inspect with `ros2 service call`.
# test/contact_planner/test_replay.py brings this graph up on bags of the simulated kitchen and table top.
graph: replay
nodes:
  - name: segmentation
    package: contact_perception
    executable: segmentation_node
    parameters:
      detector: geometric           # a real camera's bag; ground_truth for a bag of sim_node (see above)
      publish_objects: false        # segment on request (segment_objects) only
      completion: symmetric         # hidden halves completed, as in the task graph
  - name: task_decomposer
    package: contact_planner
    executable: task_decomposer_node
    parameters:
      backend: rules
  - name: object_planner
    package: contact_planner
    executable: object_planner_node
  - name: heatmap
    package: contact_net
    executable: heatmap_node
  - name: wbr
    package: hand_controller
    executable: wbr_node
  - name: player
    package: contact_common
    executable: contact_bag
    # Last, so the consumers are starting when it does; it waits (at most 30 s) until every topic of the bag has a
    # subscriber, plays the bag once and exits — not required: the graph stays up on the last frame.
    args: [play, "${REPLAY_BAG:-replay_bag}", --wait-for-subscribers, "30"]
    required: false
