"""contact_description.hands: hand models from URDF (joints and frames by name), open poses, the KG-3 hand-only
URDF, the project's parallel gripper, per-finger IK, and the Allegro hand reserved for evaluation."""

from __future__ import annotations

import numpy as np
import pytest

from contact_description import hands

TRAINABLE = ("leap_hand", "kg3_gripper", "parallel_gripper")


@pytest.mark.parametrize("name", hands.HAND_NAMES)
def test_hands_load_with_named_joints_tips_and_open_pose(name):
    hand = hands.load_hand(name)
    spec = hands.HAND_SPECS[name]
    assert sorted(hand.joint_names) == sorted(j for f in spec.fingers for j in f.joints)
    for finger in spec.fingers:
        assert hand.model.existFrame(finger.tip_frame)
        model_finger = hand.fingers[finger.name]
        assert model_finger.joints == finger.joints and len(model_finger.open_q) == len(finger.joints)
    for joint, value in hand.open_pose.items():
        lo, hi = hand.limits[joint]
        assert lo <= value <= hi
    assert np.isclose(np.linalg.norm(hand.approach), 1.0)


def test_open_poses_are_the_documented_ones():
    assert set(hands.load_hand("leap_hand").open_pose.values()) == {0.0}  # the flat open hand
    allegro = hands.load_hand("allegro_hand").open_pose
    assert allegro["joint_12.0"] == 0.3 and all(v == 0.0 for k, v in allegro.items() if k != "joint_12.0")
    assert set(hands.load_hand("kg3_gripper").open_pose.values()) == {0.0}
    gripper = hands.load_hand("parallel_gripper")
    assert all(gripper.open_pose[j] == gripper.limits[j][1] == 0.045 for j in gripper.joint_names)


def test_kg3_is_the_gripper_subtree_and_loads_in_pybullet(tmp_path):
    import pybullet as pb

    hand = hands.load_hand("kg3_gripper")
    assert hand.root_frame == "right_gripper_base_link"
    assert hand.joint_names == tuple(f"right_gripper_finger{i}_joint" for i in (1, 2, 3))
    assert "shoulder" not in hand.urdf_xml and "BSD-3-Clause" in hand.urdf_xml
    path = hands.hand_urdf_path("kg3_gripper", folder=tmp_path)
    assert path.is_file() and path.parent == tmp_path
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        names = {pb.getJointInfo(body, i, physicsClientId=client)[1].decode()
                 for i in range(pb.getNumJoints(body, physicsClientId=client))}
        assert set(hand.joint_names) <= names
    finally:
        pb.disconnect(client)


def test_parallel_gripper_is_project_authored():
    path = hands.hand_urdf_path("parallel_gripper")
    assert "project-authored" in path.read_text() and "Apache-2.0" in path.read_text()
    assert "project-authored, Apache-2.0" in (path.parent / "SOURCES.md").read_text()
    hand = hands.load_hand("parallel_gripper")
    tips = hand.tip_positions(hand.open_pose)
    assert np.allclose(tips["left"], [0, 0.045, 0.065]) and np.allclose(tips["right"], [0, -0.045, 0.065])


@pytest.mark.parametrize("name", ("leap_hand", "kg3_gripper", "allegro_hand"))
def test_closing_moves_the_tips_along_the_approach(name):
    hand = hands.load_hand(name)
    for finger in hand.fingers.values():
        closed = finger.open_q + 0.5 * (finger.upper - finger.open_q)
        gain = (finger.tip_position(closed) - finger.tip_position(finger.open_q)) @ hand.approach
        assert gain > 0.005, finger.name


@pytest.mark.parametrize("name", TRAINABLE)
def test_ik_reaches_reachable_targets_within_limits(name):
    hand = hands.load_hand(name)
    rng = np.random.default_rng(0)
    for finger in hand.fingers.values():
        errors = []
        for _ in range(20):
            target = finger.tip_position(rng.uniform(finger.lower, finger.upper))
            q, err = hands.solve_finger_ik(hand, finger.name, target)
            assert q.shape == (len(finger.joints),)
            assert np.all(q >= finger.lower) and np.all(q <= finger.upper)
            assert err == pytest.approx(np.linalg.norm(finger.tip_position(q) - target), abs=1e-9)
            errors.append(err)
            # From the open pose, with the joints given by name:
            _, err_named = hands.solve_finger_ik(hand, finger.name, target,
                                                 {j: hand.open_pose[j] for j in finger.joints})
            errors.append(err_named)
        assert np.median(errors) < 5e-4 and np.mean(np.array(errors) < 1e-3) > 0.8, (finger.name, errors)
        far = finger.tip_position(finger.open_q) + 10 * hand.approach  # out of reach: best effort, within limits
        q, err = hands.solve_finger_ik(hand, finger.name, far)
        assert err > 1.0 and np.all(q >= finger.lower) and np.all(q <= finger.upper)


def test_the_allegro_hand_is_evaluation_only():
    assert hands.HAND_SPECS["allegro_hand"].trainable is False
    assert "allegro_hand" not in hands.TRAINABLE_HANDS and set(TRAINABLE) == set(hands.TRAINABLE_HANDS)
    with pytest.raises(hands.HandNotTrainable, match="reserved for evaluation"):
        hands.require_trainable("allegro_hand")
    with pytest.raises(KeyError, match="unknown hand"):
        hands.require_trainable("shadow_hand")
