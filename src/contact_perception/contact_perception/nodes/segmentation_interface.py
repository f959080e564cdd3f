"""What ``segmentation_node`` declares (parameters, topics, service): the table of its ``--help`` and the README."""

from __future__ import annotations

from contact_common.node import Endpoint, NodeInterface, Param

INTERFACE = NodeInterface(
    package="contact_perception",
    executable="segmentation_node",
    node_name="segmentation",
    summary="RGB-D + text prompts -> labelled object clouds (2048 points, outward normals) in the base frame",
    parameters=(
        Param("detector", "geometric", "segmentation backend: geometric, ground_truth (sim only), open_vocab"),
        Param("prompts", ["*"], "standing prompts published on objects every frame ('*' = every object found)"),
        Param("max_per_prompt", 1, "objects per standing prompt"),
        Param("publish_objects", True, "segment every synchronised frame for the standing prompts"),
        Param("slop_s", 0.02, "largest stamp difference [s] between the images and camera info of one frame"),
        Param("queue_size", 10, "frames kept per input while waiting for its partners"),
        Param("base_frame", "base_link", "frame of every published cloud, pose and size"),
        Param("camera_pose", [0.0], "colour optical frame in base_frame [x,y,z,qx,qy,qz,qw]; one element = /tf_static"),
        Param("min_depth_m", 0.1, "depth below this [m] is treated as no return"),
        Param("max_depth_m", 4.0, "depth beyond this [m] is treated as no return"),
        Param("num_points", 2048, "points per object (farthest-point sampling; resampled when fewer)"),
        Param("min_points", 20, "objects with fewer valid points are reported as not measurable"),
        Param("edge_jump_m", 0.02, "depth step (at 1 m, scaled by depth) between neighbours that marks an edge"),
        Param("edge_erosion_px", 1, "flying pixels within this distance of a depth edge are dropped; 0 = off"),
        Param("outlier_std_ratio", 2.5, "statistical outlier removal: mean + ratio * std; 0 = off"),
        Param("normal_radius_px", 3, "normals from (2r+1)^2-pixel windows"),
        Param("up_axis", [0.0, 0.0, 1.0], "up in base_frame: z of the object frame; one element = plain 3-D PCA"),
        Param("support_ring_px", 6, "ring around an object searched for its support (box to its bottom); 0 = off"),
        Param("completion", "none", "symmetric: add the hidden half (visible half turned 180 deg about the vertical "
                                    "axis, minus what the camera sees through); none = the visible surface only"),
        Param("link_parents", ["handle:door"], "ground_truth: child:parent links (parents are not in the table)"),
        Param("exclude_objects", ["robot", "pedestal", "floor"], "ground_truth: objects never returned"),
        Param("table_height_range_m", [-0.5, 0.5], "geometric: table height range in base_frame; one element = any"),
        Param("plane_distance_m", 0.01, "geometric: RANSAC inlier distance to the table plane"),
        Param("min_height_m", 0.004, "geometric: object points start this high above the table (or 3 noise std)"),
        Param("max_height_m", 0.6, "geometric: and end this high"),
        Param("cluster_eps_m", 0.02, "geometric: DBSCAN neighbourhood radius"),
        Param("voxel_m", 0.01, "geometric: voxel size of the points DBSCAN clusters"),
        Param("stride_px", 0, "geometric: pixel stride of plane fit and clustering; 0 = width / 320"),
        Param("min_score", 0.15, "geometric / open_vocab: matches scoring lower are not returned"),
        Param("detector_model", "", "open_vocab: local directory of an OWLv2 or Grounding DINO checkpoint"),
        Param("segmenter_model", "", "open_vocab: local directory of a SAM checkpoint"),
        Param("box_threshold", 0.1, "open_vocab: detector score threshold"),
    ),
    subscriptions=(
        Endpoint("camera/color/image_raw", "sensor_msgs/Image", "colour (rgb8, bgr8, rgba8, bgra8)", "sensor_data"),
        Endpoint("camera/aligned_depth_to_color/image_raw", "sensor_msgs/Image",
                 "depth aligned to colour (16UC1 mm or 32FC1 m)", "sensor_data"),
        Endpoint("camera/color/camera_info", "sensor_msgs/CameraInfo", "colour intrinsics, every frame", "sensor_data"),
        Endpoint("camera/segmentation", "sensor_msgs/Image", "ground_truth only: 32SC1 ids (sim)", "sensor_data"),
        Endpoint("sim/segmentation_table", "contact_interfaces/SegmentationTable", "ground_truth only", "latched"),
        Endpoint("/tf_static", "tf2_msgs/TFMessage", "camera pose, unless camera_pose is set", "latched"),
    ),
    publications=(
        Endpoint("objects", "contact_interfaces/ObjectCloudArray", "clouds for the standing prompts, every frame"),
        Endpoint("~/clouds", "sensor_msgs/PointCloud2", "the last answer's clouds in one, field object = index "
                 "(for viewers: Foxglove, RViz)", "latched"),
    ),
    services=(
        Endpoint("segment_objects", "contact_interfaces/SegmentObjects", "prompts -> clouds, latest frame", "-"),
    ),
)

TOPICS = ("camera/color/image_raw", "camera/aligned_depth_to_color/image_raw", "camera/color/camera_info",
          "camera/segmentation")  # colour, depth, camera info, segmentation (the inputs of one frame)
