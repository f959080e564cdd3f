# The whole task graph: the simulated cell (Flexiv Rizon 4s + LEAP Hand in the kitchen) and every stage from
# perception to execution, with the task runner serving execute_task.
#   contact_task "put the cup in the microwave"            (brings this graph up, runs the task, shuts it down)
#   contact_launch config/graphs/task.yaml                  (just the graph; then contact_task --attach "...")
#   contact_launch config/graphs/task.yaml -p sim.robot:=movo -p grasp_executor.robot:=movo -p task_runner.robot:=movo
graph: task
nodes:
  - name: sim
    package: sim_bridge
    executable: sim_node
    parameters:
      robot: flexiv_leap
      scene: kitchen
      seed: 0
      camera_width: 640
      camera_height: 480
      camera_rate_hz: 5.0
      use_sim_time: true            # drivers on simulated time: a loaded machine slows the physics, not the arm
  - name: segmentation
    package: contact_perception
    executable: segmentation_node
    parameters:
      detector: ground_truth        # the simulator's segmentation ids; geometric / open_vocab on a real camera
      publish_objects: false        # segment on request (segment_objects) only
      completion: symmetric         # hidden halves completed: grasps from behind need the back of the object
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
  - name: grasp_executor
    package: hand_controller
    executable: grasp_executor_node
    parameters:
      robot: flexiv_leap
      preshape_fraction: 0.7        # fingers most of the way closed on the approach: less to sweep past neighbours
      torque_squeeze_rad: 0.08      # the fingers press along the refined torques (the sim's LEAP has torque caps)
  - name: task_runner
    package: contact_planner
    executable: task_runner_node
    parameters:
      robot: flexiv_leap
      runs_dir: runs
