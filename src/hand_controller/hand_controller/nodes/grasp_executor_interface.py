"""What ``grasp_executor_node`` declares (parameters, topics, the action it serves, the drivers it calls): the table
of its ``--help`` and the README."""

from __future__ import annotations

from contact_common.node import Endpoint, NodeInterface, Param

USAGE = """Start state: the latest ``joint_states``; scene: the goal's ``scene_cloud``, else the ``scene_cloud``
topic (no object). A phase sends the arm and hand trajectories together (times shifted by ``start_delay_s``) and
waits for both; ``dry_run`` returns them unsent; a cancelled goal cancels the running phase's driver goals (they
stop and hold) and ends CANCELED. Position-controlled drivers: grasp torques go only with ``send_efforts``."""

INTERFACE = NodeInterface(
    package="hand_controller",
    executable="grasp_executor_node",
    node_name="grasp_executor",
    summary="execute_grasp: a refined grasp + an object trajectory → arm/hand trajectories, run on the drivers",
    parameters=(
        Param("robot", "flexiv_leap", "robot of config/robots the drivers serve; a goal's robot must be it or empty"),
        Param("drivers_namespace", "", "prefix of the drivers' <controller>/follow_joint_trajectory; empty: ours"),
        Param("velocity_scale", 0.5, "fraction of the URDF joint velocity limits the trajectories use"),
        Param("arm_acceleration", 2.0, "arm joint acceleration limit [rad/s^2] (URDFs give none)"),
        Param("seed", 0, "seed of the IK's random restarts"),
        Param("start_delay_s", 0.05, "every phase's times are shifted by this much [s]"),
        Param("send_efforts", False, "send the grasp torques as efforts (the position-controlled drivers refuse)"),
        Param("preshape_fraction", 0.0, "approach/release hand posture: open + fraction (grasp - open); 0 = open"),
        Param("squeeze_rad", 0.0, "close target beyond the refined joints towards the object [rad]"),
        Param("torque_squeeze_rad", 0.0, "goals with joint_torques: close target this far along the torques [rad]"),
    ),
    subscriptions=(
        Endpoint("joint_states", "sensor_msgs/JointState", "the drivers' joints: the start state"),
        Endpoint("scene_cloud", "sensor_msgs/PointCloud2", "scene without the object, base frame", "sensor_data"),
    ),
    clients=(Endpoint("<controller>/follow_joint_trajectory", "control_msgs/action/FollowJointTrajectory",
                      "the drivers: the arm's and the hand's group", "-"),),
    actions=(Endpoint("execute_grasp", "contact_interfaces/action/ExecuteGrasp",
                      "plan and (unless dry_run) run a grasp; feedback per phase", "-"),),
    extra_usage=USAGE,
)
