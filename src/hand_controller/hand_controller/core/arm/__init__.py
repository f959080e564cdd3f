"""The arm side of grasp execution (ROS-free): inverse kinematics of the palm pose with collision checks
(:mod:`.ik`), and the phase-by-phase joint trajectories that execute a refined grasp (:mod:`.execution`)."""
