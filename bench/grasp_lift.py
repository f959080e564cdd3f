"""Refined grasps executed in pybullet: does the box come up and follow the trajectory?

The issue-14 scenario without ROS, stage by stage on the real cores: a box free on the table of a sim_bridge world
(flexiv_leap: Rizon 4s + LEAP Hand, gravity on); its ground-truth cloud (points + outward normals, box frame at
the box centre, axes as the world's); a thumb-opposition contact set (index + middle on one face, thumb on the
opposite one, ``--contact-height`` above the centre); ``refine_grasp`` (method ``wbr``) with the box's weight as
the target wrench; the palm pose taken into the base frame (refine_grasp answers in the cloud's frame);
``GraspExecutionPlanner.plan`` with the table as the scene cloud and the box as the object cloud (the box yaw of
the cloud frame is searched over ``--yaws``, the first one the planner accepts is executed); every phase's arm and
hand trajectory sampled at the physics rate and commanded as position targets, as the sim's drivers do.
Object trajectory: ``--lift`` up, then ``--shift`` sideways (+y), 20 poses.

Success (per trial): the box centre rose by at least 80 % of the lift during the follow phase, and at the end of
the follow phase (before the release, which drops the box by design) it is within 2 cm / 10 deg of the
trajectory's last pose. Prints one line per trial and a JSON last line (success rate, per-trial outcome).

    python bench/grasp_lift.py [--sizes 0.06x0.06x0.12 ...] [--seeds 0 1] [--robot-z 0.95]
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from contact_common.errors import ContactError
from hand_controller.core.arm.execution import (
    ExecutionConfig,
    GraspExecutionPlanner,
    GraspExecutionRequest,
    matrix_to_pose,
)
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.core.grasp.api import GraspRequest, refine_grasp
from sim_bridge.core.world import SimWorld, WorldSpec

TABLE_Z = 0.75  # the scene's table top [m, world]


def box_cloud(size, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted points + outward normals on a box centred at the origin (box frame, m)."""
    size = np.asarray(size, dtype=float)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]] * 2)
    faces = rng.choice(6, n, p=areas / areas.sum())
    pts = (rng.random((n, 3)) - 0.5) * size
    nrm = np.zeros((n, 3))
    for f in range(6):
        sel = faces == f
        ax, sign = f % 3, (1.0 if f < 3 else -1.0)
        pts[sel, ax] = sign * size[ax] / 2
        nrm[sel, ax] = sign
    return pts, nrm


def scene_file(path: str, size, mass: float, x: float) -> str:
    with open(path, "w") as f:
        f.write("scene: box_lift\ndescription: one box free on the table\ntable: {}\nobjects:\n"
                f"  - {{name: box, type: box, params: {{size_m: [{size[0]}, {size[1]}, {size[2]}], "
                f"mass_kg: {mass}}}, xy: [{x}, 0.0]}}\n")
    return path


def samples(traj, dt: float):
    for t in np.arange(0.0, traj.duration_s + dt, dt):
        yield dict(zip(traj.joint_names, (np.interp(t, traj.times, traj.positions[:, j])
                                          for j in range(len(traj.joint_names))), strict=True))


def trial(size, seed: int, args, planner: GraspExecutionPlanner, tmp: str) -> dict:
    rng = np.random.default_rng(seed)
    out: dict = {"size_m": list(size), "seed": seed}
    spec = WorldSpec(robot="flexiv_leap", scene=scene_file(f"{tmp}/box_{seed}.yaml", size, args.mass, args.box_x),
                     seed=seed, robot_xyz=(-0.62, 0.0, args.robot_z))
    world = SimWorld(spec)
    try:
        T_wb = world.T_world_base
        T_oc = np.eye(4)
        T_oc[2, 3] = size[2] / 2  # the sim's box frame is at its bottom face; the cloud's at its centre

        def centre() -> np.ndarray:
            return np.linalg.inv(T_wb) @ world.scene.get_pose("box") @ T_oc

        pts, nrm = box_cloud(size, 2048, rng)
        hx, z = size[0] / 2, args.contact_height
        wanted = np.array([[hx, 0.012, z], [hx, -0.012, z], [-hx, 0.0, z]])
        contacts = np.array([pts[np.argmin(np.linalg.norm(pts - c, axis=1))] for c in wanted])
        weight = np.array([0.0, 0.0, args.mass * 9.81, 0.0, 0.0, 0.0])
        res = refine_grasp(GraspRequest(points=pts, normals=nrm, hand="leap_hand", contact_points=contacts,
                                        target_wrench=weight, friction=args.friction))
        out.update(refine=res.status, residual=round(float(res.wrench_residual), 4))
        if not res.success:
            return out | {"success": False, "failed": "refine"}
        xs, ys = np.meshgrid(np.arange(0.03, 1.2, 0.01), np.arange(-0.4, 0.4, 0.01))
        table = np.c_[xs.ravel(), ys.ravel(), np.full(xs.size, TABLE_Z - args.robot_z)]
        c0 = centre()
        table = table[np.abs(table[:, :2] - c0[:2, 3]).max(axis=1) > max(size[:2]) / 2 + 0.02]
        q0, _, _ = world.robot_state()
        state = dict(zip(world.joint_names, q0, strict=True))
        plan, reasons = None, []
        for yaw in args.yaws:
            R = np.eye(4)
            R[:3, :3] = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
            T_bo = c0 @ R  # the cloud frame in the base frame
            goal_poses = []
            for k in range(1, 21):
                T = T_bo.copy()
                T[2, 3] += args.lift * min(k, 10) / 10
                T[1, 3] += args.shift * max(0, k - 10) / 10
                goal_poses.append(matrix_to_pose(T))
            request = GraspExecutionRequest(
                robot="flexiv_leap", arm="", palm_pose=matrix_to_pose(T_bo @ res.palm_link_pose),
                hand_joints=dict(zip(res.joint_names, res.joint_positions, strict=True)),
                joint_torques=np.zeros(0), object_start_pose=matrix_to_pose(T_bo),
                object_trajectory=np.array(goal_poses), time_from_start=np.arange(1, 21) * 0.25)
            try:
                plan = planner.plan(request, state, table, object_points=(T_bo[:3, :3] @ pts.T).T + T_bo[:3, 3])
                out["yaw_deg"] = float(yaw)
                break
            except ContactError as exc:
                reasons.append(f"yaw {yaw:g}: {exc.message[:300]}")
        if plan is None:
            return out | {"success": False, "failed": "plan", "reasons": reasons}
        dt = world.timestep_s
        z0 = c0[2, 3]
        for phase in plan.phases:
            arm = list(samples(phase.arm, dt))
            hand = list(samples(phase.hand, dt)) if phase.hand else []
            rise = []
            for i in range(max(len(arm), len(hand))):
                cmd = dict(arm[min(i, len(arm) - 1)])
                if hand:
                    cmd.update(hand[min(i, len(hand) - 1)])
                world.command(cmd)
                world.step()
                if phase.name == "follow" and i % 12 == 0:
                    rise.append(centre()[2, 3] - z0)
            if phase.name == "follow":
                T = centre()
                goal = np.array(goal_poses[-1])
                err = float(np.linalg.norm(T[:3, 3] - goal[:3]))
                R_goal = Rotation.from_quat(goal[3:]).as_matrix()
                # the box is symmetric about z by quarter turns: compare the tilt and the yaw modulo 90 deg
                rel = Rotation.from_matrix(R_goal.T @ T[:3, :3])
                angle = math.degrees(rel.magnitude())
                out.update(max_rise_m=round(float(max(rise)), 4), end_error_m=round(err, 4),
                           end_angle_deg=round(angle, 2))
        lifted = out["max_rise_m"] >= 0.8 * args.lift
        out["success"] = bool(lifted and out["end_error_m"] <= 0.02 and out["end_angle_deg"] <= 10.0)
        if not out["success"]:
            out["failed"] = "lift" if not lifted else "follow"
        return out
    finally:
        world.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["0.06x0.06x0.12", "0.05x0.05x0.12"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--mass", type=float, default=0.1, help="box mass [kg]")
    ap.add_argument("--box-x", type=float, default=-0.2, help="box position on the table [m, world x]")
    ap.add_argument("--robot-z", type=float, default=0.75, help="robot base height [m, world]; the table is 0.75")
    ap.add_argument("--contact-height", type=float, default=0.03, help="contacts above the box centre [m]")
    ap.add_argument("--friction", type=float, default=0.5, help="friction coefficient refine_grasp assumes")
    ap.add_argument("--lift", type=float, default=0.10)
    ap.add_argument("--shift", type=float, default=0.10)
    ap.add_argument("--preshape", type=float, default=0.7, help="ExecutionConfig.preshape_fraction")
    ap.add_argument("--squeeze", type=float, default=0.15, help="ExecutionConfig.squeeze_rad [rad]")
    ap.add_argument("--yaws", nargs="+", type=float, default=[270, 0, 90, 45, 135, 315, 180, 225])
    args = ap.parse_args(argv)
    import tempfile

    planner = GraspExecutionPlanner(ArmKinematics("flexiv_leap"),
                                    ExecutionConfig(preshape_fraction=args.preshape, squeeze_rad=args.squeeze))
    trials = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in args.sizes:
            size = [float(v) for v in s.split("x")]
            for seed in args.seeds:
                t = trial(size, seed, args, planner, tmp)
                trials.append(t)
                print({k: v for k, v in t.items() if k != "reasons"}, file=sys.stderr, flush=True)
                for r in t.get("reasons", []):
                    print("   ", r, file=sys.stderr)
    ok = sum(t["success"] for t in trials)
    print(json.dumps({"bench": "grasp_lift", "trials": len(trials), "success": ok,
                      "success_rate": ok / max(1, len(trials)), "robot_z_m": args.robot_z, "results": trials}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
