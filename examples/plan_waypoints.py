#!/usr/bin/env python3
"""Task script 1: segment the scene, then plan a hand-written list of waypoints for one object.

Needs a running graph with segmentation_node and object_planner_node, e.g. (in another terminal)

    contact_launch config/graphs/task.yaml

then

    python examples/plan_waypoints.py --object cup --lift 0.15 --slide 0.2

It prints the dense trajectory's length and duration. Everything goes through the graph's services over DDS,
exactly as the task runner does it — copy this file to start your own script.
"""

from __future__ import annotations

import argparse

import numpy as np
import rclpy

from contact_common.conversions import cloud_xyz_normals, points_to_cloud, pose_to_matrix
from contact_interfaces.srv import PlanObjectTrajectory, SegmentObjects


def call(node, srv_type, name: str, request, timeout_s: float = 30.0):
    """Call a service and wait for its answer (raises if the node is not there or does not answer)."""
    client = node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise SystemExit(f"service {name} is not available: is the graph running?")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if future.result() is None:
        raise SystemExit(f"service {name} did not answer within {timeout_s} s")
    return future.result()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--object", default="cup", help="label of the object to move")
    parser.add_argument("--lift", type=float, default=0.15, help="first waypoint: straight up [m]")
    parser.add_argument("--slide", type=float, default=0.2, help="second waypoint: then along +y [m]")
    args = parser.parse_args()

    rclpy.init()
    node = rclpy.create_node("example_plan_waypoints")
    try:
        # 1. Perception: every object the segmentation node sees (its standing prompts), with clouds and poses.
        seg = call(node, SegmentObjects, "segment_objects", SegmentObjects.Request())
        if not seg.success:
            raise SystemExit(f"segmentation failed: {seg.message}")
        objects = {o.label: o for o in seg.objects.objects}
        if args.object not in objects:
            raise SystemExit(f"no {args.object!r} among {sorted(objects)}")
        obj = objects[args.object]

        # 2. The request: the object's cloud in its own frame, the other objects as obstacles.
        points, _normals = cloud_xyz_normals(obj.cloud)
        start = pose_to_matrix(obj.pose)
        local = (points - start[:3, 3]) @ start[:3, :3]
        obstacles = np.concatenate([cloud_xyz_normals(o.cloud)[0] for o in seg.objects.objects if o is not obj])
        obstacles = obstacles[np.linalg.norm(obstacles - points.mean(axis=0), axis=1) > 0.1]  # not its support

        req = PlanObjectTrajectory.Request()
        req.header.frame_id = obj.header.frame_id
        req.object_cloud = points_to_cloud(local, obj.header.frame_id)
        req.obstacle_cloud = points_to_cloud(obstacles, obj.header.frame_id)
        req.start_pose = obj.pose
        # Hand-written waypoints: up, then sideways. Poses of the object frame; the orientation is kept.
        # Note: float fields need floats — `w = 1` would be refused (ROS_PYTHON_CHECK_FIELDS=1 in env.sh).
        for dz, dy in ((args.lift, 0.0), (args.lift, args.slide)):
            pose = type(obj.pose)()
            pose.position.x = obj.pose.position.x
            pose.position.y = obj.pose.position.y + dy
            pose.position.z = obj.pose.position.z + dz
            pose.orientation = obj.pose.orientation
            req.waypoints.poses.append(pose)
        lo, hi = np.minimum(points.min(0), obstacles.min(0)) - 0.3, np.maximum(points.max(0), obstacles.max(0)) + 0.3
        req.workspace_min.x, req.workspace_min.y, req.workspace_min.z = (float(v) for v in lo)
        hi[2] += args.lift
        req.workspace_max.x, req.workspace_max.y, req.workspace_max.z = (float(v) for v in hi)

        # 3. Plan, and say what came back.
        res = call(node, PlanObjectTrajectory, "plan_object_trajectory", req)
        if not res.success:
            raise SystemExit(f"planning failed ({res.error_code}): {res.message}")
        path = np.array([[p.position.x, p.position.y, p.position.z] for p in res.trajectory.poses])
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        print(f"{args.object}: {len(path)} poses, {length:.3f} m, {res.time_from_start[-1]:.2f} s, "
              f"planned in {res.planning_time * 1e3:.0f} ms")
        return 0
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
