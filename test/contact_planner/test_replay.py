"""Recorded sim runs replayed into the perception and planning graph (``config/graphs/replay.yaml``, brought up by
``contact_launch``: ``contact_bag play`` → segmentation_node, task_decomposer_node, object_planner_node,
heatmap_node, wbr_node, each its own process over DDS), and every stage's output checked.

The bags are rendered here, seeded, by the simulator core in ``sim_node``'s topic layout
(``sim_bridge.testing.simdata``): the kitchen with the simulator's segmentation topics (the ``ground_truth``
detector: objects and their parts) and the table top with the camera's topics only, as a real camera's bag (the
``geometric`` detector, the graph's default). Checked against the simulator's ground truth and independently of
the nodes' own code: the labels and boxes of the objects found, the sub-tasks of the decomposition, the object
trajectory's clearance from the other objects (the planner's margin, re-checked densely with a k-d tree), the
contacts on the object's surface, and the refined grasp's fingertips on it — or a named failure. Last, the task
script ``examples/plan_waypoints.py`` runs against the replayed table top as a user would run it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from contact_common.conversions import (
    cloud_xyz_normals,
    matrix_to_pose,
    points_to_cloud,
    pose_array_to_array,
    pose_to_matrix,
)
from contact_common.errors import code_name
from contact_common.testing import repo_root
from contact_interfaces.msg import ObjectCloudArray
from contact_interfaces.srv import DecomposeTask, PlanObjectTrajectory, PredictContacts, RefineGrasp, SegmentObjects
from sim_bridge.testing.simdata import Box, SimCamera, box_iou, object_truth, render_frames, write_bag

pytestmark = pytest.mark.dds

GRAPH = repo_root() / "config" / "graphs" / "replay.yaml"
KITCHEN_PROMPTS = ["cup", "microwave", "microwave door", "the handle of the microwave door", "milk box", "plate",
                   "bread", "toaster", "fridge", "fridge door"]
KITCHEN_TRUTH = {"cup": "cup", "microwave": "microwave", "milk box": "milk", "toaster": "toaster"}  # label -> object
CAMERA_TOPICS = ("color", "depth", "info", "tf_static")  # what a real camera's bag holds
SERVICES = ("/segment_objects", "/decompose_task", "/plan_object_trajectory", "/predict_contacts", "/refine_grasp")
MARGIN_M = 0.01  # object_planner_node's default margin_m


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Bags of the kitchen (every topic of sim_node) and the table top (the camera's only), seeded, with the
    ground truth of the objects the tests look at: label -> (true box, visible centroid [m], base_link)."""
    root = tmp_path_factory.mktemp("replay_bags")
    out = {}
    with SimCamera("kitchen", seed=0) as sim:
        frames = render_frames(sim, 3)
        out["kitchen"] = write_bag(root / "kitchen", sim, frames)
        out["kitchen_truth"] = {label: object_truth(sim, frames[-1], name) for label, name in KITCHEN_TRUTH.items()}
    with SimCamera("tabletop", seed=0) as sim:
        frames = render_frames(sim, 3)
        out["tabletop"] = write_bag(root / "tabletop", sim, frames, include=CAMERA_TOPICS)
        out["tabletop_truth"] = {"mug": object_truth(sim, frames[-1], "mug")}
    return out


def bring_up(ros, launch, bag: Path, tmp_path: Path, *overrides: str):
    """``contact_launch replay.yaml`` on ``bag`` (the graph's own REPLAY_BAG), logs under ``tmp_path``; returns once
    every service has a server of this graph (a server of an earlier test can stay in the DDS graph for its 20 s
    lease, and a request that reaches only that one is lost)."""
    earlier = {name: ros.service_servers(name) for name in SERVICES}
    args = [str(GRAPH), "--log-dir", str(tmp_path / "graph_logs")]
    for text in overrides:
        args += ["-p", text]
    graph = launch("contact_launch", *args, env={"REPLAY_BAG": str(bag)})
    for name, old in earlier.items():
        ros.wait_for_new_service_server(name, old, timeout=90.0)
    return graph


def segment_until(ros, prompts, count: int, timeout: float = 60.0):
    """segment_objects until ``count`` objects are found (the node may still be starting or taking frames in). Each
    ask waits 10 s at most: a request that reached only a server of an earlier test still in the DDS graph (a
    participant's lease is 20 s) is asked again."""
    deadline = time.monotonic() + timeout
    while True:
        left = min(10.0, max(1.0, deadline - time.monotonic()))
        try:
            response = ros.call(SegmentObjects, "/segment_objects", SegmentObjects.Request(prompts=list(prompts)),
                                left)
        except TimeoutError:
            if time.monotonic() > deadline:
                raise
            continue
        if (response.success and len(response.objects.objects) >= count) or time.monotonic() > deadline:
            return response
        time.sleep(0.3)


def perceived_box(obj):
    """The object's box as the cloud and the object frame give it (a ``simdata.Box`` in base_link)."""
    T = pose_to_matrix(obj.pose)
    points, _ = cloud_xyz_normals(obj.cloud)
    local = (points - T[:3, 3]) @ T[:3, :3]
    lo, hi = local.min(axis=0), local.max(axis=0)
    return Box(center=T[:3, :3] @ ((lo + hi) / 2) + T[:3, 3], rotation=T[:3, :3], size=hi - lo)


def check_boxes(found: dict, truth: dict) -> None:
    for label, t in truth.items():
        box = perceived_box(found[label])
        iou = box_iou(box, t.box)
        assert iou >= 0.5, f"{label}: box IoU {iou:.2f} with the simulator's ({box} vs {t.box})"
        assert np.linalg.norm(box.center - t.box.center) < 0.03, f"{label}: box centre {box.center} vs {t.box.center}"


def decompose(ros, instruction: str, objects):
    request = DecomposeTask.Request(instruction=instruction, objects=objects, robot="flexiv_leap")
    response = ros.call(DecomposeTask, "/decompose_task", request, timeout=30.0)
    assert response.success, response.message
    return response


def plan_request(obj, objects, subtask):
    """The object in its own frame, the other objects (less what it stands on) as obstacles, the sub-task's
    waypoints, a workspace around all of them."""
    points, _ = cloud_xyz_normals(obj.cloud)
    T = pose_to_matrix(obj.pose)
    others = np.concatenate([cloud_xyz_normals(o.cloud)[0] for o in objects.objects if o.id != obj.id])
    near, _ = cKDTree(points).query(others, distance_upper_bound=0.015)
    obstacles = others[~np.isfinite(near)]  # the support touches the object: not in its way
    every = np.concatenate([points, obstacles, pose_array_to_array(subtask.waypoints)[:, :3]])
    req = PlanObjectTrajectory.Request(start_pose=obj.pose, waypoints=subtask.waypoints, planning_time=5.0)
    req.header.frame_id = obj.header.frame_id
    req.object_cloud = points_to_cloud((points - T[:3, 3]) @ T[:3, :3], obj.header.frame_id)
    req.obstacle_cloud = points_to_cloud(obstacles, obj.header.frame_id)
    req.workspace_min.x, req.workspace_min.y, req.workspace_min.z = (float(v) for v in every.min(axis=0) - 0.3)
    req.workspace_max.x, req.workspace_max.y, req.workspace_max.z = (float(v) for v in every.max(axis=0) + 0.3)
    return req, (points - T[:3, 3]) @ T[:3, :3], obstacles


def plan_predict_refine(ros, recheck, obj, objects, subtask) -> dict:
    """The stages after the decomposition, each checked; returns what the grasp stage said."""
    # plan: from where the object is to the sub-task's last waypoint, clear of the rest of the scene
    req, local, obstacles = plan_request(obj, objects, subtask)
    plan = ros.call(PlanObjectTrajectory, "/plan_object_trajectory", req, timeout=30.0)
    assert plan.success, plan.message
    poses = pose_array_to_array(plan.trajectory)
    goal = pose_array_to_array(subtask.waypoints)[-1]
    start = pose_to_matrix(obj.pose)
    assert np.linalg.norm(poses[0, :3] - start[:3, 3]) < 1e-6
    assert np.linalg.norm(poses[-1, :3] - goal[:3]) < 1e-3 or plan.waypoint_repaired[-1]
    assert np.all(np.diff(plan.time_from_start) > 0) and len(plan.time_from_start) == len(poses)
    assert recheck(poses, local, obstacles) >= MARGIN_M * 0.99  # collision-free, with the margin, densely

    # predict: contacts for the first 5 cm of the motion, on the object
    points, _ = cloud_xyz_normals(obj.cloud)
    T0, T1 = pose_to_matrix(plan.trajectory.poses[0]), None
    for pose in plan.trajectory.poses:
        T1 = pose_to_matrix(pose)
        if np.linalg.norm(T1[:3, 3] - T0[:3, 3]) >= 0.05:
            break
    req = PredictContacts.Request(hand="leap_hand", object_type="rigid", num_samples=3, max_contacts=4, seed=0,
                                  object_cloud=obj.cloud, target_pose_delta=matrix_to_pose(T1 @ np.linalg.inv(T0)))
    req.header = obj.header
    height = points[:, 2] - points[:, 2].min()
    req.region_mask = (height >= 0.05).astype(np.uint8).tobytes()  # fingers and palm fit above the support
    contacts = ros.call(PredictContacts, "/predict_contacts", req, timeout=30.0)
    assert contacts.success and contacts.heatmaps, contacts.message
    surface = cKDTree(points)
    for heatmap in contacts.heatmaps:
        assert len(heatmap.contact) == len(points) and 0.0 <= min(heatmap.contact) <= max(heatmap.contact) <= 1.0
        at = np.array([[p.x, p.y, p.z] for p in heatmap.contact_points])
        assert 1 <= len(at) <= 4
        assert surface.query(at)[0].max() < 1e-4  # contacts are points of the object's cloud
        assert np.all(height[heatmap.contact_indices] >= 0.05)  # inside the region asked for

    # refine: the best proposal that the refinement realises; its fingertips on the object
    failures = []
    for proposal in contacts.heatmaps:
        req = RefineGrasp.Request(hand="leap_hand", proposal=proposal, method="wbr", seed=0, object_cloud=obj.cloud)
        req.header = obj.header
        grasp = ros.call(RefineGrasp, "/refine_grasp", req, timeout=30.0)
        if not grasp.success:
            assert code_name(grasp.error_code) == "NO_FEASIBLE_GRASP", grasp.message  # a grasp that misses is named
            failures.append(f"NO_FEASIBLE_GRASP: {grasp.message}")
            continue
        tips = np.array([[p.x, p.y, p.z] for p in grasp.fingertip_points])
        assert len(tips) == len(proposal.contact_points) and len(grasp.fingers) == len(tips)
        assert surface.query(tips)[0].max() < 0.01  # on the object's surface (1 cm: the cloud's spacing)
        assert grasp.wrench_residual <= 0.05 and grasp.max_penetration <= 1e-3
        return {"refined": True, "failures": failures}
    return {"refined": False, "failures": failures}


def test_a_kitchen_bag_replayed_through_perception_and_planning(recordings, ros, launch, tmp_path, recheck):
    graph = bring_up(ros, launch, recordings["kitchen"], tmp_path, "segmentation.detector:=ground_truth")
    response = segment_until(ros, KITCHEN_PROMPTS, len(KITCHEN_PROMPTS))
    assert graph.alive(), graph.output()[-3000:]
    objects = response.objects
    found = {o.label: o for o in objects.objects}
    assert sorted(found) == sorted(KITCHEN_PROMPTS), response.message
    assert found["microwave door"].id.startswith("microwave/") and found["fridge door"].id.startswith("fridge/")
    check_boxes(found, recordings["kitchen_truth"])

    steps = decompose(ros, "put the cup in the microwave", objects).subtasks
    assert [(s.object_label, s.object_type) for s in steps] == [("microwave door", "articulated"), ("cup", "rigid")]
    assert steps[0].part == "the handle of the microwave door" or "handle" in steps[0].region_prompt

    (lift,) = decompose(ros, "pick up the milk box", objects).subtasks
    assert lift.object_label == "milk box" and lift.object_id == found["milk box"].id
    outcome = plan_predict_refine(ros, recheck, found["milk box"], objects, lift)
    assert outcome["refined"], outcome
    assert graph.alive(), graph.output()[-3000:]


def test_a_camera_only_tabletop_bag_replayed_with_the_geometric_detector(recordings, ros, ros_env, launch, tmp_path,
                                                                          recheck):
    graph = bring_up(ros, launch, recordings["tabletop"], tmp_path)
    response = segment_until(ros, ["*"], 5)
    assert len(response.objects.objects) == 5, response.message
    mug = segment_until(ros, ["red mug"], 1).objects
    assert [o.label for o in mug.objects] == ["red mug"]
    check_boxes({"mug": mug.objects[0]}, recordings["tabletop_truth"])

    # the scene as the decomposer sees it: the mug by name, the rest as found
    (the_mug,) = mug.objects
    rest = [o for o in response.objects.objects if o.id != the_mug.id]
    assert len(rest) == 4  # the same cluster answers both prompts
    scene = ObjectCloudArray(header=response.objects.header, objects=[the_mug, *rest])
    (lift,) = decompose(ros, "pick up the mug", scene).subtasks
    assert lift.object_id == the_mug.id and lift.object_type == "rigid"
    outcome = plan_predict_refine(ros, recheck, the_mug, scene, lift)
    # the shipped network's proposals for the mug do not all refine: a refined grasp, or each proposal's failure
    # named NO_FEASIBLE_GRASP (checked in plan_predict_refine)
    assert outcome["refined"] or len(outcome["failures"]) == 3, outcome

    # a task script, run as a user runs it against this graph on their own bag
    script = subprocess.run([sys.executable, str(repo_root() / "examples" / "plan_waypoints.py"), "--object",
                             "green object"], cwd=tmp_path, env=ros_env, capture_output=True, text=True, timeout=120)
    assert script.returncode == 0, script.stdout + script.stderr
    assert script.stdout.startswith("green object: ") and " poses, " in script.stdout
    assert graph.alive(), graph.output()[-3000:]
