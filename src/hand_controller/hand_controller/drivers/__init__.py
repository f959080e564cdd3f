"""Real-robot drivers (ROS-free): the LEAP Hand's Dynamixel bus, Flexiv RDK and the MOVO bridge."""
