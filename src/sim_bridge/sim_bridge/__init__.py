"""pybullet stand-ins of the robot cell: robots with the ROS interface of their real drivers, an RGB-D camera
in the RealSense layout, seeded scenes (rigid, articulated, cloth, rope, plasticine) and ground-truth
services.

``core`` is ROS-free (numpy/torch in, numpy/torch out); ``nodes`` holds the thin rclpy shells.
"""
