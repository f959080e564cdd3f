"""The object planner assembled from its parts (the seed's Algorithm 1 with ``OPT(τ_i)``): sparse waypoints of
the manipulated object → a dense, collision-free, smoothed, time-parameterised object trajectory.

Order of work for one request (all under one time budget):

1. :func:`~.validation.validate` — malformed input → ``INVALID_INPUT``;
2. representations — :class:`~.collision.ObjectModel` (sphere set) and :class:`~.collision.SceneModel` (cell grid
   with a summed-area table), the checker and the motion validator at a resolution tied to the object's size;
3. the start must be valid (``START_IN_COLLISION`` otherwise); each waypoint is repaired when infeasible
   (:func:`~.repair.repair_waypoint`; ``WAYPOINT_UNREACHABLE`` when nothing valid is near);
4. one problem per consecutive pair: the straight motion when it is valid, else OMPL RRT-Connect — first with
   the orientation on the start → goal geodesic (a 4-D search), then in full SE(3), both on the sphere tree's
   conservative clearance, then in SE(3) on the exact point clearance (``WAYPOINT_UNREACHABLE`` when nothing is
   found in the time left) — then OMPL's simplifier;
5. interpolation to the output resolution, every pose and motion re-checked, time parameterisation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from contact_common.errors import ContactError
from contact_planner.core.collision import CollisionChecker, FclCollisionChecker, ObjectModel, SceneModel
from contact_planner.core.geometry import densify, rotation_angle
from contact_planner.core.motion import ClearanceMotionValidator, SampledMotionValidator
from contact_planner.core.ompl_planner import GeodesicSetup, OmplSetup, seed_ompl
from contact_planner.core.repair import repair_waypoint
from contact_planner.core.timing import MotionLimits, time_parameterize
from contact_planner.core.validation import PlanningProblem, validate

BACKENDS = ("grid", "fcl")


@dataclass
class PlannerConfig:
    """Every setting of the planner (the node's parameters map onto these one to one)."""

    margin_m: float = 0.005  # every object point stays at least this far from every scene point
    n_spheres: int = 64  # size of the sphere set fitted to the object cloud
    motion_resolution_fraction: float = 0.01  # validator resolution = this × the object's bounding diagonal…
    min_motion_resolution_m: float = 0.0005  # …clamped to [min, max]
    max_motion_resolution_m: float = 0.004
    clearance_cap_m: float = 0.03  # scene points farther than this beyond the reachable region are dropped (the
    #                                checker never looks farther than 2 cm beyond a sphere)
    max_object_points: int = 4096  # larger object clouds are voxel-downsampled (conservatively)
    max_scene_points: int = 300_000  # larger scenes (after cropping) are voxel-downsampled (conservatively)
    max_scene_cells: int = 65_536  # size of the scene's cell grid (rebuilt per request)
    collision_backend: str = "grid"  # "grid" (sphere tree vs cell grid, compiled) or "fcl" (python-fcl spheres vs BVH)
    seed: int = 1
    default_planning_time_s: float = 2.0
    default_translation_step_m: float = 0.01
    default_rotation_step_rad: float = 0.087
    try_direct_motion: bool = True  # use the straight motion between waypoints when it is valid
    simplify: bool = True
    smooth_steps: int = 0  # OMPL smoothBSpline steps (0: none; each step roughly doubles simplification time)
    rrt_range_m: float = 0.1  # RRT-Connect's extension range (0: OMPL's default, 0.2 × the space's extent; the
    #                           suite's narrow passage needs ~0.1 m: 0/9 solved in 1 s at 0.15 m, 9/9 at 0.1 m)
    rotation_weight: float = 0.0  # weight of OMPL's SO(3) distance (θ/2) in SE(3); 0: 2 × object radius, so the
    #                               metric is the displacement of the object's farthest point (OMPL's own is 1)
    geodesic_first: bool = True  # search first with the orientation on the start → goal geodesic (x, y, z, σ)
    geodesic_time_fraction: float = 0.5  # share of the time left that the geodesic search may use
    search_checker: str = "spheres"  # "spheres": search on the sphere tree's conservative clearance, then on the
    #                                  exact point clearance if that fails; "exact": exact throughout
    coarse_time_fraction: float = 0.6  # share of the time left for the SE(3) search on the sphere tree
    repair_max_translation_m: float = 0.1
    repair_max_rotation_rad: float = 0.5
    repair_rings: int = 8
    repair_samples_per_ring: int = 128
    allow_empty_scene: bool = False
    postprocess_reserve_s: float = 0.05  # budget kept back from the search for post-processing
    limits: MotionLimits = field(default_factory=MotionLimits)

    def __post_init__(self) -> None:
        if self.search_checker not in ("spheres", "exact"):
            raise ValueError(f"search_checker must be 'spheres' or 'exact', got {self.search_checker!r}")
        for name in ("geodesic_time_fraction", "coarse_time_fraction"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in (0, 1]")
        if self.collision_backend not in BACKENDS:
            raise ValueError(f"collision_backend must be one of {BACKENDS}, got {self.collision_backend!r}")
        for name in ("margin_m", "clearance_cap_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be ≥ 0")
        if not 0 < self.min_motion_resolution_m <= self.max_motion_resolution_m:
            raise ValueError("need 0 < min_motion_resolution_m <= max_motion_resolution_m")
        if self.default_planning_time_s <= 0:
            raise ValueError("default_planning_time_s must be > 0")


@dataclass
class PlanResult:
    poses: np.ndarray  # (N, 7) dense trajectory, start first
    times: np.ndarray  # (N,) time_from_start [s]
    waypoint_indices: np.ndarray  # (W,) index in poses where each waypoint is reached
    reached: np.ndarray  # (W, 7) the poses used for the waypoints
    repaired: np.ndarray  # (W,) bool
    repair_translation_m: np.ndarray  # (W,)
    repair_rotation_rad: np.ndarray  # (W,)
    planning_time_s: float
    message: str
    stats: dict


class ObjectTrajectoryPlanner:
    """``plan(problem) -> PlanResult``; raises :class:`ContactError` with the response's code on failure."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        from contact_planner.core.kernels import warm_up

        self.config = config or PlannerConfig()
        warm_up()  # compiled checker: compile or load now, not inside the first request's budget

    # ------------------------------------------------------------------ parts, reusable by benches and tests

    def resolution_for(self, obj: ObjectModel) -> float:
        c = self.config
        return float(np.clip(c.motion_resolution_fraction * obj.size_m, c.min_motion_resolution_m,
                             c.max_motion_resolution_m))

    def build(self, problem: PlanningProblem):
        """(object model, scene model, checker, validator) for a validated problem."""
        c = self.config
        obj = ObjectModel.from_points(problem.object_points, c.n_spheres, c.max_object_points)
        resolution = self.resolution_for(obj)
        reach = obj.radius_m + c.margin_m + resolution
        scene = SceneModel.from_points(
            problem.scene_points, problem.bounds_lo, problem.bounds_hi, reach, c.clearance_cap_m,
            max_points=c.max_scene_points, max_cells=c.max_scene_cells,
        )
        if c.collision_backend == "fcl":
            checker = FclCollisionChecker(obj, scene, c.margin_m, extra_m=0.5 * resolution)
            validator = SampledMotionValidator(checker, obj.radius_m, resolution)
        else:
            checker = CollisionChecker(obj, scene, c.margin_m)
            validator = ClearanceMotionValidator(checker, obj.radius_m, resolution)
        return obj, scene, checker, validator

    # ------------------------------------------------------------------ the request

    def plan(self, problem: PlanningProblem) -> PlanResult:
        c = self.config
        t0 = time.perf_counter()
        budget = problem.planning_time_s or c.default_planning_time_s
        deadline = t0 + budget
        stats: dict = {}

        def out_of_time(stage: str) -> None:
            if time.perf_counter() > deadline:
                raise ContactError("TIMEOUT", f"the {budget:g} s budget ran out while {stage}")

        problem, dropped = validate(problem, max_repair_translation_m=c.repair_max_translation_m,
                                    allow_empty_scene=c.allow_empty_scene)
        step_t = problem.max_translation_step_m or c.default_translation_step_m
        step_r = problem.max_rotation_step_rad or c.default_rotation_step_rad
        out_of_time("validating the request")

        tb = time.perf_counter()
        obj, scene, checker, validator = self.build(problem)
        stats.update(
            build_s=time.perf_counter() - tb, object_points=len(obj.points), spheres=obj.n_spheres,
            scene_points_in=len(problem.scene_points) + dropped, scene_points_used=len(scene.points),
            scene_nonfinite_dropped=dropped, scene_downsample_voxel_m=scene.downsample_voxel_m,
            motion_resolution_m=validator.resolution_m, backend=c.collision_backend,
        )
        out_of_time("building the collision representations")

        start = problem.start
        if not validator.state_valid(start):
            clearance = float(checker.clearance(start[None], validator.threshold)[0]) if checker.provides_clearance \
                else float("nan")
            detail = f" (closest object point {clearance + c.margin_m:.4g} m from the scene)" \
                if math.isfinite(clearance) else ""
            raise ContactError("START_IN_COLLISION", f"the start pose is closer than margin {c.margin_m:g} m + "
                               f"{validator.threshold:.3g} m to the obstacle cloud{detail}")

        rng = np.random.default_rng(c.seed)
        reached, repaired, moved_t, moved_r = [], [], [], []
        n_wp = len(problem.waypoints)
        for i, wp in enumerate(problem.waypoints):
            name = "the goal (last waypoint)" if i == n_wp - 1 else f"waypoint {i}"
            fix = repair_waypoint(
                wp, problem.bounds_lo, problem.bounds_hi, validator.states_valid, obj.radius_m, rng,
                max_translation_m=c.repair_max_translation_m, max_rotation_rad=c.repair_max_rotation_rad,
                rings=c.repair_rings, samples_per_ring=c.repair_samples_per_ring, name=name,
            )
            reached.append(fix.pose)
            repaired.append(fix.repaired)
            moved_t.append(fix.translation_m)
            moved_r.append(fix.rotation_rad)
            out_of_time(f"repairing {name}")

        seed_ompl(c.seed)
        # The search runs on the sphere tree alone (a conservative clearance: what it accepts is valid), and only
        # when that finds nothing on the exact point clearance, which can use the last few millimetres.
        search = validator
        if c.search_checker == "spheres" and isinstance(checker, CollisionChecker):
            search = ClearanceMotionValidator(checker.coarse(), obj.radius_m, validator.resolution_m)
        setups: dict[int, OmplSetup] = {}

        def setup_for(v) -> OmplSetup:
            if id(v) not in setups:
                setups[id(v)] = OmplSetup(problem.bounds_lo, problem.bounds_hi, v, c.rrt_range_m,
                                          c.rotation_weight or 2.0 * obj.radius_m)
            return setups[id(v)]

        attempts = []  # (space, validator, share of the time left)
        if c.geodesic_first:
            attempts.append(("geodesic", search, c.geodesic_time_fraction))
        attempts.append(("se3", search, 1.0 if search is validator else c.coarse_time_fraction))
        if search is not validator:
            attempts.append(("se3", validator, 1.0))
        vertices = [start]
        wp_vertex = []
        direct = searched = geodesic = exact_searches = 0
        planner_s = simplify_s = 0.0
        prev = start
        for i, goal in enumerate(reached):
            name = "the goal (last waypoint)" if i == n_wp - 1 else f"waypoint {i}"
            if _same_pose(prev, goal):
                wp_vertex.append(len(vertices) - 1)
                continue
            if c.try_direct_motion and (search.check(prev, goal) or (search is not validator
                                                                     and validator.check(prev, goal))):
                segment = np.array([prev, goal])
                direct += 1
            else:
                if deadline - time.perf_counter() - c.postprocess_reserve_s <= 0:
                    raise ContactError("TIMEOUT", f"the {budget:g} s budget ran out before planning to {name}")
                segment, took, used = None, 0.0, validator
                for space, v, share in attempts:
                    left = deadline - time.perf_counter() - c.postprocess_reserve_s
                    if left <= 0:
                        break
                    if space == "geodesic":
                        geo = GeodesicSetup(problem.bounds_lo, problem.bounds_hi, v, prev, goal, obj.radius_m,
                                            c.rrt_range_m)
                        segment, spent = geo.solve(share * left)
                    else:
                        segment, spent = setup_for(v).solve(prev, goal, share * left)
                    took += spent
                    if segment is not None:
                        used = v
                        geodesic += space == "geodesic"
                        exact_searches += v is validator and search is not validator
                        break
                planner_s += took
                searched += 1
                if segment is None:
                    raise ContactError("WAYPOINT_UNREACHABLE",
                                       f"RRT-Connect found no collision-free path to {name} within {took:.3g} s")
                if c.simplify:
                    ts = time.perf_counter()
                    simpler = setup_for(used).simplify(segment, smooth_steps=c.smooth_steps)
                    if used.check_path(simpler) == -1:
                        segment = simpler
                    simplify_s += time.perf_counter() - ts
            for pose in segment[1:]:
                if not _same_pose(vertices[-1], pose):
                    vertices.append(pose)
            wp_vertex.append(len(vertices) - 1)
            prev = goal

        verts = np.asarray(vertices)
        dense, index = densify(verts, step_t, step_r)
        if c.collision_backend == "fcl":
            recheck = SampledMotionValidator(FclCollisionChecker(obj, scene, c.margin_m, extra_m=0.0), obj.radius_m,
                                             validator.resolution_m, threshold=0.0)
        else:
            recheck = validator
        bad = recheck.check_path(dense)
        if bad != -1:  # every dense motion lies on a validated one: this is a bug, not bad input
            raise ContactError("INTERNAL_ERROR", f"dense re-check failed at pose {bad} of {len(dense)}")
        times = time_parameterize(dense, c.limits) if len(dense) > 1 else np.zeros(1)
        elapsed = time.perf_counter() - t0
        stats.update(
            checks=checker.checks + (search.checker.checks if search is not validator else 0),
            motions=validator.motions + (search.motions if search is not validator else 0),
            segments_direct=direct, segments_searched=searched, segments_geodesic=geodesic,
            segments_exact_search=exact_searches,
            planner_s=planner_s, simplify_s=simplify_s, vertices=len(verts), poses=len(dense),
            duration_s=float(times[-1]),
        )
        repaired_arr = np.asarray(repaired, dtype=bool)
        notes = [f"{len(dense)} poses over {times[-1]:.2f} s, {n_wp} waypoint(s) ({direct} direct, {searched} "
                 f"searched) in {elapsed * 1e3:.1f} ms"]
        for i in np.flatnonzero(repaired_arr):
            notes.append(f"waypoint {i} repaired: moved {moved_t[i]:.4f} m, turned {moved_r[i]:.4f} rad")
        if dropped:
            notes.append(f"{dropped} non-finite obstacle points dropped")
        if scene.downsample_voxel_m:
            notes.append(f"scene downsampled to {len(scene.points)} points ({scene.downsample_voxel_m * 1e3:.1f} mm "
                         "voxels, counted into the margin)")
        return PlanResult(
            poses=dense, times=times, waypoint_indices=index[np.asarray(wp_vertex, dtype=np.int64)],
            reached=np.asarray(reached), repaired=repaired_arr, repair_translation_m=np.asarray(moved_t),
            repair_rotation_rad=np.asarray(moved_r), planning_time_s=elapsed, message="; ".join(notes), stats=stats,
        )


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.linalg.norm(a[:3] - b[:3]) < 1e-9 and rotation_angle(a[3:], b[3:]) < 1e-9)
