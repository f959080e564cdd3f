"""The ``sim`` block of a robot YAML (sim_bridge.core.robot_physics) and what SimWorld makes of it: the simulated
LEAP's finger motors push no harder than the real driver's Goal Current allows, its fingertips have the pads'
friction and torsional friction; bad blocks fail with INVALID_INPUT naming the key."""

from __future__ import annotations

import pybullet as p
import pytest

from contact_common.errors import ContactError, error_code
from sim_bridge.core.robot_physics import parse_robot_physics
from sim_bridge.core.world import SimWorld, WorldSpec
from sim_bridge.testing import grasp_lift as gl

GROUPS = {"arm": ("j1", "j2"), "hand": ("f1", "f2")}
LINKS = {"base", "tip"}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "box.yaml"
    path.write_text(gl.scene_yaml((0.06, 0.06, 0.12), 0.1, -0.2))
    return str(path)


def test_parse_groups_joints_and_links():
    phys = parse_robot_physics({"effort_limits": {"hand": 0.2, "j1": 5},
                                "link_dynamics": {"tip": {"lateral_friction": 1.0, "spinning_friction": 0.003}}},
                               GROUPS, LINKS, "r.yaml")
    assert phys.effort_limits == {"f1": 0.2, "f2": 0.2, "j1": 5.0}
    assert phys.link_dynamics == {"tip": {"lateralFriction": 1.0, "spinningFriction": 0.003}}
    assert parse_robot_physics(None, GROUPS, LINKS, "r.yaml").effort_limits == {}


@pytest.mark.parametrize("block, words", [
    ({"efforts": {}}, "unknown keys ['efforts']"),
    ({"effort_limits": {"leg": 1.0}}, "'leg' is neither a group"),
    ({"effort_limits": {"hand": 0.0}}, "must be > 0"),
    ({"effort_limits": {"hand": "strong"}}, "is not a number"),
    ({"link_dynamics": {"nail": {"lateral_friction": 1.0}}}, "no link 'nail'"),
    ({"link_dynamics": {"tip": {"grip": 1.0}}}, "unknown keys ['grip']"),
    ({"link_dynamics": {"tip": {"lateral_friction": float("nan")}}}, "must be finite"),
    ({"link_dynamics": {"tip": {}}}, "non-empty mapping"),
    ([1, 2], "sim must be a mapping"),
])
def test_bad_blocks_name_the_key(block, words):
    with pytest.raises(ContactError) as err:
        parse_robot_physics(block, GROUPS, LINKS, "r.yaml")
    assert err.value.code == error_code("INVALID_INPUT")
    assert "r.yaml" in err.value.message and words in err.value.message


def peak_torque(world: SimWorld, joint: str, step_rad: float, steps: int = 60) -> float:
    """The largest motor torque [N m] the joint's servo applies after a step of its target."""
    i = world.joint_names.index(joint)
    q0 = world.robot_state()[0][i]
    world.command({joint: q0 + step_rad})
    peak = 0.0
    for _ in range(steps):
        world.step()
        peak = max(peak, abs(world.robot_state()[2][i]))
    return peak


def test_leap_fingers_are_capped_at_the_goal_current_torque_and_tips_have_pads(scene):
    world = SimWorld(WorldSpec(robot="flexiv_leap", scene=scene))
    try:
        assert world.limits["1"].effort == pytest.approx(0.95)  # the URDF's stall rating
        assert peak_torque(world, "1", 1.0) == pytest.approx(0.18, rel=1e-3)  # the motor saturates at the cap
        index = {name: j for j, name in world.link_names.items()}
        for tip in ("index_tip", "middle_tip", "ring_tip", "thumb_tip"):
            info = p.getDynamicsInfo(world.robot_id, index[tip], physicsClientId=world.client)
            assert info[1] == pytest.approx(1.0) and info[7] == pytest.approx(0.005)  # lateral, spinning
    finally:
        world.close()


def test_a_robot_without_a_sim_block_uses_the_urdf_efforts(scene):
    world = SimWorld(WorldSpec(robot="flexiv_allegro", scene=scene))
    try:
        joint = world.robot.groups["hand_controller"][1]
        assert world.physics.effort_limits == {}
        assert peak_torque(world, joint, 1.0) > 2 * 0.18  # no cap below the URDF's effort
    finally:
        world.close()
