# The demo graph (make demo): replay a recorded RGB-D sequence through rgbd_to_cloud_node and
# record the clouds it publishes.  Paths are relative to the working directory: tools/demo.py runs the
# graph in its output folder (out/demo under `make demo`) after rendering rgbd/ there.
graph: demo
nodes:
  - name: recorder
    package: contact_common
    executable: contact_bag
    args: [record, -o, clouds, camera/depth/color/points]
    required: false
  - name: rgbd_to_cloud
    package: contact_perception
    executable: rgbd_to_cloud_node
    parameters:
      organized: false
      max_depth_m: 2.5
  - name: player
    package: contact_common
    executable: contact_bag
    # Starts paused (tools/demo.py resumes it once every consumer is subscribed) and waits until its
    # own publishers are matched (DDS matching, not just graph discovery); when the bag
    # ends it lingers 1 s for the last cloud, exits 0, and the graph stops.
    args: [play, rgbd, --start-paused, --wait-for-subscribers, "20", --linger, "1.0"]
