"""Test and benchmark fixtures built on the simulator (not used by the nodes): RGB-D frames, bags and ground truth."""
