"""Shared plumbing of the contact-synthesis stack.

- ``conversions``: the one module that turns ROS messages into numpy arrays and back.
- ``errors``: the common error convention of every service response.
- ``node``: declared node interfaces (``--help``, README table) and the node runner.
- ``qos``: the QoS profiles the stack uses.
- ``graph``: the graph YAML of a bring-up (validation, node command lines); ``supervisor`` runs it,
  ``launch_file`` writes it as a ``ros2 launch`` file, ``bringup`` is their command line (``contact_launch``).
- ``bag``: rosbag2 (MCAP/SQLite3) record and play without a ROS install (``contact_bag``).
- ``testing``: the pytest harness (isolated domain, node subprocesses, matching waits).

Importing this package never initialises rclpy or touches DDS.
"""
