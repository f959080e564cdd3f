"""Object planner benchmark: a seeded scene suite, the planner against a plain OMPL + python-fcl baseline and a
pure-Python RRT-Connect, in one run. Prints a table, then one JSON line.

Suite (``contact_planner.benchmarks.scenes``): wall, shelf slot, microwave, cluttered table (20 random obstacles),
narrow passage; objects box, cylinder, mug (2048 points); scenes 20k-100k points; ``--trials`` seeds each.

Per scene: success within the budget (default 1 s), median / p95 planning time (the whole request: validation,
representations, search, simplification, interpolation, re-check, timing), path length ratio (translation
along the path / straight line), checks/s (object poses checked per second of planning).

Baseline (same problems, same run): OMPL RRT-Connect in SE(3) with its default motion validator and distance,
validity = python-fcl distance between a BVH of the raw object points and a BVH of the raw scene points ≥
margin. (``fcl.collide`` between point BVHs never reports contact — points have no area — so distance is the
plain query that answers the margin question.) Its time includes building the BVHs.

pyroboplan is not used: ``pip install pyroboplan`` (1.3.1) would downgrade pin 4.1.0 to 4.0.0 and pull in drake
and Mosek, which the pinned environment cannot take. The pure-Python comparison is
``contact_planner.benchmarks.rrt_connect.PythonRRTConnect`` (a textbook RRT-Connect written for this project) with the
planner's own collision checker and motion validator, on the wall scene.

    python bench/planner.py [--trials 4] [--budget 1.0] [--baseline-budget 3.0] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np


def quiet_ompl() -> None:
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_NONE)


def planning_problem(p, budget: float):
    from contact_planner.core.validation import PlanningProblem

    return PlanningProblem(p.object_points, p.start, p.waypoints, p.scene_points, p.bounds_lo, p.bounds_hi, budget)


def length_ratio(poses: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    travelled = float(np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1).sum())
    straight = float(np.linalg.norm(goal[:3] - start[:3]))
    return travelled / straight if straight > 0 else math.nan


# ------------------------------------------------------------------------------------------------ baseline


def point_bvh(points: np.ndarray):
    import fcl

    n = len(points)
    model = fcl.BVHModel()
    model.beginModel(n, n)
    model.addSubModel(np.ascontiguousarray(points, dtype=np.float64), np.repeat(np.arange(n)[:, None], 3, axis=1))
    model.endModel()
    return model


def baseline(p, margin: float, budget: float, seed: int) -> dict:
    """Plain OMPL RRT-Connect + python-fcl raw-point BVHs (see the module docstring)."""
    import fcl
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    from contact_geometry.rotations import quaternion_to_matrix
    from contact_planner.core.ompl_planner import pose_to_state

    t0 = time.perf_counter()
    ou.RNG.setSeed(max(1, seed))
    scene = fcl.CollisionObject(point_bvh(p.scene_points), fcl.Transform())
    obj = fcl.CollisionObject(point_bvh(p.object_points), fcl.Transform())
    request = fcl.DistanceRequest()
    checks = [0]

    def valid(state) -> bool:
        checks[0] += 1
        r = state.rotation()
        rot = quaternion_to_matrix(np.array([r.x, r.y, r.z, r.w]), normalize=False)
        obj.setTransform(fcl.Transform(rot, np.array([state.getX(), state.getY(), state.getZ()])))
        return fcl.distance(obj, scene, request, fcl.DistanceResult()) >= margin

    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(p.bounds_lo[i]))
        bounds.setHigh(i, float(p.bounds_hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(valid)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    ss.setStartAndGoalStates(pose_to_state(space, p.start), pose_to_state(space, p.waypoints[-1]))
    build = time.perf_counter() - t0
    status = ss.solve(budget)
    solved = status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    total = time.perf_counter() - t0
    return {"solved": bool(solved), "time_s": total, "build_s": build, "checks": checks[0]}


# ------------------------------------------------------------------------------------------------ representations


def representation_table(p, margin: float, n_poses: int = 400, seed: int = 0) -> list[dict]:
    """Speed and fidelity of each collision representation on random poses of one problem.

    Fidelity against the truth (raw point distance ≥ margin + threshold): ``false_free`` must be 0 (a
    representation that accepts a colliding pose is wrong); ``false_blocked`` is its conservatism.
    """
    import fcl
    from scipy.spatial import cKDTree

    from contact_geometry.rotations import quaternion_to_matrix, random_quaternions
    from contact_planner.core.collision import FclCollisionChecker
    from contact_planner.core.geometry import transform_points
    from contact_planner.core.pipeline import ObjectTrajectoryPlanner, PlannerConfig
    from contact_planner.core.validation import validate

    planner = ObjectTrajectoryPlanner(PlannerConfig(margin_m=margin))
    problem, _ = validate(planning_problem(p, 1.0), max_repair_translation_m=0.1)
    t = time.perf_counter()
    obj, scene, checker, validator = planner.build(problem)
    build_grid = time.perf_counter() - t
    threshold = validator.threshold
    rng = np.random.default_rng(seed)
    poses = np.c_[rng.uniform(p.bounds_lo, p.bounds_hi, (n_poses, 3)), random_quaternions(rng, n_poses)]
    tree = cKDTree(p.scene_points)
    truth = np.array([tree.query(transform_points(q, p.object_points))[0].min() >= margin + threshold for q in poses])
    rows = []

    def row(name, build_s, fn):
        t0 = time.perf_counter()
        ok = np.array([fn(q) for q in poses])
        dt = time.perf_counter() - t0
        rows.append({
            "representation": name, "build_ms": 1e3 * build_s, "us_per_check": 1e6 * dt / n_poses,
            "false_free": int(np.sum(ok & ~truth)), "false_blocked": int(np.sum(~ok & truth)),
            "free_poses": int(truth.sum()),
        })

    row("sphere tree vs cell grid (default, numba)", build_grid,
        lambda q: bool(checker.is_valid(q[None], threshold)[0]))
    t = time.perf_counter()
    fcl_checker = FclCollisionChecker(obj, scene, margin, extra_m=threshold)
    row("spheres (fcl) vs point BVH (fcl)", build_grid + time.perf_counter() - t,
        lambda q: bool(fcl_checker.is_valid(q[None], threshold)[0]))
    t = time.perf_counter()
    scene_bvh = fcl.CollisionObject(point_bvh(p.scene_points), fcl.Transform())
    obj_bvh = fcl.CollisionObject(point_bvh(p.object_points), fcl.Transform())
    build_raw = time.perf_counter() - t
    request = fcl.DistanceRequest()

    def raw(q):
        obj_bvh.setTransform(fcl.Transform(quaternion_to_matrix(q[3:], normalize=False), q[:3]))
        return fcl.distance(obj_bvh, scene_bvh, request, fcl.DistanceResult()) >= margin + threshold

    row("raw point BVHs, fcl.distance (baseline)", build_raw, raw)
    return rows


# ------------------------------------------------------------------------------------------------ main


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=4, help="seeds per scene and object")
    parser.add_argument("--budget", type=float, default=1.0, help="planning budget per problem [s]")
    parser.add_argument("--baseline-budget", type=float, default=3.0, help="budget of the plain baseline [s]")
    parser.add_argument("--python-budget", type=float, default=10.0, help="budget of the pure-Python RRT-Connect")
    parser.add_argument("--margin", type=float, default=0.005)
    parser.add_argument("--seed", type=int, default=0, help="first problem seed")
    parser.add_argument("--scenes", default="wall,shelf,microwave,table,passage")
    parser.add_argument("--no-baseline", action="store_true")
    args = parser.parse_args(argv)

    quiet_ompl()
    from contact_common.errors import ContactError, code_name
    from contact_planner.benchmarks.rrt_connect import PythonRRTConnect
    from contact_planner.benchmarks.scenes import OBJECTS, make_problem
    from contact_planner.core.motion import ClearanceMotionValidator
    from contact_planner.core.pipeline import ObjectTrajectoryPlanner, PlannerConfig
    from contact_planner.core.validation import validate

    scenes = args.scenes.split(",")
    planner = ObjectTrajectoryPlanner(PlannerConfig(margin_m=args.margin, seed=1))
    # Warm-up: imports and first-call costs are not planning time.
    planner.plan(planning_problem(make_problem("wall", "box", 999), args.budget))

    per_scene: dict[str, dict] = {}
    failures = []
    for scene in scenes:
        rec = per_scene.setdefault(scene, {"times": [], "ok": 0, "n": 0, "ratios": [], "checks_per_s": [],
                                           "base_times": [], "base_ok_budget": 0, "base_ok": 0, "speedups": []})
        for kind in OBJECTS:
            for trial in range(args.trials):
                seed = args.seed + trial
                p = make_problem(scene, kind, seed)
                rec["n"] += 1
                try:
                    r = planner.plan(planning_problem(p, args.budget))
                    ok = r.planning_time_s <= args.budget
                    rec["times"].append(r.planning_time_s)
                    rec["ok"] += ok
                    rec["ratios"].append(length_ratio(r.poses, p.start, p.waypoints[-1]))
                    rec["checks_per_s"].append(r.stats["checks"] / r.planning_time_s)
                    ours = r.planning_time_s
                except ContactError as err:
                    failures.append(f"{scene}/{kind}/{seed}: {code_name(err.code)} {err.message}")
                    ours = None
                if not args.no_baseline:
                    b = baseline(p, args.margin, args.baseline_budget, seed=1)
                    if b["solved"]:
                        rec["base_ok"] += 1
                        rec["base_ok_budget"] += b["time_s"] <= args.budget
                        rec["base_times"].append(b["time_s"])
                        if ours is not None:
                            rec["speedups"].append(b["time_s"] / ours)
                print(f"  {scene:9s} {kind:8s} seed {seed}: ours "
                      f"{'-' if ours is None else f'{ours * 1e3:7.1f} ms'}"
                      + ("" if args.no_baseline else
                         f"   baseline {'%7.1f ms' % (b['time_s'] * 1e3) if b['solved'] else 'unsolved'}"),
                      file=sys.stderr, flush=True)

    # Pure-Python RRT-Connect on the wall scene, with our checker (where it applies: one-goal problems).
    py_times, py_ok, our_wall, our_search = [], 0, [], []
    if "wall" in scenes:
        for kind in OBJECTS:
            p = make_problem("wall", kind, args.seed)
            prob, _ = validate(planning_problem(p, args.budget), max_repair_translation_m=0.1)
            obj, _, checker, validator = planner.build(prob)
            # The search's own settings: the sphere-tree clearance, the same range and SE(3) metric.
            search = ClearanceMotionValidator(checker.coarse(), obj.radius_m, validator.resolution_m)
            t = time.perf_counter()
            path = PythonRRTConnect(search, p.bounds_lo, p.bounds_hi, seed=1, range_m=planner.config.rrt_range_m,
                                    rotation_weight=2.0 * obj.radius_m).solve(
                p.start, p.waypoints[-1], args.python_budget)
            py_times.append(time.perf_counter() - t)
            py_ok += path is not None
            t = time.perf_counter()
            r = planner.plan(planning_problem(p, args.budget))
            our_wall.append(time.perf_counter() - t)
            our_search.append(r.stats["planner_s"])

    reps = representation_table(make_problem("wall", "box", args.seed), args.margin)

    print()
    print(f"object planner suite: {len(scenes)} scenes x {len(OBJECTS)} objects x {args.trials} seeds, "
          f"budget {args.budget:g} s, margin {args.margin * 1e3:g} mm")
    head = (f"{'scene':10s} {'success':>9s} {'median ms':>10s} {'p95 ms':>8s} {'len ratio':>9s} {'checks/s':>9s}"
            + ("" if args.no_baseline else f" {'base ok':>8s} {'base med ms':>11s} {'speedup':>8s}"))
    print(head)
    summary = {}
    all_ok = all_n = 0
    all_speedups = []
    for scene, rec in per_scene.items():
        t = np.asarray(rec["times"]) * 1e3
        med = float(np.median(t)) if len(t) else math.nan
        p95 = float(np.percentile(t, 95)) if len(t) else math.nan
        ratio = float(np.nanmedian(rec["ratios"])) if rec["ratios"] else math.nan
        cps = float(np.median(rec["checks_per_s"])) if rec["checks_per_s"] else math.nan
        bmed = float(np.median(rec["base_times"]) * 1e3) if rec["base_times"] else math.nan
        speed = float(np.median(rec["speedups"])) if rec["speedups"] else math.nan
        all_ok += rec["ok"]
        all_n += rec["n"]
        all_speedups += rec["speedups"]
        line = (f"{scene:10s} {rec['ok']:4d}/{rec['n']:<4d} {med:10.1f} {p95:8.1f} {ratio:9.2f} {cps:9.0f}")
        if not args.no_baseline:
            line += f" {rec['base_ok_budget']:3d}/{rec['n']:<4d} {bmed:11.1f} {speed:8.1f}"
        print(line)
        summary[scene] = {"success": rec["ok"], "n": rec["n"], "median_ms": med, "p95_ms": p95,
                          "length_ratio": ratio, "checks_per_s": cps, "baseline_success_in_budget":
                          rec["base_ok_budget"], "baseline_solved": rec["base_ok"], "baseline_median_ms": bmed,
                          "speedup_median": speed}
    rate = all_ok / all_n if all_n else math.nan
    print(f"suite success within {args.budget:g} s: {all_ok}/{all_n} = {100 * rate:.1f} %")
    if all_speedups:
        print(f"speed-up over the plain baseline (per problem, baseline time / ours), median: "
              f"{np.median(all_speedups):.1f}x")
    for f in failures:
        print(f"  failed: {f}")
    if py_times:
        print(f"pure-Python RRT-Connect (this project's, same checker), wall: {py_ok}/{len(py_times)} solved, "
              f"search median {np.median(py_times) * 1e3:.1f} ms; ours (OMPL): search "
              f"{np.median(our_search) * 1e3:.1f} ms, whole request {np.median(our_wall) * 1e3:.1f} ms")
    print()
    print(f"{'representation (wall, box, 400 random poses)':45s} {'build ms':>9s} {'us/check':>9s} "
          f"{'false free':>10s} {'false blocked':>13s}")
    for r in reps:
        print(f"{r['representation']:45s} {r['build_ms']:9.1f} {r['us_per_check']:9.1f} {r['false_free']:10d} "
              f"{r['false_blocked']:9d}/{r['free_poses']}")
    print(json.dumps({
        "bench": "planner", "budget_s": args.budget, "trials": args.trials, "suite_success_rate": rate,
        "scenes": summary, "speedup_median": float(np.median(all_speedups)) if all_speedups else None,
        "python_rrt_connect": {"solved": py_ok, "n": len(py_times),
                               "median_ms": float(np.median(py_times) * 1e3) if py_times else None,
                               "ours_median_ms": float(np.median(our_wall) * 1e3) if our_wall else None,
                               "ours_search_median_ms": float(np.median(our_search) * 1e3) if our_search else None},
        "representations": reps, "failures": failures,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
