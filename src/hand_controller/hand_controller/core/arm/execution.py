"""The joint trajectories that execute a refined grasp and carry the object along a planned trajectory.

Input (:class:`GraspExecutionRequest`, the ``contact_interfaces/action/ExecuteGrasp`` goal 1:1): the refined grasp
(the hand root link's pose in the robot base frame at the object's start pose, the finger joints, optionally the
joint torques that realise the contact forces), the object's start pose and its dense trajectory (as
``plan_object_trajectory`` returns it), the arm, and the approach/retreat distances. Poses are
``[x, y, z, qx, qy, qz, qw]`` rows in the base frame (m).

Output (:class:`ExecutionPlan`): per phase one arm and one hand :class:`JointTrajectoryData` (names, positions,
velocities, efforts, times from the phase's start: ``trajectory_msgs/JointTrajectory`` 1:1, accepted by
:func:`hand_controller.core.trajectory.validate_trajectory` against the description's limits). Every phase starts
where the previous one ended and starts and ends at rest; a controller that does not move in a phase holds its
position for the phase's duration (two points).

Phases:

1. ``pre_grasp`` — arm: from the current configuration to the pre-grasp configuration (the palm
   ``approach_distance`` back along the approach direction), collision-free against the scene and, when the
   caller gives it, the object's own cloud, checked at every 0.05 rad of joint motion: the joint-space straight
   line when it is free, else a path of RRT-Connect in joint space (:mod:`.motion`, at most
   ``arm_planning_time_s``; none found is ``IN_COLLISION``); hand: to its pre-shape (``preshape_fraction`` of
   the way from the open pose to the grasp; approach, release and retreat use it too).
2. ``approach`` — arm: the palm on a straight line (every 5 mm / 0.05 rad) to the grasp pose; hand: pre-shape.
   With the object's cloud, every approach configuration farther than ``approach_contact_m`` from the grasp is
   checked against it and the scene: a pre-shaped finger that would hit the object on the way in (and push it
   away before the hand closes) is ``IN_COLLISION``.
3. ``close`` — hand: through the refined joint positions (where every fingertip comes to its contact at the
   same time: a finger that arrives first pushes the object round before the others hold it) on to the close
   target (``squeeze_rad`` beyond them towards the object, or ``torque_squeeze_rad`` along the grasp torques
   when they are given), the torques (``joint_torques``, when
   given; scaled down together where one is over its joint's effort limit) as the efforts of the last point;
   arm: holds.
4. ``follow`` — arm: IK of ``T_object(t) · T_object(start)⁻¹ · T_palm`` (the grasp held fixed relative to the
   object) at every object pose, each solve seeded by the previous solution (one seed: the arm stays on one
   branch), consecutive solutions at most ``max_joint_step_rad`` apart; hand: holds the grasp and its efforts. An
   empty object trajectory lifts the object by ``lift_height_m``.
5. ``release`` — hand: back to the pre-shape; arm: holds.
6. ``retreat`` — arm: the palm on a straight line ``retreat_distance`` back along the approach direction; hand:
   pre-shape.

With ``hold`` (a pick-up: the object stays in the hand) the plan ends with ``follow``: no release, no retreat.

Approach direction: from the palm origin to the centroid of the fingertips with the fingers at the refined
joints (where the object is), in the palm frame; the end effector's z axis when the hand has no fingertips or
they are within 1 cm of the palm origin.

Time parameterisation: ``toppra`` (TOPP-RA, a cubic spline through the joint waypoints, grid points every
``grid_step_rad`` of joint motion, constant acceleration between grid points) within the URDF velocity limits
scaled by ``velocity_scale`` and the acceleration limits of :class:`ExecutionConfig` (URDFs carry none). The
follow phase is slowed down uniformly when the object plan's ``time_from_start`` is longer than the arm's fastest
time (never faster than the planned object motion, never over the limits).

Errors (:class:`~contact_common.errors.ContactError`): ``ARM_UNREACHABLE`` (the grasp pose), ``TRAJECTORY_INFEASIBLE``
(a pre-grasp, approach, follow or retreat pose the arm cannot reach continuously: the message names the phase and
the waypoint index), ``IN_COLLISION`` (the message names the phase, the waypoint and the links), ``INVALID_INPUT``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint

from contact_common.errors import ContactError, error_code
from hand_controller.core.arm.ik import ArmKinematics, IKSolution
from hand_controller.core.arm.motion import free_joint_path, line_collision

toppra.setup_logging("WARNING")

PHASES = ("pre_grasp", "approach", "close", "follow", "release", "retreat")
# Phases in which the fingers close on / hold the object: a finger pressing on it neither reaches its target nor
# comes to rest exactly, so the drivers must not judge the hand's goal there by position or stopped velocity.
GRASPING_PHASES = ("close", "follow")
MAX_OFFSET_M = 1.0  # longest approach / retreat distance a goal may ask for [m] (a 1e300 m one overflowed the IK)
MAX_TORQUE_NM = 1e3  # largest joint torque a goal may give [N m] (anything above is not a hand's torque)


@dataclass(frozen=True)
class ExecutionConfig:
    default_approach_distance_m: float = 0.10
    default_retreat_distance_m: float = 0.10
    lift_height_m: float = 0.10                 # an empty object trajectory: lift straight up by this much
    lift_step_m: float = 0.01
    cartesian_step_m: float = 0.005             # approach / retreat waypoint spacing
    cartesian_rotation_step_rad: float = 0.05
    max_joint_step_rad: float = 0.25            # continuity: largest joint change between consecutive waypoints
    collision_step_rad: float = 0.05            # joint-space line check resolution (pre-grasp)
    velocity_scale: float = 0.5                 # of the URDF velocity limits
    default_velocity: float = 1.0               # [rad/s or m/s] for joints whose URDF gives none
    arm_acceleration: float = 2.0               # [rad/s^2] per arm joint
    hand_acceleration: float = 10.0             # [rad/s^2] per finger joint
    grid_step_rad: float = 0.01                 # TOPP-RA grid: at most this joint change between grid points
    min_hold_s: float = 0.2                     # shortest phase
    # Hand posture of pre-grasp, approach, release and retreat: open + preshape_fraction · (grasp − open). 0 is
    # the open pose; the flat open LEAP hand, carried to a grasp pose, puts its straight fingers through the table
    # and the object, so the approach keeps the fingers partly closed.
    preshape_fraction: float = 0.0
    # Close target beyond the refined joints along the closing direction (pre-shape → grasp), by at most this much
    # per joint [rad]: refined fingertips only touch the surface, so position-controlled fingers commanded exactly
    # there press with (almost) no force; commanded slightly inside the object they squeeze it.
    squeeze_rad: float = 0.0
    # With the grasp's joint torques in the request (refine_grasp's τ = Jᵀ f) and this > 0, the close target lies
    # instead torque_squeeze_rad · τ / max|τ| beyond the refined joints: a blocked finger whose stiff position loop
    # is commanded Δq ∝ τ presses with joint torques ∝ τ, i.e. along its refined contact force (the force
    # distribution the refinement balanced), where a squeeze along pre-shape → grasp pushes each finger by its
    # own travel and may leave one off the object. Capped by the drivers' torque limits.
    torque_squeeze_rad: float = 0.0
    arm_planning_time_s: float = 2.0            # RRT-Connect's budget for a pre-grasp move the line cannot make
    # The approach (pre-shaped hand) is checked against the object's cloud up to this distance from the grasp [m]:
    # the last part of the way the fingertips come to the surface they will touch.
    approach_contact_m: float = 0.01


@dataclass(frozen=True)
class TrajectoryPoint:
    """``trajectory_msgs/JointTrajectoryPoint`` without ROS (what ``validate_trajectory`` reads)."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]
    time_from_start: float


@dataclass(frozen=True)
class JointTrajectoryData:
    """One controller's trajectory of one phase: ``N`` points of ``J`` joints; ``times`` [s] from the phase start,
    ``positions`` [rad or m], ``velocities`` [rad/s or m/s], ``efforts`` [N m or N] or None.
    ``waypoint_indices``: for the follow phase, the point at which each object pose is reached."""

    controller: str
    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray | None = None
    waypoint_indices: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        return float(self.times[-1])

    def points(self) -> list[TrajectoryPoint]:
        eff = self.efforts
        return [TrajectoryPoint(tuple(map(float, self.positions[i])), tuple(map(float, self.velocities[i])), (),
                                () if eff is None or np.isnan(eff[i]).all() else tuple(map(float, eff[i])),
                                float(self.times[i])) for i in range(len(self.times))]


@dataclass(frozen=True)
class Phase:
    name: str
    arm: JointTrajectoryData
    hand: JointTrajectoryData | None


@dataclass(frozen=True)
class ExecutionPlan:
    robot: str
    arm_controller: str
    hand_controller: str | None
    phases: list[Phase]
    approach_direction: np.ndarray        # unit, palm frame
    notes: list[str] = field(default_factory=list)

    @property
    def phase_names(self) -> list[str]:
        return [p.name for p in self.phases]

    def phase(self, name: str) -> Phase:
        return next(p for p in self.phases if p.name == name)


@dataclass(frozen=True)
class GraspExecutionRequest:
    """``ExecuteGrasp`` goal as core types (poses ``[x y z qx qy qz qw]`` in the base frame)."""

    robot: str
    arm: str
    palm_pose: np.ndarray
    hand_joints: Mapping[str, float]
    joint_torques: np.ndarray            # in hand_joints order, or empty
    object_start_pose: np.ndarray
    object_trajectory: np.ndarray        # (N, 7), may be empty
    time_from_start: np.ndarray          # (N,) or empty
    approach_distance_m: float = 0.0     # 0 = the default
    retreat_distance_m: float = 0.0
    dry_run: bool = False
    hold: bool = False                   # end with follow, the object in the hand (no release, no retreat)
    frame_id: str = ""
    object_points: np.ndarray | None = None  # (N, 3) the object at its start pose, or None (not checked)
    scene_points: np.ndarray | None = None   # (M, 3) obstacles, or None (the executor's own scene)


def pose_to_matrix(pose: Sequence[float]) -> np.ndarray:
    p = np.asarray(pose, dtype=float)
    if p.shape != (7,) or not np.all(np.isfinite(p)):
        raise ContactError("INVALID_INPUT", f"a pose must be 7 finite numbers [x y z qx qy qz qw], got {p.tolist()}")
    n = np.linalg.norm(p[3:])
    if abs(n - 1.0) > 1e-3:
        raise ContactError("INVALID_INPUT", f"pose quaternion {p[3:].tolist()} is not unit (norm {n:.4g})")
    return pin.XYZQUATToSE3(np.r_[p[:3], p[3:] / n]).homogeneous


def matrix_to_pose(t: np.ndarray) -> np.ndarray:
    return np.asarray(pin.SE3ToXYZQUAT(pin.SE3(t[:3, :3].copy(), t[:3, 3].copy())), dtype=float)


# ------------------------------------------------------------------------------------------ time parameterisation

def time_parameterise(waypoints: np.ndarray, vmax: np.ndarray, amax: np.ndarray, grid_step: float = 0.01
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """TOPP-RA through joint waypoints ``(N, J)``, at rest at both ends: ``(times, positions, velocities,
    waypoint_point_index)``; the points are the grid points (each waypoint is one of them)."""
    w = np.asarray(waypoints, dtype=float)
    steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
    keep = np.r_[True, steps > 1e-9]
    kept_of = np.cumsum(keep) - 1
    w = w[keep]
    if len(w) == 1:
        return np.zeros(1), w.copy(), np.zeros_like(w), np.zeros(len(keep), dtype=int)
    ss = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))]
    grid, at = [], []
    for k in range(len(w) - 1):
        n = max(1, math.ceil(np.abs(w[k + 1] - w[k]).max() / grid_step))
        at.append(len(grid))
        grid.extend(np.linspace(ss[k], ss[k + 1], n + 1)[:-1])
    at.append(len(grid))
    grid.append(ss[-1])
    grid = np.asarray(grid)
    if len(grid) < 3:  # TOPP-RA needs an interior grid point to accelerate and stop
        grid = np.array([ss[0], 0.5 * (ss[0] + ss[-1]), ss[-1]])
        at = [0, 2]
    path = toppra.SplineInterpolator(ss, w)
    constraints = [toppra.constraint.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1)),
                   toppra.constraint.JointAccelerationConstraint(np.stack([-amax, amax], axis=1))]
    algorithm = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    _, sd, _ = algorithm.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise ContactError("TRAJECTORY_INFEASIBLE", f"TOPP-RA found no time parameterisation "
                           f"({algorithm.problem_data.return_code})")
    sd = np.maximum(sd, 0.0)
    mean = sd[:-1] + sd[1:]
    if np.any(mean <= 0.0):
        raise ContactError("TRAJECTORY_INFEASIBLE", "TOPP-RA stalls on the path (zero path velocity inside it)")
    times = np.r_[0.0, np.cumsum(2.0 * np.diff(grid) / mean)]
    positions = path(grid)
    positions[0], positions[-1] = w[0], w[-1]
    velocities = path(grid, 1) * sd[:, None]
    velocities[0] = velocities[-1] = 0.0
    # TOPP-RA's collocation enforces the limits at the grid points up to its discretisation; the point velocities
    # and the mean velocities between points (what validate_trajectory checks) are made to hold exactly by a
    # uniform slow-down where they are over.
    mean_v = np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None]
    over = max(1.0, float((np.abs(velocities) / vmax).max()), float((mean_v / vmax).max()))
    if over > 1.0:
        times, velocities = times * over, velocities / over
    return times, positions, velocities, np.asarray(at)[kept_of]


# ------------------------------------------------------------------------------------------ planner

class GraspExecutionPlanner:
    """Plans :class:`ExecutionPlan` s for one arm of one robot (reuse it: the kinematic and collision models are
    built once). ``scene_points``: the scene cloud for collision checks (base frame, without the object)."""

    def __init__(self, kinematics: ArmKinematics, config: ExecutionConfig | None = None):
        self.kin = kinematics
        self.config = config or ExecutionConfig()
        robot = self.kin.robot
        cfg = self.config
        self.hand_controller = self.kin.hand_group

        def limits(names: Sequence[str], accel: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            """(velocity, acceleration, (lower, upper) positions) per joint."""
            lim = [robot.limits[n] for n in names]
            v = np.array([x.velocity for x in lim], dtype=float)
            v = np.where(np.isfinite(v) & (v > 0), v, cfg.default_velocity) * cfg.velocity_scale
            bounds = np.array([[x.lower, x.upper] for x in lim], dtype=float).T
            return v, np.full(len(names), accel), bounds

        self._arm_v, self._arm_a, self._arm_bounds = limits(self.kin.joint_names, cfg.arm_acceleration)
        self._hand_v, self._hand_a, self._hand_bounds = limits(self.kin.hand_joint_names, cfg.hand_acceleration)
        self._hand_iq = np.array([self.kin.model.joints[self.kin.model.getJointId(n)].idx_q
                                  for n in self.kin.hand_joint_names], dtype=int)
        self.open_hand = np.array([robot.default_pose.get(self.hand_controller, {}).get(n, 0.0)
                                   for n in self.kin.hand_joint_names])

    # ---------------------------------------------------------------------------------------- inputs

    def _hand_targets(self, request: GraspExecutionRequest) -> tuple[np.ndarray, np.ndarray | None]:
        names = self.kin.hand_joint_names
        given = {str(k): float(v) for k, v in request.hand_joints.items()}
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise ContactError("INVALID_INPUT", f"hand_joints names joints the {self.hand_controller} does not have: "
                               f"{', '.join(unknown)}")
        missing = [n for n in names if n not in given]
        if missing:
            raise ContactError("INVALID_INPUT", f"hand_joints must give every joint of {self.hand_controller}; "
                               f"missing: {', '.join(missing)}")
        q = np.array([given[n] for n in names])
        limits = self.kin.robot.limits
        for n, v in zip(names, q, strict=True):
            if not math.isfinite(v) or not limits[n].contains(v, 1e-9):
                raise ContactError("INVALID_INPUT", f"hand joint {n} = {v} is outside its limits "
                                   f"[{limits[n].lower:g}, {limits[n].upper:g}]")
        torques = np.asarray(request.joint_torques, dtype=float).ravel()
        if torques.size == 0:
            return q, None
        if torques.size != len(given):
            raise ContactError("INVALID_INPUT", f"joint_torques has {torques.size} values for {len(given)} hand joints")
        order = list(given)
        efforts = np.array([torques[order.index(n)] for n in names])
        for n, e in zip(names, efforts, strict=True):
            if not math.isfinite(e) or abs(e) > MAX_TORQUE_NM:
                raise ContactError("INVALID_INPUT", f"joint torque {e} N m of hand joint {n} is not a torque a hand "
                                   f"joint applies (finite, |tau| <= {MAX_TORQUE_NM:g} N m)")
        # The hand cannot press harder than its effort limits: torques over them are scaled down together, which
        # keeps the force distribution the refinement balanced (and the squeeze that follows it).
        caps = np.array([limits[n].effort for n in names], dtype=float)
        over = float(np.max(np.abs(efforts) / np.where(caps > 0, caps, np.inf), initial=0.0))
        return q, efforts / over if over > 1.0 else efforts

    def _object_path(self, request: GraspExecutionRequest, start: np.ndarray) -> tuple[list[np.ndarray], float]:
        poses = np.asarray(request.object_trajectory, dtype=float).reshape(-1, 7)
        times = np.asarray(request.time_from_start, dtype=float).ravel()
        if len(poses) == 0:
            cfg = self.config
            n = max(1, math.ceil(cfg.lift_height_m / cfg.lift_step_m))
            path = []
            for k in range(n + 1):
                t = start.copy()
                t[2, 3] += cfg.lift_height_m * k / n
                path.append(t)
            return path, 0.0
        if len(times) != len(poses):
            raise ContactError("INVALID_INPUT", f"time_from_start has {len(times)} values for {len(poses)} object "
                               "poses")
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
            raise ContactError("INVALID_INPUT", "time_from_start must be finite and non-decreasing")
        return [pose_to_matrix(p) for p in poses], float(times[-1] - times[0])

    def approach_direction(self, hand_q: np.ndarray) -> np.ndarray:
        """Unit approach direction in the palm frame (see the module docstring)."""
        kin = self.kin
        tips = kin.robot.fingertips.get(self.hand_controller or "", ())
        if tips:
            q = kin.reference_q.copy()
            q[self._hand_iq] = hand_q
            pin.framesForwardKinematics(kin.model, kin.data, q)
            palm = kin.data.oMf[kin.model.getFrameId(kin.hand_root)]
            centroid = np.mean([palm.actInv(kin.data.oMf[kin.model.getFrameId(t)]).translation for t in tips], axis=0)
            if np.linalg.norm(centroid) > 0.01:
                return centroid / np.linalg.norm(centroid)
        return np.linalg.inv(kin.mount)[:3, :3] @ np.array([0.0, 0.0, 1.0])

    # ---------------------------------------------------------------------------------------- plan

    def plan(self, request: GraspExecutionRequest, start_state: Mapping[str, float] | None = None,
             scene_points: np.ndarray | None = None, seed: int = 0,
             object_points: np.ndarray | None = None) -> ExecutionPlan:
        """The phases of the request from ``start_state`` (joint name → position; missing joints at the
        description's default pose). ``object_points``: the object's cloud at its start pose (base frame, m),
        optional; when given, the pre-grasp line is checked against it too (the arm and the open hand must not
        sweep through the object on the way to the pre-grasp pose). Raises ContactError as the module docstring
        says. The request's own clouds (``scene_points``, ``object_points``), when it has them, come first."""
        kin, cfg = self.kin, self.config
        scene_points = request.scene_points if request.scene_points is not None else scene_points
        object_points = object_points if object_points is not None else request.object_points
        palm = pose_to_matrix(request.palm_pose)
        obj0 = pose_to_matrix(request.object_start_pose)
        hand_q, efforts = self._hand_targets(request)
        for name, value in (("approach_distance", request.approach_distance_m),
                            ("retreat_distance", request.retreat_distance_m)):
            if not (math.isfinite(value) and 0 <= value <= MAX_OFFSET_M):
                raise ContactError("INVALID_INPUT", f"{name} {value} m must be in [0, {MAX_OFFSET_M:g}] m (0 = the "
                                   "default)")
        approach_d = request.approach_distance_m or cfg.default_approach_distance_m
        retreat_d = request.retreat_distance_m or cfg.default_retreat_distance_m
        objects, planned_s = self._object_path(request, obj0)
        kin.set_scene(scene_points)

        q_start = kin.configuration(start_state)
        hand_start = q_start[self._hand_iq].copy()
        direction = self.approach_direction(hand_q)
        # Grasp configuration: every seed (current configuration first), the hand at its grasp joints.
        grasp_state = dict(start_state or {})
        grasp_state.update(zip(kin.hand_joint_names, hand_q, strict=True))
        grasp = kin.solve(palm, grasp_state, seed=seed)
        # Approach, solved backwards from the grasp (same IK branch), the hand open.
        q_grasp_open = grasp.q.copy()
        preshape = self.preshape(hand_q)
        close_q = self.squeezed(hand_q, preshape, efforts)
        q_grasp_open[self._hand_iq] = preshape
        pre_palm = self._offset(palm, -approach_d, direction)
        approach = self._cartesian("approach (counted from the grasp)", palm, pre_palm, q_grasp_open)[::-1]
        q_pre = approach[0]
        if object_points is not None and len(object_points):
            kin.set_scene(np.vstack([np.asarray(object_points, dtype=float).reshape(-1, 3),
                                     np.zeros((0, 3)) if scene_points is None else
                                     np.asarray(scene_points, dtype=float).reshape(-1, 3)]))
            pre_path = self._free_path("pre_grasp", q_start, q_pre, preshape, seed)
            self._check_approach(approach)
            kin.set_scene(scene_points)
        else:
            pre_path = self._free_path("pre_grasp", q_start, q_pre, preshape, seed)
        # Follow: the palm fixed relative to the object.
        rel = np.linalg.inv(obj0) @ palm
        follow = [grasp.q]  # the follow phase starts where the close phase ended; then one point per object pose
        for i, obj in enumerate(objects):
            follow.append(self._step("follow", i, obj @ rel, follow[-1]))

        arm = self._arm_trajectory
        hand = self._hand_trajectory
        phases = []
        a = arm(pre_path)
        phases.append(Phase("pre_grasp", a, hand([hand_start, preshape], min_s=a.duration_s)))
        phases[-1] = self._sync(phases[-1])
        a = arm(approach)
        phases.append(Phase("approach", a, hand([preshape], min_s=a.duration_s)))
        h = hand([preshape, hand_q, close_q], final_effort=efforts)
        phases.append(self._sync(Phase("close", arm([grasp.q], min_s=h.duration_s), h)))
        a = arm(follow, min_s=planned_s, waypoints=True)
        a = JointTrajectoryData(a.controller, a.joint_names, a.times, a.positions, a.velocities, None,
                                a.waypoint_indices[1:])
        phases.append(Phase("follow", a, hand([close_q], min_s=a.duration_s, hold_effort=efforts)))
        notes = [f"grasp IK: {grasp.seeds_tried} seed(s), {grasp.position_error_m * 1e3:.3f} mm, "
                 f"{math.degrees(grasp.orientation_error_rad):.3f} deg"]
        if request.hold:
            return ExecutionPlan(kin.robot.name, kin.arm_group, self.hand_controller, phases, direction,
                                 [*notes, "hold: the object stays in the hand (no release, no retreat)"])
        h = hand([close_q, preshape])
        phases.append(self._sync(Phase("release", arm([follow[-1]], min_s=h.duration_s), h)))
        q_end = follow[-1].copy()
        q_end[self._hand_iq] = preshape
        held = kin.palm_pose(follow[-1])
        a = arm(self._cartesian("retreat", held, self._offset(held, -retreat_d, direction), q_end))
        phases.append(Phase("retreat", a, hand([preshape], min_s=a.duration_s)))
        return ExecutionPlan(kin.robot.name, kin.arm_group, self.hand_controller, phases, direction, notes)

    def preshape(self, hand_q: np.ndarray) -> np.ndarray:
        """The approach / release posture of a grasp (``ExecutionConfig.preshape_fraction``)."""
        return self.open_hand + self.config.preshape_fraction * (np.asarray(hand_q, dtype=float) - self.open_hand)

    def squeezed(self, hand_q: np.ndarray, preshape: np.ndarray, torques: np.ndarray | None = None) -> np.ndarray:
        """The close target, within the joint limits: with ``torques`` (hand joint order, N m) and
        ``torque_squeeze_rad`` > 0, ``hand_q`` + ``torque_squeeze_rad`` · τ / max|τ|; otherwise ``hand_q`` moved
        on along pre-shape → grasp by ``squeeze_rad`` (largest joint change)."""
        hand_q = np.asarray(hand_q, dtype=float)
        cfg = self.config
        if torques is not None and cfg.torque_squeeze_rad > 0.0 and float(np.abs(torques).max()) > 1e-9:
            step, size = np.asarray(torques, dtype=float), cfg.torque_squeeze_rad
        else:
            step, size = hand_q - preshape, cfg.squeeze_rad
        span = float(np.abs(step).max())
        if size <= 0.0 or span < 1e-9:
            return hand_q.copy()
        return np.clip(hand_q + size * step / span, *self._hand_bounds)

    @staticmethod
    def _offset(palm: np.ndarray, distance: float, direction_palm: np.ndarray) -> np.ndarray:
        out = palm.copy()
        out[:3, 3] += distance * (palm[:3, :3] @ direction_palm)
        return out

    def _step(self, phase: str, index: int, target: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """IK of one path pose seeded by the previous solution, with the continuity check."""
        try:
            sol: IKSolution = self.kin.solve_near(target, q_prev)
        except ContactError as exc:
            code = "IN_COLLISION" if exc.code == error_code("IN_COLLISION") else "TRAJECTORY_INFEASIBLE"
            raise ContactError(code, f"{phase}: waypoint {index}: {exc.message}") from None
        jump = np.abs(sol.arm_positions - self.kin.arm_positions(q_prev))
        if jump.max() > self.config.max_joint_step_rad:
            j = int(np.argmax(jump))
            raise ContactError("TRAJECTORY_INFEASIBLE", f"{phase}: waypoint {index}: joint {self.kin.joint_names[j]} "
                               f"jumps {jump[j]:.3f} rad from the previous waypoint (continuity limit "
                               f"{self.config.max_joint_step_rad:g} rad; near a singularity or a joint limit)")
        return sol.q

    def _cartesian(self, phase: str, a: np.ndarray, b: np.ndarray, q_a: np.ndarray) -> list[np.ndarray]:
        """Configurations along the straight palm line a → b (screw interpolation), starting at ``q_a``."""
        cfg = self.config
        sa, sb = pin.SE3(a[:3, :3].copy(), a[:3, 3].copy()), pin.SE3(b[:3, :3].copy(), b[:3, 3].copy())
        delta = pin.log6(sa.actInv(sb)).vector
        n = max(1, math.ceil(max(np.linalg.norm(b[:3, 3] - a[:3, 3]) / cfg.cartesian_step_m,
                                 np.linalg.norm(delta[3:]) / cfg.cartesian_rotation_step_rad)))
        path = [q_a]
        for k in range(1, n + 1):
            target = (sa * pin.exp6(delta * k / n)).homogeneous
            path.append(self._step(phase, k, target, path[-1]))
        return path

    def _check_approach(self, approach: Sequence[np.ndarray]) -> None:
        """The pre-shaped hand must not run into the object on its way in: every approach configuration but those
        within ``approach_contact_m`` of the grasp is checked against the scene set now (object + obstacles)."""
        kin, cfg = self.kin, self.config
        end = kin.palm_pose(approach[-1])[:3, 3]
        for k, q in enumerate(approach):
            left = float(np.linalg.norm(kin.palm_pose(q)[:3, 3] - end))
            if left <= cfg.approach_contact_m:
                break
            hits = kin.collisions(q, self_collision=False)
            if hits:
                raise ContactError("IN_COLLISION", f"approach: waypoint {k}: the pre-shaped hand runs into the "
                                   f"object or the scene {left * 1e3:.0f} mm before the grasp: "
                                   f"{', '.join(map(str, hits[:4]))}")

    def _free_path(self, phase: str, qa: np.ndarray, qb: np.ndarray, hand: np.ndarray, seed: int
                   ) -> list[np.ndarray]:
        """Full configurations from ``qa`` to ``qb`` (the hand at ``hand``), collision-free (:mod:`.motion`)."""
        kin, cfg = self.kin, self.config
        template = qa.copy()
        template[self._hand_iq] = hand

        def full(arm_q: np.ndarray) -> np.ndarray:
            return kin.with_arm(template, arm_q)

        def free(arm_q: np.ndarray) -> bool:
            return not kin.collisions(full(arm_q))

        a, b = kin.arm_positions(qa), kin.arm_positions(qb)
        try:
            path = free_joint_path(free, a, b, kin.lower, kin.upper, resolution_rad=cfg.collision_step_rad,
                                   time_s=cfg.arm_planning_time_s, seed=seed)
        except ContactError as exc:
            k = line_collision(free, a, b, cfg.collision_step_rad)
            n = max(1, math.ceil(np.abs(b - a).max() / cfg.collision_step_rad))
            hits = kin.collisions(full(a + (b - a) * (k / n))) if k is not None else []
            raise ContactError("IN_COLLISION", f"{phase}: the joint-space line to the pre-grasp configuration "
                               f"collides at {k}/{n}: {', '.join(map(str, hits[:4]))}; {exc.message}") from None
        out = [full(q) for q in path]
        out[0], out[-1] = qa, qb
        return out

    # ---------------------------------------------------------------------------------------- trajectories

    def _arm_trajectory(self, configs: Sequence[np.ndarray], *, min_s: float = 0.0, waypoints: bool = False
                        ) -> JointTrajectoryData:
        qs = np.array([self.kin.arm_positions(q) for q in configs])
        return self._trajectory(self.kin.arm_group, self.kin.joint_names, qs, self._arm_v, self._arm_a,
                                self._arm_bounds, min_s, waypoints=waypoints)

    def _hand_trajectory(self, qs: Sequence[np.ndarray], *, min_s: float = 0.0, final_effort=None, hold_effort=None
                         ) -> JointTrajectoryData | None:
        if self.hand_controller is None:
            return None
        traj = self._trajectory(self.hand_controller, self.kin.hand_joint_names, np.array(qs), self._hand_v,
                                self._hand_a, self._hand_bounds, min_s)
        effort = hold_effort if hold_effort is not None else final_effort
        if effort is None:
            return traj
        efforts = np.full(traj.positions.shape, np.nan)
        if hold_effort is not None:
            efforts[:] = effort
        else:
            efforts[-1] = effort
        return JointTrajectoryData(traj.controller, traj.joint_names, traj.times, traj.positions, traj.velocities,
                                   efforts, traj.waypoint_indices)

    def _trajectory(self, controller: str, names: tuple[str, ...], qs: np.ndarray, vmax: np.ndarray,
                    amax: np.ndarray, bounds: np.ndarray, min_s: float, *, waypoints: bool = False
                    ) -> JointTrajectoryData:
        times, pos, vel, at = time_parameterise(qs, vmax, amax, self.config.grid_step_rad)
        # The spline through waypoints on a joint limit (IK clamps to it) overshoots it by a hair between them.
        pos = np.clip(pos, *bounds)
        duration = max(float(times[-1]), float(min_s), self.config.min_hold_s)
        if len(times) == 1:  # no motion: hold for the duration
            times, pos, vel = np.array([0.0, duration]), np.repeat(pos, 2, axis=0), np.zeros((2, len(names)))
            at = np.zeros(len(qs), dtype=int)
        elif duration > times[-1]:
            scale = duration / times[-1]
            times, vel = times * scale, vel / scale
        return JointTrajectoryData(controller, tuple(names), times, pos, vel, None, at if waypoints else None)

    def _sync(self, phase: Phase) -> Phase:
        """Both controllers of a phase last as long as the slower one (the faster one is slowed uniformly)."""
        if phase.hand is None:
            return phase
        duration = max(phase.arm.duration_s, phase.hand.duration_s)

        def stretch(t: JointTrajectoryData) -> JointTrajectoryData:
            if t.duration_s >= duration:
                return t
            s = duration / t.duration_s
            return JointTrajectoryData(t.controller, t.joint_names, t.times * s, t.positions, t.velocities / s,
                                       t.efforts, t.waypoint_indices)

        return Phase(phase.name, stretch(phase.arm), stretch(phase.hand))
