"""The rules backend on what perception really gives: the kitchen and the rope built in pybullet, rendered from
their scene view, segmented by the ground-truth backend of the perception core (single-view clouds, boxes from
the visible points), then decomposed.  Checked against the simulator: the inferred hinge against the door joint,
the opened door against the door rendered and perceived at that angle, the cup's goal inside the microwave, the
letter on the table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contact_common.conversions import Intrinsics
from contact_planner.core.task.backend import TaskDecomposer
from contact_planner.core.task.scene import Perceived, Scene

p = pytest.importorskip("pybullet")

KITCHEN_PROMPTS = ["cup", "microwave", "microwave door", "the handle of the microwave door", "milk box", "plate",
                   "bread", "toaster", "fridge", "fridge door", "fridge door handle"]


class Sim:
    def __init__(self, name: str, cache):
        from contact_perception.core.ground_truth import GroundTruthBackend, parse_link_parents
        from sim_bridge.core.camera import PybulletCamera, look_at
        from sim_bridge.core.scene import build_scene
        from sim_bridge.core.scene_library import load_scene_config

        self.client = p.connect(p.DIRECT)
        config = load_scene_config(name)
        self.scene = build_scene(self.client, config, seed=0, cache_dir=cache)
        self.camera = PybulletCamera(Intrinsics.from_fov(640, 480, math.radians(config.view.fov_deg)))
        self.T = look_at(config.view.eye, config.view.target, config.view.up)
        self.backend = GroundTruthBackend(parse_link_parents(["handle:door"]))
        self.backend.set_table([(v, o, ln) for v, (o, ln) in self.scene.segmentation_table().items()])

    def perceive(self, prompts) -> list[Perceived]:
        from contact_perception.core.cloud import RgbdFrame
        from contact_perception.core.pipeline import Perception

        f = self.camera.render(self.client, self.T)
        frame = RgbdFrame(f.rgb, f.depth_m.astype(np.float32), self.camera.intrinsics, self.T,
                          segmentation=f.segmentation)
        result = Perception(self.backend).run(frame, prompts)
        assert [o.label for o in result.objects] == list(prompts), result.message
        return [Perceived(f"obj_{i}", o.label,
                          np.r_[o.cloud.centroid, Rotation.from_matrix(o.cloud.rotation).as_quat()], o.cloud.size,
                          o.cloud.points.astype(np.float64)) for i, o in enumerate(result.objects)]

    def close(self):
        p.disconnect(self.client)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("sim_assets")


@pytest.fixture(scope="module")
def kitchen_sim(cache):
    sim = Sim("kitchen", cache)
    yield sim
    sim.close()


def hinge_of(sim: Sim, name: str) -> np.ndarray:
    obj = sim.scene.object(name)
    body, j = obj.joints["door_hinge"]
    return np.asarray(p.getLinkState(body, j, physicsClientId=sim.client)[4])  # the joint frame's origin


def test_put_the_cup_in_the_microwave_from_perceived_clouds(kitchen_sim):
    objs = kitchen_sim.perceive(KITCHEN_PROMPTS)
    result = TaskDecomposer().decompose("put the cup in the microwave", objs)
    door, cup = result.decomposition.subtasks
    assert (door.object_label, cup.object_label) == ("microwave door", "cup")
    # the inferred hinge is the simulator's (the joint frame sits on the hinge line)
    note = next(line for line in result.decomposition.reasoning.splitlines() if "hinge inferred" in line)
    point = np.array([float(v) for v in note.split("axis through [")[1].split("]")[0].split(",")])
    assert np.linalg.norm(point[:2] - hinge_of(kitchen_sim, "microwave")[:2]) < 0.015
    # the cup's goal (its box centre) lies inside the microwave's compartment, on its floor
    sc = Scene(objs)
    cup_obj = sc.by_id[cup.object_id]
    last = np.asarray(cup.waypoints[-1])
    centre = last[:3] + Rotation.from_quat(last[3:]).apply(cup_obj.offset)
    body = kitchen_sim.scene.object("microwave").bodies[0]
    lo, hi = p.getAABB(body, -1, physicsClientId=kitchen_sim.client)
    assert np.all(centre[:2] > np.asarray(lo[:2]) + 0.04) and np.all(centre[:2] < np.asarray(hi[:2]) - 0.04)
    assert lo[2] < centre[2] - cup_obj.size[2] / 2 < lo[2] + 0.05


def test_the_opened_door_is_where_the_simulator_puts_it(kitchen_sim):
    objs = kitchen_sim.perceive(KITCHEN_PROMPTS)
    result = TaskDecomposer().decompose("open the microwave door", objs)
    (door,) = result.decomposition.subtasks
    sc = Scene(objs)
    d = sc.by_id[door.object_id]
    last = np.asarray(door.waypoints[-1])
    planned = last[:3] + Rotation.from_quat(last[3:]).apply(d.offset)
    kitchen_sim.scene.set_joint_positions("microwave", {"door_hinge": math.pi / 2})
    try:
        seen = Scene(kitchen_sim.perceive(["microwave", "microwave door"])).by_id["obj_1"]
    finally:
        kitchen_sim.scene.set_joint_positions("microwave", {"door_hinge": 0.0})
    assert np.linalg.norm(planned[:2] - seen.position[:2]) < 0.03  # box centres; a single view sees part of it


def test_completion_leaves_the_parts_as_seen(kitchen_sim):
    # The task graph completes every cloud by symmetry (grasps from behind need the back of an object); a door's
    # hidden half is inside its body, and a completed door grew a back face there that the refinement reached for.
    from contact_perception.core.cloud import CloudParams, RgbdFrame
    from contact_perception.core.pipeline import Perception

    f = kitchen_sim.camera.render(kitchen_sim.client, kitchen_sim.T)
    frame = RgbdFrame(f.rgb, f.depth_m.astype(np.float32), kitchen_sim.camera.intrinsics, kitchen_sim.T,
                      segmentation=f.segmentation)
    prompts = ["microwave door", "the handle of the microwave door", "cup"]
    seen, completed = (Perception(kitchen_sim.backend, CloudParams(completion=c)).run(frame, prompts).objects
                       for c in ("none", "symmetric"))
    for a, b in zip(seen[:2], completed[:2], strict=True):
        assert np.array_equal(a.cloud.points, b.cloud.points), a.label
    assert not np.array_equal(seen[2].cloud.points, completed[2].cloud.points)  # the cup is completed


def test_the_rope_letter_lies_on_the_table_where_the_rope_is(cache):
    sim = Sim("rope", cache)
    try:
        objs = sim.perceive(["rope"])
        (step,) = TaskDecomposer().decompose("rearrange the rope into the letter U", objs).decomposition.subtasks
        t = np.asarray(step.point_targets)
        lo, hi = sim.scene.aabb("rope")
    finally:
        sim.close()
    assert np.allclose(t[:, 2], (lo[2] + hi[2]) / 2, atol=0.01)
    assert np.linalg.norm(t.mean(axis=0)[:2] - (lo[:2] + hi[:2]) / 2) < 0.1
    assert np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1)) == pytest.approx(0.6, rel=0.1)


@pytest.mark.parametrize("degrees", [45.0, 90.0])
def test_an_open_door_is_seen_open_and_closes_onto_the_body(kitchen_sim, degrees):
    closed = Scene(kitchen_sim.perceive(["microwave", "microwave door"])).by_id["obj_1"]
    kitchen_sim.scene.set_joint_positions("microwave", {"door_hinge": math.radians(degrees)})
    try:
        objs = kitchen_sim.perceive(["microwave", "microwave door", "the handle of the microwave door", "cup"])
    finally:
        kitchen_sim.scene.set_joint_positions("microwave", {"door_hinge": 0.0})
    result = TaskDecomposer().decompose("close the microwave door", objs)
    note = next(line for line in result.decomposition.reasoning.splitlines() if "hinge inferred" in line)
    seen = float(note.split("opening now ")[1].split(" deg")[0])
    assert seen == pytest.approx(degrees, abs=10.0)
    point = np.array([float(v) for v in note.split("axis through [")[1].split("]")[0].split(",")])
    assert np.linalg.norm(point[:2] - hinge_of(kitchen_sim, "microwave")[:2]) < 0.04
    (step,) = result.decomposition.subtasks
    door = Scene(objs).by_id[step.object_id]
    last = np.asarray(step.waypoints[-1])
    planned = last[:3] + Rotation.from_quat(last[3:]).apply(door.offset)
    assert np.linalg.norm(planned[:2] - closed.position[:2]) < 0.05  # single views of two sides of the door
    steps = TaskDecomposer().decompose("put the cup in the microwave", objs).decomposition.subtasks
    assert [s.object_label for s in steps] == (["cup"] if degrees > 60 else ["microwave door", "cup"])
