# One contact proposal of heatmap_node (one latent sample of the network) for an object cloud: per-point
# contact and force heatmaps, the contacts selected on them, and the forces at those contacts.
# Everything is in header.frame_id (the request's frame), metres and newtons; per-point arrays follow the
# order of the request's object_cloud.

std_msgs/Header header

float32[] contact                        # per input point: contact heat in [0, 1]
float32[] force                          # per input point: force-map vector (x, y, z), flattened N x 3. Rigid:
                                         # contact-force direction, largest norm ~1 over the cloud; deformable:
                                         # post-contact gripper motion direction

int32[] contact_indices                  # selected contacts (non-maximum suppression): indices into the input cloud,
                                         # hottest first
geometry_msgs/Point[] contact_points     # their positions
geometry_msgs/Vector3[] contact_forces   # rigid/articulated: forces [N] from the friction-cone program realising
                                         # target_wrench; deformable: gripper displacement at the contact [m]

geometry_msgs/Wrench target_wrench       # rigid/articulated: the wrench implied by the motion (force [N], torque
                                         # [N m] about the header frame's origin), scaled so that
                                         # |[force, torque_c / L]| = 1 N (torque_c about the object's hull centroid,
                                         # L the object's half-size, object_scale); zero for deformables
float64 wrench_residual                  # rigid: |G f - w| / |w| of the friction-cone program (0 = realised
                                         # exactly, 1 = not at all); NaN for deformables
float64 object_scale                     # L [m]: the largest absolute coordinate of the centred cloud
float32 score                            # ranking of this proposal (higher = better): 1 - wrench_residual for
                                         # rigid objects, the mean contact heat at the contacts for deformables
