"""Object-centric motion planning over point clouds: OMPL RRT-Connect with compiled sphere-tree vs cell-grid
collision checks (python-fcl as an alternative), from sparse waypoints to dense, collision-free,
time-parameterised object trajectories.

``core`` is ROS-free (numpy/torch in, numpy/torch out); ``nodes`` holds the thin rclpy shells.
"""
