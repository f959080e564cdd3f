"""Robot drivers behind the FollowJointTrajectory interface (LEAP Hand over Dynamixel, Flexiv RDK, the MOVO
bridge, a mock) and the trajectory handling they share: validation against URDF limits, sampling, tolerances,
watchdog and e-stop.

``core`` is ROS-free (numpy/torch in, numpy/torch out); ``nodes`` holds the thin rclpy shells.
"""
