"""The ROS-free object planner, part by part (no DDS): geometry, representations and clearance, motion
validation, repair, time parameterisation, input validation, and the assembled pipeline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from contact_common.errors import ContactError, error_code
from contact_geometry.rotations import axis_angle_to_quaternion, random_quaternions, rotation_angle
from contact_planner.benchmarks.rrt_connect import PythonRRTConnect
from contact_planner.benchmarks.scenes import make_problem, object_cloud
from contact_planner.core.collision import (
    FclCollisionChecker,
    ObjectModel,
    voxel_downsample,
)
from contact_planner.core.geometry import densify, displacement_bound, interpolate, transform_points
from contact_planner.core.motion import SampledMotionValidator
from contact_planner.core.pipeline import ObjectTrajectoryPlanner, PlannerConfig
from contact_planner.core.repair import repair_waypoint
from contact_planner.core.timing import MotionLimits, limit_ratios, time_parameterize
from contact_planner.core.validation import PlanningProblem, validate

MARGIN = 0.005


def raw_clearance(pose, obj_points, tree) -> float:
    """True point clearance minus the margin, straight from the raw clouds."""
    d, _ = tree.query(transform_points(pose, obj_points), k=1)
    return float(d.min()) - MARGIN


@pytest.fixture(scope="module")
def wall():
    return make_problem("wall", "box", seed=3, n_scene_points=12_000)


@pytest.fixture(scope="module")
def wall_parts(wall):
    planner = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN))
    problem, _ = validate(as_problem(wall), max_repair_translation_m=0.1)
    obj, scene, checker, validator = planner.build(problem)
    return obj, scene, checker, validator, cKDTree(wall.scene_points)


def as_problem(p, **kw) -> PlanningProblem:
    fields = dict(object_points=p.object_points, start=p.start, waypoints=p.waypoints, scene_points=p.scene_points,
                  bounds_lo=p.bounds_lo, bounds_hi=p.bounds_hi, planning_time_s=2.0)
    fields.update(kw)
    return PlanningProblem(**fields)


def random_poses(rng, lo, hi, n) -> np.ndarray:
    return np.c_[rng.uniform(lo, hi, (n, 3)), random_quaternions(rng, n)]


# ----------------------------------------------------------------------------------------------- geometry


def test_interpolation_is_ompl_se3_interpolation():
    import ompl.base as ob

    from contact_planner.core.ompl_planner import pose_to_state, state_to_pose

    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    bounds.setLow(-2)
    bounds.setHigh(2)
    space.setBounds(bounds)
    rng = np.random.default_rng(0)
    out = space.allocState()
    for a, b in zip(random_poses(rng, -1, 1, 20), random_poses(rng, -1, 1, 20)):
        for u in (0.0, 0.3, 0.77, 1.0):
            space.interpolate(pose_to_state(space, a), pose_to_state(space, b), u, out)
            ours = interpolate(a, b, np.array([u]))[0]
            theirs = state_to_pose(out)
            assert np.allclose(ours[:3], theirs[:3], atol=1e-12)
            assert rotation_angle(ours[3:], theirs[3:]) < 1e-6


def test_rotation_angle_and_displacement_bound():
    rng = np.random.default_rng(1)
    assert rotation_angle(np.array([0, 0, 0, 1.0]), axis_angle_to_quaternion(np.array([0, 0, 0.3]))) == \
        pytest.approx(0.3)
    q = random_quaternions(rng, 1)[0]
    assert rotation_angle(q, -q) == pytest.approx(0.0, abs=1e-12)  # q and −q are one rotation
    points = object_cloud("mug")
    radius = float(np.linalg.norm(points, axis=1).max())
    for a, b in zip(random_poses(rng, -0.5, 0.5, 10), random_poses(rng, -0.5, 0.5, 10)):
        bound = float(displacement_bound(a, b, radius)[0])
        path = interpolate(a, b, np.linspace(0, 1, 200))
        start = transform_points(a, points)
        moved = max(np.linalg.norm(transform_points(p, points) - start, axis=1).max() for p in path)
        assert moved <= bound + 1e-9


def test_densify_respects_steps_and_keeps_the_input_poses():
    rng = np.random.default_rng(2)
    poses = random_poses(rng, -0.5, 0.5, 4)
    dense, index = densify(poses, 0.01, 0.05)
    assert np.array_equal(dense[index], poses)
    assert np.linalg.norm(np.diff(dense[:, :3], axis=0), axis=1).max() <= 0.01 + 1e-12
    assert rotation_angle(dense[:-1, 3:], dense[1:, 3:]).max() <= 0.05 + 1e-9


# ----------------------------------------------------------------------------------------------- representations


def test_sphere_set_covers_every_object_point():
    for kind in ("box", "cylinder", "mug"):
        model = ObjectModel.from_points(object_cloud(kind), n_spheres=64)
        assert 32 <= model.n_spheres <= 64
        for k in range(model.n_spheres):
            members = model.points[model.order[model.offsets[k]:model.offsets[k + 1]]]
            assert np.linalg.norm(members - model.centers[k], axis=1).max() <= model.radii[k] + 1e-12


def test_fine_spheres_nest_in_their_sphere_and_cover_their_points():
    model = ObjectModel.from_points(object_cloud("mug"), n_spheres=64)
    assert model.children[0] == 0 and model.children[-1] == len(model.fine_radii)
    assert len(model.fine_radii) > model.n_spheres
    for k in range(model.n_spheres):
        for f in range(model.children[k], model.children[k + 1]):
            lo, hi = model.fine_offsets[f], model.fine_offsets[f + 1]
            assert model.offsets[k] <= lo < hi <= model.offsets[k + 1]  # a fine sphere's points are its sphere's
            members = model.points[model.order[lo:hi]]
            assert np.linalg.norm(members - model.fine_centers[f], axis=1).max() <= model.fine_radii[f] + 1e-12


def test_voxel_downsample_keeps_every_point_within_the_inflation():
    pts = np.random.default_rng(3).uniform(-1, 1, (20_000, 3))
    centres, inflation = voxel_downsample(pts, 0.1)
    assert len(centres) < len(pts)
    d, _ = cKDTree(centres).query(pts)
    assert d.max() <= inflation + 1e-12


def test_cell_grid_nearest_is_exact_within_the_bound(wall, wall_parts):
    _, scene, _, _, tree = wall_parts
    rng = np.random.default_rng(4)
    # Queries spread over the workspace, plus some right next to scene points (where the scan does the work);
    # all in the workspace: scene points beyond the crop around it are unknown to the grid, by design.
    inside = np.all((wall.scene_points >= wall.bounds_lo) & (wall.scene_points <= wall.bounds_hi), axis=1)
    near_scene = wall.scene_points[inside][rng.choice(int(inside.sum()), 1000)] + rng.normal(0, 0.01, (1000, 3))
    q = np.r_[rng.uniform(wall.bounds_lo, wall.bounds_hi, (4000, 3)), near_scene]
    for ub in (0.004, 0.03, 0.08):
        d, _ = tree.query(q)
        ours = scene.nearest(q, ub)
        near = d < ub
        assert near.any() and (~near).any()
        assert np.allclose(ours[near], d[near], atol=1e-12)
        assert np.all(ours[~near] == ub)


def test_clearance_is_a_lower_bound_and_exact_near_obstacles(wall, wall_parts):
    _obj, _, checker, _, tree = wall_parts
    rng = np.random.default_rng(5)
    poses = random_poses(rng, wall.bounds_lo, wall.bounds_hi, 300)
    need = 0.003
    ours = checker.clearance(poses, need)
    true = np.array([raw_clearance(p, wall.object_points, tree) for p in poses])
    assert np.all(ours <= true + 1e-9)
    near = ours < need
    assert near.sum() > 20  # the sample does reach the obstacles
    assert np.allclose(ours[near], true[near], atol=1e-9)


def test_stopping_early_decides_validity_like_the_full_clearance(wall, wall_parts):
    _obj, _, checker, _, _tree = wall_parts
    poses = random_poses(np.random.default_rng(8), wall.bounds_lo, wall.bounds_hi, 400)
    for threshold in (0.0005, 0.002):
        full = checker.clearance(poses, 0.01)
        early = checker.clearance(poses, 0.01, stop_below=threshold)
        assert np.array_equal(full < threshold, early < threshold)
        assert (full < threshold).any() and (full >= threshold).any()
        valid = full >= threshold
        assert np.array_equal(early[valid], full[valid])  # nothing stopped early: the same value


def test_a_non_finite_pose_is_never_valid(wall, wall_parts):
    _obj, _, checker, validator, _tree = wall_parts
    good = np.r_[wall.start]
    for bad_value in (np.nan, np.inf):
        bad = good.copy()
        bad[1] = bad_value
        assert checker.clearance(np.stack([good, bad]), 0.01)[1] == -np.inf
        assert not validator.state_valid(bad) and not validator.check(good, bad)


def test_coarse_clearance_is_a_lower_bound_within_a_fine_sphere_of_exact(wall, wall_parts):
    obj, _, checker, _, _tree = wall_parts
    poses = random_poses(np.random.default_rng(7), wall.bounds_lo, wall.bounds_hi, 300)
    need = 0.003
    exact = checker.clearance(poses, need)
    coarse = checker.coarse().clearance(poses, need)
    assert np.all(coarse <= exact + 1e-12)
    near = exact < need
    assert near.any() and np.any(coarse[near] < exact[near])  # the points level does refine
    assert np.all(exact[near] - coarse[near] <= 2 * obj.fine_radii.max() + 1e-9)


def test_fcl_checker_is_conservative(wall, wall_parts):
    obj, scene, _checker, _, tree = wall_parts
    fcl_checker = FclCollisionChecker(obj, scene, MARGIN, extra_m=0.001)
    poses = random_poses(np.random.default_rng(6), wall.bounds_lo, wall.bounds_hi, 150)
    valid = fcl_checker.is_valid(poses, 0.001)
    true = np.array([raw_clearance(p, wall.object_points, tree) for p in poses])
    assert valid.any() and not valid.all()
    assert np.all(true[valid] >= 0.001 - 1e-9)


# ----------------------------------------------------------------------------------------------- motion validation


@pytest.mark.parametrize("kind", ["clearance", "sampled"])
def test_motion_validator_accepts_only_collision_free_motions(wall, wall_parts, kind, recheck):
    obj, scene, _checker, validator, _tree = wall_parts
    if kind == "sampled":
        validator = SampledMotionValidator(FclCollisionChecker(obj, scene, MARGIN, extra_m=validator.threshold),
                                           obj.radius_m, validator.resolution_m)
    rng = np.random.default_rng(7)
    accepted = rejected = 0
    for _ in range(40):
        a = random_poses(rng, wall.bounds_lo, wall.bounds_hi, 1)[0]
        if not validator.state_valid(a):
            continue
        b = a.copy()
        b[:3] += rng.normal(0, 0.08, 3)
        b[:3] = np.clip(b[:3], wall.bounds_lo, wall.bounds_hi)
        b[3:] = random_quaternions(rng, 1)[0] if rng.random() < 0.3 else b[3:]
        if validator.check(a, b):
            accepted += 1
            assert recheck(np.array([a, b]), wall.object_points, wall.scene_points) >= MARGIN - 1e-9
        else:
            rejected += 1
    assert accepted >= 5 and rejected >= 1
    through = np.array([[-0.2, 0.0, 0.2, 0, 0, 0, 1.0], [0.2, 0.0, 0.2, 0, 0, 0, 1.0]])  # through the wall
    assert not validator.check(*through)


def test_clearance_validator_check_path_finds_the_bad_motion(wall_parts):
    validator = wall_parts[3]
    good = np.array([[-0.3, 0.0, 0.2, 0, 0, 0, 1.0], [-0.2, 0.1, 0.25, 0, 0, 0, 1.0]])
    assert validator.check_path(good) == -1
    bad = np.vstack([good, [[0.2, 0.1, 0.25, 0, 0, 0, 1.0]]])
    assert validator.check_path(bad) == 2


# ----------------------------------------------------------------------------------------------- repair


def test_repair_moves_a_waypoint_out_of_collision_and_reports_how_far(wall, wall_parts, recheck):
    obj, _, _, validator, _ = wall_parts
    inside_wall = np.array([0.0, 0.0, 0.2, 0, 0, 0, 1.0])
    result = repair_waypoint(inside_wall, wall.bounds_lo, wall.bounds_hi, validator.states_valid, obj.radius_m,
                             np.random.default_rng(0), max_translation_m=0.15)
    assert result.repaired
    assert result.translation_m == pytest.approx(np.linalg.norm(result.pose[:3] - inside_wall[:3]))
    assert result.rotation_rad == pytest.approx(float(rotation_angle(result.pose[3:], inside_wall[3:])))
    assert recheck(result.pose[None], wall.object_points, wall.scene_points) >= MARGIN
    free = np.array([-0.3, 0.0, 0.2, 0, 0, 0, 1.0])
    same = repair_waypoint(free, wall.bounds_lo, wall.bounds_hi, validator.states_valid, obj.radius_m,
                           np.random.default_rng(0))
    assert not same.repaired and np.array_equal(same.pose, free)
    outside = free.copy()
    outside[2] = wall.bounds_hi[2] + 0.03
    clamped = repair_waypoint(outside, wall.bounds_lo, wall.bounds_hi, validator.states_valid, obj.radius_m,
                              np.random.default_rng(0))
    assert clamped.repaired and clamped.pose[2] == pytest.approx(wall.bounds_hi[2])
    assert clamped.translation_m == pytest.approx(0.03)
    with pytest.raises(ContactError) as err:
        repair_waypoint(inside_wall, wall.bounds_lo, wall.bounds_hi, validator.states_valid, obj.radius_m,
                        np.random.default_rng(0), max_translation_m=0.01, max_rotation_rad=0.01, rings=2)
    assert err.value.code == error_code("WAYPOINT_UNREACHABLE")


# ----------------------------------------------------------------------------------------------- timing


def test_time_parameterisation_respects_every_limit():
    rng = np.random.default_rng(8)
    limits = MotionLimits(0.3, 1.2, 0.6, 2.5)
    for _ in range(5):
        sparse = np.c_[rng.uniform(-0.5, 0.5, (5, 3)), axis_angle_to_quaternion(rng.uniform(-1, 1, (5, 3)))]
        dense, _ = densify(sparse, 0.01, 0.087)
        times = time_parameterize(dense, limits)
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
        assert max(limit_ratios(dense, times, limits).values()) <= 1.0 + 1e-9


def test_straight_line_gets_a_near_trapezoidal_profile():
    line = np.c_[np.linspace(0, 1, 101)[:, None] * [1.0, 0, 0], np.tile([0, 0, 0, 1.0], (101, 1))]
    limits = MotionLimits(0.25, 1.0, 0.5, 2.0)
    duration = time_parameterize(line, limits)[-1]
    ideal = 1.0 / 0.25 + 0.25 / 0.5  # cruise + the time lost accelerating and braking
    assert ideal <= duration <= 1.02 * ideal


def test_time_parameterisation_refuses_repeated_poses():
    with pytest.raises(ValueError):
        time_parameterize(np.array([[0, 0, 0, 0, 0, 0, 1.0]] * 2), MotionLimits())


# ----------------------------------------------------------------------------------------------- validation


def bad(problem, **kw) -> ContactError:
    with pytest.raises(ContactError) as err:
        ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN)).plan(as_problem(problem, **kw))
    return err.value


def test_bad_inputs_are_refused_with_invalid_input(wall):
    invalid = error_code("INVALID_INPUT")
    cases = {
        "empty object": dict(object_points=np.zeros((0, 3))),
        "NaN object": dict(object_points=np.full((10, 3), np.nan)),
        "empty scene": dict(scene_points=np.zeros((0, 3))),
        "NaN scene": dict(scene_points=np.full((100, 3), np.nan)),
        "non-unit start quaternion": dict(start=np.r_[wall.start[:3], 0, 0, 0, 0.5]),
        "non-unit waypoint quaternion": dict(waypoints=np.r_[wall.waypoints[0, :3], 0.1, 0, 0, 2.0][None]),
        "zero waypoints": dict(waypoints=np.zeros((0, 7))),
        "goal outside the bounds": dict(waypoints=np.r_[wall.waypoints[0, :3] + [0, 0, 1.0], 0, 0, 0, 1][None]),
        "start outside the bounds": dict(start=np.r_[wall.start[:3] - [0, 0, 1.0], 0, 0, 0, 1]),
        "inverted bounds": dict(bounds_lo=wall.bounds_hi, bounds_hi=wall.bounds_lo),
        "negative budget": dict(planning_time_s=-1.0),
        "a sub-0.1 mm output step (found by fuzzing: ~5e8 poses, out of memory)": dict(max_translation_step_m=1e-6),
        "a sub-1e-4 rad output step": dict(max_rotation_step_rad=1e-9),
        "a budget over 60 s (found by fuzzing: 1e300 s held the node for good)": dict(planning_time_s=1e300),
        "an object point 3e38 m away (found by fuzzing: the motion check never ended)": dict(
            object_points=np.vstack([wall.object_points, [[3e38, 0.0, 0.0]]])),
    }
    for name, kw in cases.items():
        err = bad(wall, **kw)
        assert err.code == invalid, name
        assert err.message, name


def test_a_dense_trajectory_beyond_the_pose_cap_is_refused(wall, monkeypatch):
    import contact_planner.core.pipeline as pipeline

    monkeypatch.setattr(pipeline, "MAX_DENSE_POSES", 10)
    err = bad(wall, max_translation_step_m=1e-3, planning_time_s=5.0)
    assert err.code == error_code("INVALID_INPUT") and "dense trajectory would have" in err.message


def test_nan_scene_points_are_dropped_not_refused(wall):
    scene = np.vstack([wall.scene_points, np.full((50, 3), np.nan)])
    problem, dropped = validate(as_problem(wall, scene_points=scene), max_repair_translation_m=0.1)
    assert dropped == 50 and np.isfinite(problem.scene_points).all()


def test_start_in_collision_is_an_error_not_a_repair(wall):
    err = bad(wall, start=np.array([0.0, 0.0, 0.2, 0, 0, 0, 1.0]))
    assert err.code == error_code("START_IN_COLLISION")


# ----------------------------------------------------------------------------------------------- pipeline


def test_wall_problem_is_solved_collision_free_and_deterministic(wall, recheck):
    planner = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN, seed=7))
    result = planner.plan(as_problem(wall))
    assert np.array_equal(result.poses[0], wall.start)
    assert np.allclose(result.poses[result.waypoint_indices[-1]], result.reached[-1])
    assert result.waypoint_indices[-1] == len(result.poses) - 1
    assert len(result.times) == len(result.poses) and result.times[0] == 0.0
    assert recheck(result.poses, wall.object_points, wall.scene_points) >= MARGIN - 1e-9
    steps = np.linalg.norm(np.diff(result.poses[:, :3], axis=0), axis=1)
    assert steps.max() <= 0.01 + 1e-9 and rotation_angle(result.poses[:-1, 3:], result.poses[1:, 3:]).max() <= 0.087
    again = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN, seed=7)).plan(as_problem(wall))
    assert np.array_equal(again.poses, result.poses)


def test_several_waypoints_with_one_repaired(wall, recheck):
    via = np.array([0.0, 0.2, 0.42, 0, 0, 0, 1.0])  # just above the wall's top edge: in collision
    waypoints = np.vstack([via, wall.waypoints])
    result = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN)).plan(as_problem(wall, waypoints=waypoints))
    assert result.repaired.tolist() == [True, False]
    assert result.repair_translation_m[0] > 0
    assert np.allclose(result.poses[result.waypoint_indices], result.reached)
    assert np.all(np.diff(result.waypoint_indices) > 0)
    assert recheck(result.poses, wall.object_points, wall.scene_points) >= MARGIN - 1e-9
    assert "repaired" in result.message


def test_output_resolution_is_the_requested_one(wall):
    result = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN)).plan(
        as_problem(wall, max_translation_step_m=0.004, max_rotation_step_rad=0.02))
    assert np.linalg.norm(np.diff(result.poses[:, :3], axis=0), axis=1).max() <= 0.004 + 1e-9
    assert rotation_angle(result.poses[:-1, 3:], result.poses[1:, 3:]).max() <= 0.02 + 1e-9


def test_fcl_backend_plans_too(wall, recheck):
    # FCL's checks are several times slower than the compiled ones: a budget that a loaded 2-core machine does not
    # exhaust (the planner returns as soon as it has a path).
    result = ObjectTrajectoryPlanner(PlannerConfig(margin_m=MARGIN, collision_backend="fcl")).plan(
        as_problem(wall, planning_time_s=40.0))
    assert recheck(result.poses, wall.object_points, wall.scene_points) >= MARGIN - 1e-9


def test_two_million_point_scene_is_downsampled_within_the_budget(wall, recheck):
    rng = np.random.default_rng(9)
    big = np.vstack([wall.scene_points, rng.uniform([-1, -1, -0.2], [1, 1, 0.0], (2_000_000, 3))])
    config = PlannerConfig(margin_m=MARGIN, max_scene_points=100_000)
    # A generous budget, so that a slow, shared machine cannot turn the outcome into a TIMEOUT.
    result = ObjectTrajectoryPlanner(config).plan(as_problem(wall, scene_points=big, planning_time_s=20.0))
    assert result.planning_time_s <= 20.0 + 1.0
    assert result.stats["scene_points_in"] == len(big)
    assert result.stats["scene_points_used"] <= 100_000
    assert "downsampled" in result.message
    assert recheck(result.poses, wall.object_points, big[big[:, 2] > -0.05]) >= MARGIN - 1e-9


def test_unreachable_goal_is_reported(wall):
    boxed = np.vstack([wall.scene_points, make_cage(wall.waypoints[0, :3])])
    err = bad(wall, scene_points=boxed, planning_time_s=0.5)
    assert err.code in (error_code("WAYPOINT_UNREACHABLE"), error_code("TIMEOUT"))


def make_cage(centre: np.ndarray, half: float = 0.13, n: int = 30_000) -> np.ndarray:
    """Points on the faces of a closed cube around ``centre``, far enough for the object to fit inside."""
    rng = np.random.default_rng(10)
    p = rng.uniform(-half, half, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.where(rng.random(n) < 0.5, -half, half)
    return p + centre


def test_python_rrt_connect_solves_the_wall(wall, wall_parts, recheck):
    validator = wall_parts[3]
    path = PythonRRTConnect(validator, wall.bounds_lo, wall.bounds_hi, seed=3).solve(wall.start, wall.waypoints[0],
                                                                                      20.0)
    assert path is not None
    assert np.array_equal(path[0], wall.start) and np.array_equal(path[-1], wall.waypoints[0])
    assert recheck(path, wall.object_points, wall.scene_points) >= MARGIN - 1e-9
    assert math.isfinite(float(path.sum()))


def test_planning_leaves_no_ompl_objects_behind_at_exit():
    # A callback or Python MotionValidator that refers back to its SpaceInformation makes a cycle through
    # C++ that Python's collector cannot free; nanobind then lists every object of it as leaked at exit.
    import subprocess
    import sys

    code = (
        "from contact_planner.core.pipeline import ObjectTrajectoryPlanner, PlannerConfig\n"
        "from contact_planner.benchmarks.scenes import make_problem\n"
        "from contact_planner.core.validation import PlanningProblem\n"
        "for scene in ('wall', 'passage'):\n"
        "    p = make_problem(scene, 'box', seed=3)\n"
        "    r = ObjectTrajectoryPlanner(PlannerConfig()).plan(PlanningProblem(object_points=p.object_points,\n"
        "        start=p.start, waypoints=p.waypoints, scene_points=p.scene_points, bounds_lo=p.bounds_lo,\n"
        "        bounds_hi=p.bounds_hi))\n"
        "    print(scene, r.stats)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "nanobind: leaked" not in done.stderr, done.stderr[-3000:]
