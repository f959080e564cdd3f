# One step of a decomposed task (decompose_task): what object (or part) moves where, and what the hand does.
string instruction                       # the step in words, e.g. "open the microwave door"
string object_id                         # the ObjectCloud.id it acts on
string object_label                      # its label
string part                              # e.g. "the handle of the microwave door"; empty = the whole object
string object_type                       # rigid, articulated, cloth, rope, plasticine
string region_prompt                     # text prompt of the manipulation region (for segmentation of parts)
geometry_msgs/PoseArray waypoints        # rigid/articulated: sparse 6-DoF poses of the object frame (base frame)
float32[] point_targets                  # deformables: N x 3 target positions [m], flattened; empty = none
string target_shape                      # deformables: e.g. the letter "U"; empty = none
string end_action                        # what the hand does at the end: hold, release
