"""What ``sim_node`` declares (parameters, topics, services, actions): the table of its ``--help`` and the README."""

from __future__ import annotations

from contact_common.node import Endpoint, NodeInterface, Param
from sim_bridge.core.render_meshes import DEFAULT_BUDGET

INTERFACE = NodeInterface(
    package="sim_bridge",
    executable="sim_node",
    node_name="sim",
    summary="pybullet robot cell: RGB-D camera, joint states and trajectory actions like the real drivers",
    parameters=(
        Param("robot", "flexiv_leap", "robot of config/robots: flexiv_leap, flexiv_allegro, movo"),
        Param("scene", "kitchen", "scene of config/scenes (kitchen, tabletop, cloth, rope, plasticine) or a YAML path"),
        Param("seed", 0, "scene seed: the same seed gives the same world"),
        Param("real_time_factor", 1.0, "simulated seconds per wall second; 0 = as fast as possible"),
        Param("robot_base_xyz", [0.0], "robot base position in the world [m]; one element = the robot's default"),
        Param("robot_base_rpy", [0.0], "robot base roll, pitch, yaw [rad]; one element = the robot's default"),
        Param("camera_enabled", True, "render and publish the RGB-D camera"),
        Param("renderer", "auto", "camera: auto (OpenGL via EGL, else tiny), opengl or tiny; reads back the one used"),
        Param("render_mesh_budget", DEFAULT_BUDGET, "camera: triangles per visual mesh it renders (decimated copies; "
              "collisions and physics keep the full meshes); 0 = the full meshes"),
        Param("camera_width", 640, "image width [px]"),
        Param("camera_height", 480, "image height [px]"),
        Param("camera_rate_hz", 10.0, "frame rate target [Hz]; rendering bounds it (bench/sim.py: 7-14 Hz at 640x480)"),
        Param("camera_fov_deg", 0.0, "vertical field of view [deg]; 0 = the scene's view"),
        Param("camera_eye", [0.0], "camera position in the world [m]; one element = the scene's view"),
        Param("camera_target", [0.0], "point the camera looks at [m]; one element = the scene's view"),
        Param("depth_format", "16UC1", "16UC1 (millimetres, like a RealSense) or 32FC1 (metres)"),
        Param("depth_noise_std_m", 0.0, "Gaussian depth noise at 1 m [m], growing with depth squared"),
        Param("depth_dropout", 0.0, "fraction of depth pixels dropped (0 = no return)"),
        Param("publish_segmentation", "auto", "camera/segmentation (sim ground truth): always, never, or auto = "
              "rendered and published while it has a subscriber (OpenGL renders a pass less without it)"),
        Param("clock_rate_hz", 100.0, "/clock publication rate [Hz of simulated time]"),
        Param("joint_state_rate_hz", 125.0, "joint_states rate [Hz] (nominal; >= 100 Hz delivered under load)"),
        Param("control_rate_hz", 100.0, "trajectory control loop rate [Hz]"),
        Param("world_frame", "world", "frame of object poses, forces and the robot base"),
    ),
    subscriptions=(
        Endpoint("<group>/joint_trajectory", "trajectory_msgs/JointTrajectory", "streamed trajectories, per group"),
    ),
    publications=(
        Endpoint("/clock", "rosgraph_msgs/Clock", "simulated time (for use_sim_time)"),
        Endpoint("camera/color/image_raw", "sensor_msgs/Image", "rgb8", "sensor_data"),
        Endpoint("camera/aligned_depth_to_color/image_raw", "sensor_msgs/Image", "16UC1 mm or 32FC1 m", "sensor_data"),
        Endpoint("camera/color/camera_info", "sensor_msgs/CameraInfo", "intrinsics, with every frame", "sensor_data"),
        Endpoint("camera/segmentation", "sensor_msgs/Image", "32SC1 ids (sim only)", "sensor_data"),
        Endpoint("sim/segmentation_table", "contact_interfaces/SegmentationTable", "id -> object, link", "latched"),
        Endpoint("/tf_static", "tf2_msgs/TFMessage", "world -> base_link -> camera_color_optical_frame", "latched"),
        Endpoint("joint_states", "sensor_msgs/JointState", "every robot joint, >= 100 Hz"),
        Endpoint("~/estopped", "std_msgs/Bool", "e-stop state", "latched"),
    ),
    services=(
        Endpoint("~/reset_scene", "contact_interfaces/ResetScene", "reload a scene (by seed)", "-"),
        Endpoint("~/spawn_object", "contact_interfaces/SpawnObject", "add an object", "-"),
        Endpoint("~/remove_object", "contact_interfaces/RemoveObject", "remove an object", "-"),
        Endpoint("~/get_object_states", "contact_interfaces/GetObjectStates", "ground-truth poses, joints", "-"),
        Endpoint("~/set_object_pose", "contact_interfaces/SetObjectPose", "teleport an object", "-"),
        Endpoint("~/set_joint_positions", "contact_interfaces/SetJointPositions", "articulation by name", "-"),
        Endpoint("~/apply_contact_forces", "contact_interfaces/ApplyContactForces", "push, report motion", "-"),
        Endpoint("~/get_soft_body_nodes", "contact_interfaces/GetSoftBodyNodes", "deformable nodes", "-"),
        Endpoint("~/estop", "std_srvs/Trigger", "hold position, refuse goals", "-"),
        Endpoint("~/enable", "std_srvs/Trigger", "leave e-stop", "-"),
    ),
    actions=(
        Endpoint(
            "<group>/follow_joint_trajectory",
            "control_msgs/FollowJointTrajectory",
            "one per controller group of the robot (arm_controller, hand_controller, ...)",
            "-",
        ),
    ),
)

# The camera publications by role (sim_bridge.messages.camera_messages).
CAMERA_TOPICS = {"color": "camera/color/image_raw", "depth": "camera/aligned_depth_to_color/image_raw",
                 "info": "camera/color/camera_info", "segmentation": "camera/segmentation"}
