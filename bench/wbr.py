"""Grasp-refinement benchmark: ``wbr``, ``no_wbr`` and ``baseline`` on the contact network's proposals for
held-out objects, with LEAP and the unseen Allegro hand, plus the reference formulation (cvxpy programs rebuilt
every iteration) on a subset for the speed ratio. Prints a table, then one JSON line.

Queries: ``--objects`` meshes of pybullet_data's ``random_urdfs`` (never trained on; the same held-out set and
sensor model as ``bench/contact_net.py --quality``), each with ``--motions`` random rigid target motions
(1-3 cm, ≤ 0.3 rad), per hand: the shipped checkpoint's best of ``--samples`` proposals (up to 4 contacts, its
heatmap and its unit target wrench, μ = 0.5) → one ``GraspRequest`` per method.

Success: :meth:`hand_controller.core.grasp.refine.State.success` — wrench residual ≤ 0.05, every fingertip's
sphere-centre distance in the hand's contact band, no link sphere deeper than 1 mm, joints within limits.
Reachable query: the proposal's own contacts realise the wrench (its friction-cone residual ≤ 0.05) and the
best finger assignment's per-finger IK, at its Kabsch palm pose, brings every fingertip within 1 cm of its
contact target (``contact + tip radius · normal``) — i.e. a hand pose near the network's contacts exists.

Reference formulation (``--reference`` queries of LEAP, the first ones on which ``wbr`` iterated at least once):
the same loop (same geometry, same linearisation, as many iterations as ``wbr`` took over all its candidates,
from the returned candidate's start) with each iteration's two convex
programs built from scratch in cvxpy and solved as the original does — the force SOCP min ‖G f − w‖₂ over
8-facet pyramids with bounded normal forces, then the step SOCP in (dq, df, slacks): ‖G(f + df) + D dq − w‖₂ +
Σ |ŝ − s*| + 10 Σ slacks, pyramids on f + df, soft/hard non-penetration and finger-finger rows, joint limits,
|dq| ≤ 0.1 (Clarabel; ECOS is no longer a cvxpy default). The speed ratio is its time per grasp over ``wbr``'s on
the same queries, in the same run; it is conservative: ``wbr``'s time is the whole request (validation,
assignment, every candidate tried), the reference's only its loop on the returned candidate.

Timing: one thread (OMP/MKL/OpenBLAS and torch set to 1 before import), ``time.perf_counter`` around each
``refine_grasp`` call (the network's prediction not included).

    python bench/wbr.py [--objects 25] [--motions 2] [--samples 10] [--reference 6] [--seed 0]
    python bench/wbr.py --quick          # < 2 min: 4 objects, 1 motion, reference on 2 queries
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

_HERE = Path(__file__).resolve().parent
# bench/contact_net.py is named like the package: keep this folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
HANDS = ("leap_hand", "allegro_hand")
METHODS = ("wbr", "no_wbr", "baseline")


def _bench_contact_net():
    """bench/contact_net.py as a module (its held-out clouds and random motions)."""
    spec = importlib.util.spec_from_file_location("bench_contact_net", _HERE / "contact_net.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reference_refine(problem, q0: np.ndarray, iterations: int) -> dict:
    """The reference formulation for ``iterations`` steps (see the module docstring): time and final state."""
    import cvxpy as cp

    from contact_geometry.wrench import contact_frames, grasp_matrix

    hand, cfg, cloud = problem.hand, problem.cfg, problem.cloud
    q = q0.copy()
    q[7:] = np.clip(q[7:], hand.lower, hand.upper)
    facets, tol = cfg.facets, 0.0
    theta = np.arange(facets) * 2.0 * np.pi / facets
    hard = False
    t0 = time.perf_counter()
    st = problem.evaluate(q)
    for _ in range(iterations):
        k = len(problem.fingers)
        rel = (st.contacts - cloud.centroid) / problem.L
        frames = contact_frames(st.normals)
        g = grasp_matrix(rel, frames)
        # (1) the force SOCP
        f = cp.Variable(3 * k)
        cons = []
        for i in range(k):
            fx, fy, fz = f[3 * i], f[3 * i + 1], f[3 * i + 2]
            cons += [fz >= problem.mu * (np.cos(t) * fx + np.sin(t) * fy) + tol for t in theta]
            cons += [fz >= cfg.f_min + tol, fz <= cfg.f_max - tol]
        cp.Problem(cp.Minimize(cp.norm(g @ f - problem.w, 2)), cons).solve(solver="CLARABEL")
        f_val = np.zeros(3 * k) if f.value is None else np.asarray(f.value)
        # (2) the step SOCP
        nv = hand.nv
        dq, df = cp.Variable(nv), cp.Variable(3 * k)
        d = np.zeros((6, nv))
        for i in range(k):
            n, c = st.normals[i], rel[i]
            fw = frames[i] @ f_val[3 * i:3 * i + 3]
            proj = np.eye(3) - np.outer(n, n)
            jt = proj @ st.tip_jac[i]
            a = -_skew(fw) @ _skew(n) @ cloud.shape_operator(int(st.cloud_index[i])) @ jt
            d[:3] += a
            d[3:] += -_skew(fw) @ jt / problem.L + _skew(c) @ a
        nj = -np.einsum("ki,kij->kj", st.sgrad[problem.tip_spheres], st.tip_jac)  # ds = −nj dq
        objective = cp.norm(g @ (f_val + df) + d @ dq - problem.w, 2) + cp.sum(
            cp.abs(st.distances - nj @ dq - problem.s_target)) / cfg.sigma_distance_m * cfg.sigma_wrench
        cons = [cp.abs(dq) <= cfg.step_joint, q[7:] + dq[6:] >= hand.lower, q[7:] + dq[6:] <= hand.upper]
        for i in range(k):
            fx, fy, fz = f_val[3 * i] + df[3 * i], f_val[3 * i + 1] + df[3 * i + 1], f_val[3 * i + 2] + df[3 * i + 2]
            cons += [fz >= problem.mu * (np.cos(t) * fx + np.sin(t) * fy) + tol for t in theta]
            cons += [fz >= cfg.f_min + tol, fz <= cfg.f_max - tol]
        slacks = []
        for j in problem.checked:  # every checked sphere, one row each, as the original
            s, r = st.sdist[j], hand.spheres.radius[j]
            row = -st.sgrad[j] @ st.jac[j]
            if hard or s >= r:
                cons.append(s - row @ dq >= r)
            else:
                sl = cp.Variable(nonneg=True)
                slacks.append(sl)
                cons.append(s - row @ dq >= r - sl)
        pa, pb = hand.pairs[:, 0], hand.pairs[:, 1]
        delta = st.centres[pa] - st.centres[pb]
        dist = np.linalg.norm(delta, axis=1)
        need = hand.spheres.radius[pa] + hand.spheres.radius[pb]
        for m in np.flatnonzero(dist < need + cfg.self_margin_m):
            u = delta[m] / max(dist[m], 1e-9)
            row = u @ (st.jac[pa[m]] - st.jac[pb[m]])
            target = need[m] + cfg.self_clearance_m
            if hard or dist[m] >= target:
                cons.append(dist[m] + row @ dq >= min(target, dist[m]))
            else:
                sl = cp.Variable(nonneg=True)
                slacks.append(sl)
                cons.append(dist[m] + row @ dq >= target - sl)
        if slacks:
            objective = objective + 10.0 * cp.sum(cp.hstack(slacks))
        prob = cp.Problem(cp.Minimize(objective), cons)
        try:
            prob.solve(solver="CLARABEL")
        except cp.error.SolverError:
            break
        if dq.value is None:
            break
        if not slacks:
            hard = True
        q = hand.integrate(st.q, np.asarray(dq.value))
        q[7:] = np.clip(q[7:], hand.lower, hand.upper)
        st = problem.evaluate(q)
    return {"time_s": time.perf_counter() - t0, "iterations": iterations, "success": st.success(cfg),
            "residual": st.residual}


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def run(args) -> dict:
    import torch
    from tqdm import tqdm

    from contact_net.core.example import physics_vector
    from contact_net.core.network.predictor import ContactPredictor, ContactQuery, hand_cloud_lookup
    from hand_controller.core.grasp.api import GraspRequest, refine_grasp, validate
    from hand_controller.core.grasp.assignment import candidates, initial_configuration
    from hand_controller.core.grasp.refine import Problem, RefineConfig

    torch.set_num_threads(1)
    bcn = _bench_contact_net()
    predictor = ContactPredictor(args.checkpoint, hand_cloud=hand_cloud_lookup())
    clouds = bcn.evaluation_clouds(args.objects, args.seed)
    rng = np.random.default_rng(args.seed)
    queries = []
    for name, pts, nrm in clouds:
        for _ in range(args.motions):
            motion = bcn.random_motion(pts, rng)
            qseed = int(rng.integers(2**31))
            for hand in HANDS:
                q = ContactQuery(pts, nrm, hand, motion=motion, physics=physics_vector(friction=0.5))
                pred = predictor.predict(q, num_samples=args.samples, max_contacts=4, seed=qseed)
                best = pred.best
                queries.append({"object": name, "hand": hand, "seed": qseed, "points": pts, "normals": nrm,
                                "contacts": best.contact_points, "heat": best.contact, "wrench": pred.target_wrench,
                                "scale": pred.object_scale, "proposal_residual": float(best.wrench_residual)})
    # Warm up (not part of a grasp's time): the hand models are built once per process, and the first request
    # imports the solvers; one untimed request per hand and method.
    for hand in HANDS:
        qd = next(q for q in queries if q["hand"] == hand)
        for method in METHODS:
            refine_grasp(GraspRequest(qd["points"], qd["normals"], hand, qd["contacts"], qd["wrench"], heat=qd["heat"],
                                      friction=0.5, method=method, length_scale=qd["scale"]))
    rows = []
    for qd in tqdm(queries, desc="grasps", file=sys.stderr):
        row = {"object": qd["object"], "hand": qd["hand"], "contacts": len(qd["contacts"]),
               "proposal_residual": qd["proposal_residual"]}
        for method in METHODS:
            req = GraspRequest(qd["points"], qd["normals"], qd["hand"], qd["contacts"], qd["wrench"], heat=qd["heat"],
                               friction=0.5, method=method, max_iterations=args.iterations, seed=args.seed,
                               length_scale=qd["scale"])
            t0 = time.perf_counter()
            res = refine_grasp(req)
            row[method] = {"success": res.success, "time_s": time.perf_counter() - t0, "iterations": res.iterations,
                           "total_iterations": res.total_iterations, "candidates": res.candidates_tried,
                           "residual": res.wrench_residual, "penetration_m": res.max_penetration,
                           "status": res.status}
        # Reachability (see the module docstring).
        v = validate(GraspRequest(qd["points"], qd["normals"], qd["hand"], qd["contacts"], qd["wrench"],
                                  heat=qd["heat"], friction=0.5, length_scale=qd["scale"]))
        cand = candidates(v.hand, v.cloud, v.contacts, v.outward, v.heat, keep=1)[0]
        _, ik_err = initial_configuration(v.hand, cand, v.contacts + v.hand.tip_radius * v.outward)
        row["reachable"] = bool(qd["proposal_residual"] <= 0.05 and np.all(ik_err <= 0.01))
        row["_problem"] = (v, cand)
        rows.append(row)
    # The reference formulation on the first LEAP queries.
    ref_rows = []
    # Queries the refinement had to work on (at least one iteration): the loops compared, not the set-up.
    leap = [r for r in rows if r["hand"] == "leap_hand" and r["wbr"]["total_iterations"] >= 1][:args.reference]
    for row in tqdm(leap, desc="reference", file=sys.stderr):
        v, cand = row["_problem"]
        problem = Problem(v.hand, v.cloud, cand.fingers, v.unit_wrench, v.friction, v.length_scale,
                          RefineConfig(max_iterations=args.iterations))
        iters = max(1, row["wbr"]["total_iterations"])
        ref = reference_refine(problem, cand.q, iters)
        ref_rows.append({"wbr_time_s": row["wbr"]["time_s"], "reference_time_s": ref["time_s"], "iterations": iters,
                         "reference_per_iteration_s": ref["time_s"] / iters})
    for row in rows:
        row.pop("_problem")
    return summarise(rows, ref_rows, args)


def summarise(rows: list[dict], ref_rows: list[dict], args) -> dict:
    out: dict = {"queries": len(rows), "objects": args.objects, "motions": args.motions, "samples": args.samples,
                 "seed": args.seed, "max_iterations": args.iterations, "threads": 1}
    print(f"\n{'hand':13s} {'method':9s} {'success':>8s} {'on reachable':>13s} {'median ms':>10s} {'p95 ms':>8s} "
          f"{'median it':>10s}")
    for hand in HANDS:
        hr = [r for r in rows if r["hand"] == hand]
        reach = [r for r in hr if r["reachable"]]
        out[f"{hand}_queries"] = len(hr)
        out[f"{hand}_reachable"] = len(reach)
        for method in METHODS:
            times = np.array([r[method]["time_s"] for r in hr]) * 1e3
            its = [r[method]["total_iterations"] for r in hr]
            key = f"{hand}_{method}"
            out[f"{key}_success"] = float(np.mean([r[method]["success"] for r in hr])) if hr else float("nan")
            out[f"{key}_success_reachable"] = (float(np.mean([r[method]["success"] for r in reach])) if reach
                                               else float("nan"))
            out[f"{key}_median_ms"] = float(np.median(times)) if hr else float("nan")
            out[f"{key}_p95_ms"] = float(np.percentile(times, 95)) if hr else float("nan")
            out[f"{key}_median_iterations"] = float(np.median(its)) if hr else float("nan")  # all candidates
            cands = [r[method]["candidates"] for r in hr]
            out[f"{key}_mean_candidates"] = float(np.mean(cands)) if hr else float("nan")
            print(f"{hand:13s} {method:9s} {100 * out[key + '_success']:7.1f}% "
                  f"{100 * out[key + '_success_reachable']:11.1f}%  {out[key + '_median_ms']:9.1f} "
                  f"{out[key + '_p95_ms']:8.1f} {out[key + '_median_iterations']:10.1f}")
        print(f"{hand:13s} reachable queries: {len(reach)} of {len(hr)}")
    if ref_rows:
        ref_t = sum(r["reference_time_s"] for r in ref_rows)
        wbr_t = sum(r["wbr_time_s"] for r in ref_rows)
        out["reference_queries"] = len(ref_rows)
        out["reference_median_ms"] = float(np.median([r["reference_time_s"] for r in ref_rows]) * 1e3)
        out["reference_median_per_iteration_ms"] = float(
            np.median([r["reference_per_iteration_s"] for r in ref_rows]) * 1e3)
        out["reference_subset_wbr_median_ms"] = float(np.median([r["wbr_time_s"] for r in ref_rows]) * 1e3)
        out["speed_ratio"] = ref_t / wbr_t if wbr_t > 0 else float("nan")
        print(f"reference formulation on {len(ref_rows)} LEAP queries: median {out['reference_median_ms']:.0f} ms "
              f"per grasp ({out['reference_median_per_iteration_ms']:.0f} ms per iteration), wbr on the same "
              f"{out['reference_subset_wbr_median_ms']:.0f} ms: {out['speed_ratio']:.1f}x faster")
    out["targets"] = {
        "leap_wbr_median_within_150ms": out.get("leap_hand_wbr_median_ms", np.inf) <= 150.0,
        "speed_ratio_at_least_20": out.get("speed_ratio", 0.0) >= 20.0,
        "leap_wbr_success_reachable_at_least_0.9": out.get("leap_hand_wbr_success_reachable", 0.0) >= 0.9,
        "allegro_wbr_success_reachable_at_least_0.9": out.get("allegro_hand_wbr_success_reachable", 0.0) >= 0.9,
    }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--objects", type=int, default=25)
    p.add_argument("--motions", type=int, default=2)
    p.add_argument("--samples", type=int, default=10)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--reference", type=int, default=6, help="LEAP queries the reference formulation also runs")
    p.add_argument("--checkpoint", help="the contact network checkpoint [the shipped one]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="4 objects, 1 motion, reference on 2 queries (< 2 min)")
    args = p.parse_args(argv)
    if args.quick:
        args.objects, args.motions, args.reference = 4, 1, 2
    result = run(args)
    print(json.dumps(result, sort_keys=True, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
