"""The rules backend of the task decomposer: every task family with varied phrasings, checked against the
geometry (hinge arcs, containers, table, letters, folds), the error codes, determinism and the strict schema."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contact_common.errors import ContactError, error_code
from contact_planner.benchmarks.task_scenes import TABLE_Z, box, cloth, kitchen, rope, scene
from contact_planner.core.task.backend import DecomposerConfig, TaskDecomposer
from contact_planner.core.task.model import decomposition_schema
from contact_planner.core.task.rules import RulesBackend
from contact_planner.core.task.validation import problems

RULES = RulesBackend()


def run(instruction, objs):
    sc = scene(objs)
    d = RULES.decompose(instruction, sc)
    assert problems(d, sc) == [], problems(d, sc)
    return d, sc


def wp(step):
    return np.asarray(step.waypoints, dtype=float)


def yaw_of(q):
    return Rotation.from_quat(q).as_euler("xyz")[2]


@pytest.mark.parametrize("instruction", [
    "put the cup in the microwave",
    "Place the mug inside the oven.",
    "could you put the cup into the microwave?",
    "please move the mug in the microwave",
])
def test_put_in_a_closed_microwave_opens_its_door_first(instruction):
    d, sc = run(instruction, kitchen())
    assert [s.object_id for s in d.subtasks] == ["obj_1", "obj_8"]
    door, put = d.subtasks
    assert door.object_type == "articulated" and "handle" in door.part
    # the door turns about the vertical hinge at the edge away from the handle (y = 0.67, x = -0.02)
    hinge = np.array([-0.02, 0.67])
    radius = np.linalg.norm(np.array([-0.03, 0.48]) - hinge)
    assert np.allclose(np.linalg.norm(wp(door)[:, :2] - hinge, axis=1), radius, atol=0.01)
    assert np.allclose(wp(door)[:, 2], sc.by_id["obj_1"].position[2])
    assert math.degrees(abs(yaw_of(wp(door)[-1, 3:]) - yaw_of(sc.by_id["obj_1"].pose[3:]))) % 360 == pytest.approx(
        90.0, abs=0.5)
    assert wp(door)[-1, 0] < -0.15  # opened outwards (towards the robot, -x), not into the body
    assert put.object_type == "rigid" and put.end_action == "release"
    last = wp(put)[-1]
    assert sc.by_id["obj_0"].contains(last[:3])
    assert last[2] - 0.095 / 2 == pytest.approx(TABLE_Z + 0.03 + 0.005, abs=1e-3)  # on the floor inside
    assert np.allclose(wp(put)[0, :2], sc.by_id["obj_8"].position[:2])  # lifted first


def test_put_in_an_open_microwave_goes_straight_in():
    d, sc = run("put the cup in the microwave", kitchen(door_open_deg=90.0))
    assert [s.object_id for s in d.subtasks] == ["obj_8"]
    assert sc.by_id["obj_0"].contains(wp(d.subtasks[0])[-1, :3])


def test_open_and_close_follow_the_hinge_arc_both_ways():
    closed = scene(kitchen()).by_id["obj_1"].pose
    d, _ = run("close the microwave door", kitchen(door_open_deg=90.0))
    (step,) = d.subtasks
    assert np.allclose(wp(step)[-1, :2], closed[:2], atol=0.015)
    turn = Rotation.from_quat(wp(step)[-1, 3:]) * Rotation.from_quat(closed[3:]).inv()
    assert turn.magnitude() < math.radians(2)
    d, _ = run("open the oven", kitchen(door_open_deg=45.0))
    assert len(d.subtasks[0].waypoints) == 2  # 45 -> 90 deg in 22.5 deg steps


def test_a_door_without_a_perceived_handle_is_hinged_from_its_offset_and_says_so():
    d, _ = run("open the microwave", kitchen(with_handles=False))
    assert "handle not perceived" in d.reasoning
    assert np.allclose(np.linalg.norm(wp(d.subtasks[0])[:, :2] - [-0.02, 0.67], axis=1), 0.19, atol=0.015)


def test_the_fridge_door_is_hinged_away_from_its_handle():
    d, _ = run("open the refrigerator", kitchen())
    arc = wp(d.subtasks[0])
    assert np.allclose(np.linalg.norm(arc[:, :2] - [-0.25, -1.45], axis=1), 0.3, atol=0.02)


def test_already_closed_is_nothing_to_do():
    d, _ = run("shut the fridge", kitchen())
    assert d.subtasks == [] and "already closed" in d.reasoning


@pytest.mark.parametrize("instruction", ["put the milk box on the table", "place the carton onto the counter"])
def test_put_on_the_table_finds_a_free_spot(instruction):
    d, sc = run(instruction, kitchen())
    (step,) = d.subtasks
    last = wp(step)[-1]
    assert last[2] - 0.1 == pytest.approx(TABLE_Z + 0.005, abs=2e-3)
    for o in sc.objects:
        if o.id != "obj_9" and o.bottom < TABLE_Z + 0.05:
            assert np.any(np.abs(last[:2] - o.position[:2]) > o.half_extent[:2] + 0.035), o.label


def test_put_on_an_object_sets_it_on_its_top():
    d, sc = run("set the toast on the dish", kitchen())
    last = wp(d.subtasks[0])[-1]
    assert np.allclose(last[:2], sc.by_id["obj_6"].position[:2])
    assert last[2] == pytest.approx(sc.by_id["obj_6"].top + 0.008 + 0.005, abs=1e-3)


def milk_in_fridge():
    objs = [o for o in kitchen() if o.id != "obj_9"]
    return [*objs, box("obj_9", "milk box", (0.05, -1.15, 0.85), (0.07, 0.07, 0.2))]


def test_take_out_of_the_fridge_opens_it_and_ends_outside_holding():
    d, sc = run("take the milk out of the fridge", milk_in_fridge())
    assert [s.object_id for s in d.subtasks] == ["obj_4", "obj_9"]
    out = d.subtasks[1]
    assert out.end_action == "hold"
    assert not sc.by_id["obj_3"].contains(wp(out)[-1, :3])
    with pytest.raises(ContactError) as e:
        RULES.decompose("remove the milk from the fridge", scene(kitchen()))  # not inside
    assert e.value.code == error_code("INVALID_INPUT")


def test_breakfast_follows_the_seed_sequence():
    d, sc = run("prepare breakfast", milk_in_fridge())
    assert [s.instruction for s in d.subtasks] == [
        "open the fridge door", "take the milk box out of the fridge", "put the milk box on the table",
        "put the bread into the toaster", "put the bread on the plate"]
    toast = wp(d.subtasks[3])[-1]
    bread = sc.by_id["obj_7"]
    up = Rotation.from_quat(toast[3:]).apply(np.eye(3)[int(np.argmin(bread.size))])
    assert abs(up[2]) < 0.05  # the slice stands upright in the slot
    assert sc.by_id["obj_5"].contains(toast[:3])
    d2, _ = run("make breakfast", kitchen())
    assert len(d2.subtasks) == 2 and "already stands on the table" in d2.reasoning


def test_multi_step_instructions_share_state():
    d, _ = run("open the microwave, then put the mug in it and close the microwave door", kitchen())
    assert [s.instruction for s in d.subtasks] == ["open the microwave door", "put the cup in the microwave",
                                                    "close the microwave door"]
    assert np.allclose(wp(d.subtasks[2])[0], wp(d.subtasks[0])[-2], atol=1e-6)  # closes from where it was left


def test_pick_push_pull_rotate():
    sc = scene(kitchen())
    cup = sc.by_id["obj_8"].pose
    d, _ = run("pick up the mug", kitchen())
    assert d.subtasks[0].end_action == "hold" and wp(d.subtasks[0])[-1, 2] > cup[2] + 0.1
    d, _ = run("push the cup to the left by 5 cm", kitchen())
    assert np.allclose(wp(d.subtasks[0])[-1, :3] - cup[:3], [0, 0.05, 0], atol=1e-6)
    d, _ = run("drag the cup 20 mm to the right", kitchen())
    assert np.allclose(wp(d.subtasks[0])[-1, :3] - cup[:3], [0, -0.02, 0], atol=1e-6)
    d, _ = run("pull the cup", kitchen())
    assert np.allclose(wp(d.subtasks[0])[-1, :3] - cup[:3], [-0.1, 0, 0], atol=1e-6)
    d, _ = run("rotate the milk box by 90 degrees clockwise", kitchen())
    milk = sc.by_id["obj_9"].pose
    turn = Rotation.from_quat(wp(d.subtasks[0])[-1, 3:]) * Rotation.from_quat(milk[3:]).inv()
    assert np.allclose(turn.as_rotvec(), [0, 0, -math.pi / 2], atol=1e-6)
    d, _ = run("turn the mug 45 degrees counterclockwise", kitchen())
    turn = Rotation.from_quat(wp(d.subtasks[0])[-1, 3:]) * Rotation.from_quat(cup[3:]).inv()
    assert np.allclose(turn.as_rotvec(), [0, 0, math.pi / 4], atol=1e-6)


@pytest.mark.parametrize(("instruction", "letter"), [
    ("rearrange the rope into the letter U", "U"), ("pull the rope into the shape of N", "N"),
    ("make an S with the cable", "S"), ("form a u-shape with the rope", "U"),
])
def test_rope_letters_have_the_rope_length(instruction, letter):
    d, sc = run(instruction, rope())
    (step,) = d.subtasks
    assert step.object_type == "rope" and step.target_shape == letter and step.waypoints == []
    t = np.asarray(step.point_targets)
    assert t.shape == (20, 3)
    assert np.allclose(t[:, 2], sc.by_id["rope_0"].position[2], atol=0.01)
    assert np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1)) == pytest.approx(0.6, rel=0.1)
    if letter == "U":  # both ends at the letter's top (+x), the bend nearest the robot
        assert t[0, 0] == pytest.approx(t[:, 0].max(), abs=1e-6) and t[-1, 0] == pytest.approx(t[:, 0].max(), abs=1e-6)


def test_fold_the_towel_and_the_tshirt_in_three_stages():
    sc = scene(cloth())
    for instruction, oid in (("fold the towel", "c0"), ("please fold the T-shirt", "c1")):
        d, _ = run(instruction, cloth())
        assert len(d.subtasks) == 3 and {s.object_id for s in d.subtasks} == {oid}
        c = sc.by_id[oid]
        for k, s in enumerate(d.subtasks, start=1):
            t = np.asarray(s.point_targets)
            assert s.object_type == "cloth" and t.shape == (5, 3)
            assert np.all(np.abs(t[:, :2] - c.position[:2]) <= c.half_extent[:2] + 1e-6)
            assert np.allclose(t[:, 2], c.bottom + 0.01 * k)


@pytest.mark.parametrize(("instruction", "code"), [
    ("dance a jig", "TASK_NOT_UNDERSTOOD"),
    ("", "TASK_NOT_UNDERSTOOD"),
    ("put the cup", "TASK_NOT_UNDERSTOOD"),
    ("open the door", "TASK_NOT_UNDERSTOOD"),  # which: microwave or fridge
    ("put the banana in the microwave", "UNKNOWN_TASK_OBJECT"),
    ("put the cup in the dishwasher", "UNKNOWN_TASK_OBJECT"),
    ("fold the cloth", "UNKNOWN_TASK_OBJECT"),
    ("open the toaster", "UNKNOWN_TASK_OBJECT"),  # no door perceived
])
def test_errors_have_codes_and_say_what_is_understood_or_perceived(instruction, code):
    with pytest.raises(ContactError) as e:
        RULES.decompose(instruction, scene(kitchen()))
    assert e.value.code == error_code(code), e.value.message
    if code == "TASK_NOT_UNDERSTOOD" and instruction in ("dance a jig", "", "put the cup"):
        assert "I understand" in e.value.message
    if code == "UNKNOWN_TASK_OBJECT" and "banana" in instruction:
        assert "banana" in e.value.message and "cup (id obj_8)" in e.value.message


def test_decompositions_are_deterministic():
    a = TaskDecomposer().decompose("prepare breakfast", milk_in_fridge())
    b = TaskDecomposer(DecomposerConfig()).decompose("prepare breakfast", list(milk_in_fridge()))
    assert a.decomposition.model_dump() == b.decomposition.model_dump() and a.backend_used == "rules"


def test_the_schema_is_strict():
    def walk(node):
        if isinstance(node, dict):
            if node.get("type") == "object":
                assert node["additionalProperties"] is False
                assert sorted(node["required"]) == sorted(node["properties"])
            assert "$ref" not in node
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    schema = decomposition_schema()
    walk(schema)
    assert list(schema["properties"]) == ["reasoning", "subtasks"]  # the reasoning comes first


def single_view_cup():
    """The cup as one view from -x sees it: the near half of its wall, its lower part hidden behind the plate's
    rim, the frame at the points' centroid, the box extended down to the table (as perception does)."""
    rng = np.random.default_rng(1)
    a = rng.uniform(math.pi / 2, 3 * math.pi / 2, 600)
    z = rng.uniform(TABLE_Z + 0.04, TABLE_Z + 0.095, 600)
    pts = np.c_[-0.16 + 0.04 * np.cos(a), -0.22 + 0.04 * np.sin(a), z]
    centroid = pts.mean(axis=0)
    local = pts - centroid
    size = np.array([np.ptp(local[:, 0]), np.ptp(local[:, 1]), TABLE_Z + 0.095 - TABLE_Z])
    objs = [o for o in kitchen() if o.id != "obj_8"]
    return [*objs, box("obj_8", "cup", centroid, size, 0.0, pts)]


def test_waypoints_are_of_the_request_frame_not_the_box():
    objs = single_view_cup()
    sc = scene(objs)
    cup = sc.by_id["obj_8"]
    frame = next(o for o in objs if o.id == "obj_8").pose
    assert np.allclose(cup.frame_pose, frame)
    assert cup.bottom == pytest.approx(TABLE_Z, abs=1e-4)  # the box reaches the table, the centroid does not
    assert cup.position[2] < frame[2]
    d, _ = run("put the cup on the plate", objs)
    last = wp(d.subtasks[0])[-1]
    box_centre = last[:3] + Rotation.from_quat(last[3:]).apply(cup.offset)
    assert box_centre[2] - cup.size[2] / 2 == pytest.approx(sc.by_id["obj_6"].top + 0.005, abs=1e-6)
    d, _ = run("rotate the cup by 180 degrees", objs)
    for w in wp(d.subtasks[0]):  # the box turns about its own centre; the frame's origin swings round it
        assert np.allclose(w[:3] + Rotation.from_quat(w[3:]).apply(cup.offset), cup.position, atol=1e-6)
    assert np.linalg.norm(wp(d.subtasks[0])[-1, :2] - frame[:2]) > 0.01


@pytest.mark.parametrize(("change", "said"), [
    # The cup's cloud 0.8 m below its box moved the box there, and the rules planned waypoints above the workspace
    # (an INTERNAL_ERROR, found by bench/fuzz.py).
    ({"points": np.random.default_rng(0).uniform(-0.05, 0.05, (64, 3))}, "outside its box"),
    ({"size": np.array([1e300, 1e300, 1e300])}, "is over 10 m"),  # the rules' geometry overflowed
    ({"pose": np.r_[1e12, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}, "farther than 100 m"),
])
def test_objects_no_camera_perceives_are_invalid_input(change, said):
    import dataclasses

    objects = [dataclasses.replace(o, **change) if o.label == "cup" else o for o in kitchen()]
    with pytest.raises(ContactError) as err:
        TaskDecomposer().decompose("put the cup on the plate", objects)
    assert err.value.code == error_code("INVALID_INPUT") and said in err.value.message and "obj_8" in err.value.message
