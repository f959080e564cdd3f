"""sim_node: the pybullet stand-in of a robot cell, with the ROS interface of the real one.

What a real cell gives the graph — RGB-D in the RealSense topic layout, camera info, joint states,
``follow_joint_trajectory`` actions per controller group, e-stop — comes from the real drivers' code paths
(``hand_controller.driver_interface``); what only a simulator can give (instance segmentation, object poses,
scene services, applying forces) is under ``sim/`` and ``~/`` names, never mistaken for what a robot provides.

The executor serves ROS callbacks; the loops of ``sim_bridge.core.cell`` publish ``/clock`` and the camera
topics (extrinsics on ``/tf_static``: ``world`` → ``base_link`` → ``camera_color_optical_frame``).
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage

from contact_common.conversions import points_to_cloud, pose_to_matrix, to_stamp
from contact_common.errors import ContactError
from contact_common.node import (
    NodeStartError,
    declare_parameters,
    declared_publisher,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_interfaces import srv
from contact_interfaces.msg import SegmentationTable
from hand_controller.driver_interface import DriverInterface, driver_config
from sim_bridge import messages
from sim_bridge.core.cell import SimCell, spawn_entry
from sim_bridge.nodes.sim_interface import CAMERA_TOPICS, INTERFACE


class SimNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.p = p = read_parameters(self, INTERFACE)
        try:
            self.cell = SimCell(messages.world_spec(p), messages.camera_settings(p))
        except ValueError as exc:
            raise NodeStartError(str(exc)) from None
        except ContactError as exc:
            raise NodeStartError(exc.message) from None
        self.frames_published = 0
        self._clock_pub = declared_publisher(self, INTERFACE, "/clock", Clock)
        self._camera_pubs = {role: declared_publisher(self, INTERFACE, topic, CameraInfo if role == "info" else Image)
                             for role, topic in CAMERA_TOPICS.items()}
        self._table_pub = declared_publisher(self, INTERFACE, "sim/segmentation_table", SegmentationTable)
        self._tf_pub = declared_publisher(self, INTERFACE, "/tf_static", TFMessage)
        self._publish_static()
        for kind, handler in (
            (srv.ResetScene, self._reset_scene),
            (srv.SpawnObject, self._spawn_object),
            (srv.RemoveObject, self._remove_object),
            (srv.GetObjectStates, self._get_object_states),
            (srv.SetObjectPose, self._set_object_pose),
            (srv.SetJointPositions, self._set_joint_positions),
            (srv.ApplyContactForces, self._apply_contact_forces),
            (srv.GetSoftBodyNodes, self._get_soft_body_nodes),
        ):
            name = handler.__name__.removeprefix("_")  # ~/reset_scene by _reset_scene, ..., under the world's lock
            serve = guarded_service(handler, self.get_logger(), label=name, lock=self.cell.lock)
            self.create_service(kind, INTERFACE.service(f"~/{name}").name, serve)
        world = self.cell.world
        # joint_state_rate_hz and control_rate_hz are the only driver settings sim_node has; the rest keep defaults
        self.driver = DriverInterface(self, world.robot.groups, world.limits, self.cell.robot, driver_config(p))
        camera_period_s = 1.0 / max(float(p["camera_rate_hz"]), 1e-3) if p["camera_enabled"] else None
        try:
            self.cell.start(real_time_factor=float(p["real_time_factor"]), on_clock=self._on_clock,
                            clock_period_s=1.0 / max(float(p["clock_rate_hz"]), 1e-3), camera_period_s=camera_period_s,
                            on_frame=self._on_frame, on_camera_error=self._on_camera_error,
                            segmentation_wanted=self._camera_pubs["segmentation"].get_subscription_count)
        except (RuntimeError, ValueError) as exc:  # the render worker did not start
            raise NodeStartError(str(exc)) from None
        if (render := self.cell.render) is not None:  # which renderer runs: logged and read back as the parameter
            (self.get_logger().warning if render.fallback else self.get_logger().info)(render.summary)
            self.set_parameters([Parameter("renderer", value=render.renderer)])
        spec = self.cell.spec
        self.get_logger().info(f"robot {spec.robot} in scene {spec.scene} (seed {spec.seed}); "
                               f"controllers: {', '.join(world.robot.groups)}")

    def _on_clock(self, time_s: float) -> None:
        self._clock_pub.publish(messages.clock_message(time_s))

    def _on_frame(self, frame, time_s: float) -> None:
        msgs = messages.camera_messages(frame.rgb, self.cell.noisy_depth(frame.depth_m), frame.segmentation,
                                        self.cell.intrinsics, self.p["depth_format"], to_stamp(round(time_s * 1e9)))
        for role, msg in msgs.items():  # info, colour, depth, segmentation
            self._camera_pubs[role].publish(msg)
        self.frames_published += 1

    def _on_camera_error(self, exc: Exception) -> None:
        self.get_logger().error(f"camera: {exc}", throttle_duration_sec=5.0)

    def _publish_static(self) -> None:
        world = self.cell.world
        self._tf_pub.publish(messages.static_transforms(self.p["world_frame"], world.robot.base_frame,
                                                        world.T_world_base, self.cell.T_world_optical))
        self._table_pub.publish(messages.segmentation_table(self.cell.segmentation_table()))

    def _reset_scene(self, request, response) -> None:
        response.objects = self.cell.reset(request.scene, int(request.seed))
        self._publish_static()

    def _spawn_object(self, request, response) -> None:
        entry = spawn_entry(request.name, request.model, request.scale, request.fixed)  # checked before the pose
        response.body_id = self.cell.spawn(entry, pose_to_matrix(request.pose))
        self._publish_static()

    def _remove_object(self, request, response) -> None:
        self.cell.remove(request.name)
        self._publish_static()

    def _get_object_states(self, request, response) -> None:
        response.objects = [messages.object_state(s) for s in self.cell.object_states(list(request.names))]

    def _set_object_pose(self, request, response) -> None:
        self.cell.object(request.name)  # an unknown object is said before a bad pose
        self.cell.set_pose(request.name, pose_to_matrix(request.pose))

    def _set_joint_positions(self, request, response) -> None:
        self.cell.set_joint_positions(request.object, list(request.joint_names), list(request.positions))

    def _apply_contact_forces(self, request, response) -> None:
        points, forces = messages.push_inputs(request)
        push = self.cell.push(request.object, points, forces, request.duration, request.disable_gravity)
        messages.fill_push_response(response, push)

    def _get_soft_body_nodes(self, request, response) -> None:
        nodes = self.cell.soft_nodes(request.object)
        response.nodes = points_to_cloud(nodes, self.p["world_frame"], round(self.cell.world.time_s * 1e9))

    def close(self) -> None:
        self.cell.stop()
        self.driver.close()
        self.cell.close()


main = main_for(SimNode)


if __name__ == "__main__":
    raise SystemExit(main())
