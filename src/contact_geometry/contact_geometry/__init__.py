"""The shared ROS-free math layer (see README.md): one implementation of each helper, used by every package."""
