"""A task run's executed grasp, executed again in an in-process simulator and watched step by step.

The run folder keeps the ``execute_grasp`` goal it sent (``requests/``, :mod:`contact_planner.run_requests`). This
builds the run's cell as a ``SimWorld`` (the robot of its summary, ``--scene`` and the summary's seed: the scene the
graph's simulator had after its reset), plans the goal with ``GraspExecutionPlanner`` (the task graph's executor
settings unless overridden) and commands every phase at the physics rate, as the simulator's drivers do. It
follows the object in the palm frame (how far it slips and turns from where it was when the hand had closed) and
the normal force on each of the hand's links that touch it, and draws them over time (``grasp_replay.png`` in the
run folder: the object's height, its slip and turn in the hand, the contact forces; a line per phase). A drop
shows where it happens and which finger let go first; run it again with another ``--preshape`` or
``--torque-squeeze`` to see what that changes. The replay is not the graph (no DDS, no driver timing), so its
figures are close to the run's, not equal.

    python bench/replay_grasp.py runs/<timestamp> --scene tabletop [--object duck] [--hold-s 1.0]

Prints a line per phase and a JSON last line (per phase: height change, slip [m] and turn [deg] in the hand at
its end; held: the object rose with the hand and ended within 2 cm / 10 deg of its pose in the hand).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from contact_common.conversions import pose_to_matrix
from contact_geometry.rotations import matrix_to_quaternion, rotation_angle
from contact_planner.graph_client import perceived_after_motion
from contact_planner.run_requests import load_requests
from hand_controller.core.arm.execution import ExecutionConfig, GraspExecutionPlanner
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.messages import execution_request_from_goal
from sim_bridge.core.world import SimWorld, WorldSpec
from sim_bridge.testing.grasp_lift import phase_commands

# The task graph's executor (config/graphs/task.yaml).
PRESHAPE = 0.7
TORQUE_SQUEEZE_RAD = 0.08


def turn_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(float(rotation_angle(matrix_to_quaternion(a), matrix_to_quaternion(b))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a run folder (runs/<timestamp>)")
    ap.add_argument("--scene", default="kitchen", help="the simulator's scene of the run")
    ap.add_argument("--seed", type=int, default=None, help="the scene's seed (default: the run's)")
    ap.add_argument("--object", default="", help="the simulator's object (default: the run's first sub-task's)")
    ap.add_argument("--preshape", type=float, default=PRESHAPE, help="ExecutionConfig.preshape_fraction")
    ap.add_argument("--torque-squeeze", type=float, default=TORQUE_SQUEEZE_RAD,
                    help="ExecutionConfig.torque_squeeze_rad [rad]")
    ap.add_argument("--hold-s", type=float, default=1.0, help="the last phase held this much longer [s]")
    ap.add_argument("--every", type=float, default=0.02, help="sample period [s]")
    ap.add_argument("--out", type=Path, default=None, help="the plot (default: RUN/grasp_replay.png)")
    args = ap.parse_args(argv)

    try:
        summary = json.loads((args.run / "summary.json").read_text())
        executed = [c for c in load_requests(args.run) if c.service == "execute_grasp"]
    except FileNotFoundError as exc:
        print(f"{args.run}: not a run folder that kept its requests ({exc.filename} is missing)", file=sys.stderr)
        return 2
    if not executed:
        print(f"{args.run}: the run executed no grasp (it ended at {summary.get('failed_stage') or 'no stage'})",
              file=sys.stderr)
        return 2
    goal = executed[-1].request
    label = args.object or summary["subtasks"][0]["object"].split(" (")[0]
    robot = summary.get("robot", "flexiv_leap")
    world = SimWorld(WorldSpec(robot=robot, scene=args.scene,
                               seed=summary.get("seed", 0) if args.seed is None else args.seed))
    try:
        return replay(args, world, goal, label, robot)
    finally:
        world.close()


def replay(args: argparse.Namespace, world: SimWorld, goal, label: str, robot: str) -> int:
    import pybullet as p

    kin = ArmKinematics(robot, goal.arm)
    planner = GraspExecutionPlanner(kin, ExecutionConfig(preshape_fraction=args.preshape,
                                                         torque_squeeze_rad=args.torque_squeeze))
    q0, _, _ = world.robot_state()
    plan = planner.plan(execution_request_from_goal(goal), dict(zip(world.joint_names, q0, strict=True)))
    body = world.scene.object(label).root
    dt = world.timestep_s
    every = max(1, round(args.every / dt))

    def palm_world() -> np.ndarray:
        q, _, _ = world.robot_state()
        return world.T_world_base @ kin.palm_pose(kin.configuration(dict(zip(world.joint_names, q, strict=True))))

    def touching() -> dict[str, float]:
        forces: dict[str, float] = {}
        for c in p.getContactPoints(world.robot_id, body, physicsClientId=world.client):
            link = world.link_names.get(c[3], str(c[3]))
            forces[link] = forces.get(link, 0.0) + c[9]
        return forces

    start = world.scene.get_pose(label)
    z0 = float(start[2, 3])
    rows, boundaries, phases, in_hand0 = [], [], {}, None
    t = 0.0
    for k, phase in enumerate(plan.phases):
        commands = phase_commands(phase, dt)
        if k == len(plan.phases) - 1:
            commands += [commands[-1]] * round(args.hold_s / dt)
        boundaries.append((t, phase.name))
        for i, cmd in enumerate(commands):
            world.command(cmd)
            world.step()
            t += dt
            if i % every:
                continue
            T = world.scene.get_pose(label)
            in_hand = np.linalg.inv(palm_world()) @ T
            if in_hand0 is None and phase.name in ("close", "follow", "release"):
                in_hand0 = in_hand  # where the closed hand holds it
            slip = 0.0 if in_hand0 is None else float(np.linalg.norm(in_hand[:3, 3] - in_hand0[:3, 3]))
            turn = 0.0 if in_hand0 is None else turn_deg(in_hand0, in_hand)
            rows.append((t, float(T[2, 3]) - z0, slip, turn, touching()))
        _, rise, slip, turn, forces = rows[-1]
        phases[phase.name] = {"rise_m": round(rise, 4), "slip_m": round(slip, 4), "turn_deg": round(turn, 1),
                              "touching": sorted(forces)}
        print(f"{phase.name:<9} rise {rise * 100:6.1f} cm  slip {slip * 100:5.1f} cm  turn {turn:5.1f} deg  "
              f"touching {', '.join(f'{n} {f:.1f} N' for n, f in sorted(forces.items())) or 'nothing'}", flush=True)
    # As the task runner's check: the perceived start pose moved with the body, against the planned end pose.
    if goal.object_trajectory.poses:
        final = perceived_after_motion(world.T_world_base, start, world.scene.get_pose(label),
                                       pose_to_matrix(goal.object_start_pose))
        want = pose_to_matrix(goal.object_trajectory.poses[-1])
        end = {"goal_error_m": round(float(np.linalg.norm(final[:3, 3] - want[:3, 3])), 4),
               "goal_error_deg": round(turn_deg(final, want), 1)}
        print(f"end: {end['goal_error_m'] * 100:.1f} cm / {end['goal_error_deg']:.1f} deg from the planned pose")
    else:
        end = {}
    follow = phases.get("follow", {})
    planned = goal.object_trajectory.poses[-1].position.z - goal.object_start_pose.position.z \
        if goal.object_trajectory.poses else planner.config.lift_height_m
    held = bool(follow and follow["rise_m"] >= 0.8 * planned and follow["slip_m"] <= 0.02
                and follow["turn_deg"] <= 10.0)  # in the hand; the end pose (as the check) is in end
    out = args.out or args.run / "grasp_replay.png"
    plot(rows, boundaries, out, f"{label}: {'held' if held else 'not held'}")
    print(json.dumps({"bench": "replay_grasp", "run": str(args.run), "object": label, "held": held,
                      "planned_rise_m": round(planned, 4), **end, "phases": phases, "plot": str(out)}))
    return 0


def plot(rows: list, boundaries: list, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r[0] for r in rows])
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, [r[1] * 100 for r in rows])
    axes[0].set_ylabel("height change [cm]")
    axes[1].plot(t, [r[2] * 100 for r in rows], label="slip [cm]")
    axes[1].plot(t, [r[3] for r in rows], label="turn [deg]")
    axes[1].set_ylabel("in the hand")
    axes[1].legend(loc="upper left")
    links = sorted({name for r in rows for name in r[4]})
    for name in links:
        axes[2].plot(t, [r[4].get(name, 0.0) for r in rows], label=name)
    axes[2].set_ylabel("normal force [N]")
    axes[2].set_xlabel("time [s]")
    if links:
        axes[2].legend(loc="upper left", fontsize=7, ncol=2)
    for ax in axes:
        for start, name in boundaries:
            ax.axvline(start, color="0.7", lw=0.8)
            if ax is axes[0]:
                ax.text(start, ax.get_ylim()[1], f" {name}", va="top", fontsize=7, color="0.4")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
