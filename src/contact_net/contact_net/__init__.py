"""The contact-point and contact-force heatmap network (PointNet++ + CVAE): data synthesis, training
and inference.

``core`` is ROS-free (numpy/torch in, numpy/torch out; ``core.synthesis`` and ``core.network``), ``training``
trains the network, the other modules are the ``contact_net`` command line; ``nodes`` holds the thin rclpy
shells.
"""
