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

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from contact_common.errors import ContactError
from contact_geometry.rotations import rotation_angle
from contact_planner.core.collision import CollisionChecker, FclCollisionChecker, ObjectModel, SceneModel
from contact_planner.core.deadline import Deadline
from contact_planner.core.geometry import densify, steps_for
from contact_planner.core.motion import ClearanceMotionValidator, SampledMotionValidator
from contact_planner.core.ompl_planner import GeodesicSetup, OmplSetup, seed_ompl
from contact_planner.core.repair import repair_waypoint
from contact_planner.core.timing import MotionLimits, time_parameterize
from contact_planner.core.validation import PlanningProblem, validate

BACKENDS = ("grid", "fcl")
MAX_DENSE_POSES = 200_000  # a longer dense trajectory is refused (its re-check alone would outlast any budget)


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
        deadline = Deadline(problem.planning_time_s or c.default_planning_time_s, c.postprocess_reserve_s)
        problem, dropped = validate(problem, max_repair_translation_m=c.repair_max_translation_m,
                                    allow_empty_scene=c.allow_empty_scene)
        deadline.check("validating the request")

        tb = time.perf_counter()
        obj, scene, checker, validator = self.build(problem)
        stats: dict = dict(
            build_s=time.perf_counter() - tb, object_points=len(obj.points), spheres=obj.n_spheres,
            scene_points_in=len(problem.scene_points) + dropped, scene_points_used=len(scene.points),
            scene_nonfinite_dropped=dropped, scene_downsample_voxel_m=scene.downsample_voxel_m,
            motion_resolution_m=validator.resolution_m, backend=c.collision_backend,
        )
        deadline.check("building the collision representations")

        self._check_start(problem.start, checker, validator)
        repairs = self._repair_waypoints(problem, obj, validator, deadline)
        search = _SegmentSearch(c, problem, obj, checker, validator)
        vertices, wp_vertex = search.connect_all(problem.start, repairs.poses, deadline)

        steps = (problem.max_translation_step_m or c.default_translation_step_m,
                 problem.max_rotation_step_rad or c.default_rotation_step_rad)
        count = 1 + sum(steps_for(a, b, *steps) for a, b in itertools.pairwise(vertices))
        if count > MAX_DENSE_POSES:
            raise ContactError("INVALID_INPUT", f"the dense trajectory would have {count} poses (at most "
                               f"{MAX_DENSE_POSES}): ask for larger max_translation_step / max_rotation_step")
        dense, index = densify(np.asarray(vertices), *steps)
        self._recheck(dense, obj, scene, validator)
        times = time_parameterize(dense, c.limits) if len(dense) > 1 else np.zeros(1)
        elapsed = deadline.elapsed()
        stats.update(search.stats(checker, validator), vertices=len(vertices), poses=len(dense),
                     duration_s=float(times[-1]))
        notes = [f"{len(dense)} poses over {times[-1]:.2f} s, {len(repairs.poses)} waypoint(s) ({search.direct} "
                 f"direct, {search.searched} searched) in {elapsed * 1e3:.1f} ms"]
        notes += _input_notes(repairs, dropped, scene)
        return PlanResult(
            poses=dense, times=times, waypoint_indices=index[np.asarray(wp_vertex, dtype=np.int64)],
            reached=np.asarray(repairs.poses), repaired=repairs.repaired, repair_translation_m=repairs.translation_m,
            repair_rotation_rad=repairs.rotation_rad, planning_time_s=elapsed, message="; ".join(notes), stats=stats,
        )

    # ------------------------------------------------------------------ the request's steps

    def _check_start(self, start: np.ndarray, checker, validator) -> None:
        """``START_IN_COLLISION`` when the start pose is not valid."""
        if validator.state_valid(start):
            return
        c = self.config
        clearance = float(checker.clearance(start[None], validator.threshold)[0]) if checker.provides_clearance \
            else float("nan")
        detail = f" (closest object point {clearance + c.margin_m:.4g} m from the scene)" \
            if math.isfinite(clearance) else ""
        raise ContactError("START_IN_COLLISION", f"the start pose is closer than margin {c.margin_m:g} m + "
                           f"{validator.threshold:.3g} m to the obstacle cloud{detail}")

    def _repair_waypoints(self, problem: PlanningProblem, obj: ObjectModel, validator,
                          deadline: Deadline) -> _Repairs:
        """Each waypoint, or a valid pose near it (``WAYPOINT_UNREACHABLE`` when there is none)."""
        c = self.config
        rng = np.random.default_rng(c.seed)
        poses, repaired, moved_t, moved_r = [], [], [], []
        n_wp = len(problem.waypoints)
        for i, wp in enumerate(problem.waypoints):
            name = _waypoint_name(i, n_wp)
            fix = repair_waypoint(
                wp, problem.bounds_lo, problem.bounds_hi, validator.states_valid, obj.radius_m, rng,
                max_translation_m=c.repair_max_translation_m, max_rotation_rad=c.repair_max_rotation_rad,
                rings=c.repair_rings, samples_per_ring=c.repair_samples_per_ring, name=name,
            )
            poses.append(fix.pose)
            repaired.append(fix.repaired)
            moved_t.append(fix.translation_m)
            moved_r.append(fix.rotation_rad)
            deadline.check(f"repairing {name}")
        return _Repairs(poses, np.asarray(repaired, dtype=bool), np.asarray(moved_t), np.asarray(moved_r))

    def _recheck(self, dense: np.ndarray, obj: ObjectModel, scene: SceneModel, validator) -> None:
        """Every dense pose and motion re-checked (exactly, for fcl); a failure is a bug, not bad input."""
        c = self.config
        if c.collision_backend == "fcl":
            recheck = SampledMotionValidator(FclCollisionChecker(obj, scene, c.margin_m, extra_m=0.0), obj.radius_m,
                                             validator.resolution_m, threshold=0.0)
        else:
            recheck = validator
        bad = recheck.check_path(dense)
        if bad != -1:  # every dense motion lies on a validated one
            raise ContactError("INTERNAL_ERROR", f"dense re-check failed at pose {bad} of {len(dense)}")


@dataclass
class _Repairs:
    """The poses used for the waypoints and how far each was moved to be valid."""

    poses: list[np.ndarray]
    repaired: np.ndarray  # (W,) bool
    translation_m: np.ndarray  # (W,)
    rotation_rad: np.ndarray  # (W,)


class _SegmentSearch:
    """Connects consecutive poses: the straight motion when it is valid, else OMPL searches in turn, then OMPL's
    simplifier; counts what it did.

    The search runs on the sphere tree alone (a conservative clearance: what it accepts is valid), and only when
    that finds nothing on the exact point clearance, which can use the last few millimetres.
    """

    def __init__(self, config: PlannerConfig, problem: PlanningProblem, obj: ObjectModel, checker, validator) -> None:
        c = self.config = config
        self.problem, self.obj, self.validator = problem, obj, validator
        seed_ompl(c.seed)
        self.search = validator
        if c.search_checker == "spheres" and isinstance(checker, CollisionChecker):
            self.search = ClearanceMotionValidator(checker.coarse(), obj.radius_m, validator.resolution_m)
        self.attempts = []  # (space, validator, share of the time left)
        if c.geodesic_first:
            self.attempts.append(("geodesic", self.search, c.geodesic_time_fraction))
        self.attempts.append(("se3", self.search, 1.0 if self.search is validator else c.coarse_time_fraction))
        if self.search is not validator:
            self.attempts.append(("se3", validator, 1.0))
        self._setups: dict[int, OmplSetup] = {}
        self.direct = self.searched = self.geodesic = self.exact_searches = 0
        self.planner_s = self.simplify_s = 0.0

    def connect_all(self, start: np.ndarray, goals: list[np.ndarray],
                    deadline: Deadline) -> tuple[list[np.ndarray], list[int]]:
        """The path's vertices from ``start`` through every goal, and the vertex index where each goal is reached."""
        vertices = [start]
        wp_vertex = []
        prev = start
        for i, goal in enumerate(goals):
            if _same_pose(prev, goal):
                wp_vertex.append(len(vertices) - 1)
                continue
            for pose in self.connect(prev, goal, _waypoint_name(i, len(goals)), deadline)[1:]:
                if not _same_pose(vertices[-1], pose):
                    vertices.append(pose)
            wp_vertex.append(len(vertices) - 1)
            prev = goal
        return vertices, wp_vertex

    def connect(self, prev: np.ndarray, goal: np.ndarray, name: str, deadline: Deadline) -> np.ndarray:
        """A valid segment (k, 7) from ``prev`` to ``goal``; ``TIMEOUT`` / ``WAYPOINT_UNREACHABLE`` otherwise."""
        c, search, validator = self.config, self.search, self.validator
        if c.try_direct_motion and (search.check(prev, goal) or (search is not validator
                                                                 and validator.check(prev, goal))):
            self.direct += 1
            return np.array([prev, goal])
        if deadline.search_left() <= 0:
            raise ContactError("TIMEOUT", f"the {deadline.budget_s:g} s budget ran out before planning to {name}")
        segment, took, used = None, 0.0, validator
        for space, v, share in self.attempts:
            left = deadline.search_left()
            if left <= 0:
                break
            if space == "geodesic":
                geo = GeodesicSetup(self.problem.bounds_lo, self.problem.bounds_hi, v, prev, goal, self.obj.radius_m,
                                    c.rrt_range_m)
                segment, spent = geo.solve(share * left)
            else:
                segment, spent = self._setup_for(v).solve(prev, goal, share * left)
            took += spent
            if segment is not None:
                used = v
                self.geodesic += space == "geodesic"
                self.exact_searches += v is validator and search is not validator
                break
        self.planner_s += took
        self.searched += 1
        if segment is None:
            raise ContactError("WAYPOINT_UNREACHABLE",
                               f"RRT-Connect found no collision-free path to {name} within {took:.3g} s")
        if c.simplify:
            ts = time.perf_counter()
            simpler = self._setup_for(used).simplify(segment, smooth_steps=c.smooth_steps)
            if used.check_path(simpler) == -1:
                segment = simpler
            self.simplify_s += time.perf_counter() - ts
        return segment

    def _setup_for(self, v) -> OmplSetup:
        if id(v) not in self._setups:
            self._setups[id(v)] = OmplSetup(self.problem.bounds_lo, self.problem.bounds_hi, v, self.config.rrt_range_m,
                                            self.config.rotation_weight or 2.0 * self.obj.radius_m)
        return self._setups[id(v)]

    def stats(self, checker, validator) -> dict:
        coarse = self.search is not validator
        return dict(
            checks=checker.checks + (self.search.checker.checks if coarse else 0),
            motions=validator.motions + (self.search.motions if coarse else 0),
            segments_direct=self.direct, segments_searched=self.searched, segments_geodesic=self.geodesic,
            segments_exact_search=self.exact_searches, planner_s=self.planner_s, simplify_s=self.simplify_s,
        )


def _waypoint_name(i: int, n_waypoints: int) -> str:
    return "the goal (last waypoint)" if i == n_waypoints - 1 else f"waypoint {i}"


def _input_notes(repairs: _Repairs, dropped: int, scene: SceneModel) -> list[str]:
    """The result message's notes on what was changed in the input: repaired waypoints, dropped or merged points."""
    notes = []
    for i in np.flatnonzero(repairs.repaired):
        notes.append(f"waypoint {i} repaired: moved {repairs.translation_m[i]:.4f} m, "
                     f"turned {repairs.rotation_rad[i]:.4f} rad")
    if dropped:
        notes.append(f"{dropped} non-finite obstacle points dropped")
    if scene.downsample_voxel_m:
        notes.append(f"scene downsampled to {len(scene.points)} points ({scene.downsample_voxel_m * 1e3:.1f} mm "
                     "voxels, counted into the margin)")
    return notes


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.linalg.norm(a[:3] - b[:3]) < 1e-9 and rotation_angle(a[3:], b[3:]) < 1e-9)
