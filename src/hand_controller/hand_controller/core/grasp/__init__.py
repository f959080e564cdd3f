"""Grasp refinement (ROS-free): from contacts + target wrench to a hand pose, joints and fingertip forces.

- :mod:`.api` — ``GraspRequest`` → ``refine_grasp`` → ``GraspResult`` (methods ``wbr``, ``no_wbr``,
  ``baseline``), input validation with error codes;
- :mod:`.assignment` — finger assignment and the Kabsch initial palm pose;
- :mod:`.refine` — the wrench-based refinement loop (force problem + step QP);
- :mod:`.model` — the hand with a free-flyer root, fingertip frames, collision spheres, Jacobians;
- :mod:`.spheres` — collision spheres fitted from link meshes;
- :mod:`.cloud` — the object cloud: KD-tree, signed distance, curvature.
"""
