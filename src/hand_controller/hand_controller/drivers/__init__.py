"""Real-robot drivers: the LEAP Hand's Dynamixel bus, Flexiv's RDK, the MOVO bridge (rclpy), and the registry
from which ``driver_node`` makes its backend (rclpy). The emulated Dynamixel bus to test against is in
``hand_controller.testing``."""
