"""Real-robot drivers: the LEAP Hand's Dynamixel bus, Flexiv's RDK, the MOVO bridge (rclpy), an emulated bus to
test against, and the registry from which ``driver_node`` makes its backend (rclpy)."""
