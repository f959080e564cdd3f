"""object_planner_node across processes: valid problems solved collision-free (re-checked independently at
2 mm / 1° against the raw clouds with the margin), every bad input of issue 5 answered with its code, the last
trajectory latched on ``~/trajectory``, and the node still serving afterwards."""

from __future__ import annotations

import time

import numpy as np
import pytest

from contact_common.errors import error_code
from contact_planner.benchmarks.scenes import make_problem

pytestmark = pytest.mark.dds

MARGIN = 0.005
SERVICE = "plan_object_trajectory"


def request_for(problem, *, object_points=None, scene_points=None, start=None, waypoints=None,
                planning_time=2.0, frame="world"):
    from geometry_msgs.msg import Point

    from contact_common.conversions import array_to_pose_array, points_to_cloud
    from contact_interfaces.srv import PlanObjectTrajectory

    req = PlanObjectTrajectory.Request()
    req.header.frame_id = frame
    req.object_cloud = points_to_cloud(problem.object_points if object_points is None else object_points, "object")
    req.obstacle_cloud = points_to_cloud(problem.scene_points if scene_points is None else scene_points, frame)
    s = problem.start if start is None else start
    req.start_pose.position.x, req.start_pose.position.y, req.start_pose.position.z = (float(v) for v in s[:3])
    o = req.start_pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in s[3:])
    wps = problem.waypoints if waypoints is None else waypoints
    msg = array_to_pose_array(np.asarray(wps).reshape(-1, 7), frame) if len(wps) else array_to_pose_array(
        np.zeros((0, 7)), frame)
    if waypoints is not None and len(wps):  # keep the caller's quaternions exactly (array_to_pose_array normalises)
        for pose, row in zip(msg.poses, np.asarray(wps).reshape(-1, 7)):
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in row[3:])
    req.waypoints = msg
    req.workspace_min = Point(x=float(problem.bounds_lo[0]), y=float(problem.bounds_lo[1]),
                              z=float(problem.bounds_lo[2]))
    req.workspace_max = Point(x=float(problem.bounds_hi[0]), y=float(problem.bounds_hi[1]),
                              z=float(problem.bounds_hi[2]))
    req.planning_time = float(planning_time)
    return req


@pytest.fixture(scope="module")
def planner_node(request):
    launch = request.getfixturevalue("launch_module")
    ros = request.getfixturevalue("ros")
    proc = launch("object_planner_node", params={"margin_m": MARGIN, "seed": 3})
    ros.wait_for_node("object_planner", timeout=60.0)
    return proc


def call(ros, req, timeout=60.0):
    from contact_interfaces.srv import PlanObjectTrajectory

    return ros.call(PlanObjectTrajectory, SERVICE, req, timeout=timeout)


def poses_of(pose_array) -> np.ndarray:
    from contact_common.conversions import pose_array_to_array

    return pose_array_to_array(pose_array)


def test_valid_problems_are_solved_collision_free(planner_node, ros, recheck):
    from nav_msgs.msg import Path

    from contact_common.qos import LATCHED

    for scene, kind, seed in (("wall", "box", 1), ("microwave", "cylinder", 2)):
        problem = make_problem(scene, kind, seed)
        res = call(ros, request_for(problem, planning_time=5.0))
        assert res.success, res.message
        assert res.error_code == 0
        poses = poses_of(res.trajectory)
        assert res.trajectory.header.frame_id == "world"
        assert len(res.time_from_start) == len(poses) and res.time_from_start[0] == 0.0
        assert np.all(np.diff(res.time_from_start) > 0)
        assert list(res.waypoint_indices) == [len(poses) - 1]
        assert list(res.waypoint_repaired) == [False]
        assert np.allclose(poses[0], problem.start, atol=1e-9)
        assert res.planning_time > 0
        assert recheck(poses, problem.object_points, problem.scene_points) >= MARGIN - 1e-6
    path = ros.subscribe(Path, "/object_planner/trajectory", LATCHED)
    try:
        latched = path.wait_for(1, timeout=15.0)[-1]
    finally:
        ros.unsubscribe(path)
    assert len(latched.poses) == len(poses)


def test_bad_inputs_are_answered_with_codes_and_the_node_keeps_serving(planner_node, ros):
    problem = make_problem("wall", "box", 4)
    goal = problem.waypoints[0]
    invalid = error_code("INVALID_INPUT")
    cases = [
        ("empty object cloud", dict(object_points=np.zeros((0, 3))), invalid),
        ("NaN object cloud", dict(object_points=np.full((64, 3), np.nan)), invalid),
        ("NaN obstacle cloud", dict(scene_points=np.full((500, 3), np.nan)), invalid),
        ("empty obstacle cloud", dict(scene_points=np.zeros((0, 3))), invalid),
        ("non-unit quaternion", dict(waypoints=np.r_[goal[:3], 0.0, 0.0, 0.3, 0.3][None]), invalid),
        ("goal outside bounds", dict(waypoints=np.r_[goal[:3] + np.array([0, 0, 2.0]), goal[3:]][None]), invalid),
        ("zero waypoints", dict(waypoints=np.zeros((0, 7))), invalid),
        ("start in collision", dict(start=np.array([0.0, 0.0, 0.2, 0, 0, 0, 1.0])),
         error_code("START_IN_COLLISION")),
    ]
    for name, kw, code in cases:
        t0 = time.monotonic()
        res = call(ros, request_for(problem, planning_time=2.0, **kw))
        assert not res.success, name
        assert res.error_code == code, f"{name}: {res.error_code} {res.message}"
        assert res.message, name
        assert time.monotonic() - t0 < 2.0 + 10.0, name  # answered, not hung (transport included)
    assert planner_node.alive()
    res = call(ros, request_for(problem))
    assert res.success, res.message


def test_two_million_point_scene_is_answered_within_the_budget(planner_node, ros, recheck):
    problem = make_problem("wall", "box", 5)
    rng = np.random.default_rng(0)
    # A dense floor slab under the whole workspace: inside the region the object can reach, so none of it may be
    # cropped away and the planner has to downsample it. The budget is generous (a slow, shared machine must not
    # turn this into a TIMEOUT): what is asserted is the outcome — solved on the downsampled scene, within the
    # budget it was given, collision-free against the raw cloud.
    big = np.vstack([problem.scene_points, rng.uniform([-0.5, -0.5, -0.03], [0.5, 0.5, -0.005], (2_000_000, 3))])
    big = big.astype(np.float32)
    budget = 20.0
    res = call(ros, request_for(problem, scene_points=big, planning_time=budget), timeout=180.0)
    assert res.success, f"{res.error_code}: {res.message}"
    assert res.error_code == 0
    assert "downsampled" in res.message
    assert 0.0 < res.planning_time <= budget + 1.0
    poses = poses_of(res.trajectory)
    assert np.allclose(poses[0], problem.start, atol=1e-6)
    assert list(res.waypoint_indices) == [len(poses) - 1]
    # The slab is 5 mm below the table top; the object never goes under it, so re-checking against the slab's top
    # layer and the wall is re-checking against every point the object can come near.
    near = big[big[:, 2] > -0.01].astype(np.float64)
    assert recheck(poses, problem.object_points, near) >= MARGIN - 1e-6
    assert planner_node.alive()
