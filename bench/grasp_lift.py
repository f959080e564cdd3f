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
import sys

import numpy as np

from hand_controller.core.arm.execution import ExecutionConfig, GraspExecutionPlanner
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.core.grasp.api import GraspRequest, refine_grasp
from sim_bridge.core.world import SimWorld, WorldSpec
from sim_bridge.testing import grasp_lift as gl


def trial(size, seed: int, args, planner: GraspExecutionPlanner, tmp: str) -> dict:
    rng = np.random.default_rng(seed)
    out: dict = {"size_m": list(size), "seed": seed}
    path = f"{tmp}/box_{seed}.yaml"
    with open(path, "w") as f:
        f.write(gl.scene_yaml(size, args.mass, args.box_x, args.spinning_friction))
    world = SimWorld(WorldSpec(robot="flexiv_leap", scene=path, seed=seed, robot_xyz=(-0.62, 0.0, args.robot_z)))
    try:
        T_wb, T_oc = world.T_world_base, gl.centre_offset(size)

        def centre() -> np.ndarray:
            return np.linalg.inv(T_wb) @ world.scene.get_pose("box") @ T_oc

        pts, nrm = gl.box_cloud(size, 2048, rng)
        weight = np.array([0.0, 0.0, args.mass * 9.81, 0.0, 0.0, 0.0])
        res = refine_grasp(GraspRequest(points=pts, normals=nrm, hand="leap_hand", target_wrench=weight,
                                        contact_points=gl.contacts(pts, size, args.contact_height, args.fingers),
                                        friction=args.friction))
        out.update(refine=res.status, residual=round(float(res.wrench_residual), 4))
        if not res.success:
            return out | {"success": False, "failed": "refine"}
        c0 = centre()
        q0, _, _ = world.robot_state()
        yaw, request, plan, reasons = gl.choose_yaw(
            planner, res.palm_link_pose, dict(zip(res.joint_names, res.joint_positions, strict=True)), c0, pts,
            gl.table_cloud(args.robot_z, c0[:2, 3], size), dict(zip(world.joint_names, q0, strict=True)),
            args.yaws, args.lift, args.shift, res.joint_torques if args.torque_squeeze > 0 else ())
        if plan is None:
            return out | {"success": False, "failed": "plan", "reasons": reasons}
        out["yaw_deg"] = yaw
        dt, z0 = world.timestep_s, c0[2, 3]
        for phase in plan.phases:
            rise = []
            for i, cmd in enumerate(gl.phase_commands(phase, dt)):
                world.command(cmd)
                world.step()
                if phase.name == "follow" and i % 12 == 0:
                    rise.append(centre()[2, 3] - z0)
            T = centre()
            out.setdefault("phases", {})[phase.name] = {"rise_m": round(float(T[2, 3] - z0), 4),
                                                        "tilt_deg": round(gl.tilt_deg(T), 1)}
            if phase.name == "follow":
                err, angle = gl.pose_error(T, request.object_trajectory[-1])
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
    ap.add_argument("--spinning-friction", type=float, default=0.0, help="the box's (scene physics) [m]")
    ap.add_argument("--fingers", type=int, default=3, choices=(3, 4), help="contacts: 3 or 4 fingers")
    ap.add_argument("--lift", type=float, default=0.10)
    ap.add_argument("--shift", type=float, default=0.10)
    ap.add_argument("--preshape", type=float, default=gl.PRESHAPE_FRACTION, help="ExecutionConfig.preshape_fraction")
    ap.add_argument("--squeeze", type=float, default=gl.SQUEEZE_RAD, help="ExecutionConfig.squeeze_rad [rad]")
    ap.add_argument("--torque-squeeze", type=float, default=gl.TORQUE_SQUEEZE_RAD,
                    help="ExecutionConfig.torque_squeeze_rad [rad]; 0: the goal carries no torques (squeeze_rad)")
    ap.add_argument("--yaws", nargs="+", type=float, default=[270, 0, 90, 45, 135, 315, 180, 225])
    args = ap.parse_args(argv)
    import tempfile

    planner = GraspExecutionPlanner(ArmKinematics("flexiv_leap"),
                                    ExecutionConfig(preshape_fraction=args.preshape, squeeze_rad=args.squeeze,
                                                    torque_squeeze_rad=args.torque_squeeze))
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
