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

import os
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from contact_common.errors import ContactError
from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    declared_publisher,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_interfaces.srv import PredictContacts
from contact_net.messages import heatmap_cloud, heatmap_message, prediction_summary, query_from_request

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


class HeatmapNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.predictor = None
        self._unavailable = ""
        self._load(read_parameters(self, INTERFACE))
        self.requests = 0
        self._best_pub = declared_publisher(self, INTERFACE, "~/best_heatmap", PointCloud2)
        # One request at a time: torch and the compiled programs are shared.
        serve = guarded_service(self._predict, self.get_logger(), label=lambda: f"request {self.requests}",
                                lock=threading.Lock(), log_refusals=True, elapsed_field="inference_time")
        self.create_service(PredictContacts, INTERFACE.service("predict_contacts").name, serve)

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

    def _predict(self, request, response) -> str:
        self.requests += 1
        t0 = time.perf_counter()
        if self.predictor is None:
            raise ContactError("CHECKPOINT_UNAVAILABLE", self._unavailable)
        query = query_from_request(request)
        prediction = self.predictor.predict(
            query,
            num_samples=int(request.num_samples) or int(self.get_parameter("num_samples").value),
            max_contacts=int(request.max_contacts) or int(self.get_parameter("max_contacts").value),
            seed=int(request.seed) if request.seed >= 0 else int(self.get_parameter("seed").value),
        )
        response.heatmaps = [heatmap_message(p, prediction, request.header) for p in prediction.proposals]
        if self.get_parameter("publish_best").value:
            self._best_pub.publish(heatmap_cloud(query.points, prediction.best, request.header))
        response.inference_time = time.perf_counter() - t0
        message = prediction_summary(prediction)
        self.get_logger().info(f"request {self.requests}: {message}")
        return message


main = main_for(HeatmapNode)


if __name__ == "__main__":
    raise SystemExit(main())
