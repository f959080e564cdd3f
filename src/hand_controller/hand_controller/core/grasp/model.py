"""The hand as a floating body for grasp refinement: the shared hand model (:mod:`contact_description.hands`)
with a pinocchio free-flyer root, its fingertip frames and the collision spheres of its links.

Configuration ``q`` (pinocchio's): ``[x, y, z, qx, qy, qz, qw]`` of the hand's URDF root link in the object
frame (metres, unit quaternion xyzw), then the hand's joints in :attr:`GraspHand.joint_names` order (radians or
metres). Velocities / steps ``dq`` (size ``nv = 6 + joints``): the root's linear and angular velocity in its own
frame (pinocchio's free-flyer tangent), then the joints; ``q ⊕ dq`` is ``pin.integrate``. Jacobians are
``LOCAL_WORLD_ALIGNED``: world (object-frame) rows, columns over ``dq``.

Collision spheres (:mod:`.spheres`) are fitted from each link's visual meshes (or given per link in the hand's
YAML, ``collision_spheres``). A finger's tip link (the link of
its tip frame) and any sphere whose centre lies within the tip radius of the tip frame are covered by the
fingertip sphere (centre = tip frame, radius = the hand's tip radius), which the contact-distance band governs,
so they are exempt from the non-penetration constraint; the fingertip sphere still counts for finger–finger
collision.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from contact_description.hands import Hand, load_hand
from hand_controller.core.grasp.spheres import fit_spheres, sample_link_points


@dataclass(frozen=True)
class SphereSet:
    """Collision spheres, all in one array: sphere i belongs to ``frame[i]`` (pinocchio frame id of its link) at
    ``offset[i]`` (link frame, m), radius ``radius[i]`` (m), finger group ``group[i]`` (-1 = palm / static)."""

    frame: np.ndarray  # (m,) int
    offset: np.ndarray  # (m, 3)
    radius: np.ndarray  # (m,)
    group: np.ndarray  # (m,) int, index into GraspHand.finger_names, -1 for the palm
    object_check: np.ndarray  # (m,) bool: constrained against the object (False: covered by a fingertip)
    links: tuple[str, ...]  # (m,) link names


class GraspHand:
    """A hand with a free-flyer root for refinement. Build with :func:`grasp_hand` (memoised)."""

    def __init__(self, hand: Hand) -> None:
        import pinocchio as pin

        self.hand = hand
        self.name = hand.name
        self.model = pin.buildModelFromXML(hand.urdf_xml, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.joint_names: tuple[str, ...] = tuple(self.model.names[2:])
        self.lower = self.model.lowerPositionLimit[7:].copy()
        self.upper = self.model.upperPositionLimit[7:].copy()
        self.tip_radius = float(hand.spec.tip_radius_m)
        self.band = tuple(float(v) for v in hand.spec.contact_band_m)  # sphere-centre distance of a touching tip
        self.finger_names: tuple[str, ...] = tuple(f.name for f in hand.spec.fingers)
        self.tip_frames = np.array([self.model.getFrameId(f.tip_frame) for f in hand.spec.fingers])
        # Joint slices per finger, in v (dq) and q (config) indices.
        self.finger_v: dict[str, np.ndarray] = {}
        self.finger_q: dict[str, np.ndarray] = {}
        for f in hand.spec.fingers:
            ids = [self.model.getJointId(j) for j in f.joints]
            self.finger_v[f.name] = np.array([self.model.joints[i].idx_v for i in ids])
            self.finger_q[f.name] = np.array([self.model.joints[i].idx_q for i in ids])
        self.open_joints = np.array([hand.open_pose[n] for n in self.joint_names])
        self.mid_joints = 0.5 * (self.lower + self.upper)
        self.spheres = self._spheres(hand.spec.collision_spheres)
        self.sphere_frames = np.unique(self.spheres.frame)
        # Each sphere on its frame's parent joint: the offset in that joint's frame and the dq columns that move it.
        parent = np.array([self.model.frames[int(f)].parentJoint for f in self.spheres.frame])
        self._joints = np.unique(parent)
        self._joint_list = [int(j) for j in self._joints]
        self._joint_slot = np.searchsorted(self._joints, parent)
        self._joint_offset = np.array([np.asarray(self.model.frames[int(f)].placement.act(o)) for f, o in
                                       zip(self.spheres.frame, self.spheres.offset)])
        self._support = np.zeros((len(parent), self.nv))
        for i, j in enumerate(parent):
            while j > 0:
                jm = self.model.joints[int(j)]
                self._support[i, jm.idx_v:jm.idx_v + jm.nv] = 1.0
                j = self.model.parents[int(j)]
        # Finger-finger pairs: every sphere pair of two fingers the YAML pairs (default: every pair of different
        # fingers, the reference's index-{middle, ring, thumb}, middle-{ring, thumb}, ring-thumb), tips included.
        g = self.spheres.group
        a, b = np.triu_indices(len(g), 1)
        keep = (g[a] >= 0) & (g[b] >= 0) & (g[a] != g[b])
        if hand.spec.collision_pairs:
            allowed = {frozenset(self.finger_names.index(f) for f in pair) for pair in hand.spec.collision_pairs}
            keep &= np.array([frozenset((int(x), int(y))) in allowed for x, y in zip(g[a], g[b])], dtype=bool)
        self.pairs = np.stack([a[keep], b[keep]], axis=1)

    def _spheres(self, overrides) -> SphereSet:
        import pinocchio as pin

        model = self.model
        link_group: dict[str, int] = {}
        for i, f in enumerate(self.hand.spec.fingers):
            # Every link moved by one of this finger's joints (body frames below its first joint).
            finger_joints = {model.getJointId(j) for j in f.joints}
            for frame in model.frames:
                if frame.type != pin.FrameType.BODY:
                    continue
                j = frame.parentJoint
                while j > 1:
                    if j in finger_joints:
                        link_group[frame.name] = i
                        break
                    j = model.parents[j]
        tip_links = {self._link_of(f.tip_frame) for f in self.hand.spec.fingers}
        frames, offsets, radii, groups, check, links = [], [], [], [], [], []
        for link, meshes in sorted(self.hand.visuals.items()):
            if link in overrides:
                centres = np.array([sp.centre for sp in overrides[link]], dtype=np.float64).reshape(-1, 3)
                rad = np.array([sp.radius for sp in overrides[link]], dtype=np.float64)
            else:
                centres, rad = fit_spheres(sample_link_points(meshes, seed=len(links)))
            fid = model.getFrameId(link)
            for c, r in zip(centres, rad):
                frames.append(fid)
                offsets.append(c)
                radii.append(r)
                groups.append(link_group.get(link, -1))
                check.append(link not in tip_links)
                links.append(link)
        for i, f in enumerate(self.hand.spec.fingers):  # the fingertip spheres
            frames.append(model.getFrameId(f.tip_frame))
            offsets.append(np.zeros(3))
            radii.append(max(self.tip_radius, 0.005))
            groups.append(i)
            check.append(False)
            links.append(f.tip_frame)
        sph = SphereSet(np.array(frames), np.array(offsets), np.array(radii), np.array(groups), np.array(check),
                        tuple(links))
        # Spheres inside a fingertip sphere (at the open pose) are covered by it.
        centres = self.sphere_centres(self.neutral_q(), sph)
        tips = centres[-len(self.finger_names):]
        for i in range(len(frames) - len(self.finger_names)):
            g = sph.group[i]
            if g >= 0 and np.linalg.norm(centres[i] - tips[g]) < self.tip_radius:
                sph.object_check[i] = False
        return sph

    def _link_of(self, frame_name: str) -> str:
        """The body (link) a frame is attached to: itself if it is a link, else the link of its parent joint."""
        import pinocchio as pin

        fr = self.model.frames[self.model.getFrameId(frame_name)]
        if fr.type == pin.FrameType.BODY:
            return fr.name
        for frame in self.model.frames:
            if frame.type == pin.FrameType.BODY and frame.parentJoint == fr.parentJoint:
                return frame.name
        return fr.name

    # ------------------------------------------------------------------------------------------ configurations

    def neutral_q(self, joints: np.ndarray | None = None) -> np.ndarray:
        """Root at the identity, joints = ``joints`` (default: the open pose)."""
        q = np.zeros(self.nq)
        q[6] = 1.0
        q[7:] = self.open_joints if joints is None else joints
        return q

    @staticmethod
    def pose_q(transform: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """q from a root pose (4×4, object frame) and the joint vector."""
        from scipy.spatial.transform import Rotation

        return np.concatenate([transform[:3, 3], Rotation.from_matrix(transform[:3, :3]).as_quat(), joints])

    @staticmethod
    def root_transform(q: np.ndarray) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        t = np.eye(4)
        t[:3, :3] = Rotation.from_quat(q[3:7]).as_matrix()
        t[:3, 3] = q[:3]
        return t

    def integrate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        return pin.integrate(self.model, q, dq)

    # ------------------------------------------------------------------------------------------- kinematics

    def forward(self, q: np.ndarray) -> None:
        """Frame placements at ``q`` (into :attr:`data`)."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def sphere_centres(self, q: np.ndarray, spheres: SphereSet | None = None) -> np.ndarray:
        sph = self.spheres if spheres is None else spheres
        self.forward(q)
        rot = np.array([self.data.oMf[int(f)].rotation for f in sph.frame])
        pos = np.array([self.data.oMf[int(f)].translation for f in sph.frame])
        return pos + np.einsum("mij,mj->mi", rot, sph.offset)

    def tip_positions(self, q: np.ndarray) -> np.ndarray:
        """(fingers, 3) fingertip frame origins (sphere centres) in the object frame."""
        self.forward(q)
        return np.array([self.data.oMf[int(f)].translation for f in self.tip_frames])

    def jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sphere centres (m, 3) and their linear Jacobians (m, 3, nv), world rows, at ``q``: one
        ``computeJointJacobians`` and one ``getFrameJacobian`` per sphere-carrying frame."""
        import pinocchio as pin

        pin.computeJointJacobians(self.model, self.data, q)  # data.J: WORLD-frame spatial columns, data.oMi
        jv, jw = self.data.J[:3], self.data.J[3:]
        oMi = self.data.oMi
        placements = np.array([oMi[j].homogeneous for j in self._joint_list])
        rot, pos = placements[:, :3, :3], placements[:, :3, 3]
        k = self._joint_slot
        centres = pos[k] + np.einsum("mij,mj->mi", rot[k], self._joint_offset)
        # A world point p moves with v_o + ω × p = Jv dq − p × (Jw dq), over the columns of its joint's ancestors.
        p = centres
        cross = np.stack([p[:, 1, None] * jw[2] - p[:, 2, None] * jw[1],
                          p[:, 2, None] * jw[0] - p[:, 0, None] * jw[2],
                          p[:, 0, None] * jw[1] - p[:, 1, None] * jw[0]], axis=1)
        return centres, (jv[None] - cross) * self._support[:, None, :]

    @property
    def tip_sphere_index(self) -> np.ndarray:
        """Indices of the fingertip spheres in :attr:`spheres`, in finger order."""
        n = len(self.finger_names)
        return np.arange(len(self.spheres.frame) - n, len(self.spheres.frame))


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@functools.lru_cache(maxsize=8)
def grasp_hand(name: str) -> GraspHand:
    """The refinement model of hand ``name`` (``contact_description.hands`` names), built once per process.
    Raises KeyError for an unknown hand."""
    return GraspHand(load_hand(name))
