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


# ------------------------------------------------------------------------------------------ hand YAMLs


def test_every_hand_comes_from_its_yaml():
    import yaml

    from contact_description.paths import hand_config_dirs

    files = {p.stem: p for d in hand_config_dirs() if d.is_dir() for p in d.glob("*.yaml")}
    assert set(hands.HAND_NAMES) == {"leap_hand", "allegro_hand", "kg3_gripper", "parallel_gripper"}
    for name in hands.HAND_NAMES:
        assert hands.HAND_SPECS[name] == hands.spec_from_dict(yaml.safe_load(files[name].read_text()))
    assert "leap_hand_dynamixel" in files and "leap_hand_dynamixel" not in hands.HAND_SPECS  # the bus config
    # The grippers have no Python of their own: the module never names them.
    import inspect

    source = inspect.getsource(hands).split('"""', 2)[2]  # past the module docstring
    for word in ("kg3", "parallel", "gripper_finger", "leap", "allegro"):
        assert word not in source.lower(), word


def test_the_loader_is_strict():
    import yaml

    from contact_description.paths import hand_config_dirs

    data = yaml.safe_load(next(d / "parallel_gripper.yaml" for d in hand_config_dirs()
                               if (d / "parallel_gripper.yaml").is_file()).read_text())
    with pytest.raises(ValueError, match="unknown keys"):
        hands.spec_from_dict({**data, "tip_radius": 0.01})
    with pytest.raises(ValueError, match="missing keys"):
        hands.spec_from_dict({k: v for k, v in data.items() if k != "palm_frame"})
    with pytest.raises(ValueError, match="unknown keys"):
        hands.spec_from_dict({**data, "fingers": [{**data["fingers"][0], "tip": "x"}]})
    with pytest.raises(ValueError, match="contact_band_m"):
        hands.spec_from_dict({**data, "contact_band_m": [0.01, 0.0]})
    with pytest.raises(ValueError, match="collision pair"):
        hands.spec_from_dict({**data, "collision_pairs": [["left", "thumb"]]})


def test_a_new_hand_needs_only_a_yaml(tmp_path):
    """A gripper described by a YAML alone (here: the parallel gripper's under a new name, with overridden
    collision spheres and its own contact band) is a full hand: model, fingers, IK (the refinement model of such
    a hand: test/hand_controller/test_wbr.py)."""
    import yaml

    from contact_description.paths import hand_config_dirs

    data = yaml.safe_load(next(d / "parallel_gripper.yaml" for d in hand_config_dirs()
                               if (d / "parallel_gripper.yaml").is_file()).read_text())
    data.update(name="yaml_only_gripper", contact_band_m=[0.0, 0.004],
                collision_spheres={"base_link": [{"centre": [0.0, 0.0, 0.01], "radius": 0.02}]})
    (tmp_path / "yaml_only_gripper.yaml").write_text(yaml.safe_dump(data))
    specs = hands.load_hand_specs([tmp_path])
    assert list(specs) == ["yaml_only_gripper"]
    hand = hands.Hand(specs["yaml_only_gripper"])
    assert set(hand.fingers) == {"left", "right"}
    assert hand.spec.contact_band_m == (0.0, 0.004)
    assert hand.spec.collision_spheres["base_link"] == (hands.SphereSpec((0.0, 0.0, 0.01), 0.02),)
    _, err = hands.solve_finger_ik(hand, "left", hand.tip_positions(hand.open_pose)["left"])
    assert err < 1e-6


@pytest.mark.parametrize(("name", "robot"), [("leap_hand", "flexiv_leap"), ("allegro_hand", "flexiv_allegro"),
                                             ("kg3_gripper", "movo")])
def test_mount_transforms_come_from_the_robot_yamls(name, robot):
    import yaml
    from scipy.spatial.transform import Rotation

    from contact_description.paths import config_path

    t = hands.mount_transform(name, robot)
    assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-9)
    hand = hands.load_hand(name)
    palm = t @ hand.frame_placements(hand.open_pose)[hand.model.getFrameId(hand.spec.palm_frame)]
    config = yaml.safe_load(config_path(robot).read_text())
    mount = next((p["mount"] for p in config["parts"] if p.get("root") == hand.spec.palm_frame and "mount" in p),
                 None)
    if mount is not None:  # the hand is its own part: its palm sits where the robot YAML mounts it
        assert np.allclose(palm[:3, 3], mount["xyz"], atol=1e-9)
        assert np.allclose(palm[:3, :3], Rotation.from_euler("xyz", mount.get("rpy", [0, 0, 0])).as_matrix(),
                           atol=1e-9)
    with pytest.raises(KeyError, match="no mount"):
        hands.mount_transform(name, "no_such_robot")
