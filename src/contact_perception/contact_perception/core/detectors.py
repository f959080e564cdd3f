"""The segmentation node's parameters → its core objects: cloud parameters, detector backend, fixed camera pose.

Takes the parameter values by name (the table of ``segmentation_node``); an unusable value raises ``ValueError``
saying which.  A backend that cannot be made here (a missing model, an optional library not installed) raises
``ContactError`` from its own constructor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from contact_geometry.rotations import quaternion_to_matrix
from contact_perception.core.backend import Backend
from contact_perception.core.cloud import CloudParams
from contact_perception.core.geometric import GeometricBackend, GeometricParams
from contact_perception.core.ground_truth import GroundTruthBackend, parse_link_parents
from contact_perception.core.open_vocab import OpenVocabBackend

DETECTORS = ("geometric", "ground_truth", "open_vocab")


def up_axis(p: Mapping[str, Any]) -> tuple[float, float, float] | None:
    """``up_axis``: three numbers, or one element for plain 3-D PCA (``None``)."""
    up = [float(v) for v in p["up_axis"]]
    return tuple(up) if len(up) == 3 else None


def cloud_params(p: Mapping[str, Any]) -> CloudParams:
    return CloudParams(
        num_points=int(p["num_points"]),
        min_points=int(p["min_points"]),
        edge_jump_m=float(p["edge_jump_m"]),
        edge_erosion_px=int(p["edge_erosion_px"]),
        outlier_std_ratio=float(p["outlier_std_ratio"]),
        normal_radius_px=int(p["normal_radius_px"]),
        up_axis=up_axis(p),
        support_ring_px=int(p["support_ring_px"]),
        completion=str(p["completion"]),
    )


def camera_pose(values: Sequence[float]) -> np.ndarray | None:
    """``camera_pose`` ``[x, y, z, qx, qy, qz, qw]`` → T_base_camera; one element → ``None`` (use /tf_static)."""
    if len(values) == 1:
        return None
    if len(values) != 7:
        raise ValueError(f"camera_pose needs 7 numbers [x, y, z, qx, qy, qz, qw] (or one for /tf_static), got "
                         f"{len(values)}")
    T = np.eye(4)
    try:
        T[:3, :3] = quaternion_to_matrix([float(v) for v in values[3:]])
    except ValueError as exc:
        raise ValueError(f"camera_pose: {exc}") from None
    T[:3, 3] = [float(v) for v in values[:3]]
    return T


def make_backend(p: Mapping[str, Any]) -> Backend:
    """The backend ``detector`` names, configured from the parameters of its name."""
    detector = p["detector"]
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {', '.join(DETECTORS)}, got {detector!r}")
    if detector == "ground_truth":
        parents = parse_link_parents([str(x) for x in p["link_parents"]])
        return GroundTruthBackend(parents, [str(x) for x in p["exclude_objects"]])
    if detector == "geometric":
        band = [float(v) for v in p["table_height_range_m"]]
        if len(band) not in (1, 2):
            raise ValueError("table_height_range_m needs [min, max] or one element for 'any height'")
        params = GeometricParams(
            stride_px=max(0, int(p["stride_px"])),
            plane_distance_m=float(p["plane_distance_m"]),
            table_height_range_m=(band[0], band[1]) if len(band) == 2 else None,
            min_height_m=float(p["min_height_m"]),
            max_height_m=float(p["max_height_m"]),
            voxel_m=float(p["voxel_m"]),
            cluster_eps_m=float(p["cluster_eps_m"]),
            min_score=float(p["min_score"]),
        )
        return GeometricBackend(params, up_axis(p))
    return OpenVocabBackend(
        str(p["detector_model"]), str(p["segmenter_model"]), float(p["box_threshold"]), float(p["min_score"])
    )
