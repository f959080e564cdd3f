"""sim_node: the pybullet stand-in of a robot cell, with the ROS interface of the real one.

What a real cell gives the graph — RGB-D in the RealSense topic layout, camera info, joint
states, ``follow_joint_trajectory`` actions per controller group, e-stop — comes from the same
code paths as the real drivers (``hand_controller.driver_interface``); what only a simulator can
give (instance segmentation, object poses, scene services, applying forces) is under ``sim/``
and ``~/`` names, so it is never mistaken for something a robot provides.

Threads: the physics loop steps the world (paced by ``real_time_factor``, publishing
``/clock``); the executor serves ROS callbacks; the camera loop hands world snapshots to a
render process (pybullet holds the GIL while rendering).  All pybullet calls take the world's
lock.  Camera extrinsics are published on ``/tf_static`` (``world`` → ``base_link`` →
``camera_color_optical_frame``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from contact_common.conversions import (
    Intrinsics,
    array_to_image,
    intrinsics_to_camera_info,
    matrix_to_pose,
    matrix_to_transform,
    points_to_cloud,
    pose_to_matrix,
    to_stamp,
)
from contact_common.errors import ContactError, fill_error, fill_ok
from contact_common.node import Endpoint, NodeInterface, NodeStartError, Param, declare_parameters, main_for
from contact_common.qos import LATCHED, RELIABLE, SENSOR_DATA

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
        Param("camera_width", 640, "image width [px]"),
        Param("camera_height", 480, "image height [px]"),
        Param("camera_rate_hz", 10.0, "frame rate target [Hz]; rendering bounds it (bench/sim.py: 7-14 Hz at 640x480)"),
        Param("camera_fov_deg", 0.0, "vertical field of view [deg]; 0 = the scene's view"),
        Param("camera_eye", [0.0], "camera position in the world [m]; one element = the scene's view"),
        Param("camera_target", [0.0], "point the camera looks at [m]; one element = the scene's view"),
        Param("depth_format", "16UC1", "16UC1 (millimetres, like a RealSense) or 32FC1 (metres)"),
        Param("depth_noise_std_m", 0.0, "Gaussian depth noise at 1 m [m], growing with depth squared"),
        Param("depth_dropout", 0.0, "fraction of depth pixels dropped (0 = no return)"),
        Param("publish_segmentation", True, "publish camera/segmentation (ground truth, simulation only)"),
        Param("clock_rate_hz", 100.0, "/clock publication rate [Hz of simulated time]"),
        Param("joint_state_rate_hz", 125.0, "joint_states rate [Hz] (nominal; >= 100 Hz delivered under load)"),
        Param("control_rate_hz", 100.0, "trajectory control loop rate [Hz]"),
        Param("world_frame", "world", "frame of object poses, forces and the robot base"),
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

OPTICAL_FRAME = "camera_color_optical_frame"


class SimNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.p = {param.name: self.get_parameter(param.name).value for param in INTERFACE.parameters}
        from sim_bridge.core.world import SimRobotBackend, SimWorld, WorldSpec

        self.spec = WorldSpec(
            robot=self.p["robot"],
            scene=self.p["scene"],
            seed=int(self.p["seed"]),
            robot_xyz=self._triple("robot_base_xyz"),
            robot_rpy=self._triple("robot_base_rpy"),
        )
        if self.p["depth_format"] not in ("16UC1", "32FC1"):
            raise NodeStartError(f"depth_format must be 16UC1 or 32FC1, got {self.p['depth_format']!r}")
        try:
            self.world = SimWorld(self.spec)
        except ContactError as exc:
            raise NodeStartError(exc.message) from None
        self._rng = np.random.default_rng(self.spec.seed)
        self._stop = threading.Event()
        self.frames_published = 0

        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, Image

        self._clock_pub = self.create_publisher(Clock, "/clock", RELIABLE)
        self._color_pub = self.create_publisher(Image, "camera/color/image_raw", SENSOR_DATA)
        self._depth_pub = self.create_publisher(Image, "camera/aligned_depth_to_color/image_raw", SENSOR_DATA)
        self._info_pub = self.create_publisher(CameraInfo, "camera/color/camera_info", SENSOR_DATA)
        self._seg_pub = self.create_publisher(Image, "camera/segmentation", SENSOR_DATA)
        from tf2_msgs.msg import TFMessage

        from contact_interfaces.msg import SegmentationTable

        self._table_pub = self.create_publisher(SegmentationTable, "sim/segmentation_table", LATCHED)
        self._tf_pub = self.create_publisher(TFMessage, "/tf_static", LATCHED)

        self._camera_setup()
        self._publish_static()
        self._make_services()

        from hand_controller.driver_interface import DriverConfig, DriverInterface

        self.driver = DriverInterface(
            self,
            self.world.robot.groups,
            self.world.limits,
            SimRobotBackend(self.world),
            DriverConfig(
                joint_state_rate_hz=float(self.p["joint_state_rate_hz"]),
                control_rate_hz=float(self.p["control_rate_hz"]),
            ),
        )
        self._threads = [threading.Thread(target=self._physics_loop, name="sim-physics", daemon=True)]
        if self.p["camera_enabled"]:
            from sim_bridge.core.render_worker import CameraSpec, RenderWorker

            camera = CameraSpec(self.intrinsics, self.T_world_optical, segmentation=self.p["publish_segmentation"])
            try:
                self.render = RenderWorker(self.spec, camera, renderer=self.p["renderer"])
            except (RuntimeError, ValueError) as exc:
                raise NodeStartError(str(exc)) from None
            (self.get_logger().warning if self.render.fallback else self.get_logger().info)(self.render.summary)
            self.set_parameters([Parameter("renderer", value=self.render.renderer)])
            self._threads.append(threading.Thread(target=self._camera_loop, name="sim-camera", daemon=True))
        else:
            self.render = None
        for thread in self._threads:
            thread.start()
        self.get_logger().info(
            f"robot {self.spec.robot} in scene {self.spec.scene} (seed {self.spec.seed}); "
            f"controllers: {', '.join(self.world.robot.groups)}"
        )

    def _triple(self, name: str) -> tuple[float, float, float] | None:
        value = list(self.p[name])
        if len(value) == 1:
            return None
        if len(value) != 3:
            raise NodeStartError(f"{name} needs 3 numbers (or one for the default), got {value}")
        return tuple(float(v) for v in value)

    # ------------------------------------------------------------------ camera

    def _camera_setup(self) -> None:
        from sim_bridge.core.camera import look_at

        view = self.world.scene.config.view
        eye = self._triple("camera_eye") or (tuple(view.eye) if view else (-1.5, 0.0, 1.6))
        target = self._triple("camera_target") or (tuple(view.target) if view else (0.0, 0.0, 0.75))
        fov = float(self.p["camera_fov_deg"]) or (float(view.fov_deg) if view else 58.0)
        base = Intrinsics.from_fov(int(self.p["camera_width"]), int(self.p["camera_height"]), np.deg2rad(fov))
        self.intrinsics = Intrinsics(
            base.width, base.height, base.k, base.d, base.distortion_model, base.r, base.p, frame_id=OPTICAL_FRAME
        )
        self.T_world_optical = look_at(eye, target)

    def _camera_loop(self) -> None:
        period = 1.0 / max(float(self.p["camera_rate_hz"]), 1e-3)
        next_t = time.monotonic()
        sent_ops, world = 0, self.world
        while not self._stop.is_set():
            with self.world.lock:
                if self.world is not world:  # reset: the worker rebuilt its mirror from the new spec
                    sent_ops, world = 0, self.world
                snapshot = world.snapshot()
                ops = world.ops[sent_ops:]
                sent_ops = len(world.ops)
            try:  # the worker renders this snapshot while the last one's frame is published
                done = self.render.exchange(snapshot, ops, self.T_world_optical)
            except (RuntimeError, OSError, EOFError) as exc:
                if not self._stop.is_set():
                    self.get_logger().error(f"camera: {exc}", throttle_duration_sec=5.0)
                    self._stop.wait(1.0)
                continue
            if done is not None:
                self._publish_frame(done[1], round(done[0] * 1e9))
            next_t += period
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)

    def _publish_frame(self, frame, stamp_ns: int) -> None:
        from sim_bridge.core.camera import depth_to_millimetres, noisy_depth

        stamp = to_stamp(stamp_ns)
        depth_m = noisy_depth(frame.depth_m, self._rng, self.p["depth_noise_std_m"], self.p["depth_dropout"])
        if self.p["depth_format"] == "16UC1":
            depth = array_to_image(depth_to_millimetres(depth_m), "16UC1", OPTICAL_FRAME, stamp)
        else:
            depth = array_to_image(np.nan_to_num(depth_m, nan=0.0), "32FC1", OPTICAL_FRAME, stamp)
        self._info_pub.publish(intrinsics_to_camera_info(self.intrinsics, stamp))
        self._color_pub.publish(array_to_image(frame.rgb, "rgb8", OPTICAL_FRAME, stamp))
        self._depth_pub.publish(depth)
        if self.p["publish_segmentation"]:
            self._seg_pub.publish(array_to_image(frame.segmentation, "32SC1", OPTICAL_FRAME, stamp))
        self.frames_published += 1

    def _publish_static(self) -> None:
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage

        from contact_interfaces.msg import SegmentationEntry, SegmentationTable

        world, base = self.p["world_frame"], self.world.robot.base_frame
        transforms = []
        for parent, child, T in (
            (world, base, self.world.T_world_base),
            (base, OPTICAL_FRAME, np.linalg.inv(self.world.T_world_base) @ self.T_world_optical),
        ):
            msg = TransformStamped()
            msg.header.frame_id, msg.child_frame_id = parent, child
            msg.header.stamp = to_stamp(0)
            msg.transform = matrix_to_transform(T)
            transforms.append(msg)
        self._tf_pub.publish(TFMessage(transforms=transforms))
        with self.world.lock:
            table = self.world.segmentation_table()
        self._table_pub.publish(
            SegmentationTable(
                entries=[
                    SegmentationEntry(id=int(k), object=obj, link=link) for k, (obj, link) in sorted(table.items())
                ]
            )
        )

    # ------------------------------------------------------------------ physics

    def _physics_loop(self) -> None:
        from rosgraph_msgs.msg import Clock

        dt = self.world.timestep_s
        rtf = float(self.p["real_time_factor"])
        clock_period = 1.0 / max(float(self.p["clock_rate_hz"]), 1e-3)
        next_clock = 0.0
        wall0, sim0 = time.monotonic(), self.world.time_s
        while not self._stop.is_set():
            if rtf > 0:
                due = sim0 + (time.monotonic() - wall0) * rtf
                steps = int((due - self.world.time_s) / dt)
                if steps <= 0:
                    self._stop.wait(min(dt / rtf, 0.002))
                    continue
                steps = min(steps, 20)  # behind: catch up a little at a time, keep callbacks responsive
            else:
                steps = 8
            with self.world.lock:
                self.world.step(steps)
                now = self.world.time_s
            if now >= next_clock:
                msg = Clock()
                msg.clock = to_stamp(round(now * 1e9))
                self._clock_pub.publish(msg)
                next_clock = now + clock_period
            if rtf > 0 and self.world.time_s - (sim0 + (time.monotonic() - wall0) * rtf) < -1.0:
                wall0, sim0 = time.monotonic(), self.world.time_s  # more than 1 s behind: do not race

    # ------------------------------------------------------------------ services

    def _make_services(self) -> None:
        from contact_interfaces import srv

        for name, kind, handler in (
            ("~/reset_scene", srv.ResetScene, self._reset_scene),
            ("~/spawn_object", srv.SpawnObject, self._spawn_object),
            ("~/remove_object", srv.RemoveObject, self._remove_object),
            ("~/get_object_states", srv.GetObjectStates, self._get_object_states),
            ("~/set_object_pose", srv.SetObjectPose, self._set_object_pose),
            ("~/set_joint_positions", srv.SetJointPositions, self._set_joint_positions),
            ("~/apply_contact_forces", srv.ApplyContactForces, self._apply_contact_forces),
            ("~/get_soft_body_nodes", srv.GetSoftBodyNodes, self._get_soft_body_nodes),
        ):
            self.create_service(kind, name, self._guarded(handler))

    def _guarded(self, handler):
        """Every failure becomes the response's error fields; the node keeps serving."""

        def serve(request: Any, response: Any) -> Any:
            try:
                with self.world.lock:
                    handler(request, response)
                return fill_ok(response) if not response.message else fill_ok(response, response.message)
            except ContactError as exc:
                return fill_error(response, exc)
            except Exception as exc:  # noqa: BLE001 - reported as INTERNAL_ERROR, never fatal
                self.get_logger().error(f"{handler.__name__}: {type(exc).__name__}: {exc}")
                return fill_error(response, exc)

        return serve

    def _object_or_error(self, name: str):
        if name not in self.world.scene.objects:
            raise ContactError("UNKNOWN_OBJECT", f"no object {name!r}; objects: {', '.join(self.world.scene.names)}")
        return self.world.scene.object(name)

    def _reset_scene(self, request, response) -> None:
        from dataclasses import replace

        from sim_bridge.core.world import SimWorld

        seed = self.spec.seed if request.seed < 0 else int(request.seed)
        spec = replace(self.spec, scene=request.scene or self.spec.scene, seed=seed)
        new_world = SimWorld(spec)  # raises SCENE_NOT_FOUND / INVALID_INPUT before anything changes
        old = self.world
        with old.lock:
            new_world.lock = old.lock  # the same lock guards the replacement
            self.world = new_world
            self.driver._backend.world = new_world
            self.spec = spec
            old.close()
        if self.render is not None:
            self.render.reset(spec)
        self._publish_static()
        response.objects = list(new_world.scene.names)

    def _spawn_object(self, request, response) -> None:
        from sim_bridge.core.scene import object_types

        model = request.model.strip()
        if not model:
            raise ContactError(
                "INVALID_INPUT", "model is empty: give a URDF path or one of " + ", ".join(object_types())
            )
        if model in object_types():
            entry: dict[str, Any] = {"name": request.name, "type": model}
            if request.scale > 0:
                raise ContactError("INVALID_INPUT", "scale applies to URDF models; size a scene type by its params")
        else:
            params = {"file": model, **({"scale": float(request.scale)} if request.scale > 0 else {})}
            entry = {"name": request.name, "type": "urdf", "params": params}
        if request.fixed:
            entry["fixed"] = True
        obj = self.world.spawn(entry, pose_to_matrix(request.pose))
        response.body_id = int(obj.root)
        self._publish_static()

    def _remove_object(self, request, response) -> None:
        self._object_or_error(request.name)
        self.world.remove(request.name)
        self._publish_static()

    def _get_object_states(self, request, response) -> None:
        import pybullet as p
        from geometry_msgs.msg import Twist

        from contact_interfaces.msg import ObjectState

        names = list(request.names) or self.world.scene.names
        for name in names:
            obj = self._object_or_error(name)
            state = ObjectState(name=name, body_id=int(obj.root))
            state.pose = matrix_to_pose(self.world.scene.get_pose(name))
            lin, ang = p.getBaseVelocity(obj.root, physicsClientId=self.world.client)
            twist = Twist()
            twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in lin)
            twist.angular.x, twist.angular.y, twist.angular.z = (float(v) for v in ang)
            state.twist = twist
            state.link_names = [obj.parts[k] for k in sorted(obj.parts, key=lambda k: k[1]) if k[0] == obj.root]
            joints = self.world.scene.joint_positions(name) if obj.joints else {}
            state.joint_names = list(joints)
            state.joint_positions = [float(v) for v in joints.values()]
            response.objects.append(state)

    def _set_object_pose(self, request, response) -> None:
        self._object_or_error(request.name)
        self.world.scene.set_pose(request.name, pose_to_matrix(request.pose))

    def _set_joint_positions(self, request, response) -> None:
        obj = self._object_or_error(request.object)
        if len(request.joint_names) != len(request.positions):
            raise ContactError("INVALID_INPUT", "joint_names and positions differ in length")
        unknown = [j for j in request.joint_names if j not in obj.joints]
        if unknown:
            raise ContactError(
                "UNKNOWN_JOINT", f"{request.object} has no joint(s) {unknown}; it has {list(obj.joints)}"
            )
        self.world.scene.set_joint_positions(
            request.object, dict(zip(request.joint_names, request.positions, strict=True))
        )

    def _apply_contact_forces(self, request, response) -> None:
        import pybullet as p

        from sim_bridge.core.scene import apply_contact_forces

        self._object_or_error(request.object)
        if len(request.points) != len(request.forces) or not request.points:
            raise ContactError("INVALID_INPUT", "need one force per point, and at least one point")
        if not (0 < request.duration <= 10.0):
            raise ContactError("INVALID_INPUT", f"duration must be in (0, 10] s, got {request.duration}")
        points = np.array([[q.x, q.y, q.z] for q in request.points])
        forces = np.array([[f.x, f.y, f.z] for f in request.forces])
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(forces))):
            raise ContactError("INVALID_INPUT", "points and forces must be finite")
        start = self.world.scene.get_pose(request.object)
        gravity = self.world.scene.config.physics.gravity
        if request.disable_gravity:
            p.setGravity(0, 0, 0, physicsClientId=self.world.client)
        try:
            dp, rotvec = apply_contact_forces(self.world.scene, request.object, points, forces, request.duration)
        finally:
            if request.disable_gravity:
                p.setGravity(*gravity, physicsClientId=self.world.client)
        response.start_pose = matrix_to_pose(start)
        response.end_pose = matrix_to_pose(self.world.scene.get_pose(request.object))
        response.translation.x, response.translation.y, response.translation.z = (float(v) for v in dp)
        response.rotation.x, response.rotation.y, response.rotation.z = (float(v) for v in rotvec)

    def _get_soft_body_nodes(self, request, response) -> None:
        obj = self._object_or_error(request.object)
        if not obj.soft:
            raise ContactError("INVALID_INPUT", f"{request.object} is not a soft body")
        nodes = self.world.scene.soft_nodes(request.object).astype(np.float32)
        response.nodes = points_to_cloud(nodes, self.p["world_frame"], round(self.world.time_s * 1e9))

    # ------------------------------------------------------------------ shutdown

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5.0)
        if self.render is not None:
            self.render.close()
        self.driver.close()
        self.world.close()


main = main_for(SimNode)


if __name__ == "__main__":
    raise SystemExit(main())
