"""Test fixtures for the drivers (not used by the nodes): an emulated Dynamixel bus to test the hand driver against."""
