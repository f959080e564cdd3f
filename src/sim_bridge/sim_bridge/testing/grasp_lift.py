"""Test and benchmark fixture: the grasp-and-lift scenario of a box free on the table (bench/grasp_lift.py and
test/hand_controller/test_sim_grasp_lift.py share it; no node uses it), and :func:`phase_commands`, an execution
plan as per-step joint targets (bench/replay_grasp.py too).

Frames: the *box frame* is at the box centre with the world's axes (the sim's box model frame is at its bottom
face: :func:`centre_offset`); the box cloud, the contacts and the target wrench are in it (refine_grasp answers
in the cloud's frame); the *cloud frame* handed to the planner is the box frame turned by a yaw about z (the box
is symmetric, so the yaw picks which way the hand comes from); poses for the executor are in the robot base
frame. SI units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from contact_common.errors import ContactError
from hand_controller.core.arm.execution import (
    ExecutionPlan,
    GraspExecutionPlanner,
    GraspExecutionRequest,
    Phase,
    matrix_to_pose,
)

TABLE_Z = 0.75  # the table top of the scene below [m, world]
# What works in pybullet (bench/grasp_lift.py): the fingers 70 % closed for the approach; the close target
# 0.08 rad (largest joint) beyond the refined joints along the grasp torques τ = Jᵀ f (the box is carried at
# 0.06-0.12 rad; below, the fingers press too little to lift it; above, the squeeze tips it over while closing);
# SQUEEZE_RAD: the squeeze along pre-shape → grasp, for goals without torques.
PRESHAPE_FRACTION = 0.7
SQUEEZE_RAD = 0.2
TORQUE_SQUEEZE_RAD = 0.08


def scene_yaml(size: Sequence[float], mass_kg: float, x: float, spinning_friction: float = 0.0) -> str:
    """A scene file: the default table, one box of ``size`` [m] at world ``(x, 0)`` on it."""
    return ("scene: box_lift\ndescription: one box free on the table\n"
            f"physics: {{spinning_friction: {spinning_friction}}}\ntable: {{}}\nobjects:\n"
            f"  - {{name: box, type: box, params: {{size_m: [{size[0]}, {size[1]}, {size[2]}], "
            f"mass_kg: {mass_kg}}}, xy: [{x}, 0.0]}}\n")


def centre_offset(size: Sequence[float]) -> np.ndarray:
    """(4, 4) the box frame (centre) in the sim's box model frame (bottom face)."""
    t = np.eye(4)
    t[2, 3] = size[2] / 2
    return t


def box_cloud(size: Sequence[float], n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted points + outward unit normals on the box surface (box frame, m)."""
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


def contacts(points: np.ndarray, size: Sequence[float], height_m: float, fingers: int = 3) -> np.ndarray:
    """A thumb-opposition contact set on the cloud, ``height_m`` above the centre: index + middle (+ ring when
    ``fingers`` is 4) on the +x face, the thumb on the -x face."""
    hx = size[0] / 2
    if fingers == 4:
        wanted = [[hx, 0.02, height_m], [hx, 0.0, height_m], [hx, -0.02, height_m], [-hx, 0.0, height_m]]
    else:
        wanted = [[hx, 0.012, height_m], [hx, -0.012, height_m], [-hx, 0.0, height_m]]
    return np.array([points[np.argmin(np.linalg.norm(points - c, axis=1))] for c in wanted])


def object_trajectory(T_base_cloud: np.ndarray, lift_m: float, shift_m: float, n: int = 20, step_s: float = 0.25
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``n`` poses ``[x y z qx qy qz qw]`` (base frame): up by ``lift_m`` in the first half, then ``shift_m``
    along base +y; their ``time_from_start`` [s]."""
    half = n // 2
    poses = []
    for k in range(1, n + 1):
        t = T_base_cloud.copy()
        t[2, 3] += lift_m * min(k, half) / half
        t[1, 3] += shift_m * max(0, k - half) / (n - half)
        poses.append(matrix_to_pose(t))
    return np.array(poses), np.arange(1, n + 1) * step_s


def table_cloud(robot_z: float, box_xy: np.ndarray, size: Sequence[float]) -> np.ndarray:
    """The table top as a 1 cm grid (base frame), without the box's footprint (+2 cm): the executor's scene."""
    xs, ys = np.meshgrid(np.arange(0.03, 1.2, 0.01), np.arange(-0.4, 0.4, 0.01))
    grid = np.c_[xs.ravel(), ys.ravel(), np.full(xs.size, TABLE_Z - robot_z)]
    return grid[np.abs(grid[:, :2] - box_xy).max(axis=1) > max(size[:2]) / 2 + 0.02]


def yawed(T_base_box: np.ndarray, yaw_deg: float) -> np.ndarray:
    r = np.eye(4)
    r[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    return T_base_box @ r


def choose_yaw(planner: GraspExecutionPlanner, palm_in_box: np.ndarray, hand_joints: dict[str, float],
               T_base_box: np.ndarray, points: np.ndarray, table: np.ndarray, state: dict[str, float],
               yaws: Sequence[float], lift_m: float, shift_m: float, joint_torques: Sequence[float] = ()
               ) -> tuple[float | None, GraspExecutionRequest | None, ExecutionPlan | None, list[str]]:
    """The first yaw of the cloud frame whose grasp the planner accepts (table as the scene, the box as the
    object cloud): ``(yaw, request, plan, reasons of the refused yaws)``. ``palm_in_box``: the refined palm link
    pose in the box frame (refine_grasp's answer, cloud frame = box frame); ``joint_torques``: the grasp's
    τ = Jᵀ f in ``hand_joints`` order [N m], or empty."""
    reasons = []
    for yaw in yaws:
        # The box is symmetric: the same grasp on the box turned by yaw is the grasp in the yawed cloud frame.
        T = yawed(T_base_box, yaw)
        poses, times = object_trajectory(T, lift_m, shift_m)
        request = GraspExecutionRequest(
            robot=planner.kin.robot.name, arm="", palm_pose=matrix_to_pose(T @ palm_in_box), hand_joints=hand_joints,
            joint_torques=np.asarray(joint_torques, dtype=float), object_start_pose=matrix_to_pose(T),
            object_trajectory=poses, time_from_start=times, frame_id="base_link")
        try:
            plan = planner.plan(request, state, table, object_points=(T[:3, :3] @ points.T).T + T[:3, 3])
            return float(yaw), request, plan, reasons
        except ContactError as exc:
            reasons.append(f"yaw {yaw:g}: {exc.message[:300]}")
    return None, None, None, reasons


def pose_error(T: np.ndarray, goal_pose: np.ndarray) -> tuple[float, float]:
    """Position [m] and rotation [deg] of ``T`` (4×4) from ``goal_pose`` ``[x y z qx qy qz qw]``."""
    rot = Rotation.from_matrix(Rotation.from_quat(goal_pose[3:]).as_matrix().T @ T[:3, :3])
    return float(np.linalg.norm(T[:3, 3] - goal_pose[:3])), math.degrees(rot.magnitude())


def tilt_deg(T: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, max(-1.0, float(T[2, 2])))))


def phase_commands(phase: Phase, dt: float) -> list[dict[str, float]]:
    """A phase's arm and hand trajectories sampled every ``dt`` [s] (linear between their points) as joint
    position targets, one dict per physics step: what the sim's drivers command, step by step."""
    trajectories = [t for t in (phase.arm, phase.hand) if t is not None]
    times = np.arange(0.0, max(t.duration_s for t in trajectories) + dt, dt)
    out = [dict() for _ in times]
    for t in trajectories:
        for j, name in enumerate(t.joint_names):
            for step, value in zip(out, np.interp(times, t.times, t.positions[:, j]), strict=True):
                step[name] = float(value)
    return out
