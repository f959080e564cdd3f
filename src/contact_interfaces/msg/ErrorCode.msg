# The error convention shared by every service response and action result of this project.
#
# Each response carries three fields, in this order:
#   bool success        # true exactly when error_code == SUCCESS
#   int32 error_code    # one of the constants below
#   string message      # human-readable reason; empty on success is allowed
#
# Codes are grouped by stage so a code alone tells where it came from:
#   0-99 generic, 100-199 perception, 200-299 planning, 300-399 contact synthesis,
#   400-499 hand/arm control, 500-599 simulation.  Stages add their own codes here.
#
# This message itself is only a namespace for the constants (and may carry a code
# where a standalone value is useful, e.g. in diagnostics).

int32 SUCCESS = 0
int32 INVALID_INPUT = 1        # malformed request: wrong sizes, NaN, empty cloud, bad quaternion
int32 UNKNOWN_FRAME = 2        # a frame_id this node cannot relate to its own frames
int32 TIMEOUT = 3              # the time budget ran out before an answer was found
int32 NOT_READY = 4            # a required input (sensor data, model, peer) is not available yet
int32 UNSUPPORTED = 5          # a valid request this node or backend does not support
int32 BUSY = 6                 # another request is being served and this one cannot be queued
int32 INTERNAL_ERROR = 99      # a bug: the message says what failed; the node keeps running

# 100-199 perception
int32 SENSOR_DATA_INVALID = 101  # images of mismatched sizes, all-invalid depth, missing camera info
int32 MODEL_UNAVAILABLE = 102    # a detector's weights are not at the configured path (no downloads at run time)

# 200-299 planning
int32 START_IN_COLLISION = 201   # the start pose collides (not repaired: the caller's state is wrong)
int32 WAYPOINT_UNREACHABLE = 202 # no valid pose near a waypoint, or no path to it within the budget
int32 TASK_NOT_UNDERSTOOD = 210  # the decomposer cannot parse the instruction (the message lists what it understands)
int32 UNKNOWN_TASK_OBJECT = 211  # the instruction names an object that was not perceived
int32 LLM_UNAVAILABLE = 212      # the language-model endpoint did not answer (dead, timeout, HTTP error)
int32 LLM_INVALID_ANSWER = 213   # every attempt's answer failed validation (schema or semantics), or was refused

# 300-399 contact synthesis (contact_net)
int32 UNKNOWN_HAND = 301         # no hand cloud of that name (contact_net.core.hands, or the node's hand_cloud_dir)
int32 CHECKPOINT_UNAVAILABLE = 302  # no usable network checkpoint (missing, unreadable, or none shipped yet)

# 400-499 hand/arm control
int32 TRAJECTORY_REJECTED = 401  # outside joint position/velocity limits, unknown joints, bad timing
int32 ESTOP_ACTIVE = 402         # the driver is e-stopped; call ~/enable first
int32 HARDWARE_FAULT = 403       # the bus or controller reported an error / disconnect
int32 NO_FEASIBLE_GRASP = 410    # grasp refinement found no hand pose realising the wrench within its bounds
int32 INVALID_CONTACTS = 411     # contacts off the object surface, too many for the hand, or inconsistent forces
int32 ARM_UNREACHABLE = 420      # no arm configuration reaches the palm pose within tolerance (every seed tried)
int32 TRAJECTORY_INFEASIBLE = 421  # the arm cannot follow the object trajectory (the message names the waypoint)
int32 IN_COLLISION = 422         # the arm or hand would collide with the scene at a required configuration
int32 EXECUTION_FAILED = 423     # a driver rejected or aborted a trajectory during execution
int32 STAGE_FAILED = 430         # a task stage failed or timed out (the message names the stage and its error)

# 500-599 simulation
int32 UNKNOWN_OBJECT = 501       # no scene object of that name
int32 UNKNOWN_JOINT = 502        # the object has no joint of that name
int32 SCENE_NOT_FOUND = 503      # no scene file of that name

int32 value
