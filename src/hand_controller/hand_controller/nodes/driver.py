"""driver_node: the real robot drivers behind the drivers' ROS interface, one backend per process.

``backend`` picks the hardware; every backend gets the same
:class:`hand_controller.driver_interface.DriverInterface` as ``sim_node``: ``joint_states``, one
``<controller>/follow_joint_trajectory`` (and ``<controller>/joint_trajectory``) per group, ``~/estop``,
``~/enable``. ``robot`` (a config/robots name or a robot YAML path) gives the groups and the URDF limits; the
node serves the groups its backend owns (``controllers`` narrows them):

- ``leap_dynamixel``: the LEAP Hand's Dynamixel bus on ``port`` (``hand_config`` maps joints to motors;
  the motors' current limits there cap the effort); groups whose joints are all the hand's
  (``hand_controller``). A bus failure e-stops the driver and names the port; ``~/enable`` reconnects.
- ``flexiv_rdk``: the Rizon 4s through Flexiv's RDK (``flexivrdk``, RDK 1.6 API; ``robot_serial``,
  ``network``), streaming the sampled trajectory in NRT joint-position mode; group ``arm_controller``.
- ``movo_bridge``: MOVO's ROS 1 controllers through ros1_bridge. Whole goals are forwarded to the robot's
  ``<remote_namespace>/<group>/follow_joint_trajectory`` (``remote_controllers`` renames them per group)
  after validation here; the robot's joint states (``remote_joint_states``) are mirrored. Joint states that
  stop for ``remote_timeout_s`` e-stop the driver. Every group of ``robot``.
- ``fake`` (the default, so that the node starts anywhere; it says so with a warning): a mock robot for
  bring-up without hardware, like ros2_control's mock components: every joint of ``robot`` follows its
  set-point as a first-order lag (``time_constant_s``), starting from the robot's default pose.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    main_for,
    read_parameters,
)
from contact_description import load_robot
from hand_controller.driver_interface import DriverInterface, driver_config, driver_parameters
from hand_controller.drivers.registry import BACKENDS, Setup, flexiv_rdk

INTERFACE = NodeInterface(
    package="hand_controller",
    executable="driver_node",
    node_name="driver",
    summary="the real drivers (LEAP Hand, Rizon 4s, MOVO) behind joint_states + FollowJointTrajectory",
    parameters=(
        Param("backend", "fake", "leap_dynamixel, flexiv_rdk, movo_bridge, or fake (a mock: no hardware)"),
        Param("robot", "flexiv_leap", "robot of config/robots (groups, URDF limits): flexiv_leap, movo, ..."),
        Param("controllers", "", "comma-separated groups to serve; empty: every group the backend owns"),
        *driver_parameters(
            {"stopped_velocity_tolerance": 0.05},
            {
                "control_rate_hz": "rate of the trajectory control loop [Hz] (flexiv_rdk: at most 100)",
                "stopped_velocity_tolerance": "default goal velocity tolerance [rad/s]; > 1 Dynamixel unit",
            },
        ),
        Param("time_constant_s", 0.02, "fake: first-order lag of every joint [s]; larger makes the mock lag behind"),
        Param("startup_timeout_s", 10.0, "flexiv_rdk: wait to become operational; movo_bridge: for joint states [s]"),
        Param("port", "", "leap_dynamixel: the U2D2's serial port (prefer /dev/serial/by-id/usb-FTDI_...)"),
        Param("hand_config", "leap_hand_dynamixel", "leap_dynamixel: config/hands name or YAML path (motor map)"),
        Param("poll_rate_hz", 200.0, "leap_dynamixel: rate of the bus state poll [Hz], >= 100"),
        Param("robot_serial", "", "flexiv_rdk: the robot's serial number, e.g. Rizon4s-123456"),
        Param("network", "", "flexiv_rdk: comma-separated local interface IPs the RDK may use; empty: any"),
        Param("remote_namespace", "/movo", "movo_bridge: namespace of the robot's bridged ROS 1 interface"),
        Param("remote_controllers", "", "movo_bridge: YAML {group: action}; default <remote_namespace>/<group>/..."),
        Param("remote_joint_states", "", "movo_bridge: the robot's joint states; empty: <remote_namespace>/..."),
        Param("remote_timeout_s", 0.5, "movo_bridge: joint-state silence that means the robot is gone [s]"),
    ),
    subscriptions=(
        Endpoint("<controller>/joint_trajectory", "trajectory_msgs/JointTrajectory", "streamed trajectories"),
        Endpoint("<remote_joint_states>", "sensor_msgs/JointState", "movo_bridge: the robot's", "sensor_data"),
    ),
    publications=(
        Endpoint("joint_states", "sensor_msgs/JointState", "the backend's joints at joint_state_rate_hz"),
        Endpoint("~/estopped", "std_msgs/Bool", "e-stop state (a hardware fault sets it too)", "latched"),
    ),
    services=(
        Endpoint("~/estop", "std_srvs/Trigger", "hold every joint, abort goals, refuse new ones", "-"),
        Endpoint("~/enable", "std_srvs/Trigger", "release the e-stop (reconnects the hardware first)", "-"),
    ),
    clients=(
        Endpoint("<remote_controllers>", "control_msgs/action/FollowJointTrajectory", "movo_bridge: one per group",
                 "-"),
    ),
    actions=(
        Endpoint(
            "<controller>/follow_joint_trajectory",
            "control_msgs/action/FollowJointTrajectory",
            "one per served group: execute a joint trajectory (JTC semantics)",
            "-",
        ),
    ),
    extra_usage=__doc__.split("\n\n", 1)[1] if __doc__ else "",
)


class DriverNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.p = p = read_parameters(self, INTERFACE)
        backend = str(p["backend"])
        if backend not in BACKENDS:
            raise NodeStartError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        rdk = flexiv_rdk() if backend == "flexiv_rdk" else None  # the missing dependency is the first thing to say
        try:
            robot = load_robot(p["robot"])
        except (KeyError, FileNotFoundError, ValueError) as exc:
            raise NodeStartError(f"robot {p['robot']!r}: {exc}") from None
        self.limits = robot.limits
        setup = Setup(self, p, {g: list(js) for g, js in robot.groups.items()}, self.limits,
                      {j: v for pose in robot.default_pose.values() for j, v in pose.items()}, rdk)
        wanted = [c for c in str(p["controllers"]).replace(",", " ").split() if c]
        self.backend: Any = None
        try:
            made = BACKENDS[backend](setup, wanted)
            self.backend, self.groups = made.backend, made.groups
            self.driver = DriverInterface(self, self.groups, self.limits, self.backend, driver_config(p))
        except ValueError as exc:
            self._close_backend()
            raise NodeStartError(str(exc)) from None
        except NodeStartError:
            self._close_backend()
            raise
        summary = ", ".join(f"{c} ({len(js)} joints)" for c, js in self.groups.items())
        log = self.get_logger().warning if backend == "fake" else self.get_logger().info
        log(f"backend {backend} ({made.where}); controllers: {summary}")

    def _close_backend(self) -> None:
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()

    def close(self) -> None:
        self.driver.close()
        self._close_backend()


main = main_for(DriverNode)
