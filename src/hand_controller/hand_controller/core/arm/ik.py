"""Arm inverse kinematics of a palm pose, with collision checks against a scene cloud and the robot itself.

:class:`ArmKinematics` is one arm of a robot description (``contact_description.description.load_robot``): a
pinocchio model of the whole assembled robot (the hand's links are part of it, so the hand on the arm moves with
the arm and is collision-checked with it), the arm's controller group and joints, and the hand it carries.

Target: the pose of the **hand root link** (``palm_lower`` of the LEAP Hand, ``palm_link`` of the Allegro,
``<side>_gripper_base_link`` of MOVO's KG-3) in the robot's base frame, as a 4×4 homogeneous matrix (m). The
hand root is found from the description (the deepest link that is an ancestor of every joint of the hand's
controller group), and the IK drives that link's frame of the pinocchio model, so the mount transform between the
arm's end effector and the hand is the assembled URDF's (``RobotDescription.mounts``), never a second copy;
:attr:`ArmKinematics.mount` exposes it (end effector → hand root).

Solver: damped least squares (Levenberg–Marquardt) on the SE(3) log error ``log6(oMpalm⁻¹ · oMtarget)`` with
pinocchio's frame Jacobian (LOCAL) and ``Jlog6``, damping ``λ = λ₀ + w‖e‖²``, steps capped per joint, joint
positions clipped to the URDF limits after every step. Seeds: the given current configuration first, then
uniform random configurations within the limits from ``numpy.random.default_rng(seed)`` (deterministic when
seeded). Success: position error ≤ 2 mm and orientation error ≤ 1° (:class:`IKConfig`). A target farther from the
arm's first joint than the arm can reach (sum of its joint-to-joint distances) fails at once.

Collision checks (coal, through pinocchio's collision model of the URDF's ``<collision>`` geometry, meshes
replaced by their convex hulls):

- **scene**: the scene cloud (robot base frame, without the object being grasped) as a coal ``OcTree``
  (resolution :attr:`IKConfig.scene_resolution_m`, occupied cells are boxes), against every collision geometry
  the arm's joints move (arm links and the hand). Links the arm does not move (the base on its table, MOVO's
  body) are not checked against the scene.
- **self**: the description has no SRDF, so the allowed-collision list is derived automatically, as MoveIt's
  setup assistant does: pairs of geometries of the same or adjacent (parent–child) bodies, pairs both inside the
  hand (finger–finger contact is the grasp refinement's business), pairs in collision at the reference
  configuration (the description's default pose, 0 elsewhere) and pairs in collision in ≥ 95 % of
  :attr:`IKConfig.self_collision_samples` seeded random configurations are not checked; every other pair with at
  least one geometry moved by the arm is.

Errors: :class:`~contact_common.errors.ContactError` ``ARM_UNREACHABLE`` (no seed reaches the pose; the message
gives the best errors), ``IN_COLLISION`` (every configuration that reaches it collides; the message names the
links), ``INVALID_INPUT`` (non-finite or non-rigid target, unknown arm or joint).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from contact_common.errors import ContactError
from contact_description.description import RobotDescription, load_robot


@dataclass(frozen=True)
class IKConfig:
    """Solver and collision settings (SI units)."""

    position_tolerance_m: float = 2e-3          # success: palm position error ≤ this
    orientation_tolerance_rad: float = math.radians(1.0)  # and orientation error ≤ this
    converge_position_m: float = 1e-5           # a seed stops iterating once both errors are below these
    converge_orientation_rad: float = 1e-5
    max_iterations: int = 200                   # per seed
    n_seeds: int = 32                           # the current configuration + random ones
    damping: float = 1e-6                       # λ₀
    damping_error_weight: float = 1e-2          # w in λ = λ₀ + w ‖e‖²
    max_step_rad: float = 0.4                   # largest joint change per iteration
    reach_margin_m: float = 0.02                # slack on the reach bound before failing without iterating
    check_scene: bool = True
    check_self: bool = True
    scene_resolution_m: float = 0.01            # OcTree cell size of the scene cloud
    collision_margin_m: float = 0.0             # geometries closer than this count as colliding
    self_collision_samples: int = 200           # random configurations for the "always colliding" pairs
    self_collision_seed: int = 0


@dataclass(frozen=True)
class IKSolution:
    """A configuration reaching the palm pose. ``q`` is the full pinocchio configuration (every joint of the
    robot, the non-arm joints as given); ``arm_positions`` the arm's joints in ``joint_names`` order (rad)."""

    q: np.ndarray
    joint_names: tuple[str, ...]
    arm_positions: np.ndarray
    position_error_m: float
    orientation_error_rad: float
    iterations: int
    seeds_tried: int


@dataclass(frozen=True)
class Collision:
    """One colliding pair: two links of the robot, or a link and ``"scene"``."""

    link_a: str
    link_b: str

    def __str__(self) -> str:
        return f"{self.link_a} – {self.link_b}"


@dataclass
class _Attempt:
    q: np.ndarray
    pos_err: float
    ang_err: float
    iterations: int
    collisions: list[Collision] = field(default_factory=list)


def _link_tree(urdf_xml: str) -> dict[str, str]:
    """child link → parent link of the URDF."""
    root = ET.fromstring(urdf_xml)
    return {j.find("child").get("link"): j.find("parent").get("link") for j in root.iter("joint")}


def _ancestors(link: str, parent_of: Mapping[str, str]) -> list[str]:
    """``link`` and its ancestors up to the root, in that order."""
    chain = [link]
    while chain[-1] in parent_of:
        chain.append(parent_of[chain[-1]])
    return chain


def resolve_arm(robot: RobotDescription, arm: str = "") -> str:
    """The controller group of ``arm``: a group name with an end effector, a side (``left``/``right``: the group
    starting with it) or empty (the first group with an end effector)."""
    arms = list(robot.end_effectors)
    if not arms:
        raise ContactError("INVALID_INPUT", f"robot {robot.name} has no arm (no end_effectors in its description)")
    if not arm:
        return arms[0]
    if arm in arms:
        return arm
    matches = [g for g in arms if g.startswith(f"{arm}_")]
    if len(matches) == 1:
        return matches[0]
    raise ContactError("INVALID_INPUT", f"robot {robot.name} has no arm {arm!r}; arms: {', '.join(arms)} "
                       "(or their side: left/right)")


class ArmKinematics:
    """One arm of a robot with the hand it carries: forward/inverse kinematics of the hand root link's pose in
    the robot base frame, and collision checks. Not thread-safe (one pinocchio Data per instance)."""

    def __init__(self, robot: RobotDescription | str, arm: str = "", config: IKConfig | None = None):
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.config = config or IKConfig()
        self.arm_group = resolve_arm(self.robot, arm)
        self.model = pin.buildModelFromXML(self.robot.urdf_xml)
        self.data = self.model.createData()
        self.joint_names = self.robot.groups[self.arm_group]
        self._joint_ids = [self.model.getJointId(n) for n in self.joint_names]
        for name, jid in zip(self.joint_names, self._joint_ids, strict=True):
            if jid >= self.model.njoints or self.model.joints[jid].nq != 1 or self.model.joints[jid].nv != 1:
                raise ValueError(f"arm joint {name}: only 1-DoF revolute/prismatic joints are supported")
        self._iq = np.array([self.model.joints[j].idx_q for j in self._joint_ids])
        self._iv = np.array([self.model.joints[j].idx_v for j in self._joint_ids])
        limits = [self.robot.limits[n] for n in self.joint_names]
        self.lower = np.array([lim.lower for lim in limits])
        self.upper = np.array([lim.upper for lim in limits])
        self.velocity_limits = np.array([lim.velocity for lim in limits])
        self._parent_of = _link_tree(self.robot.urdf_xml)
        self.ee_frame = self.robot.end_effectors[self.arm_group]
        self.hand_group, self.hand_root = self._find_hand()
        self._palm_fid = self.model.getFrameId(self.hand_root)
        self._ee_fid = self.model.getFrameId(self.ee_frame)
        self.reference_q = self.configuration({})
        self._reach = self._reach_bound()
        self._build_collision_model()

    # ------------------------------------------------------------------------------------------ description

    def _find_hand(self) -> tuple[str | None, str]:
        """The hand group below the end effector and its root link (the end effector itself when no hand)."""
        joint_parent = {j.get("name"): j.find("parent").get("link")
                        for j in ET.fromstring(self.robot.urdf_xml).iter("joint")}
        for group, joints in self.robot.groups.items():
            if group == self.arm_group or group not in self.robot.fingertips:
                continue
            chains = [_ancestors(joint_parent[j], self._parent_of) for j in joints]
            if not all(self.ee_frame in chain for chain in chains):
                continue
            common = [link for link in chains[0] if all(link in c for c in chains[1:])]
            return group, common[0]
        return None, self.ee_frame

    def is_hand_link(self, link: str) -> bool:
        return self.hand_group is not None and self.hand_root in _ancestors(link, self._parent_of)

    @property
    def hand_joint_names(self) -> tuple[str, ...]:
        return self.robot.groups[self.hand_group] if self.hand_group else ()

    @property
    def mount(self) -> np.ndarray:
        """The hand root's pose in the end-effector frame (4×4, m), from the assembled URDF."""
        q = self.reference_q
        pin.framesForwardKinematics(self.model, self.data, q)
        return (self.data.oMf[self._ee_fid].actInv(self.data.oMf[self._palm_fid])).homogeneous

    def configuration(self, state: Mapping[str, float] | None, arm_positions: Sequence[float] | None = None
                      ) -> np.ndarray:
        """Full pinocchio configuration: ``state`` (joint name → position) where given, else the description's
        default pose, else 0 clipped into the limits; then ``arm_positions`` (arm order) when given."""
        q = pin.neutral(self.model)
        defaults = {j: v for pose in self.robot.default_pose.values() for j, v in pose.items()}
        for name, lim in self.robot.limits.items():
            jid = self.model.getJointId(name)
            value = defaults.get(name, min(max(0.0, lim.lower), lim.upper))
            q[self.model.joints[jid].idx_q] = value
        for name, value in (state or {}).items():
            if not self.model.existJointName(name):
                raise ContactError("INVALID_INPUT", f"joint {name!r} is not a joint of robot {self.robot.name}")
            if not math.isfinite(float(value)):
                raise ContactError("INVALID_INPUT", f"joint {name} position {value} is not finite")
            q[self.model.joints[self.model.getJointId(name)].idx_q] = float(value)
        if arm_positions is not None:
            q[self._iq] = np.asarray(arm_positions, dtype=float)
        return q

    def arm_positions(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q)[self._iq].copy()

    def with_arm(self, q: np.ndarray, arm_positions: Sequence[float]) -> np.ndarray:
        """A copy of full configuration ``q`` with the arm joints at ``arm_positions`` (arm order)."""
        out = np.array(q, dtype=float)
        out[self._iq] = np.asarray(arm_positions, dtype=float)
        return out

    def palm_pose(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the hand root link's pose in the base frame (4×4) at full configuration ``q``."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self._palm_fid).homogeneous.copy()

    def _reach_bound(self) -> float:
        """Upper bound on the distance from the first arm joint's origin to the palm: the sum of the joint-to-
        joint offsets along the arm and of the last joint to the palm frame."""
        first = min(self._joint_ids, key=lambda j: len(self.model.supports[j]))
        chain = [j for j in self.model.supports[self.model.frames[self._palm_fid].parentJoint] if j > 0]
        after = chain[chain.index(first) + 1:]
        reach = sum(float(np.linalg.norm(self.model.jointPlacements[j].translation)) for j in after)
        reach += float(np.linalg.norm(self.model.frames[self._palm_fid].placement.translation))
        self._first_joint = first
        return reach

    # ------------------------------------------------------------------------------------------ IK

    def solve(self, target: np.ndarray, state: Mapping[str, float] | None = None, *, seed: int = 0,
              n_seeds: int | None = None, check_collisions: bool = True) -> IKSolution:
        """A configuration whose hand root link is at ``target`` (4×4 in the base frame).

        ``state``: the current joint positions (name → value); its arm joints are the first seed, its other joints
        are held. ``n_seeds`` overrides :attr:`IKConfig.n_seeds` (1 = the current configuration only). Raises
        ``ARM_UNREACHABLE`` / ``IN_COLLISION`` / ``INVALID_INPUT`` as the module docstring says.
        """
        goal = self._target_se3(target)
        q0 = self.configuration(state)
        return self._solve(goal, q0, seed, self.config.n_seeds if n_seeds is None else int(n_seeds),
                           check_collisions)

    def solve_near(self, target: np.ndarray, q: np.ndarray, *, check_collisions: bool = True) -> IKSolution:
        """One seed only: ``q`` (a full configuration), for following a path continuously."""
        return self._solve(self._target_se3(target), np.asarray(q, dtype=float).copy(), 0, 1, check_collisions)

    def _target_se3(self, target: np.ndarray) -> pin.SE3:
        t = np.asarray(target, dtype=float)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ContactError("INVALID_INPUT", "the palm target must be a finite 4x4 homogeneous matrix")
        r = t[:3, :3]
        if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0 or np.abs(t[3] - [0, 0, 0, 1]).max() > 0:
            raise ContactError("INVALID_INPUT", "the palm target is not a rigid transform (rotation not orthonormal)")
        return pin.SE3(r.copy(), t[:3, 3].copy())

    def _solve(self, goal: pin.SE3, q0: np.ndarray, seed: int, n_seeds: int, check_collisions: bool
               ) -> IKSolution:
        cfg = self.config
        pin.forwardKinematics(self.model, self.data, q0)
        shoulder = self.data.oMi[self._first_joint].translation
        distance = float(np.linalg.norm(goal.translation - shoulder))
        if distance > self._reach + cfg.reach_margin_m:
            raise ContactError("ARM_UNREACHABLE", f"{self.robot.name} {self.arm_group}: the palm target "
                               f"{np.round(goal.translation, 4).tolist()} is {distance:.3f} m from the arm's first "
                               f"joint, beyond its reach of {self._reach:.3f} m")
        rng = np.random.default_rng(seed)
        best: _Attempt | None = None
        collided: _Attempt | None = None
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        for k in range(max(1, n_seeds)):
            q = q0.copy()
            if k > 0:
                q[self._iq] = rng.uniform(lo, hi)
            attempt = self._descend(q, goal)
            if best is None or (attempt.pos_err / cfg.position_tolerance_m + attempt.ang_err
                                / cfg.orientation_tolerance_rad) < (best.pos_err / cfg.position_tolerance_m
                                                                    + best.ang_err / cfg.orientation_tolerance_rad):
                best = attempt
            if attempt.pos_err > cfg.position_tolerance_m or attempt.ang_err > cfg.orientation_tolerance_rad:
                continue
            if check_collisions:
                attempt.collisions = self.collisions(attempt.q)
                if attempt.collisions:
                    collided = collided or attempt
                    continue
            return IKSolution(attempt.q, self.joint_names, self.arm_positions(attempt.q), attempt.pos_err,
                              attempt.ang_err, attempt.iterations, k + 1)
        if collided is not None:
            names = ", ".join(str(c) for c in collided.collisions[:4])
            raise ContactError("IN_COLLISION", f"{self.robot.name} {self.arm_group}: every configuration reaching "
                               f"the palm target collides ({n_seeds} seeds); first one: {names}")
        raise ContactError("ARM_UNREACHABLE", f"{self.robot.name} {self.arm_group}: no configuration reaches the "
                           f"palm target {np.round(goal.translation, 4).tolist()} within "
                           f"{cfg.position_tolerance_m * 1e3:g} mm / {math.degrees(cfg.orientation_tolerance_rad):g} "
                           f"deg ({n_seeds} seeds; best {best.pos_err * 1e3:.1f} mm, "
                           f"{math.degrees(best.ang_err):.2f} deg)")

    def _descend(self, q: np.ndarray, goal: pin.SE3) -> _Attempt:
        cfg, model, data = self.config, self.model, self.data
        pos_err = ang_err = math.inf
        it = 0
        for _ in range(cfg.max_iterations):
            it += 1
            pin.forwardKinematics(model, data, q)
            current = pin.updateFramePlacement(model, data, self._palm_fid)
            i_m_d = current.actInv(goal)
            err = pin.log6(i_m_d).vector
            pos_err = float(np.linalg.norm(i_m_d.translation))
            ang_err = float(np.linalg.norm(pin.log3(i_m_d.rotation)))
            if pos_err <= cfg.converge_position_m and ang_err <= cfg.converge_orientation_rad:
                break
            jac = pin.computeFrameJacobian(model, data, q, self._palm_fid, pin.LOCAL)[:, self._iv]
            jac = pin.Jlog6(i_m_d) @ jac
            lam = cfg.damping + cfg.damping_error_weight * float(err @ err)
            q_arm = q[self._iq]
            free = np.ones(len(q_arm), dtype=bool)
            for _ in range(3):  # joints at a limit that the step pushes further out leave the Jacobian
                jf = jac * free
                dq = jf.T @ np.linalg.solve(jf @ jf.T + lam * np.eye(6), err)
                pinned = ((q_arm <= self.lower + 1e-9) & (dq < 0)) | ((q_arm >= self.upper - 1e-9) & (dq > 0))
                if not (pinned & free).any():
                    break
                free &= ~pinned
            biggest = float(np.abs(dq).max())
            if biggest > cfg.max_step_rad:
                dq *= cfg.max_step_rad / biggest
            q_arm = np.clip(q[self._iq] + dq, self.lower, self.upper)
            if np.abs(q_arm - q[self._iq]).max() < 1e-12:
                break  # pinned at the limits
            q[self._iq] = q_arm
        else:
            pin.forwardKinematics(model, data, q)
            i_m_d = pin.updateFramePlacement(model, data, self._palm_fid).actInv(goal)
            pos_err = float(np.linalg.norm(i_m_d.translation))
            ang_err = float(np.linalg.norm(pin.log3(i_m_d.rotation)))
        return _Attempt(q, pos_err, ang_err, it)

    # ------------------------------------------------------------------------------------------ collisions

    def _build_collision_model(self) -> None:
        cfg = self.config
        geom = pin.buildGeomFromUrdfString(self.model, self.robot.urdf_xml, pin.COLLISION)
        for obj in geom.geometryObjects:
            if isinstance(obj.geometry, coal.BVHModelBase):
                obj.geometry.buildConvexRepresentation(False)
                obj.geometry = obj.geometry.convex
        moved_joints = set(self.model.subtrees[self._first_joint])
        self._geom_links = [self.model.frames[o.parentFrame].name for o in geom.geometryObjects]
        self._moved = [i for i, o in enumerate(geom.geometryObjects) if o.parentJoint in moved_joints]
        parents = self.model.parents
        candidates = []
        for a in self._moved:
            for b in range(geom.ngeoms):
                if b in self._moved and b <= a:
                    continue
                ja, jb = geom.geometryObjects[a].parentJoint, geom.geometryObjects[b].parentJoint
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    continue
                if self.is_hand_link(self._geom_links[a]) and self.is_hand_link(self._geom_links[b]):
                    continue
                candidates.append((min(a, b), max(a, b)))
        for a, b in candidates:
            geom.addCollisionPair(pin.CollisionPair(a, b))
        self.geom_model = geom
        self.geom_data = pin.GeometryData(geom)
        self._set_margins()
        # Allowed collisions: in contact at the reference configuration or (almost) always.
        rng = np.random.default_rng(cfg.self_collision_seed)
        counts = np.zeros(len(candidates))
        colliding_at_reference = self._pair_collisions(self.reference_q)
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        for _ in range(cfg.self_collision_samples):
            q = self.reference_q.copy()
            q[self._iq] = rng.uniform(lo, hi)
            counts += self._pair_collisions(q)
        keep = ~colliding_at_reference
        if cfg.self_collision_samples:
            keep &= counts < 0.95 * cfg.self_collision_samples
        self.allowed_pairs = [(self._geom_links[a], self._geom_links[b])
                              for (a, b), k in zip(candidates, keep, strict=True) if not k]
        geom.removeAllCollisionPairs()
        for (a, b), k in zip(candidates, keep, strict=True):
            if k:
                geom.addCollisionPair(pin.CollisionPair(a, b))
        self.geom_data = pin.GeometryData(geom)
        self._set_margins()
        self._scene: coal.CollisionObject | None = None
        self._scene_request = coal.CollisionRequest()
        self._scene_request.security_margin = cfg.collision_margin_m

    def _set_margins(self) -> None:
        for request in self.geom_data.collisionRequests:
            request.security_margin = self.config.collision_margin_m

    def _pair_collisions(self, q: np.ndarray) -> np.ndarray:
        pin.computeCollisions(self.model, self.data, self.geom_model, self.geom_data, q, False)
        return np.array([r.isCollision() for r in self.geom_data.collisionResults], dtype=bool)

    @property
    def checked_pairs(self) -> list[tuple[str, str]]:
        """The self-collision pairs checked (link names)."""
        return [(self._geom_links[p.first], self._geom_links[p.second]) for p in self.geom_model.collisionPairs]

    def set_scene(self, points: np.ndarray | None) -> None:
        """The scene cloud (N×3, base frame, m; the grasped object left out); None or empty = no scene."""
        if points is None or len(points) == 0:
            self._scene = None
            return
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(pts)):
            raise ContactError("INVALID_INPUT", "the scene cloud has non-finite points")
        tree = coal.makeOctree(np.ascontiguousarray(pts), self.config.scene_resolution_m)
        self._scene = coal.CollisionObject(tree, coal.Transform3s())

    def collisions(self, q: np.ndarray, *, scene: bool | None = None, self_collision: bool | None = None
                   ) -> list[Collision]:
        """Colliding pairs at full configuration ``q``: arm/hand links against the scene, then the self pairs."""
        cfg = self.config
        found: list[Collision] = []
        if self_collision if self_collision is not None else cfg.check_self:
            hits = self._pair_collisions(q)
            for pair, hit in zip(self.geom_model.collisionPairs, hits, strict=True):
                if hit:
                    found.append(Collision(self._geom_links[pair.first], self._geom_links[pair.second]))
        else:
            pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, q)
        if self._scene is not None and (scene if scene is not None else cfg.check_scene):
            for i in self._moved:
                placement = self.geom_data.oMg[i]
                obj = coal.CollisionObject(self.geom_model.geometryObjects[i].geometry,
                                           coal.Transform3s(placement.rotation, placement.translation))
                result = coal.CollisionResult()
                if coal.collide(obj, self._scene, self._scene_request, result):
                    found.append(Collision(self._geom_links[i], "scene"))
        return found
