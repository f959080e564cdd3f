"""heatmap_node: where to touch an object and how to push there (the contact network, as a service).

``predict_contacts`` takes an object cloud with normals, a hand name, a target motion (per-point displacement or
a rigid pose delta), a region mask, the object type and physical properties, and answers with ``num_samples``
proposals of the network (``contact_net.core.network.predictor``): per-point contact and force heatmaps on the request's
points, the contacts selected on them, the contact forces (for rigid objects from a friction-cone program that
realises the wrench implied by the motion, with its residual), best first. Each request is answered with the
project's error convention; a bad request never stops the node. The best proposal is also published, latched,
as a PointCloud2 with ``contact, fx, fy, fz`` fields for viewing.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from contact_common.conversions import (
    array_to_point_msgs,
    array_to_vector3_msgs,
    array_to_wrench,
    cloud_xyz_normals,
    from_sequence,
    points_to_cloud,
    pose_to_matrix,
    to_sequence,
)
from contact_common.errors import ContactError, fill_error, fill_ok
from contact_common.node import Endpoint, NodeInterface, NodeStartError, Param, declare_parameters, main_for
from contact_common.qos import LATCHED
from contact_interfaces.msg import ContactHeatmap
from contact_interfaces.srv import PredictContacts

# Before torch loads its OpenMP runtime: waiting threads sleep instead of spinning, so a busy core elsewhere does
# not stall every parallel region for a scheduler slice (bench/contact_net.py; an explicit setting wins).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

INTERFACE = NodeInterface(
    package="contact_net",
    executable="heatmap_node",
    node_name="heatmap",
    summary="contact-point and contact-force heatmaps (PointNet++ CVAE) for an object cloud and a target motion",
    parameters=(
        Param("checkpoint", "", "network checkpoint (.safetensors); empty = the one shipped with contact_net",
              read_only=True),
        Param("device", "cpu", "torch device: cpu, cuda, cuda:1", read_only=True),
        Param("threads", 1, "torch CPU threads (0 = torch's default); the compact network is sized for one, and "
              "more only pay on cores no other process uses", read_only=True),
        Param("num_samples", 10, "proposals (latent samples) when a request asks for 0"),
        Param("max_contacts", 4, "contacts per proposal when a request asks for 0 (1..4)"),
        Param("seed", 0, "seed when a request's seed is negative"),
        Param("hand_cloud_dir", "", "folder of extra hand clouds NAME.npy ((2048, 6): xyz m + outward normals, "
              "from `contact_net hand-cloud NAME --out DIR`), looked up before the built-in hands", read_only=True),
        Param("publish_best", True, "publish the best proposal on ~/best_heatmap"),
        Param("selection", "wrench", "rigid contact selection: wrench (the few contacts, among points spread over "
              "the hot decile, whose friction cones realise the wrench) or nms (the hottest NMS peaks)",
              read_only=True),
    ),
    publications=(
        Endpoint("~/best_heatmap", "sensor_msgs/PointCloud2",
                 "the last request's best proposal: x, y, z, contact, fx, fy, fz (request frame)", "latched"),
    ),
    services=(
        Endpoint("predict_contacts", "contact_interfaces/srv/PredictContacts",
                 "contact and force heatmaps, contacts and contact forces for an object and its target motion", "-"),
    ),
)

_PHYSICS_FIELDS = ("friction", "youngs_modulus", "poisson_ratio", "stretch_stiffness", "bend_stiffness")


def physics_from_request(request) -> np.ndarray:
    """The request's properties → the (6,) physics vector; NaN or 0 (the unset default) = absent."""
    from contact_net.core.example import physics_vector

    values = {}
    for name in _PHYSICS_FIELDS:
        v = float(getattr(request, name))
        if math.isfinite(v) and v != 0.0:
            values[name] = v
        elif math.isinf(v):
            raise ContactError("INVALID_INPUT", f"{name} is infinite")
    return physics_vector(**values)


def query_from_request(request):
    """Request message → :class:`~contact_net.core.network.predictor.ContactQuery` (metres, the request's frame)."""
    from contact_net.core.network.predictor import ContactQuery

    frame = request.header.frame_id
    cloud_frame = request.object_cloud.header.frame_id
    if frame and cloud_frame and cloud_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"object_cloud is in {cloud_frame!r} but the request is in {frame!r}; "
                           "transform it first")
    try:
        points, normals = cloud_xyz_normals(request.object_cloud, remove_nans=False)  # the core decides on NaN
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"object_cloud cannot be read: {exc}") from None
    motion = from_sequence(request.point_motion, np.float64)
    pose_delta = None
    if motion.size == 0:
        motion = None
        try:
            pose_delta = pose_to_matrix(request.target_pose_delta)
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", f"target_pose_delta: {exc}") from None
    return ContactQuery(
        points=points, normals=normals, hand=request.hand, motion=motion, target_pose_delta=pose_delta,
        region_mask=from_sequence(request.region_mask, np.uint8),
        object_type=request.object_type or "rigid", physics=physics_from_request(request),
    )


def heatmap_message(proposal, prediction, header) -> ContactHeatmap:
    msg = ContactHeatmap()
    msg.header = header
    msg.contact = to_sequence(proposal.contact, "float32")
    msg.force = to_sequence(proposal.force, "float32")
    msg.contact_indices = to_sequence(proposal.contact_indices, "int32")
    msg.contact_points = array_to_point_msgs(proposal.contact_points)
    msg.contact_forces = array_to_vector3_msgs(proposal.contact_forces)
    if prediction.target_wrench is not None:
        msg.target_wrench = array_to_wrench(prediction.target_wrench)
    msg.wrench_residual = float(proposal.wrench_residual)
    msg.object_scale = float(prediction.object_scale)
    msg.score = float(proposal.score)
    return msg


class HeatmapNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        p = {param.name: self.get_parameter(param.name).value for param in INTERFACE.parameters}
        self.predictor = None
        self._unavailable = ""
        self._load(p)
        self._lock = threading.Lock()  # one request at a time: torch and the compiled programs are shared
        self._best_pub = self.create_publisher(PointCloud2, INTERFACE.publications[0].name, LATCHED)
        self.create_service(PredictContacts, INTERFACE.services[0].name, self._on_request)
        self.requests = 0

    def _load(self, p: dict) -> None:
        import torch

        from contact_net.core.network.predictor import ContactPredictor, hand_cloud_lookup

        if int(p["threads"]) > 0:
            torch.set_num_threads(int(p["threads"]))
        if not 1 <= int(p["max_contacts"]) <= 4 or not 1 <= int(p["num_samples"]) <= 64:
            raise NodeStartError("max_contacts must be in 1..4 and num_samples in 1..64")
        if p["selection"] not in ("wrench", "nms"):
            raise NodeStartError(f"selection must be 'wrench' or 'nms', got {p['selection']!r}")
        try:
            self.predictor = ContactPredictor(p["checkpoint"] or None, device=str(p["device"]),
                                              hand_cloud=hand_cloud_lookup(p["hand_cloud_dir"] or None),
                                              selection=str(p["selection"]))
        except ContactError as exc:
            if p["checkpoint"]:  # an explicitly configured checkpoint must be there
                raise NodeStartError(exc.message) from None
            # No shipped checkpoint (yet): serve, and answer every request with the reason.
            self._unavailable = exc.message
            self.get_logger().warning(f"{exc.message}; requests are answered with CHECKPOINT_UNAVAILABLE")
        except (RuntimeError, ValueError) as exc:  # e.g. an unusable device
            raise NodeStartError(f"cannot load the network: {exc}") from None
        if self.predictor is not None:
            cfg = self.predictor.cfg
            self.get_logger().info(f"loaded {cfg.name} network from {self.predictor.checkpoint_path}")

    def _on_request(self, request, response):
        self.requests += 1
        t0 = time.perf_counter()
        with self._lock:
            try:
                if self.predictor is None:
                    raise ContactError("CHECKPOINT_UNAVAILABLE", self._unavailable)
                num_samples = int(request.num_samples) or int(self.get_parameter("num_samples").value)
                max_contacts = int(request.max_contacts) or int(self.get_parameter("max_contacts").value)
                seed = int(request.seed) if request.seed >= 0 else int(self.get_parameter("seed").value)
                query = query_from_request(request)
                prediction = self.predictor.predict(query, num_samples=num_samples, max_contacts=max_contacts,
                                                    seed=seed)
            except ContactError as exc:
                self.get_logger().warning(f"request {self.requests} refused: {exc}")
                response.inference_time = time.perf_counter() - t0
                return fill_error(response, exc)
            except Exception as exc:  # noqa: BLE001 - answered as INTERNAL_ERROR; the node keeps serving
                self.get_logger().error(f"request {self.requests} failed: {type(exc).__name__}: {exc}")
                response.inference_time = time.perf_counter() - t0
                return fill_error(response, exc)
        response.heatmaps = [heatmap_message(p, prediction, request.header) for p in prediction.proposals]
        best = prediction.best
        if self.get_parameter("publish_best").value:
            force = best.force.astype(np.float32)
            self._best_pub.publish(points_to_cloud(query.points, request.header.frame_id, request.header.stamp,
                                                   contact=best.contact, fx=force[:, 0], fy=force[:, 1],
                                                   fz=force[:, 2]))
        response.inference_time = time.perf_counter() - t0
        residual = "" if math.isnan(best.wrench_residual) else f", wrench residual {best.wrench_residual:.3g}"
        message = (f"{len(prediction.proposals)} proposals, best with {len(best.contact_indices)} contacts"
                   f"{residual} ({1e3 * prediction.inference_time_s:.0f} ms)")
        self.get_logger().info(f"request {self.requests}: {message}")
        return fill_ok(response, message)


main = main_for(HeatmapNode)


if __name__ == "__main__":
    raise SystemExit(main())
