"""The geometric backend on frames rendered by the simulator core (no DDS): plane, clusters, labels, messages."""

from __future__ import annotations

import numpy as np
import pytest

from contact_perception.core.cloud import RgbdFrame, StageTimer
from contact_perception.core.geometric import GeometricBackend, GeometricParams, _holes, fit_table_plane
from contact_perception.core.pipeline import Perception
from contact_perception.core.prompts import parse_prompt

EMPTY_SCENE = """\
scene: empty
table: {size_m: [0.8, 1.2], height_m: 0.75}
"""


def render(scene: str, noise: float = 0.0, view=None, size=(320, 240)):
    from sim_bridge.testing.simdata import SimCamera

    with SimCamera(scene, width=size[0], height=size[1], view=view) as sim:
        f = sim.render(noise, np.random.default_rng(0))
        masks = {n: np.isin(f.segmentation, sim.segment_ids(n)) for n in sim.scene_objects()}
        frame = RgbdFrame(f.rgb, f.depth_m, sim.intrinsics, sim.T_base_optical)
        centroids = {}
        k = sim.intrinsics
        for n, m in masks.items():
            rows, cols = np.nonzero(m & np.isfinite(f.depth_clean_m))
            if len(rows) == 0:
                continue
            z = f.depth_clean_m[rows, cols].astype(np.float64)
            pc = np.stack([(cols - k.cx) / k.fx * z, (rows - k.cy) / k.fy * z, z], axis=1)
            centroids[n] = (pc @ sim.T_base_optical[:3, :3].T + sim.T_base_optical[:3, 3]).mean(axis=0)
    return frame, masks, centroids


@pytest.fixture(scope="module")
def tabletop():
    return render("tabletop")


@pytest.fixture(scope="module")
def kitchen():
    return render("kitchen", size=(640, 480))


def best_object(region, masks, shape) -> tuple[str, float]:
    full = region.full(shape)
    ious = {n: (full & m).sum() / max((full | m).sum(), 1) for n, m in masks.items()}
    name = max(ious, key=ious.get)
    return name, ious[name]


def test_plane_fit_finds_the_level_table_among_other_surfaces():
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.4, 0.4, 3000), rng.uniform(-0.6, 0.6, 3000), rng.normal(0, 0.002, 3000)])
    wall = np.column_stack([np.full(4000, 0.5), rng.uniform(-0.6, 0.6, 4000), rng.uniform(-0.4, 0.4, 4000)])
    shelf = np.column_stack([rng.uniform(-0.4, 0.4, 1500), rng.uniform(-0.6, 0.6, 1500), np.full(1500, 0.3)])
    floor = np.column_stack([rng.uniform(-2, 2, 9000), rng.uniform(-2, 2, 9000), np.full(9000, -0.75)])
    pts = np.concatenate([table, wall, shelf, floor])
    plane = fit_table_plane(pts, np.array([0.0, 0.0, 1.0]), GeometricParams(), rng)
    assert plane is not None and plane.normal[2] > 0.999 and abs(plane.offset) < 0.003
    assert fit_table_plane(wall, np.array([0.0, 0.0, 1.0]), GeometricParams(), rng) is None  # nothing level


def test_holes_are_what_a_mask_encloses():
    ring = np.zeros((20, 20), bool)
    ring[5:15, 5:15] = True
    ring[8:12, 8:12] = False
    holes = _holes(ring)
    assert holes[8:12, 8:12].all() and holes.sum() == 16


def test_every_tabletop_object_is_one_cluster(tabletop):
    frame, masks, _ = tabletop
    clusters, why = GeometricBackend().clusters(frame, StageTimer())
    assert len(clusters) == 5, why
    matched = {best_object(c.region, masks, frame.shape) for c in clusters}
    assert {name for name, _ in matched} == set(masks)
    assert all(iou > 0.8 for _, iou in matched), matched


def test_prompts_pick_objects_by_colour_kind_and_position(tabletop):
    frame, masks, centroids = tabletop
    perception = Perception(GeometricBackend())
    result = perception.run(frame, ["red mug", "yellow duck", "red object on the right", "unicorn", "green duck"])
    got = {o.prompt: o for o in result.objects}
    assert best_object(got["red mug"].region, masks, frame.shape)[0] == "mug"
    assert best_object(got["yellow duck"].region, masks, frame.shape)[0] == "duck"
    assert best_object(got["red object on the right"].region, masks, frame.shape)[0] == "teddy"
    assert np.linalg.norm(got["red mug"].cloud.centroid - centroids["mug"]) < 0.01
    assert "cannot ground 'unicorn'" in result.unmatched["unicorn"]
    # No duck is green: the backend knows colours, not ducks, so the green object (duck-sized) it is.
    assert best_object(got["green duck"].region, masks, frame.shape)[0].startswith("blob")
    assert all(o.cloud.points.shape == (2048, 3) for o in result.objects)


def test_stacked_objects_are_split_and_kitchen_objects_found(kitchen):
    frame, masks, centroids = kitchen
    clusters, why = GeometricBackend().clusters(frame, StageTimer())
    names = {best_object(c.region, masks, frame.shape)[0] for c in clusters}
    assert {"plate", "bread", "cup", "milk", "toaster", "microwave"} <= names, why
    result = Perception(GeometricBackend()).run(frame, ["brown bread", "white plate", "blue cup"])
    got = {o.prompt: o for o in result.objects}
    assert best_object(got["brown bread"].region, masks, frame.shape)[0] == "bread"
    assert best_object(got["white plate"].region, masks, frame.shape)[0] == "plate"
    for prompt, name in (("brown bread", "bread"), ("blue cup", "cup")):
        assert np.linalg.norm(got[prompt].cloud.centroid - centroids[name]) < 0.01


def test_an_empty_table_gives_no_objects_and_says_so(tmp_path):
    scene = tmp_path / "empty.yaml"
    scene.write_text(EMPTY_SCENE)
    frame, _, _ = render(str(scene), view=((0.9, 0.0, 1.35), (0.0, 0.0, 0.75), 55.0))
    result = Perception(GeometricBackend()).run(frame, ["*", "red mug"])
    assert result.objects == []
    assert "nothing stands on the table" in result.unmatched["*"]
    assert "nothing stands on the table" in result.message


def test_no_table_in_view():
    frame, _, _ = render("tabletop", view=((0.0, 0.0, 3.0), (1.0, 0.0, 4.0), 50.0))  # looking at the sky
    backend = GeometricBackend()
    result = backend.segment(frame, [parse_prompt("cup")], 1, StageTimer())
    assert result.detections == [] and "table plane" in result.unmatched["cup"]
