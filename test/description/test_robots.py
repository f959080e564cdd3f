"""contact_description: every part and assembly loads in pybullet and pinocchio, and the assemblies are what
their YAMLs say.

- parts and assemblies load in pybullet (DIRECT, fixed base) and pinocchio (model + collision/visual geometry);
- the movable joints are exactly the YAML groups, by name, in both;
- fingertip / end-effector positions agree between pybullet and pinocchio for random configurations (joints
  mapped by name) to 1e-6 m;
- each hand sits on the flange at the mount transform, the MOVO arms at the published offsets;
- the mirrored MOVO arm is the mirror image of the right one for mirrored joint values;
- generated URDFs load from a copy elsewhere with the working directory elsewhere;
- the package never points at the shared folder it was copied from.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
import yaml

from contact_description import assembly, description, paths
from contact_geometry.rotations import matrix_to_rpy, rpy_to_matrix, xyz_rpy_matrix

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "robots"
ASSEMBLIES = ("flexiv_leap", "flexiv_allegro", "movo")
HANDS = {"flexiv_leap": ("flange_to_leap_palm", "flange", "palm_lower"),
         "flexiv_allegro": ("flange_to_allegro_palm", "flange", "palm_link")}
TOL_M = 1e-6
N_RANDOM = 20


@pytest.fixture(scope="module")
def robots(tmp_path_factory) -> dict[str, description.RobotDescription]:
    cache = tmp_path_factory.mktemp("urdf_cache")
    return {name: description.load_robot(CONFIG / f"{name}.yaml", cache_dir=cache) for name in ASSEMBLIES}


# ------------------------------------------------------------------------------------------------ helpers

class Bullet:
    """One DIRECT pybullet client with one robot loaded with a fixed base; frames by link name."""

    def __init__(self, urdf: Path):
        self.client = pb.connect(pb.DIRECT)
        self.body = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=self.client)
        self.root = pb.getBodyInfo(self.body, physicsClientId=self.client)[0].decode()
        self.joints: dict[str, int] = {}
        self.links: dict[str, int] = {self.root: -1}
        for i in range(pb.getNumJoints(self.body, physicsClientId=self.client)):
            info = pb.getJointInfo(self.body, i, physicsClientId=self.client)
            self.links[info[12].decode()] = i
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                self.joints[info[1].decode()] = i

    def set(self, q: dict[str, float]) -> None:
        for name, value in q.items():
            pb.resetJointState(self.body, self.joints[name], value, physicsClientId=self.client)

    def pose(self, link: str) -> np.ndarray:
        """The URDF link frame in the world (the root link frame is the world origin with a fixed base)."""
        index = self.links[link]
        if index == -1:
            return np.eye(4)
        state = pb.getLinkState(self.body, index, computeForwardKinematics=True, physicsClientId=self.client)
        t = np.eye(4)
        t[:3, :3] = np.reshape(pb.getMatrixFromQuaternion(state[5]), (3, 3))
        t[:3, 3] = state[4]
        return t

    def close(self) -> None:
        pb.disconnect(self.client)


@contextlib.contextmanager
def bullet(urdf: Path):
    sim = Bullet(urdf)
    try:
        yield sim
    finally:
        sim.close()


class Pin:
    """A pinocchio model; configurations and frames by name."""

    def __init__(self, urdf: Path):
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        self.joints = [n for n in self.model.names[1:] if self.model.joints[self.model.getJointId(n)].nq > 0]

    def set(self, q: dict[str, float]) -> None:
        vector = pin.neutral(self.model)
        for name, value in q.items():
            joint = self.model.joints[self.model.getJointId(name)]
            assert joint.nq == 1, f"{name}: nq={joint.nq}"
            vector[joint.idx_q] = value
        pin.framesForwardKinematics(self.model, self.data, vector)

    def pose(self, link: str) -> np.ndarray:
        frame = self.model.getFrameId(link, pin.BODY)
        assert frame < len(self.model.frames), f"no body frame {link}"
        return self.data.oMf[frame].homogeneous


def random_configuration(limits: dict[str, description.JointLimit], rng: np.random.Generator) -> dict[str, float]:
    q = {}
    for name, limit in limits.items():
        lower = limit.lower if math.isfinite(limit.lower) else -math.pi
        upper = limit.upper if math.isfinite(limit.upper) else math.pi
        q[name] = float(rng.uniform(lower, upper))
    return q


def part_limits(urdf: Path) -> dict[str, description.JointLimit]:
    return description.joint_limits(assembly.parse_urdf(urdf))


def load_everywhere(urdf: Path, package_dirs: list[str] | None = None) -> None:
    """Loads in pybullet and in pinocchio (model, collision and visual geometry), every mesh found."""
    with bullet(urdf) as sim:
        assert sim.body >= 0
    model = pin.buildModelFromUrdf(str(urdf))
    n_elements = {kind: sum(1 for _ in ET.parse(urdf).getroot().iter(kind)) for kind in ("collision", "visual")}
    for kind, gtype in (("collision", pin.GeometryType.COLLISION), ("visual", pin.GeometryType.VISUAL)):
        geometry = pin.buildGeomFromUrdf(model, str(urdf), gtype, package_dirs=package_dirs or [])
        assert geometry.ngeoms == n_elements[kind], f"{urdf.name}: {kind} {geometry.ngeoms} != {n_elements[kind]}"


# ------------------------------------------------------------------------------------------------ the package

def test_parts_are_listed_and_found_without_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    parts = paths.available_parts()
    assert {"leap_hand_right", "allegro_hand_right", "flexiv_rizon4s", "movo_jaco7_kg3", "movo_body"} <= set(parts)
    for name, path in parts.items():
        assert path == paths.urdf_path(name) and path.is_file() and path.is_absolute()
        assert path.is_relative_to(paths.package_dir())
    assert (paths.robots_dir() / "SOURCES.md").is_file()
    with pytest.raises(KeyError, match="unknown robot part"):
        paths.urdf_path("no_such_robot")
    assert set(ASSEMBLIES) <= set(paths.available_robots())
    assert paths.config_path("movo") == (CONFIG / "movo.yaml").resolve()


def test_licences_and_provenance_travel_with_the_models():
    for folder in ("leap_hand_right", "allegro_hand_right", "flexiv_rizon4s", "movo_jaco7_kg3"):
        assert list((paths.robots_dir() / folder).glob("LICENSE-*.txt")), folder
    for path in paths.available_parts().values():
        assert "Source" in (assembly.provenance(path) or "") or "published numbers" in assembly.provenance(path)


def test_the_package_never_references_the_shared_folder():
    needle = ("/work/" + "shared").encode()  # split so that this file does not match itself
    roots = [ROOT / "src" / "contact_description", CONFIG]
    offenders = [p for r in roots for p in r.rglob("*") if p.is_file() and needle in p.read_bytes()]
    assert not offenders
    for robot in ASSEMBLIES:
        text = (CONFIG / f"{robot}.yaml").read_text()
        assert "shared/robots" not in text


@pytest.mark.parametrize("name", ASSEMBLIES)
def test_load_by_name_uses_the_repository_config(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    robot = description.load_robot(name, cache_dir=tmp_path / "cache")
    assert robot.source == (CONFIG / f"{name}.yaml").resolve()
    assert robot.urdf_path.is_file() and robot.urdf_path.read_text() == robot.urdf_xml
    for mesh in assembly.mesh_paths(assembly.from_xml(robot.urdf_xml)):
        assert Path(mesh).is_absolute() and Path(mesh).is_file(), mesh
        assert Path(mesh).is_relative_to(paths.package_dir()), mesh


def test_the_package_under_pytest_is_the_real_one():
    # No folder of the test tree is named like this package (test/description/, not test/contact_description/),
    # so the name resolves to the package itself, not to a namespace package made of a test folder.
    import contact_description as cd

    assert cd.__file__ is not None
    assert Path(cd.__file__).resolve().parent == paths.package_dir()
    assert cd.load_robot is description.load_robot


def test_public_api_in_a_plain_interpreter(tmp_path):
    # The top-level API as an installed package sees it: in a plain interpreter, working directory elsewhere and
    # without CONTACT_ROOT (the source tree is found by itself).
    code = (
        "import contact_description as cd\n"
        f"robot = cd.load_robot('flexiv_leap', cache_dir={str(tmp_path / 'cache')!r})\n"
        "assert robot.urdf_path.is_file() and robot.groups['arm_controller'][0] == 'joint1'\n"
        "assert cd.urdf_path('leap_hand_right').is_relative_to(cd.robots_dir())\n"
        "print(sorted(cd.available_robots()), sorted(cd.available_parts()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("CONTACT_ROOT", paths.CONFIG_PATH_ENV)}
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "'flexiv_leap'" in result.stdout and "'movo_body'" in result.stdout


# ------------------------------------------------------------------------------------------------ loading

@pytest.mark.parametrize("part", sorted(paths.available_parts()))
def test_part_loads_in_pybullet_and_pinocchio(part):
    path = paths.urdf_path(part)
    load_everywhere(path, package_dirs=[str(path.parent)])


@pytest.mark.parametrize("name", ASSEMBLIES)
def test_assembly_loads_in_pybullet_and_pinocchio(robots, name):
    load_everywhere(robots[name].urdf_path)


@pytest.mark.parametrize("name", ASSEMBLIES)
def test_joints_are_exactly_the_yaml_groups(robots, name):
    robot = robots[name]
    config = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())
    assert {g: list(js) for g, js in robot.groups.items()} == config["groups"]
    grouped = [j for js in config["groups"].values() for j in js]
    assert len(grouped) == len(set(grouped))
    with bullet(robot.urdf_path) as sim:
        assert set(sim.joints) == set(grouped)
        assert sim.root == robot.base_frame == "base_link"
        for tip in robot.tips:
            assert tip in sim.links
    model = Pin(robot.urdf_path)
    assert set(model.joints) == set(grouped) == set(robot.limits)
    for group, pose in robot.default_pose.items():
        assert list(pose) == list(robot.groups[group])
        assert all(robot.limits[j].contains(v) for j, v in pose.items())


def test_groups_and_limits_are_the_urdf_ones(robots):
    leap = robots["flexiv_leap"]
    assert leap.groups["arm_controller"] == tuple(f"joint{i}" for i in range(1, 8))
    assert leap.groups["hand_controller"] == tuple(str(i) for i in range(16))
    assert leap.limits["joint4"] == description.JointLimit(-1.8675, 2.6878, 2.4435, 64.0)
    assert leap.limits["1"] == description.JointLimit(-0.314, 2.23, 8.48, 0.95)
    assert leap.fingertips["hand_controller"] == ("index_tip", "middle_tip", "ring_tip", "thumb_tip")
    assert leap.end_effectors == {"arm_controller": "flange"}
    assert set(robots["flexiv_allegro"].default_pose["hand_controller"].values()) == {0.0, 0.3}
    movo = robots["movo"]
    assert set(movo.groups) == {"left_arm_controller", "right_arm_controller", "torso_controller", "head_controller",
                                "left_gripper_controller", "right_gripper_controller"}
    assert movo.groups["torso_controller"] == ("linear_joint",)
    assert movo.limits["linear_joint"] == description.JointLimit(0.0, 0.472, 0.20, 1000.0)
    assert movo.limits["left_shoulder_lift_joint"] == movo.limits["right_shoulder_lift_joint"]
    assert len(movo.groups["left_arm_controller"]) == len(movo.groups["right_arm_controller"]) == 7


# ------------------------------------------------------------------------------------------------ kinematics

@pytest.mark.parametrize("name", ASSEMBLIES)
def test_tip_kinematics_agree_between_pybullet_and_pinocchio(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(7)
    model = Pin(robot.urdf_path)
    frames = [*robot.tips, *(m.child for m in robot.mounts.values())]
    with bullet(robot.urdf_path) as sim:
        for _ in range(N_RANDOM):
            q = random_configuration(robot.limits, rng)
            sim.set(q)
            model.set(q)
            for frame in frames:
                a, b = sim.pose(frame), model.pose(frame)
                assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < TOL_M, (name, frame)
                assert np.allclose(a[:3, :3], b[:3, :3], atol=1e-6), (name, frame)


@pytest.mark.parametrize("part", ["leap_hand_right", "allegro_hand_right", "flexiv_rizon4s", "movo_jaco7_kg3"])
def test_part_kinematics_agree_between_pybullet_and_pinocchio(part):
    path = paths.urdf_path(part)
    limits = part_limits(path)
    model = Pin(path)
    tips = [link for link in assembly.links(assembly.parse_urdf(path)) if "tip" in link or link == "flange"]
    assert tips
    rng = np.random.default_rng(3)
    with bullet(path) as sim:
        for _ in range(5):
            q = random_configuration(limits, rng)
            sim.set(q)
            model.set(q)
            # pybullet's world is the root link; pinocchio's is the URDF root too
            for tip in tips:
                assert np.linalg.norm(sim.pose(tip)[:3, 3] - model.pose(tip)[:3, 3]) < TOL_M, (part, tip)


@pytest.mark.parametrize("name", sorted(HANDS))
def test_hand_sits_on_the_flange_at_the_mount_transform(robots, name):
    robot = robots[name]
    joint, parent, child = HANDS[name]
    mount = robot.mounts[joint]
    assert (mount.parent, mount.child) == (parent, child)
    expected = xyz_rpy_matrix(mount.xyz, mount.rpy)
    config = yaml.safe_load((CONFIG / f"{name}.yaml").read_text())["parts"][1]["mount"]
    assert np.allclose(expected, xyz_rpy_matrix(config["xyz"], config["rpy"]))
    rng = np.random.default_rng(11)
    model = Pin(robot.urdf_path)
    with bullet(robot.urdf_path) as sim:
        for _ in range(5):
            q = random_configuration(robot.limits, rng)
            sim.set(q)
            model.set(q)
            for kin in (sim, model):
                relative = np.linalg.inv(kin.pose(parent)) @ kin.pose(child)
                assert np.allclose(relative, expected, atol=TOL_M), (name, type(kin).__name__)


def test_hand_mount_is_configurable(tmp_path):
    config = yaml.safe_load((CONFIG / "flexiv_leap.yaml").read_text())
    config["parts"][1]["mount"].update(xyz=[0.01, 0.02, 0.03], rpy=[0.1, -0.2, 0.3])
    path = tmp_path / "flexiv_leap_moved.yaml"
    path.write_text(yaml.safe_dump(config))
    robot = description.load_robot(path, cache_dir=tmp_path)
    model = Pin(robot.urdf_path)
    model.set({})
    relative = np.linalg.inv(model.pose("flange")) @ model.pose("palm_lower")
    assert np.allclose(relative, xyz_rpy_matrix([0.01, 0.02, 0.03], [0.1, -0.2, 0.3]), atol=1e-12)


def test_movo_arms_at_the_published_offsets(robots):
    movo = robots["movo"]
    right, left = movo.mounts["right_kinova_joint"], movo.mounts["left_kinova_joint"]
    # movo_description/urdf/movo.urdf.xacro; M_PI = 3.14159 there
    assert (right.parent, right.child) == ("linear_actuator_link", "right_base_link")
    assert (left.parent, left.child) == ("linear_actuator_link", "left_base_link")
    assert np.allclose(right.xyz, (0.0261046, -0.13335, 0.2799937), atol=1e-12)
    assert np.allclose(left.xyz, (0.0261046, 0.13335, 0.2799937), atol=1e-12)
    published = yaml.safe_load((CONFIG / "movo.yaml").read_text())["parts"][1]["mount"]
    assert published["rpy"] == [-1.570795, 0.0, -1.570795]  # -M_PI/2 with M_PI = 3.14159, as published
    assert right.rpy == left.rpy == (-math.pi / 2, 0.0, -math.pi / 2)  # snapped: snap_right_angles_rad
    model = Pin(movo.urdf_path)
    for lift in (0.0, 0.472):
        model.set({"linear_joint": lift})
        # linear_joint origin (0.0771402 0 0.3938763) on the chassis at the wheel radius 0.0762
        torso = model.pose("linear_actuator_link")[:3, 3]
        assert np.allclose(torso, (0.0771402, 0.0, 0.0762 + 0.3938763 + lift), atol=1e-12)
        rel = np.linalg.inv(model.pose("linear_actuator_link")) @ model.pose("left_base_link")
        assert np.allclose(rel, xyz_rpy_matrix(left.xyz, left.rpy), atol=1e-12)


def test_mirrored_movo_arm_is_the_mirror_image(robots):
    movo = robots["movo"]
    mirror = assembly.reflection(movo.mirrored_groups["left_arm_controller"].plane)
    arm_links = ["base_link", "shoulder_link", "arm_half_1_link", "arm_half_2_link", "forearm_link",
                 "wrist_spherical_1_link", "wrist_spherical_2_link", "wrist_3_link", "ee_link"]
    assert movo.end_effectors["left_arm_controller"] == "left_ee_link"
    rng = np.random.default_rng(5)
    model = Pin(movo.urdf_path)
    with bullet(movo.urdf_path) as sim:
        for _ in range(N_RANDOM):
            q = random_configuration(movo.limits, rng)
            right = {j: q[j] for j in movo.groups["right_arm_controller"]}
            q.update(movo.mirrored_joint_values("left_arm_controller", right))
            assert all(movo.limits[j].contains(v) for j, v in q.items())
            sim.set(q)
            model.set(q)
            for kin in (sim, model):
                for link in arm_links:
                    r = kin.pose(f"right_{link}")[:3, 3]
                    left = kin.pose(f"left_{link}")[:3, 3]
                    assert np.linalg.norm(left - mirror @ r) < TOL_M, (type(kin).__name__, link)


# ------------------------------------------------------------------------------------------------ writing

@pytest.mark.parametrize("name", ASSEMBLIES)
def test_generated_urdf_loads_from_a_copy_elsewhere(robots, name, tmp_path, monkeypatch):
    robot = robots[name]
    written = description.write_urdf(robot, tmp_path / "a" / f"{name}.urdf")
    copy = tmp_path / "b" / "copy.urdf"
    copy.parent.mkdir()
    shutil.copy(written, copy)
    elsewhere = tmp_path / "c"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    for mesh in assembly.mesh_paths(ET.parse(copy).getroot()):
        assert Path(mesh).is_absolute() and Path(mesh).is_file(), mesh
    load_everywhere(copy)

    relative = description.write_urdf(robot, tmp_path / "d" / "nested" / f"{name}.urdf", relative_meshes=True)
    meshes = assembly.mesh_paths(ET.parse(relative).getroot())
    assert meshes and not any(Path(m).is_absolute() for m in meshes)
    assert all((relative.parent / m).is_file() for m in meshes)
    load_everywhere(relative, package_dirs=[str(relative.parent)])


def test_cache_is_content_addressed(tmp_path):
    a = description.load_robot(CONFIG / "flexiv_allegro.yaml", cache_dir=tmp_path)
    b = description.load_robot(CONFIG / "flexiv_allegro.yaml", cache_dir=tmp_path)
    assert a.urdf_path == b.urdf_path and len(list(tmp_path.glob("*.urdf"))) == 1


# ------------------------------------------------------------------------------------------------ assembly

def test_rpy_round_trip_and_mirrored_origin():
    rng = np.random.default_rng(0)
    for _ in range(200):
        rpy = rng.uniform(-math.pi, math.pi, 3)
        rpy[1] /= 2
        back = matrix_to_rpy(rpy_to_matrix(rpy))
        assert np.allclose(rpy_to_matrix(back), rpy_to_matrix(rpy), atol=1e-12)
    xyz, rpy = (0.1, -0.2, 0.3), (0.4, -0.5, 0.6)
    m = assembly.reflection("xz")
    mirrored_xyz, mirrored_rpy = assembly.mirrored_origin(xyz, rpy)
    assert np.allclose(mirrored_xyz, (0.1, 0.2, 0.3))
    assert np.allclose(rpy_to_matrix(mirrored_rpy), m @ rpy_to_matrix(rpy) @ m)
    assert assembly.mirrored_origin(xyz, rpy, mirror_rotation=False)[1] == rpy


def test_assembly_refuses_collisions_and_dropping_geometry():
    arm = assembly.parse_urdf(paths.urdf_path("flexiv_rizon4s"))
    with pytest.raises(ValueError, match="mass or geometry"):
        assembly.reroot(arm, "link3")
    arm = assembly.reroot(arm, "base_link")
    assert assembly.root_link(arm) == "base_link" and "world" not in assembly.links(arm)
    with pytest.raises(ValueError, match="names used twice"):
        assembly.attach(arm, arm, "flange", "again")
    twin = assembly.add_prefix(arm, "b_")
    both = assembly.attach(arm, twin, "flange", "flange_to_twin", (0, 0, 0.1), (0, 0, 0))
    assert len(assembly.movable_joints(both)) == 14 and "b_joint7" in assembly.joints(both)
    left = assembly.replace_prefix(assembly.reroot(assembly.parse_urdf(paths.urdf_path("movo_jaco7_kg3")),
                                                   "right_base_link"), "right_", "left_")
    assert all(name.startswith("left_") for name in assembly.links(left))
    assert all(j.find("parent").get("link").startswith("left_") for j in assembly.joints(left).values())


def test_bad_yaml_is_refused(tmp_path):
    config = yaml.safe_load((CONFIG / "flexiv_leap.yaml").read_text())
    config["groups"]["hand_controller"] = config["groups"]["hand_controller"][:-1]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="in no group: \\['15'\\]"):
        description.load_robot(path, cache_dir=tmp_path)
    config = yaml.safe_load((CONFIG / "flexiv_leap.yaml").read_text())
    config["default_pose"]["hand_controller"]["1"] = 3.0
    path.write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="outside the joint limits"):
        description.load_robot(path, cache_dir=tmp_path)
    assert not list(tmp_path.glob("*.urdf"))  # nothing cached for a refused robot
