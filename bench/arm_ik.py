"""Arm IK benchmark: random reachable and unreachable palm poses for the Rizon 4s (flexiv_leap and flexiv_allegro:
the LEAP Hand or the Allegro on the flange) and both MOVO arms (KG-3 grippers), seeded. Prints a table, then one
JSON line.

Reachable targets: arm configurations drawn uniformly within the joint limits (the rest of the robot at the
description's default pose), kept when collision-free (self-collision; no scene), the hand root link's pose by
forward kinematics is the target. The solver starts from the default configuration (not the sampled one) and
may return any configuration reaching the pose without collision. Success = position ≤ 2 mm and orientation ≤ 1°.

Unreachable targets: positions 1.3-2.0 times the arm's reach bound away from its first joint, random
orientations; they must raise ARM_UNREACHABLE. ``far`` goes through the solver as configured (the reach bound
rejects them before iterating); ``far_iterative`` (fewer, ``--iterative``) disables the reach bound so every seed
runs its full descent and the seeded search itself must report them.

    python bench/arm_ik.py [--poses 300] [--unreachable 50] [--iterative 10] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np
from tqdm import tqdm

from contact_common.errors import ContactError, code_name
from hand_controller.core.arm.ik import ArmKinematics, IKConfig

ARMS = [("flexiv_leap", ""), ("flexiv_allegro", ""), ("movo", "left"), ("movo", "right")]


def reachable_targets(kin: ArmKinematics, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    targets = []
    while len(targets) < n:
        q = kin.reference_q.copy()
        q[kin._iq] = rng.uniform(kin.lower, kin.upper)
        if kin.collisions(q):
            continue
        targets.append(kin.palm_pose(q))
    return targets


def unreachable_targets(kin: ArmKinematics, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    import pinocchio as pin

    pin.forwardKinematics(kin.model, kin.data, kin.reference_q)
    shoulder = kin.data.oMi[kin._first_joint].translation
    targets = []
    for _ in range(n):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        t = np.eye(4)
        t[:3, :3] = _random_rotation(rng)
        t[:3, 3] = shoulder + direction * kin._reach * rng.uniform(1.3, 2.0)
        targets.append(t)
    return targets


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def run_arm(robot: str, arm: str, args, bar) -> dict:
    rng = np.random.default_rng(args.seed)
    kin = ArmKinematics(robot, arm)
    reach = reachable_targets(kin, args.poses, rng)
    far = unreachable_targets(kin, args.unreachable, rng)
    far_it = unreachable_targets(kin, args.iterative, rng)
    times, pos_err, ang_err, seeds, failures = [], [], [], [], {}
    for i, target in enumerate(reach):
        t0 = time.perf_counter()
        try:
            sol = kin.solve(target, seed=args.seed + i)
        except ContactError as exc:
            failures[code_name(exc.code)] = failures.get(code_name(exc.code), 0) + 1
        else:
            assert np.all(sol.arm_positions >= kin.lower - 1e-12) and np.all(sol.arm_positions <= kin.upper + 1e-12)
            pos_err.append(sol.position_error_m)
            ang_err.append(sol.orientation_error_rad)
            seeds.append(sol.seeds_tried)
        times.append(time.perf_counter() - t0)
        bar.update(1)

    def reported(k: ArmKinematics, targets: list[np.ndarray]) -> tuple[int, list[float]]:
        ok, spent = 0, []
        for i, target in enumerate(targets):
            t0 = time.perf_counter()
            try:
                k.solve(target, seed=args.seed + i)
            except ContactError as exc:
                ok += code_name(exc.code) == "ARM_UNREACHABLE"
            spent.append(time.perf_counter() - t0)
            bar.update(1)
        return ok, spent

    far_ok, far_t = reported(kin, far)
    kin_it = ArmKinematics(robot, arm, dataclasses.replace(IKConfig(), reach_margin_m=math.inf))
    it_ok, it_t = reported(kin_it, far_it)
    n = len(reach)
    return {
        "robot": robot, "arm": kin.arm_group, "hand_root": kin.hand_root, "targets": n,
        "reached_pct": 100.0 * len(pos_err) / n,
        "failures": failures,
        "position_error_p99_mm": float(np.percentile(pos_err, 99) * 1e3) if pos_err else None,
        "orientation_error_p99_deg": float(np.degrees(np.percentile(ang_err, 99))) if ang_err else None,
        "time_median_ms": float(np.median(times) * 1e3), "time_p95_ms": float(np.percentile(times, 95) * 1e3),
        "seeds_median": float(np.median(seeds)) if seeds else None, "seeds_max": int(max(seeds)) if seeds else None,
        "unreachable": len(far), "unreachable_reported_pct": 100.0 * far_ok / max(1, len(far)),
        "unreachable_time_median_ms": float(np.median(far_t) * 1e3) if far_t else None,
        "unreachable_iterative": len(far_it),
        "unreachable_iterative_reported_pct": 100.0 * it_ok / max(1, len(far_it)),
        "unreachable_iterative_time_median_ms": float(np.median(it_t) * 1e3) if it_t else None,
        "self_collision_pairs_checked": len(kin.checked_pairs), "self_collision_pairs_allowed": len(kin.allowed_pairs),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=300, help="reachable targets per arm")
    parser.add_argument("--unreachable", type=int, default=50, help="far targets per arm")
    parser.add_argument("--iterative", type=int, default=10, help="far targets per arm with the reach bound off")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    total = len(ARMS) * (args.poses + args.unreachable + args.iterative)
    with tqdm(total=total, desc="arm ik", unit="pose", file=sys.stderr, dynamic_ncols=True) as bar:
        rows = [run_arm(robot, arm, args, bar) for robot, arm in ARMS]
    print(f"{'robot':12} {'arm':22} {'reached':>8} {'pos p99':>9} {'ang p99':>9} {'med ms':>7} {'p95 ms':>7} "
          f"{'unreach':>8} {'iter.':>6}")
    for r in rows:
        print(f"{r['robot']:12} {r['arm']:22} {r['reached_pct']:7.1f}% {r['position_error_p99_mm'] or 0:7.4f}mm "
              f"{r['orientation_error_p99_deg'] or 0:7.4f}° {r['time_median_ms']:7.2f} {r['time_p95_ms']:7.2f} "
              f"{r['unreachable_reported_pct']:7.1f}% {r['unreachable_iterative_reported_pct']:5.1f}%")
    summary = {
        "bench": "arm_ik", "seed": args.seed, "poses_per_arm": args.poses,
        "reached_pct_min": min(r["reached_pct"] for r in rows),
        "unreachable_reported_pct_min": min(min(r["unreachable_reported_pct"], r["unreachable_iterative_reported_pct"])
                                            for r in rows),
        "arms": rows,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
