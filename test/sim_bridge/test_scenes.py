"""The simulated worlds: scene files build reproducibly, know every body, move as physics says."""

import math

import numpy as np
import pybullet as p
import pytest

from contact_common.conversions import Intrinsics
from contact_common.errors import ContactError, error_code
from contact_geometry.meshes import connected_components
from contact_geometry.rotations import matrix_to_rotation_vector, quaternion_to_matrix, rotation_vector_to_matrix
from sim_bridge.core.camera import PybulletCamera, look_at
from sim_bridge.core.contact_forces import apply_contact_forces
from sim_bridge.core.deformables import PlasticineParams, TshirtParams, cloth_mesh, plasticine_mesh
from sim_bridge.core.scene import build_scene, decode_segmentation
from sim_bridge.core.scene_config import SceneConfigError, parse_scene_config
from sim_bridge.core.scene_library import available_scenes, load_scene_config

SCENES = ["kitchen", "tabletop", "cloth", "rope", "plasticine"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sim_assets")


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.fixture(scope="module")
def kitchen_client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def state(scene):
    """Every pose and soft-body node of a scene, by name."""
    out = {}
    for name, obj in scene.objects.items():
        out[name] = scene.soft_nodes(name) if obj.soft else scene.get_pose(name)
        for b in obj.bodies[1:]:
            out[f"{name}/{b}"] = np.array(p.getBasePositionAndOrientation(b, physicsClientId=scene.client)[0])
    return out


def test_every_scene_file_is_available():
    assert set(SCENES) <= set(available_scenes())


@pytest.mark.parametrize("name", SCENES)
def test_scene_builds_reproducibly_under_two_seeds(name, cache):
    config = load_scene_config(name)
    a, b = p.connect(p.DIRECT), p.connect(p.DIRECT)
    try:
        s0 = state(build_scene(a, config, seed=0, cache_dir=cache))
        s0_again = state(build_scene(b, config, seed=0, cache_dir=cache))
        assert s0.keys() == s0_again.keys()
        for key in s0:
            np.testing.assert_allclose(s0[key], s0_again[key], atol=1e-9, err_msg=key)
        scene1 = build_scene(a, config, seed=1, cache_dir=cache)  # rebuilding in a used client
        s1 = state(scene1)
        assert all(np.all(np.isfinite(v)) for v in s1.values())
        if name == "tabletop":
            assert len(scene1.names) == 2 + 5  # floor, table and the default N = 5
            differs = s0.keys() != s1.keys() or any(not np.allclose(s0[k], s1[k], atol=1e-3) for k in s0)
            assert differs, "a different seed must give a different tabletop"
        # reset(seed) returns to the very same world
        np.testing.assert_allclose(state(scene1.reset(0))[scene1.names[-1]], s0[scene1.names[-1]], atol=1e-9)
    finally:
        p.disconnect(a)
        p.disconnect(b)


@pytest.mark.parametrize("name", SCENES)
def test_segmentation_table_covers_every_visible_body_and_link(name, client, cache):
    scene = build_scene(client, name, seed=3, cache_dir=cache)
    view = scene.config.view
    camera = PybulletCamera(Intrinsics.from_fov(320, 240, math.radians(view.fov_deg)))
    frame = camera.render(client, look_at(view.eye, view.target, view.up))
    table = scene.segmentation_table()
    values = {int(v) for v in np.unique(frame.segmentation) if v >= 0}
    assert values, "nothing rendered"
    unknown = values - table.keys()
    assert not unknown, f"segmentation values without an entry: {[(v & 0xFFFFFF, (v >> 24) - 1) for v in unknown]}"
    seen = {table[v] for v in values}
    body, _ = decode_segmentation(frame.segmentation)
    for v in values:  # the table's keys follow pybullet's encoding
        obj, part = table[v]
        assert scene.objects[obj].parts[(v & 0xFFFFFF, (v >> 24) - 1)] == part
    assert np.all(body[frame.segmentation < 0] == -1)
    assert {o for o, _ in seen} >= set(scene.names) - {"floor"} - ({"bread"} if name == "kitchen" else set())
    if name == "kitchen":
        assert {("microwave", "door"), ("microwave", "handle"), ("fridge", "door"), ("cup", "body")} <= seen
        door = scene.mask(frame.segmentation, "microwave", "door")
        assert door.sum() > 20 and not np.any(door & scene.mask(frame.segmentation, "fridge"))


# The robot each scene is set for (the tasks' documented combinations); the camera must see past it.
ROBOT_SCENES = [("flexiv_leap", name) for name in SCENES] + [("movo", "rope"), ("movo", "cloth"), ("movo", "tabletop")]


@pytest.mark.parametrize(("robot", "name"), ROBOT_SCENES)
def test_the_scene_view_sees_every_object_past_the_robot_at_its_start_pose(robot, name):
    # Perception runs with the arm at its start pose: a view from behind it saw the tabletop through the arm (30-60 %
    # of the objects' pixels hidden, at least one object entirely in every seed), and perception then worked on
    # slivers. Each object's pixels with the robot in place, against the same view with the robot moved away.
    from sim_bridge.core.world import SimWorld, WorldSpec

    world = SimWorld(WorldSpec(robot=robot, scene=name, seed=3))
    try:
        view = world.scene.config.view
        camera = PybulletCamera(Intrinsics.from_fov(320, 240, math.radians(view.fov_deg)))
        T = look_at(view.eye, view.target, view.up)
        names = [n for n in world.scene.names if n not in ("floor", "table")]
        before = camera.render(world.client, T).segmentation
        robot_bodies = [b for b in (world.robot_id, world.pedestal_id) if b is not None]
        for body in robot_bodies:
            _, quat = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
            p.resetBasePositionAndOrientation(body, [100.0, 100.0, -100.0], quat, physicsClientId=world.client)
        alone = camera.render(world.client, T).segmentation
        hidden = {}
        for obj in names:
            seen_alone = int(world.scene.mask(alone, obj).sum())
            assert seen_alone > 0, f"{name}: the view does not see {obj!r} even without the robot"
            hidden[obj] = 1.0 - world.scene.mask(before, obj).sum() / seen_alone
        worst = max(hidden, key=hidden.get)
        assert hidden[worst] <= 0.05, (f"{robot} hides {hidden[worst]:.0%} of {worst!r} in the {name} view "
                                       f"({ {k: round(v, 2) for k, v in hidden.items()} })")
    finally:
        world.close()


def test_articulation_by_name(kitchen_client, cache):
    scene = build_scene(kitchen_client, "kitchen", seed=0, cache_dir=cache)
    assert scene.joint_names("microwave") == ["door_hinge"]
    assert scene.link_parents("microwave") == {"body": None, "door": "body", "handle": "door"}
    lo, hi = scene.joint_limits("microwave")["door_hinge"]
    assert lo == 0.0 and hi == pytest.approx(math.radians(110))
    assert scene.joint_positions("microwave")["door_hinge"] == pytest.approx(0.0, abs=1e-6)
    handle_closed = scene.link_pose("microwave", "handle")[:3, 3]

    scene.set_joint_positions("microwave", {"door_hinge": math.pi / 2})
    assert scene.joint_positions("microwave")["door_hinge"] == pytest.approx(math.pi / 2, abs=1e-9)
    scene.step(120)  # the door's friction holds it open
    assert scene.joint_positions("microwave")["door_hinge"] == pytest.approx(math.pi / 2, abs=1e-3)
    handle_open = scene.link_pose("microwave", "handle")[:3, 3]
    # The door opens towards the robot (-x, the cabinet faces it) and swings about a vertical axis.
    assert handle_open[0] < handle_closed[0] - 0.2
    assert handle_open[2] == pytest.approx(handle_closed[2], abs=1e-3)

    scene.set_joint_positions("fridge", {"door_hinge": math.radians(45)})
    assert scene.joint_positions("fridge")["door_hinge"] == pytest.approx(math.radians(45), abs=1e-9)
    with pytest.raises(ContactError, match="outside its limits") as err:
        scene.set_joint_positions("microwave", {"door_hinge": math.radians(150)})
    assert err.value.code == error_code("INVALID_INPUT")
    with pytest.raises(ContactError, match="no joint"):
        scene.set_joint_positions("microwave", {"hinge": 0.1})


def test_spawn_and_remove(kitchen_client, cache):
    scene = build_scene(kitchen_client, "kitchen", seed=0, cache_dir=cache)
    n_bodies = p.getNumBodies(physicsClientId=kitchen_client)
    block = {"name": "block", "type": "box", "xy": [-0.25, 0.4], "z": 0.05, "params": {"size_m": [0.05, 0.05, 0.05]}}
    obj = scene.spawn(block)
    assert "block" in scene.names and ("block", "body") in scene.segmentation_table().values()
    assert scene.label(obj.root) == ("block", "body")
    scene.step(240)
    pose = scene.get_pose("block")
    assert pose[:3, 3] == pytest.approx([-0.25, 0.4, scene.table_top_z], abs=3e-3)  # fell onto the table

    T = np.eye(4)
    T[:3, 3] = [-0.3, -0.45, 0.9]
    scene.spawn({"name": "ball", "type": "sphere"}, T_world_object=T)
    np.testing.assert_allclose(scene.get_pose("ball"), T, atol=1e-9)
    with pytest.raises(ContactError, match="already taken"):
        scene.spawn({"name": "block", "type": "box"})
    with pytest.raises(ContactError, match="deformable world"):
        scene.spawn({"name": "rag", "type": "cloth"})

    scene.remove("block")
    scene.remove("ball")
    assert "block" not in scene.names and ("block", "body") not in scene.segmentation_table().values()
    assert p.getNumBodies(physicsClientId=kitchen_client) == n_bodies
    with pytest.raises(ContactError, match="no object"):
        scene.get_pose("block")


@pytest.mark.parametrize("name", ["cloth", "rope", "plasticine"])
def test_deformable_scenes_run_ten_seconds_stably(name, client, cache):
    scene = build_scene(client, name, seed=0, cache_dir=cache)
    table = scene.config.table
    top = scene.table_top_z
    lo_xy = np.asarray(table.center_xy) - np.asarray(table.size_m) / 2
    hi_xy = np.asarray(table.center_xy) + np.asarray(table.size_m) / 2

    def points():
        out = {}
        for obj_name, obj in scene.objects.items():
            if obj.soft:
                out[obj_name] = scene.soft_nodes(obj_name)
            elif obj.type == "rope":
                out[obj_name] = np.array([scene.link_pose(obj_name, link)[:3, 3] for link in obj.parts.values()])
        return out

    start = points()
    scene.step(round(10.0 / scene.timestep_s))
    assert scene.time_s == pytest.approx(10.0)
    for obj_name, pts in points().items():
        assert np.all(np.isfinite(pts)), obj_name
        # On the table: inside its outline, not below its top, not blown up.
        assert np.all(pts[:, :2] > lo_xy) and np.all(pts[:, :2] < hi_xy), obj_name
        assert pts[:, 2].min() > top - 0.01, obj_name
        assert pts[:, 2].max() < top + 0.12, obj_name
        # Nothing flew about: each node stays near where it settled.
        assert np.abs(pts - start[obj_name]).max() < 0.05, obj_name
        if scene.objects[obj_name].soft and scene.objects[obj_name].type != "plasticine":
            assert np.ptp(pts[:, 2]) < 0.03, f"{obj_name} should lie flat"


def test_cloth_and_volume_meshes():
    shirt = cloth_mesh(TshirtParams())
    assert 100 < len(shirt.vertices) <= 3500
    assert connected_components(shirt.faces, len(shirt.vertices)) == 1
    fine = cloth_mesh(TshirtParams(spacing_m=0.01))  # 3489 vertices: the finest within the limit
    assert len(fine.vertices) <= 3500 and connected_components(fine.faces, len(fine.vertices)) == 1
    with pytest.raises(ValueError, match="3500"):
        cloth_mesh(TshirtParams(spacing_m=0.008))
    lump = plasticine_mesh(PlasticineParams())
    assert len(lump.points) == 125 and np.all(lump.volumes() > 0)
    p_ = PlasticineParams()
    assert p_.mu_pa >= 2000 and p_.lambda_pa == pytest.approx(2.5 * p_.mu_pa)


# A free-floating brick whose inertial frame is offset and rotated from its link frame.
BRICK_URDF = """<?xml version="1.0"?>
<robot name="brick"><link name="body">
  <inertial><origin xyz="0.02 -0.01 0.015" rpy="0.3 -0.2 0.5"/><mass value="1.7"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0015"/></inertial>
  <visual><geometry><box size="0.2 0.1 0.06"/></geometry></visual>
  <collision><geometry><box size="0.2 0.1 0.06"/></geometry></collision>
</link></robot>
"""


def test_apply_contact_forces_matches_newton_euler(client, cache, tmp_path):
    (tmp_path / "brick.urdf").write_text(BRICK_URDF)
    config = parse_scene_config(
        {
            "floor": False,
            "physics": {"gravity": [0, 0, 0], "linear_damping": 0.0, "angular_damping": 0.0, "settle_s": 0.0},
            "objects": [
                {
                    "name": "brick",
                    "type": "urdf",
                    "support": "floor",
                    "xy": [0.1, -0.2],
                    "z": 1.0,
                    "rpy_deg": [10, 20, 30],
                    "params": {"file": str(tmp_path / "brick.urdf"), "use_file_inertia": True},
                },
            ],
        },
        name="free_flight",
    )
    scene = build_scene(client, config, seed=0, cache_dir=cache)
    body = scene.objects["brick"].root
    mass, _, inertia, com_pos, com_orn = p.getDynamicsInfo(body, -1, physicsClientId=client)[:5]
    inertia = np.asarray(inertia)
    T_link_com = np.eye(4)
    T_link_com[:3, :3], T_link_com[:3, 3] = quaternion_to_matrix(com_orn), com_pos
    assert mass == pytest.approx(1.7)

    T0 = scene.get_pose("brick")
    com0 = T0 @ T_link_com
    points = com0[:3, 3] + np.array([[0.1, 0.05, 0.0], [-0.1, 0.0, 0.03], [0.0, -0.05, -0.03]])
    forces = np.array([[0.0, 0.0, 0.6], [0.3, 0.2, 0.0], [-0.1, 0.0, 0.2]])
    duration = 1.0
    dp, dR = apply_contact_forces(scene, "brick", points, forces, duration)

    # Newton: the centre of mass moves by F/m T²/2, whatever the rotation.
    T1 = scene.get_pose("brick")
    d_com = (T1 @ T_link_com)[:3, 3] - com0[:3, 3]
    expected = forces.sum(axis=0) / mass * duration**2 / 2
    assert np.linalg.norm(d_com - expected) < 0.01 * np.linalg.norm(expected)
    np.testing.assert_allclose(dp, T1[:3, 3] - T0[:3, 3], atol=1e-12)

    # Euler: integrate the body-frame equations like pybullet (semi-implicit: velocity first), in the
    # principal frame of the inertia; the points ride on the body, the forces keep their world direction.
    dt, n = scene.timestep_s, round(duration / scene.timestep_s)
    R = com0[:3, :3].copy()
    r_body = (points - com0[:3, 3]) @ com0[:3, :3]  # rows: R0ᵀ (p - c)
    omega = np.zeros(3)
    for _ in range(n):
        torque = sum(np.cross(r, R.T @ f) for r, f in zip(r_body, forces))
        omega = omega + dt * (torque - np.cross(omega, inertia * omega)) / inertia
        R = R @ rotation_vector_to_matrix(omega * dt)
    expected_rot = matrix_to_rotation_vector(R @ com0[:3, :3].T)
    assert np.linalg.norm(expected_rot) > 0.5  # a real rotation, not a near-zero one
    assert np.linalg.norm(dR - expected_rot) < 0.03 * np.linalg.norm(expected_rot)
    # The link frame turned with the centre-of-mass frame.
    np.testing.assert_allclose(matrix_to_rotation_vector(T1[:3, :3] @ T0[:3, :3].T), dR, atol=1e-9)


def test_apply_contact_forces_refuses_soft_bodies_and_bad_shapes(client, cache):
    scene = build_scene(client, "plasticine", seed=0, cache_dir=cache)
    with pytest.raises(ContactError, match="soft body") as err:
        apply_contact_forces(scene, "plasticine", [[0, 0, 0.8]], [[0, 0, 1]], 0.1)
    assert err.value.code == error_code("UNSUPPORTED")
    with pytest.raises(ContactError, match=r"\(K, 3\)"):
        apply_contact_forces(scene, "table", [[0, 0, 0.8]], [[0, 1]], 0.1)


def test_wrong_config_keys_fail_with_clear_messages(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("table: {}\nobjects:\n  - name: cup\n    type: cup\n    params: {diamter_m: 0.08}\n")
    with pytest.raises(SceneConfigError) as err:
        load_scene_config(path)
    message = str(err.value)
    assert str(path) in message and "objects[0] (cup).params" in message
    assert "unknown key 'diamter_m'" in message and "did you mean 'diameter_m'" in message

    cases = {
        "table: {}\nphysic: {}\n": "unknown key 'physic' (did you mean 'physics'?)",
        "table: {}\nobjects:\n  - {name: a, type: microwav}\n": "unknown type 'microwav' (did you mean 'microwave'?)",
        "table: {height_m: tall}\n": "table.height_m: must be a finite number",
        "objects:\n  - {name: a, type: box}\n": "'table' but the scene has no table",
        "table: {}\nobjects:\n  - {name: a, type: box, on: table}\n": "quote it",
        "table: {}\nobjects:\n  - {name: a, type: box}\n  - {name: a, type: box}\n": "'a' is already taken",
        "physics: {timestep_s: 1/0}\n": "physics.timestep_s: must be a number",
        "table: {}\ntable: {}\n": "duplicate key 'table'",
        "table: {}\nobjects:\n  - {name: a, type: urdf, params: {file: nowhere.urdf}}\n": "no file matches",
    }
    for text, expected in cases.items():
        path.write_text(text)
        with pytest.raises(SceneConfigError, match=None) as err:
            load_scene_config(path)
        assert expected in str(err.value), (text, str(err.value))
        assert str(path) in str(err.value)
    with pytest.raises(SceneConfigError, match="unknown scene 'kitchn'") as err:
        load_scene_config("kitchn")
    assert isinstance(err.value, KeyError) and str(err.value).startswith("unknown scene")
    with pytest.raises(KeyError, match="no such scene file"):
        load_scene_config(tmp_path / "missing.yaml")


def test_a_refused_world_leaves_no_physics_server_behind(monkeypatch):
    # sim_node's ~/reset_scene builds the new world before it drops the old one; a refused scene, robot or a build
    # that failed used to leave its pybullet server connected, its memory held (fuzzing: +494 MiB in 30 requests).
    import sim_bridge.core.world as world_module
    from sim_bridge.core.world import SimWorld, WorldSpec

    def servers() -> int:
        return sum(bool(p.isConnected(i)) for i in range(1024))

    before = servers()
    for spec, code in ((WorldSpec(scene="no_such_scene"), "SCENE_NOT_FOUND"),
                       (WorldSpec(robot="no_such_robot"), "INVALID_INPUT")):
        with pytest.raises(ContactError) as refused:
            SimWorld(spec)
        assert refused.value.code == error_code(code)
    assert servers() == before

    def broken_build(*_args, **_kwargs):
        raise RuntimeError("a mesh that would not load")

    monkeypatch.setattr(world_module, "build_scene", broken_build)
    with pytest.raises(RuntimeError, match="would not load"):
        SimWorld(WorldSpec(scene="tabletop"))
    assert servers() == before
