"""Arm IK of the palm pose (hand_controller.core.arm.ik): FK-generated targets reached on each arm, unreachable
poses reported with their code, joint limits, scene and self collisions."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from contact_common.errors import ContactError, error_code
from contact_geometry.rotations import xyz_rpy_matrix
from hand_controller.core.arm.ik import ArmKinematics, IKConfig

ARMS = [("flexiv_leap", ""), ("movo", "left"), ("movo", "right")]


@pytest.fixture(scope="module", params=ARMS, ids=[f"{r}-{a or 'arm'}" for r, a in ARMS])
def kin(request) -> ArmKinematics:
    robot, arm = request.param
    return ArmKinematics(robot, arm)


@pytest.fixture(scope="module")
def rizon() -> ArmKinematics:
    return ArmKinematics("flexiv_leap")


def random_free_configs(kin: ArmKinematics, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = kin.configuration({}, rng.uniform(kin.lower, kin.upper))
        if not kin.collisions(q):
            out.append(q)
    return out


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def test_reaches_fk_generated_poses_within_limits(kin):
    for i, q in enumerate(random_free_configs(kin, 12, seed=3)):
        target = kin.palm_pose(q)
        sol = kin.solve(target, seed=i)
        reached = kin.palm_pose(sol.q)  # independent of the solver's own error report
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= 2e-3
        assert rotation_angle(reached, target) <= math.radians(1.0)
        assert np.all(sol.arm_positions >= kin.lower) and np.all(sol.arm_positions <= kin.upper)
        assert not kin.collisions(sol.q)


def test_other_joints_are_held(kin):
    q = random_free_configs(kin, 1, seed=11)[0]
    state = {n: float(v) for n, v in zip(kin.hand_joint_names, np.full(len(kin.hand_joint_names), 0.2), strict=True)}
    sol = kin.solve(kin.palm_pose(q), state)
    moved = np.flatnonzero(np.abs(sol.q - kin.configuration(state)) > 0)
    assert set(moved) <= set(kin._iq.tolist())


def test_hand_root_and_mount_come_from_the_description(rizon):
    assert rizon.hand_root == "palm_lower" and rizon.hand_group == "hand_controller"
    mount = rizon.robot.mounts["flange_to_leap_palm"]
    np.testing.assert_allclose(rizon.mount, xyz_rpy_matrix(mount.xyz, mount.rpy), atol=1e-9)
    movo = ArmKinematics("movo", "right", IKConfig(self_collision_samples=0))
    assert movo.hand_root == "right_gripper_base_link" and movo.hand_group == "right_gripper_controller"


def test_far_pose_is_arm_unreachable(kin):
    target = np.eye(4)
    target[:3, 3] = [3.0, 0.0, 1.0]
    with pytest.raises(ContactError) as err:
        kin.solve(target)
    assert err.value.code == error_code("ARM_UNREACHABLE")
    assert "reach" in err.value.message


def test_unreachable_reported_by_the_search_itself():
    kin = ArmKinematics("flexiv_leap", config=IKConfig(reach_margin_m=math.inf, n_seeds=3, self_collision_samples=0))
    target = np.eye(4)
    target[:3, 3] = [2.0, 0.5, 0.3]
    with pytest.raises(ContactError) as err:
        kin.solve(target)
    assert err.value.code == error_code("ARM_UNREACHABLE")
    assert "3 seeds" in err.value.message and "best" in err.value.message


def test_joint_limits_respected_for_a_pose_beyond_them(rizon):
    # A pose made with joint4 past its upper limit: the solver may find another configuration, never one outside.
    q_arm = np.array([0.3, -0.4, 0.2, rizon.upper[3] + 0.4, 0.1, 0.6, 0.0])
    q = rizon.configuration({}, q_arm)
    target = rizon.palm_pose(q)
    try:
        sol = rizon.solve(target, n_seeds=6)
    except ContactError as exc:
        assert exc.code in (error_code("ARM_UNREACHABLE"), error_code("IN_COLLISION"))
    else:
        assert np.all(sol.arm_positions <= rizon.upper) and np.all(sol.arm_positions >= rizon.lower)


def test_cloud_on_the_arm_is_a_collision(rizon):
    q = random_free_configs(rizon, 1, seed=5)[0]
    pin.framesForwardKinematics(rizon.model, rizon.data, q)
    link4 = rizon.data.oMf[rizon.model.getFrameId("link4")]
    local = np.random.default_rng(0).normal(scale=0.01, size=(200, 3))
    cloud = local @ link4.rotation.T + link4.translation  # around link4's origin, inside its collision hull
    try:
        rizon.set_scene(cloud)
        hits = rizon.collisions(q)
        assert any(c.link_a == "link4" and c.link_b == "scene" for c in hits)
        with pytest.raises(ContactError) as err:
            rizon.solve(rizon.palm_pose(q), {n: v for n, v in zip(rizon.joint_names, rizon.arm_positions(q),
                                                                    strict=True)}, n_seeds=1)
        assert err.value.code == error_code("IN_COLLISION")
        assert "link4" in err.value.message
        # A cloud around the palm: every configuration reaching that pose collides.
        palm = rizon.palm_pose(q)
        rizon.set_scene(palm[:3, 3] + np.random.default_rng(1).normal(scale=0.01, size=(100, 3)))
        with pytest.raises(ContactError) as err:
            rizon.solve(palm, n_seeds=4)
        assert err.value.code == error_code("IN_COLLISION")
    finally:
        rizon.set_scene(None)
    assert not rizon.collisions(q)


def test_self_collision_pairs(kin):
    pairs = kin.checked_pairs
    assert pairs
    for a, b in pairs:
        assert not (kin.is_hand_link(a) and kin.is_hand_link(b)), (a, b)
    assert not kin.collisions(kin.reference_q)
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(60):
        hits += bool(kin.collisions(kin.configuration({}, rng.uniform(kin.lower, kin.upper)), scene=False))
    assert 0 < hits < 60  # random configurations sometimes fold the arm into itself or its body


def test_bad_input(rizon):
    with pytest.raises(ContactError) as err:
        rizon.solve(np.full((4, 4), np.nan))
    assert err.value.code == error_code("INVALID_INPUT")
    skewed = np.eye(4)
    skewed[0, 0] = 2.0
    with pytest.raises(ContactError):
        rizon.solve(skewed)
    with pytest.raises(ContactError) as err:
        ArmKinematics("movo", "middle", IKConfig(self_collision_samples=0))
    assert "left" in err.value.message
    with pytest.raises(ContactError):
        rizon.solve(np.eye(4), {"no_such_joint": 0.0})
    with pytest.raises(ContactError):
        rizon.set_scene(np.array([[0.0, np.nan, 0.0]]))


def test_deterministic_when_seeded(rizon):
    q = random_free_configs(rizon, 1, seed=8)[0]
    target = rizon.palm_pose(q)
    a, b = rizon.solve(target, seed=4), rizon.solve(target, seed=4)
    np.testing.assert_array_equal(a.q, b.q)
